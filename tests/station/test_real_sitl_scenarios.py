"""Every shipped copter scenario flown on real ArduPilot SITL and on the built-in simulator
(``gcs run --backend ...``, each a child process): the outcomes must agree.

Real SITL runs inside a loopback-only network namespace (``unshare -rn``: it binds every
interface).  Skipped, with the reason, where ``ARDUPILOT_SITL_BIN`` is unset or no namespace can
be made.  Both backends fly at 10x; the station reports whether its control loop kept up with
the vehicles' clock (``control_loop`` in summary.json).  A run that did not keep up (a busy
machine) says nothing about the simulator, so that backend is flown once more at 4x; a run that
still did not keep up fails the test with the numbers.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.scenario import load_scenario
from sitl import ardupilot

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
COPTER_SCENARIOS = sorted(p.stem for p in SCENARIOS.glob("*.toml")
                          if load_scenario(p).fleet.uav_kind == "copter")
SPEEDUPS = (10.0, 4.0)  # the second only when the loop did not keep up at the first
COVERAGE_TOLERANCE = 0.03

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(600)]


def _require_real_sitl() -> None:
    if not os.environ.get(ardupilot.BIN_ENV):
        pytest.skip(f"{ardupilot.BIN_ENV} is not set (no real ArduPilot SITL binaries here)")
    if not ardupilot.can_isolate():
        pytest.skip("cannot create a loopback-only network namespace (unshare -rn failed); "
                    "real SITL binds every interface, so it is only run isolated")


def fly(scenario: str, backend: str, out: Path) -> dict:
    """``gcs run`` one scenario on one backend (at 4x again if the loop fell behind at 10x)."""
    for speedup in SPEEDUPS:
        argv = [sys.executable, "-m", "gcs", "run", str(SCENARIOS / f"{scenario}.toml"),
                "--backend", backend, "--speedup", f"{speedup:g}", "--out", str(out), "--quiet"]
        if backend == "ardupilot":
            argv = ardupilot.isolated_argv(argv)
        done = subprocess.run(argv, capture_output=True, text=True, timeout=540)
        assert done.returncode == 0, f"{backend} {scenario}: {done.stderr[-3000:]}"
        summary: dict = json.loads((out / "summary.json").read_text())
        if kept_up(summary):
            return summary
    raise AssertionError(f"{backend} {scenario}: the station's control loop did not keep up "
                         f"with the vehicles even at {SPEEDUPS[-1]:g}x (machine too busy): "
                         f"{_outcome(summary)}")


def kept_up(summary: dict) -> bool:
    return bool(summary["control_loop"]["kept_up"]) and summary["links_lost"] == 0


def _outcome(s: dict) -> dict:
    keys = ("coverage_fraction", "longest_gap_s", "threats_total", "threats_cleared",
            "threats_persistent", "threats_not_inspected_in_time", "replans", "phase",
            "min_keep_out_clearance_m", "speedup_achieved", "control_loop")
    return {k: s.get(k) for k in keys}


@pytest.mark.parametrize("scenario", COPTER_SCENARIOS)
def test_real_sitl_flies_the_scenario_as_the_builtin_simulator_does(
    scenario: str, tmp_path: Path
) -> None:
    _require_real_sitl()
    real = fly(scenario, "ardupilot", tmp_path / "ardupilot")
    builtin = fly(scenario, "builtin", tmp_path / "builtin")
    both = f"ardupilot {_outcome(real)}\nbuiltin   {_outcome(builtin)}"
    assert real["backend"] == "ardupilot" and builtin["backend"] == "builtin"
    assert abs(real["coverage_fraction"] - builtin["coverage_fraction"]) <= COVERAGE_TOLERANCE, \
        both
    for key in ("threats_total", "threats_cleared", "threats_persistent", "phase"):
        assert real[key] == builtin[key], f"{key} differs\n{both}"
    assert real["threats_open"] == 0 and builtin["threats_open"] == 0, both
    for s in (real, builtin):
        if s["min_keep_out_clearance_m"] is not None:  # a persistent threat: keep-out respected
            assert s["min_keep_out_clearance_m"] >= 0.0, both
    # Both flew the whole mission on the vehicles' clock, not a truncated one.
    assert real["sim_duration_s"] > 0.5 * builtin["sim_duration_s"], both
