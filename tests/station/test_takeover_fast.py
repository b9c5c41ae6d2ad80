"""Takeover on the fast path: a UAV switched to LOITER from outside mid-escort is left alone.

The in-process simulated vehicle's mode is changed the way another ground station would change
it (the vehicle now holds where it is, in LOITER); the station must notice it within a second of
mission time, send it nothing more, re-phase the team without it, and take it back only when the
operator releases it.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gcs.errors import InputError
from gcs.geo import EnuPoint
from gcs.station.actions import Follow, Hold, Launch, ResumeMission, ReturnToLaunch, UploadMission
from gcs.station.mission import Mission
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import CommandKind, EventKind, UavRole
from gcs.station.takeover import TRANSITION_S, TakeoverWatch
from gcs.vehicles.base import PositionVelocitySetpoint, VehicleKind

from .conftest import scenario_with

SETPOINT = Follow("u", PositionVelocitySetpoint(EnuPoint(0.0, 0.0, 30.0)))


def test_the_watch_tells_the_stations_modes_from_outside_ones() -> None:
    w = TakeoverWatch(VehicleKind.COPTER)
    assert not w.is_outside("u", "STABILIZE", 0.0)  # never commanded: nothing to judge
    w.sent("u", Launch("u", 30.0), 1.0, "STABILIZE")
    assert not w.is_outside("u", "STABILIZE", 20.0)  # the launch is under way
    assert not w.is_outside("u", "GUIDED", 21.0)
    w.ended("u", Launch("u", 30.0), 25.0)
    assert w.is_outside("u", "STABILIZE", 26.0)  # GUIDED showed: back to STABILIZE is not ours
    assert w.is_outside("u", "LOITER", 26.0)
    w.sent("u", SETPOINT, 27.0, "GUIDED")
    assert not w.is_outside("u", "GUIDED", 27.1)
    w.sent("u", ReturnToLaunch("u"), 30.0, "GUIDED")
    assert not w.is_outside("u", "GUIDED", 30.5)  # the RTL is under way
    w.ended("u", ReturnToLaunch("u"), 31.0)
    assert not w.is_outside("u", "GUIDED", 31.0 + TRANSITION_S)  # not shown yet: in transition
    assert w.is_outside("u", "GUIDED", 31.1 + TRANSITION_S)  # ... but not forever
    assert not w.is_outside("u", "RTL", 40.0)
    assert w.is_outside("u", "LAND", 40.0)  # RTL -> LAND was not asked for (a failsafe)
    w.sent("u", Launch("u", 30.0), 50.0, "LAND")
    w.ended("u", Launch("u", 30.0), 51.0, ok=False)  # refused: it stays in LAND, as it was
    assert not w.is_outside("u", "LAND", 60.0) and w.is_outside("u", "LOITER", 60.0)
    plane = TakeoverWatch(VehicleKind.PLANE)
    plane.sent("p", Launch("p", 50.0), 0.0, "MANUAL")
    assert not plane.is_outside("p", "TAKEOFF", 5.0) and not plane.is_outside("p", "GUIDED", 9.0)


def test_the_rover_watch_keeps_a_hold_through_a_refused_start_sent_on_stale_telemetry() -> None:
    """A safety hold, then a route upload with a start that the rover refuses, both sent before
    its telemetry showed the hold: the HOLD it then shows is the station's (the hold's), not a
    driver's; a MANUAL after it is not."""
    w = TakeoverWatch(VehicleKind.ROVER)
    route = (EnuPoint(0.0, 0.0, 0.0), EnuPoint(100.0, 0.0, 0.0))
    w.sent("r", UploadMission("r", route, 4.0, start=False), 0.0, "MANUAL")
    assert not w.is_outside("r", "MANUAL", 30.0)  # a route on a parked rover asks for no mode
    w.sent("r", ResumeMission("r"), 31.0, "MANUAL")
    w.ended("r", ResumeMission("r"), 31.5)
    assert not w.is_outside("r", "AUTO", 32.0)
    w.sent("r", Hold("r"), 100.0, "AUTO")
    w.ended("r", Hold("r"), 100.1)
    start = UploadMission("r", route, 4.0, start=True)
    w.sent("r", start, 100.1, "AUTO")  # telemetry still from before the hold
    assert not w.is_outside("r", "AUTO", 100.15)
    w.ended("r", start, 100.2, ok=False)
    assert not w.is_outside("r", "HOLD", 100.3) and not w.is_outside("r", "HOLD", 120.0)
    assert w.is_outside("r", "MANUAL", 120.0)


