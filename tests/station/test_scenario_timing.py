"""The scenario clock: threats and faults are timed from the moment the first team formed and the
convoy set off (not from start-escort), and a resumed station keeps that clock."""

from __future__ import annotations

from pathlib import Path

from gcs.commands.run import all_events
from gcs.station.mission import Mission
from gcs.station.resume import restore_mission
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind, MissionPhase
from gcs.station.store import StoredMission

from .conftest import scenario_with, shipped

TICK_S = 0.1
EPS_S = 1e-6  # the player reports at the first tick within 1e-6 s of the time (float sums)
FAULT = '[[faults]]\nkind = "link-loss"\nvehicle = "uav-3"\nat_s = 4.0\nduration_s = 1.5\n'


async def test_threats_and_faults_count_from_the_team_formed(tmp_path: Path) -> None:
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"}, extra=FAULT)
    run = build_fast_station(s, tmp_path / "m.sqlite")
    link: list[tuple[float, bool]] = []
    first_report: list[tuple[float, MissionPhase, float | None]] = []

    def watch(m: Mission, now: float) -> None:
        lost = run.vehicles["uav-3"].link_lost
        if not link or link[-1][1] != lost:
            link.append((now, lost))
        if m.threats and not first_report:
            first_report.append((now, m.phase, m.formed_time_s))

    run.station.hooks.append(watch)
    await start_escort(run.station)
    await run.station.run()
    m = run.station.mission
    events = all_events(run.station)
    formed = next(e.time_s for e in events if e.kind == EventKind.TEAM_FORMED)
    escorting = next(e.time_s for e in events if e.kind == EventKind.MISSION_PHASE
                     and e.data["phase"] == "escorting")
    assert m.start_time_s is not None and m.formed_time_s == formed == escorting
    assert formed - m.start_time_s > 10.0  # take-off and join: the two clocks really differ
    assert m.convoy.started
    reported = {e.data["threat_id"]: e.time_s for e in events
                if e.kind == EventKind.THREAT_REPORTED}
    assert len(reported) == len(s.threats) == 2
    for threat_id, threat in zip(("T1", "T2"), s.threats, strict=True):
        # the first tick at or after formed + appear_s
        assert -EPS_S <= reported[threat_id] - (formed + threat.appear_s) < TICK_S + EPS_S
    assert first_report[0][1] == MissionPhase.ESCORTING and first_report[0][2] == formed
    fault = s.faults[0]
    assert [on for _t, on in link] == [False, True, False]
    assert -EPS_S <= link[1][0] - (formed + fault.at_s) < TICK_S + EPS_S
    assert -EPS_S <= link[2][0] - (formed + fault.at_s + fault.duration_s) < TICK_S + EPS_S


async def test_a_resumed_station_keeps_the_scenario_clock(tmp_path: Path) -> None:
    s = shipped("figure12")
    db = tmp_path / "m.sqlite"
    first = build_fast_station(s, db)
    # "killed" 5 s after the team formed, before T1 (appear_s 15.8) is reported
    first.station.stop_when = lambda m: (m.formed_time_s is not None
                                         and m.time_s >= m.formed_time_s + 5.0)
    await start_escort(first.station)
    await first.station.run()
    formed = first.station.mission.formed_time_s
    assert formed is not None and not first.station.mission.threats
    first.station.store.close()
    first.world.step(3.0)  # the vehicles keep flying while no station runs
    second = build_fast_station(s, db, world=first.world, vehicles=first.vehicles)
    m2 = second.station.mission
    assert m2.formed_time_s == formed  # from the database, not re-timed
    await start_escort(second.station)  # a no-op: the mission already started
    await second.station.run()
    events = all_events(second.station)
    resumed = next(e.time_s for e in events if e.kind == EventKind.STATION_RESUMED)
    reformed = [e.time_s for e in events if e.kind == EventKind.TEAM_FORMED and e.time_s > resumed]
    assert reformed  # the resumed team formed again ...
    assert m2.formed_time_s == formed  # ... and the scenario clock did not move
    reported = {e.data["threat_id"]: e.time_s for e in events
                if e.kind == EventKind.THREAT_REPORTED}
    for threat_id, threat in zip(("T1", "T2"), s.threats, strict=True):
        assert -EPS_S <= reported[threat_id] - (formed + threat.appear_s) < TICK_S + EPS_S
    assert second.station.snapshot().phase == MissionPhase.COMPLETE


def _restored(meta: dict[str, object]) -> Mission:
    m = Mission(build_fast_station(shipped("figure12"), ":memory:").config)
    restore_mission(m, StoredMission(meta=dict(meta), last_time_s=60.0))
    return m


def test_the_formation_time_is_restored_from_the_meta_values() -> None:
    assert _restored({"phase": "escorting", "start_time_s": 2.0,
                      "formed_time_s": 21.5}).formed_time_s == 21.5
    assert _restored({"phase": "launching", "start_time_s": 2.0,
                      "formed_time_s": None}).formed_time_s is None
    # a database written before the key existed: its threats were timed from start-escort
    assert _restored({"phase": "escorting", "start_time_s": 2.0}).formed_time_s == 2.0
    assert _restored({"phase": "launching", "start_time_s": 2.0}).formed_time_s is None
