"""Mission rules on the fast path: decisions follow the policy, geofence and fuel reserve."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

from gcs.geo import EnuPoint
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind, UavRole

from .conftest import SCENARIOS, scenario_with, shipped


async def _run(s, tmp_path: Path):  # type: ignore[no-untyped-def]
    run = build_fast_station(s, tmp_path / "m.sqlite")
    await start_escort(run.station)
    await run.station.run()
    return run


async def test_each_decision_picks_the_policys_argmin(tmp_path: Path) -> None:
    run = await _run(shipped("figure14"), tmp_path)
    decisions = run.station.decisions(limit=100)
    assert len(decisions) == 16
    for d in decisions:
        reach = [c for c in d.costs if c.can_reach_in_time]
        assert {c.uav_id for c in d.costs} == {"uav-1", "uav-2"}  # every free UAV's cost
        key = ((lambda c: c.projected_fuel_if_chosen) if d.policy == "P"
               else (lambda c: c.projected_max_fuel_if_chosen))
        assert d.chosen_uav_id == min(reach, key=key).uav_id
        for c in d.costs:  # P's objective is f_i + Q(Va) T_i with T_i > 0
            assert c.projected_fuel_if_chosen > c.fuel_now
            assert c.time_to_clear_s > 0


async def test_setpoints_outside_the_geofence_are_pulled_in(tmp_path: Path) -> None:
    # a fence 20 m east of the convoy: the protection orbits (R = 30 m) reach beyond it
    s = scenario_with("static", {
        "vertices = [[-200.0, -200.0], [250.0, -200.0], [250.0, 200.0], [-200.0, 200.0]]":
        "vertices = [[-200.0, -200.0], [40.0, -200.0], [40.0, 200.0], [-200.0, 200.0]]",
        "duration_s = 150.0": "duration_s = 80.0"})
    run = await _run(s, tmp_path)
    clamps = run.station.events(EventKind.GEOFENCE_CLAMPED)
    assert clamps
    fence = run.station.geofence
    for e in clamps:  # the message says which of the two it was, and the data agrees
        outside = not fence.contains(EnuPoint(e.data["x_m"], e.data["y_m"]))
        assert e.data["braking"] is not outside
        assert e.message == (f"{e.data['uav_id']}'s setpoint was outside the geofence and was "
                             "pulled inside" if outside else f"{e.data['uav_id']} would have "
                             "overshot the geofence at its speed: it was stopped inside")
    xs = [row[2] for row in run.recorder.rows if row[7]]
    assert max(xs) <= 40.0 + 1.5  # the copter brakes onto the fence (overshoot < 1.5 m)


async def test_fuel_reserve_sends_the_uav_home(tmp_path: Path) -> None:
    s = scenario_with("static", {"fuel_capacity = 0.01": "fuel_capacity = 0.0001",
                                 "duration_s = 150.0": "duration_s = 200.0"})
    run = await _run(s, tmp_path)
    reserve = run.station.events(EventKind.FUEL_RESERVE)
    assert {e.data["uav_id"] for e in reserve} == {"uav-1", "uav-2", "uav-3", "uav-4"}
    limit = 0.9 * 0.0001
    assert all(e.data["fuel_used_kg"] >= limit for e in reserve)
    snap = run.station.snapshot()
    assert all(u.role == UavRole.RETURNING_TO_LAUNCH for u in snap.uavs)
    homes = {f"uav-{i + 1}": (5.0 * i, 0.0) for i in range(4)}
    for u in snap.uavs:  # landed at (or on the way to) home, never left to fly on
        assert math.dist((u.position.x_m, u.position.y_m), homes[u.uav_id]) < 2.0 or u.in_air


def test_gcs_run_fast_from_the_command_line(tmp_path: Path) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "run", str(SCENARIOS / "static.toml"), "--out",
         str(tmp_path), "--backend", "fast", "--quiet"],
        capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "coverage" in out.stdout
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["coverage_fraction"] >= 0.99


def test_gcs_run_unflyable_scenario_fails_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((SCENARIOS / "static.toml").read_text().replace(
        "uav_count = 4", "uav_count = 2"))
    out = subprocess.run(
        [sys.executable, "-m", "gcs", "run", str(bad), "--out", str(tmp_path / "o"),
         "--backend", "fast"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "needs at least 4" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o" / "summary.json").exists()


async def test_hold_switches_to_static_orbits_and_resume_drives_on(tmp_path: Path) -> None:
    from gcs.station.state import CommandKind, ProtectionMode

    run = build_fast_station(shipped("moving"), tmp_path / "m.sqlite")
    marks: dict[str, float] = {}

    def operator(m, now: float) -> None:  # type: ignore[no-untyped-def]
        if m.start_time_s is None:
            return
        t = now - m.start_time_s
        if "hold" not in marks and t >= 80.0:
            marks["hold"] = now
            m.operator_command(CommandKind.HOLD_CONVOY)
        elif "hold" in marks and "resume" not in marks and t >= 140.0:
            marks["resume"] = now
            marks["x_held"] = m.convoy.position.x_m
            m.operator_command(CommandKind.RESUME_CONVOY)

    run.station.hooks.insert(0, operator)
    await start_escort(run.station)
    await run.station.run()
    modes = [(e.time_s, e.data["mode"]) for e in run.station.events(
        EventKind.PROTECTION_REPLANNED, limit=1000)]
    assert any(marks["hold"] <= t < marks["resume"] and mode == ProtectionMode.STATIC
               for t, mode in modes)
    assert any(t >= marks["resume"] and mode == ProtectionMode.MOVING for t, mode in modes)
    held = [c for c in run.recorder.convoy if marks["hold"] + 10 <= c[0] <= marks["resume"]]
    assert max(c[1] for c in held) - min(c[1] for c in held) < 1.0  # it really stopped
    assert run.station.snapshot().phase.value == "complete"
    assert run.station.snapshot().convoy.position.x_m > marks["x_held"] + 100.0


async def _uav2_refuses_until(s, tmp_path: Path, accept_at_s: float):  # type: ignore[no-untyped-def]
    """Fly ``s`` with uav-2 refusing every command (DENIED) until ``accept_at_s`` of mission
    time; the run and uav-2's vehicle-error events."""
    run = build_fast_station(s, tmp_path / "m.sqlite")
    run.vehicles["uav-2"].deny_commands = True

    def accept_later(m, now_s: float) -> None:  # type: ignore[no-untyped-def]
        if now_s >= accept_at_s:
            run.vehicles["uav-2"].deny_commands = False

    run.station.hooks.append(accept_later)
    await start_escort(run.station)
    await run.station.run()
    errors = [e for e in run.station.events(EventKind.VEHICLE_ERROR)
              if e.data.get("vehicle_id") == "uav-2"]
    return run, errors


