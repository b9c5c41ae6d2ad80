"""End to end: the station flies the shipped scenarios through MAVSDK against the built-in
simulator (a child process on free local ports), at the simulator's speed-up."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.commands.run import check_flyable
from gcs.station.flown import flown_station, run_flown, simulator, wait_for_fleet
from gcs.station.mission import Mission
from gcs.station.scenario_run import start_escort
from gcs.station.state import EventKind, ThreatState, UavRole

from .conftest import scenario_with, shipped

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]


async def _fly(name: str, tmp_path: Path, speedup: float, **kw: object) -> dict:
    s = kw.pop("scenario", None) or shipped(name)
    summary = await run_flown(s, tmp_path, tmp_path / "m.sqlite", check_flyable(s),  # type: ignore[arg-type]
                              speedup=speedup, **kw)  # type: ignore[arg-type]
    assert json.loads((tmp_path / "summary.json").read_text())["backend"] == "builtin"
    return summary


async def test_static_minimum_team_covers_the_convoy(tmp_path: Path) -> None:
    summary = await _fly("static", tmp_path, 10.0)
    assert summary["coverage_fraction"] >= 0.99
    assert summary["coverage_window_s"][1] - summary["coverage_window_s"][0] > 100.0


async def test_moving_minimum_team_covers_the_driving_convoy(tmp_path: Path) -> None:
    summary = await _fly("moving", tmp_path, 20.0)
    assert summary["phase"] == "complete"  # the convoy really drove its 685 m route
    assert summary["coverage_fraction"] >= 0.99
    assert summary["coverage_window_s"][1] - summary["coverage_window_s"][0] > 150.0


async def test_figure12_clears_one_threat_and_replans_around_the_persistent(
    tmp_path: Path,
) -> None:
    summary = await _fly("figure12", tmp_path, 15.0)
    assert summary["threats_cleared"] == 1
    assert summary["threats_persistent"] == 1
    assert summary["replans"] >= 1
    assert summary["phase"] == "complete"
    assert summary["min_keep_out_clearance_m"] >= 0.0  # the recorded track kept out


async def test_figure14_clears_all_sixteen_with_balanced_fuel(tmp_path: Path) -> None:
    summary = await _fly("figure14", tmp_path, 15.0)
    notes = [line[:300] for line in (tmp_path / "events.jsonl").read_text().splitlines()
             if '"not-inspected-in-time"' in line or '"vehicle-error"' in line]
    assert summary["threats_cleared"] == 16, (summary, notes)
    assert summary["fuel_imbalance"] <= 1.10


async def test_link_cut_mid_mission_is_detected_and_the_threat_reassigned(
    tmp_path: Path,
) -> None:
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"})
    console: list[str] = []
    cut: list[str] = []

    def cut_dispatched(m: Mission, now: float) -> None:
        for u in m.uavs.values():
            if not cut and u.role == UavRole.DISPATCHED and u.threat_id == "T1":
                cut.append(u.uav_id)
                console.append(f"drop:{int(u.uav_id.split('-')[1])}")  # uav-k is sysid k

    summary = await _fly("figure12", tmp_path, 10.0, scenario=s, console=console,
                         extra_hooks=(cut_dispatched,))
    (lost,) = cut
    events = [json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    lost_at = next(e["time_s"] for e in events
                   if e["kind"] == "link-lost" and e["data"]["uav_id"] == lost)
    t1 = [e for e in events if e["kind"] == "decision" and e["data"]["threat_id"] == "T1"]
    assert [d["data"]["uav_id"] == lost for d in t1] == [True, False]
    assert t1[1]["time_s"] >= lost_at
    teams = [e["data"]["team"] for e in events
             if e["kind"] == "protection-replanned" and e["time_s"] >= lost_at]
    assert teams and all(lost not in team for team in teams)
    assert summary["threats_cleared"] == 1 and summary["links_lost"] == 1


async def test_killed_station_restarted_on_its_database_loses_no_threat(
    tmp_path: Path,
) -> None:
    s = shipped("figure14")
    db = tmp_path / "m.sqlite"
    speedup = 15.0
    async with simulator(s, "builtin", speedup) as sim:
        async with flown_station(s, sim, db, speedup) as first:
            await wait_for_fleet(first.station)
            await start_escort(first.station)
            start = first.station.mission
            first.station.stop_when = lambda m: (m.start_time_s is not None
                                                 and m.time_s - m.start_time_s >= 200.0)
            await first.station.run()  # then the station is gone: MAVSDK closed, DB left
            before = {t.threat_id for t in start.threats.values()}
        assert 4 <= len(before) < 16
        async with flown_station(s, sim, db, speedup) as second:
            m2 = second.station.mission
            assert set(m2.threats) == before  # read back from the database
            await wait_for_fleet(second.station)
            await start_escort(second.station)  # a no-op: the mission had started
            await second.station.run()
            snap = second.station.snapshot()
            resumed = second.station.events(EventKind.STATION_RESUMED)
            late_events = [(round(e.time_s), e.message[:90]) for e in second.station.events(
                since_s=second.station.mission.start_time_s or 0.0, limit=1000)
                if e.kind not in (EventKind.THREAT_REPORTED,)]
            (tmp_path / "late.txt").write_text("\n".join(map(str, late_events)))
    assert len(snap.threats) == 16
    assert {t.threat_id for t in snap.threats} >= before
    # every threat inspected and cleared, as in an uninterrupted run (the first route re-upload
    # after the restart re-points the driving rover, so the convoy skips no waypoint)
    diag = ([(u.uav_id, u.role.value, u.in_air, round(u.position.z_m), u.mode)
             for u in snap.uavs], snap.convoy.progress_m, snap.phase.value, late_events)
    assert [t.threat_id for t in snap.threats if t.state != ThreatState.CLEARED] == [], diag
    assert snap.phase.value == "complete"
    assert len(resumed) == 1