async def test_a_uav_taken_over_mid_escort_is_left_alone_until_released(tmp_path: Path) -> None:
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"})
    run = build_fast_station(s, tmp_path / "m.sqlite")
    station = run.station
    log: dict[str, float] = {}
    sent_at_takeover: list[int] = []

    def pilot(m: Mission, now: float) -> None:
        escorting = [u for u in m.uavs.values() if u.role == UavRole.ESCORTING]
        if "switched" not in log and m.formed_time_s is not None and len(escorting) == 3 and (
                now - m.formed_time_s > 20.0):
            uav = escorting[0]
            log["switched"], log["uav"] = now, 0.0
            victim.append(uav.uav_id)
            run.vehicles[uav.uav_id].switch_mode_from_outside("LOITER")
        if victim and "taken" not in log and m.uavs[victim[0]].role == UavRole.TAKEN_OVER:
            log["taken"] = now
            sent_at_takeover.append(station.setpoints_sent[victim[0]])
        if "taken" in log and "released" not in log:
            assert run.vehicles[victim[0]].mode == "LOITER"  # nobody switched it back
            assert station.setpoints_sent[victim[0]] == sent_at_takeover[0]
            if now - log["taken"] > 30.0:
                log["released"] = now
                m.release_uav(victim[0])
        if "released" in log and m.uavs[victim[0]].role == UavRole.ESCORTING:
            log.setdefault("rejoined", now)

    victim: list[str] = []
    station.hooks.append(pilot)
    await start_escort(station)
    await station.run()
    (uid,) = victim
    assert log["taken"] - log["switched"] <= 1.0  # noticed within a second of mission time
    events = station.events(limit=1000)
    (taken,) = [e for e in events if e.kind == EventKind.TAKEOVER]
    assert taken.data == {"uav_id": uid, "mode": "LOITER", "role": "escorting"}
    teams_while_taken = [e.data["team"] for e in events
                         if e.kind == EventKind.PROTECTION_REPLANNED
                         and log["taken"] <= e.time_s < log["released"]]
    assert teams_while_taken and all(uid not in t for t in teams_while_taken)
    assert [e.data["uav_id"] for e in events if e.kind == EventKind.RELEASED] == [uid]
    assert "rejoined" in log, "the released UAV did not rejoin the escort"
    later = [e.data["team"] for e in events
             if e.kind == EventKind.PROTECTION_REPLANNED and e.time_s >= log["rejoined"]]
    assert later and uid in later[0]
    assert station.setpoints_sent[uid] > sent_at_takeover[0]
    assert run.vehicles[uid].mode == "GUIDED"
    with pytest.raises(InputError, match="not taken over"):
        station.mission.release_uav(uid)


async def test_a_normal_run_has_no_takeover(tmp_path: Path) -> None:
    run = build_fast_station(scenario_with("figure12"), tmp_path / "m.sqlite")
    await start_escort(run.station)
    await run.station.run()
    kinds = {e.kind for e in run.station.events(limit=1000)}
    assert EventKind.INSPECTION_RESULT in kinds and EventKind.TAKEOVER not in kinds


async def test_a_rover_taken_over_is_not_commanded_until_released(tmp_path: Path) -> None:
    """The convoy's driver switches its rover to HOLD mid-route: the station must notice within
    a second, send it nothing (no start, no route), keep the UAVs over the convoy, and put it back
    on the route only when the operator releases it."""
    run = build_fast_station(scenario_with("figure12"), tmp_path / "m.sqlite")
    station = run.station
    (rid,) = station.mission.config.rover_ids
    rover = run.vehicles[rid]
    log: dict[str, float] = {}
    held_at: list[tuple[float, float]] = []

    def driver(m: Mission, now: float) -> None:
        c = m.convoy
        if "switched" not in log and c.driving and c.progress_m > 150.0:
            log["switched"] = now
            rover.switch_mode_from_outside("HOLD")
        if "switched" in log and "taken" not in log and rid in c.taken_over:
            log["taken"] = now
            assert m.snapshot().convoy.taken_over == (rid,)
        if "taken" in log and "released" not in log:
            assert rover.mode == "HOLD"  # the station did not start it again
            s = rover.state
            if not held_at and now - log["switched"] >= 5.0:  # it has braked to a stop
                held_at.append((s.x_m, s.y_m))
            if held_at:
                assert math.hypot(s.x_m - held_at[0][0], s.y_m - held_at[0][1]) < 0.5
            # the operator holds and resumes the convoy meanwhile: neither reaches the rover
            if "hold" not in log and now - log["taken"] > 10.0:
                log["hold"] = now
                m.operator_command(CommandKind.HOLD_CONVOY)
            if "resume" not in log and now - log["taken"] > 20.0:
                log["resume"] = now
                m.operator_command(CommandKind.RESUME_CONVOY)
            if now - log["taken"] > 40.0:
                log["released"] = now
                m.release_uav(rid)
        if "released" in log and rover.mode == "AUTO":
            log.setdefault("driving_again", now)

    station.hooks.append(driver)
    await start_escort(station)
    await station.run()
    assert log["taken"] - log["switched"] <= 1.0
    events = station.events(limit=1000)
    (taken,) = [e for e in events if e.kind == EventKind.TAKEOVER]
    assert taken.data == {"vehicle_id": rid, "mode": "HOLD", "role": "convoy"}
    assert [e.data["vehicle_id"] for e in events if e.kind == EventKind.RELEASED] == [rid]
    dropped = [e.data["command"] for e in events if e.kind == EventKind.VEHICLE_ERROR
               and e.data.get("vehicle_id") == rid and "was not sent" in e.message]
    assert dropped == ["Hold", "UploadMission"]
    assert log["driving_again"] - log["released"] <= 2.0  # the release started it again
    assert station.mission.convoy.arrived and not station.mission.convoy.taken_over
    # the UAVs stayed with the convoy: no UAV left the team while the rover was held
    assert not [e for e in events if e.kind == EventKind.ROLE_CHANGED
                and log["taken"] <= e.time_s < log["released"]
                and e.data["new"] in ("lost", "taken-over")]
    with pytest.raises(InputError, match="not taken over"):
        station.mission.release_uav(rid)