async def test_a_refused_launch_is_retried_and_the_uav_joins_when_it_is_accepted(
    tmp_path: Path,
) -> None:
    """uav-2 refuses its first launches (DENIED) and accepts one after ~3 s of mission time:
    the retries (back-off 2 s, then 4 s) get it up and the team forms with all three."""
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"})
    run, errors = await _uav2_refuses_until(s, tmp_path, 3.0)
    assert [e.data["retry"] for e in errors] == [True, True]  # refused at t = 0 and t = 2
    assert errors[0].time_s < 0.25 and 2.0 <= errors[1].time_s - errors[0].time_s <= 2.25
    teams = [e.data["team"] for e in run.station.events(EventKind.TEAM_FORMED)]
    assert teams and "uav-2" in teams[0]
    assert run.station.snapshot().phase.value == "complete"


async def test_a_launch_refused_every_time_leaves_the_uav_out_after_bounded_retries(
    tmp_path: Path,
) -> None:
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"})
    run = build_fast_station(s, tmp_path / "m.sqlite")
    run.vehicles["uav-2"].deny_commands = True
    await start_escort(run.station)
    await run.station.run()
    errors = [e for e in run.station.events(EventKind.VEHICLE_ERROR)
              if e.data.get("vehicle_id") == "uav-2"]
    assert [e.data["retry"] for e in errors] == [True, True, True, False]
    gaps = [b.time_s - a.time_s for a, b in itertools.pairwise(errors)]
    for gap, backoff in zip(gaps, (2.0, 4.0, 8.0), strict=True):  # one tick of slack each
        assert backoff - 1e-6 <= gap <= backoff + 0.25, gaps
    assert "left out of the team" in errors[-1].message
    teams = [e.data["team"] for e in run.station.events(EventKind.TEAM_FORMED)]
    assert teams and all("uav-2" not in t for t in teams)
    assert teams[0] == ["uav-1", "uav-3"]
    snap = run.station.snapshot()
    assert {u.uav_id: u.role for u in snap.uavs}["uav-2"] == UavRole.STANDBY


async def test_a_uav_whose_launch_is_being_retried_does_not_hold_back_the_team(
    tmp_path: Path,
) -> None:
    """uav-2 refuses its launches for 10 s (retries at 2 and 6 s fail, the one at 14 s gets it
    up): uav-1 and uav-3 are the chapter's minimum moving team (2), so they form without
    waiting, as early as a team without failures does, and uav-2 joins them once it is up."""
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"})
    (tmp_path / "clean").mkdir()
    clean = await _run(s, tmp_path / "clean")
    clean_formed = clean.station.events(EventKind.TEAM_FORMED)[0].time_s

    run, errors = await _uav2_refuses_until(s, tmp_path, 10.0)
    assert [e.data["retry"] for e in errors] == [True, True, True]  # t = 0, 2, 6
    formed = run.station.events(EventKind.TEAM_FORMED)
    assert formed[0].data["team"] == ["uav-1", "uav-3"]
    assert formed[0].time_s <= clean_formed + 1.0
    up = [e.time_s for e in run.station.events(EventKind.ROLE_CHANGED)
          if e.data["uav_id"] == "uav-2" and e.data["new"] == "escorting"]
    assert up and up[0] > formed[0].time_s
    joined = [e for e in run.station.events(EventKind.PROTECTION_REPLANNED, limit=1000)
              if e.time_s >= up[0] and "uav-2" in e.data["team"]]
    assert joined and joined[0].time_s - up[0] <= 0.25
    assert run.station.snapshot().phase.value == "complete"
