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
import statistics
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
# figure14's 16 dispatches make one flight's coverage vary from run to run on either backend
# (measured on a quiet machine, session 5: real 0.638-0.661, sd 0.008 over 5 runs; built-in
# 0.647-0.668, sd 0.010 over 4), so its coverage is the mean of two flights per backend (the
# comparison's own spread then 0.009 instead of 0.013); the others have at most two dispatches.
FLIGHTS = {"figure14": 2}

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(1200)]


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
    reals, builtins = [], []
    for k in range(FLIGHTS.get(scenario, 1)):  # alternating, so that both see the same machine
        reals.append(fly(scenario, "ardupilot", tmp_path / f"ardupilot-{k}"))
        builtins.append(fly(scenario, "builtin", tmp_path / f"builtin-{k}"))
    both = "\n".join([f"ardupilot {_outcome(s)}" for s in reals]
                     + [f"builtin   {_outcome(s)}" for s in builtins])
    coverage_real = statistics.fmean(s["coverage_fraction"] for s in reals)
    coverage_builtin = statistics.fmean(s["coverage_fraction"] for s in builtins)
    assert abs(coverage_real - coverage_builtin) <= COVERAGE_TOLERANCE, both
    for real, builtin in zip(reals, builtins, strict=True):
        assert real["backend"] == "ardupilot" and builtin["backend"] == "builtin"
        for key in ("threats_total", "threats_cleared", "threats_persistent", "phase"):
            assert real[key] == builtin[key], f"{key} differs\n{both}"
        assert real["threats_open"] == 0 and builtin["threats_open"] == 0, both
        for s in (real, builtin):
            if s["min_keep_out_clearance_m"] is not None:  # a persistent threat: keep-out kept
                assert s["min_keep_out_clearance_m"] >= 0.0, both
        # Both flew the whole mission on the vehicles' clock, not a truncated one.
        assert real["sim_duration_s"] > 0.5 * builtin["sim_duration_s"], both