async def test_a_taken_over_rover_stays_taken_over_across_a_station_restart(
        tmp_path: Path) -> None:
    """The station is killed while the rover is somebody else's: the next station resumes from
    the database and still does not command it, until the operator releases it."""
    s = scenario_with("figure12")
    db = tmp_path / "m.sqlite"
    first = build_fast_station(s, db)
    (rid,) = first.station.mission.config.rover_ids
    rover = first.vehicles[rid]

    def driver(m: Mission, now: float) -> None:
        if rover.mode == "AUTO" and m.convoy.driving and m.convoy.progress_m > 150.0:
            rover.switch_mode_from_outside("HOLD")

    first.station.hooks.append(driver)
    first.station.stop_when = lambda m: rid in m.convoy.taken_over and m.time_s > 100.0
    await start_escort(first.station)
    await first.station.run()
    assert first.station.mission.convoy.taken_over == {rid: "HOLD"}
    first.world.step(3.0)
    second = build_fast_station(s, db, world=first.world, vehicles=first.vehicles)
    m2 = second.station.mission
    assert m2.convoy.taken_over == {rid: "HOLD"}
    until_done = second.station.stop_when
    second.station.stop_when = lambda m: m.time_s > 130.0
    await second.station.run()
    assert rover.mode == "HOLD"  # the restarted station did not start it again
    m2.release_uav(rid)
    second.station.stop_when = until_done
    await second.station.run()
    assert m2.convoy.arrived and m2.phase.value == "complete"


async def test_a_taken_over_uav_is_not_taken_back_by_a_restarted_station(tmp_path: Path) -> None:
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"})
    db = tmp_path / "m.sqlite"
    first = build_fast_station(s, db)
    victim: list[str] = []

    def pilot(m: Mission, now: float) -> None:
        escorting = [u for u in m.uavs.values() if u.role == UavRole.ESCORTING]
        if not victim and m.formed_time_s is not None and len(escorting) == 3 and (
                now - m.formed_time_s > 20.0):
            victim.append(escorting[0].uav_id)
            first.vehicles[victim[0]].switch_mode_from_outside("LOITER")

    first.station.hooks.append(pilot)
    first.station.stop_when = lambda m: bool(victim) and (
        m.uavs[victim[0]].role == UavRole.TAKEN_OVER)
    await start_escort(first.station)
    await first.station.run()
    (uid,) = victim
    first.world.step(3.0)
    second = build_fast_station(s, db, world=first.world, vehicles=first.vehicles)
    m2 = second.station.mission
    assert m2.uavs[uid].role == UavRole.TAKEN_OVER
    until_done = second.station.stop_when
    second.station.stop_when = lambda m: m.time_s > first.station.mission.time_s + 30.0
    await second.station.run()
    assert m2.uavs[uid].role == UavRole.TAKEN_OVER
    assert second.station.setpoints_sent[uid] == 0  # the new station never commanded it
    assert first.vehicles[uid].mode == "LOITER"
    restart_s = first.station.mission.time_s
    teams = [e.data["team"] for e in second.station.events(EventKind.PROTECTION_REPLANNED,
                                                           limit=1000) if e.time_s > restart_s]
    assert teams and all(uid not in team for team in teams)
    m2.release_uav(uid)
    second.station.stop_when = until_done
    await second.station.run()
    assert second.station.setpoints_sent[uid] > 0 and first.vehicles[uid].mode == "GUIDED"
