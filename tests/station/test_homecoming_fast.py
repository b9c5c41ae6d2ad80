"""The end of the mission on the fast path (gcs.station.homecoming): planes are sent home when
the mission completes and land near where they took off (or loiter over it), the station says
so, and the run waits for it; copters stay over the convoy as before."""

from __future__ import annotations

import math
from pathlib import Path

from gcs.station.homecoming import HOME_LOITER_M
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind, MissionPhase, UavRole

from .conftest import scenario_with

SHORT_ROAD = {"route = [[0.0, 0.0], [1000.0, 0.0]]": "route = [[0.0, 0.0], [400.0, 0.0]]"}
LANDING_SHORT_M = 45.0  # real ArduPlane touches down ~45 m short and stops ~9 m short of it


async def _fly(s, tmp_path: Path):  # type: ignore[no-untyped-def]
    run = build_fast_station(s, tmp_path / "m.sqlite")
    await start_escort(run.station)
    await run.station.run()
    run.events = list(run.station.store.all_events())
    run.station.store.close()
    return run


def _events(run, kind: EventKind) -> list:  # type: ignore[no-untyped-def]
    return [e for e in run.events if e.kind == kind]


async def test_planes_land_near_home_when_the_mission_completes(tmp_path: Path) -> None:
    run = await _fly(scenario_with("moving-plane", SHORT_ROAD), tmp_path)
    m = run.station.mission
    assert m.phase == MissionPhase.COMPLETE and m.completed_s is not None
    sent = [e for e in _events(run, EventKind.ROLE_CHANGED)
            if e.data["new"] == UavRole.RETURNING_TO_LAUNCH.value]
    assert {e.data["uav_id"] for e in sent} == set(m.uavs)
    assert all(e.time_s == m.completed_s and "mission complete" in e.message for e in sent)
    landed = {e.data["uav_id"]: e for e in _events(run, EventKind.LANDED)}
    assert set(landed) == set(m.uavs)  # the run went on until every plane was down
    for uid, uav in m.uavs.items():
        assert uav.tel is not None and uav.home is not None
        assert not uav.tel.in_air and not uav.tel.armed
        # the landing sequence's NAV_LAND is the take-off point: down within the ground roll
        from_home = uav.tel.position.distance_xy_m(uav.home)
        assert from_home < LANDING_SHORT_M, (uid, from_home)
        assert math.isclose(landed[uid].data["from_home_m"], from_home, abs_tol=1.0)
        assert landed[uid].time_s > m.completed_s + 20.0  # it flew back first
    assert m.time_s < m.completed_s + 400.0  # ended when they were down, not on the bound


async def test_planes_told_to_loiter_circle_over_home(tmp_path: Path) -> None:
    s = scenario_with("moving-plane", {**SHORT_ROAD, 'uav_kind = "plane"':
                                       'uav_kind = "plane"\nplane_return = "loiter"'})
    run = await _fly(s, tmp_path)
    m = run.station.mission
    loiter = {e.data["uav_id"]: e for e in _events(run, EventKind.LOITERING_AT_HOME)}
    assert set(loiter) == set(m.uavs)
    assert not _events(run, EventKind.LANDED)
    for uav in m.uavs.values():
        assert uav.tel is not None and uav.tel.in_air and uav.tel.mode == "RTL"
        assert uav.home is not None and loiter[uav.uav_id].data["from_home_m"] <= HOME_LOITER_M


async def test_copters_stay_over_the_convoy_when_the_mission_completes(tmp_path: Path) -> None:
    run = await _fly(scenario_with("moving", {"route = [[15.0, 0.0], [700.0, 0.0]]":
                                              "route = [[15.0, 0.0], [200.0, 0.0]]"}), tmp_path)
    m = run.station.mission
    assert m.phase == MissionPhase.COMPLETE
    assert m.time_s - (m.completed_s or 0.0) < 0.5  # the run ends with the mission, as before
    assert all(u.role != UavRole.RETURNING_TO_LAUNCH and u.tel is not None and u.tel.in_air
               for u in m.uavs.values())
