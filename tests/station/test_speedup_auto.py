"""``--speedup auto``: its parsing, and what counts as a speed-up the machine held."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from gcs.station.speedup import HELD_FRACTION, held, parse_speedup

STATIC = str(Path(__file__).resolve().parents[2] / "scenarios" / "static.toml")


def test_speedup_is_a_number_or_auto() -> None:
    assert parse_speedup("auto") == "auto" and parse_speedup(" AUTO ") == "auto"
    assert parse_speedup("7.5") == 7.5
    with pytest.raises(argparse.ArgumentTypeError, match="neither a number nor 'auto'"):
        parse_speedup("fast")


def _summary(kept_up: bool, achieved: float, links_lost: int = 0) -> dict:
    return {"control_loop": {"kept_up": kept_up, "ticks": 100, "late_ticks": 0},
            "speedup_achieved": achieved, "links_lost": links_lost}


def test_held_needs_the_loop_on_time_the_speedup_achieved_and_no_lost_link() -> None:
    assert held(_summary(True, 9.9), 10.0)
    assert not held(_summary(False, 9.9), 10.0)  # the loop fell behind
    assert not held(_summary(True, HELD_FRACTION * 10.0 - 0.1), 10.0)  # the simulator lagged
    assert not held(_summary(True, 9.9, links_lost=1), 10.0)  # a link taken for lost
    assert not held({"speedup_achieved": 9.9}, 10.0)  # no loop report: not known to hold


def test_the_cli_refuses_a_bad_speedup_in_one_line(capsys: pytest.CaptureFixture[str],
                                                   tmp_path) -> None:
    from gcs.cli import main

    with pytest.raises(SystemExit) as info:
        main(["run", STATIC, "--out", str(tmp_path), "--speedup", "fast"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "'fast' is neither a number nor 'auto'" in err and err.count("\n") == 1
    assert main(["run", STATIC, "--out", str(tmp_path), "--speedup",
                 "-1"]) == 2
