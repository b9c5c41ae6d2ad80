"""The shipped scenarios on the fast path (in-process simulated copters, simulated clock).

Same station code as the flown runs; coverage is measured from the recorded positions."""

from __future__ import annotations

import json
import math
import statistics
from pathlib import Path

import pytest

from gcs.commands.run import check_flyable, run_fast
from gcs.station.state import EventKind

from .conftest import shipped


async def _run(name: str, tmp_path: Path) -> dict:
    s = shipped(name)
    summary = await run_fast(s, tmp_path, tmp_path / "m.sqlite", check_flyable(s))
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["coverage_fraction"] == summary["coverage_fraction"]
    for f in ("events.jsonl", "trajectory.csv", "trajectories.png", "fuel.png", "coverage.png"):
        assert (tmp_path / f).stat().st_size > 0, f
    return summary


@pytest.mark.parametrize("name", ["static", "moving"])
async def test_minimum_team_covers_the_convoy(name: str, tmp_path: Path) -> None:
    summary = await _run(name, tmp_path)
    assert summary["coverage_fraction"] >= 0.99
    start, end = summary["coverage_window_s"]
    assert end - start > 60.0  # a real window, not a few samples


async def test_one_uav_fewer_leaves_gaps(tmp_path: Path) -> None:
    from .conftest import scenario_with

    s = scenario_with("static", {"uav_count = 4": "uav_count = 3",
                                 "require_minimum_team = true": "require_minimum_team = false"})
    summary = await run_fast(s, tmp_path, tmp_path / "m.sqlite", "static")
    assert summary["coverage_fraction"] < 0.99
    assert summary["longest_gap_s"] > 0.5
    events = (tmp_path / "events.jsonl").read_text()
    assert "team-below-minimum" in events


async def test_figure12_clears_one_and_replans_around_the_persistent(tmp_path: Path) -> None:
    summary = await _run("figure12", tmp_path)
    assert summary["threats_cleared"] == 1
    assert summary["threats_persistent"] == 1
    assert summary["replans"] >= 1
    assert summary["min_keep_out_clearance_m"] is not None
    assert summary["min_keep_out_clearance_m"] >= 0.0  # the convoy kept out of the circle
    assert summary["phase"] == "complete"


async def test_figure14_clears_all_sixteen_with_balanced_fuel(tmp_path: Path) -> None:
    summary = await _run("figure14", tmp_path)
    assert summary["threats_cleared"] == 16
    assert summary["threats_not_inspected_in_time"] == 0
    assert summary["fuel_imbalance"] <= 1.10
    users = {json.loads(line)["data"].get("uav_id") for line in
             (tmp_path / "events.jsonl").read_text().splitlines()
             if json.loads(line)["kind"] == "decision"}
    assert users == {"uav-1", "uav-2"}  # both were sent: the balance is the policy's doing


async def test_copters_fly_the_dubins_references_at_speed_v_and_radius_r(tmp_path: Path) -> None:
    """In steady static protection each copter's track has speed v and curvature radius R."""
    from gcs.station.scenario_run import build_fast_station, start_escort

    s = shipped("static")
    run = build_fast_station(s, tmp_path / "m.sqlite")
    await start_escort(run.station)
    await run.station.run()
    v, big_r = s.fleet.cruise_speed_m_s, s.fleet.turn_radius_m
    formed = run.station.events(kind=EventKind.TEAM_FORMED)[0].time_s
    for uid in s.uav_ids():
        pts = [(r[0], r[2], r[3]) for r in run.recorder.rows if r[1] == uid and r[0] > formed]
        pts = pts[::10]  # one sample per second
        speeds, radii = [], []
        for (t0, x0, y0), (_t1, x1, y1), (t2, x2, y2) in zip(pts, pts[1:], pts[2:], strict=False):
            a, b = math.dist((x0, y0), (x1, y1)), math.dist((x1, y1), (x2, y2))
            c = math.dist((x0, y0), (x2, y2))
            area2 = abs((x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0))
            radii.append(a * b * c / (2.0 * area2))
            speeds.append((a + b) / (t2 - t0))
        assert statistics.median(speeds) == pytest.approx(v, rel=0.03), uid
        assert statistics.median(radii) == pytest.approx(big_r, rel=0.03), uid
