from __future__ import annotations

from pathlib import Path

import pytest

from gcs.scenario import Scenario, load_scenario, parse_scenario

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


@pytest.fixture
def scenario_path() -> object:
    def get(name: str) -> Path:
        return SCENARIOS / f"{name}.toml"

    return get


def scenario_text(name: str) -> str:
    return (SCENARIOS / f"{name}.toml").read_text()


def scenario_with(name: str, replace: dict[str, str] | None = None, extra: str = "") -> Scenario:
    """A shipped scenario with some lines replaced (exact text) and TOML appended."""
    text = scenario_text(name)
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    return parse_scenario(text + "\n" + extra, source=f"{name} (modified)")


def shipped(name: str) -> Scenario:
    return load_scenario(SCENARIOS / f"{name}.toml")
