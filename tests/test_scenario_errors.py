"""Every ScenarioError is one line that names the file (findings.md F2, F2b)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.errors import ScenarioError
from gcs.scenario import load_scenario, parse_scenario

FIGURE12 = (Path(__file__).resolve().parents[1] / "scenarios" / "figure12.toml").read_text()


def test_a_file_that_is_not_utf8_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(FIGURE12.encode() + 'description = "Défilé"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg and "not UTF-8 text" in msg and "\n" not in msg, msg


@pytest.mark.parametrize("key", ["\n", "a\nb", "tab\there", "\x00", "bell\x07", "\u2028"])
def test_a_key_with_control_characters_is_quoted_in_one_line(key: str) -> None:
    escaped = "".join(f"\\u{ord(c):04x}" for c in key)  # TOML's escapes
    text = f'"{escaped}" = 1\n' + FIGURE12  # an unknown top-level key, before the tables
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, source="bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml: ") and "\n" not in msg and "\r" not in msg, repr(msg)
    assert ascii(key) in msg and "Extra inputs are not permitted" in msg, msg


def test_a_printable_key_is_shown_as_it_is() -> None:
    with pytest.raises(ScenarioError, match=r"^bad\.toml: colour: Extra inputs"):
        parse_scenario("colour = 1\n" + FIGURE12, source="bad.toml")
