"""Safety and persistence on the fast path: a link cut mid-mission, a station restarted."""

from __future__ import annotations

from pathlib import Path

from gcs.station.mission import Mission
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind, ThreatState, UavRole

from .conftest import scenario_with, shipped


async def test_link_cut_on_the_dispatched_uav_reassigns_its_threat(tmp_path: Path) -> None:
    s = scenario_with("figure12", {"uav_count = 2": "uav_count = 3"})
    run = build_fast_station(s, tmp_path / "m.sqlite")
    cut: list[str] = []

    def cut_link(m: Mission, now: float) -> None:
        for u in m.uavs.values():
            if not cut and u.role == UavRole.DISPATCHED and u.threat_id == "T1":
                cut.append(u.uav_id)
                run.vehicles[u.uav_id].link_lost = True  # the fault switch

    run.station.hooks.append(cut_link)
    await start_escort(run.station)
    await run.station.run()
    (lost,) = cut
    events = run.station.events(limit=1000)
    lost_at = next(e.time_s for e in events
                   if e.kind == EventKind.LINK_LOST and e.data["uav_id"] == lost)
    decisions = [e for e in events if e.kind == EventKind.DECISION and e.data["threat_id"] == "T1"]
    assert decisions[0].data["uav_id"] == lost
    assert len(decisions) == 2 and decisions[1].data["uav_id"] != lost
    assert decisions[1].time_s >= lost_at
    later_teams = [e.data["team"] for e in events
                   if e.kind == EventKind.PROTECTION_REPLANNED and e.time_s >= lost_at]
    assert later_teams and all(lost not in team for team in later_teams)
    assert run.station.snapshot().threats[0].state == ThreatState.CLEARED
    assert run.station.mission.uavs[lost].role == UavRole.LOST


async def test_killed_station_resumes_from_its_database(tmp_path: Path) -> None:
    s = shipped("figure14")
    db = tmp_path / "m.sqlite"
    first = build_fast_station(s, db)
    first.station.stop_when = lambda m: m.time_s >= 250.0  # "killed" mid-run
    await start_escort(first.station)
    await first.station.run()
    before = {t.threat_id: t for t in first.station.mission.threats.values()}
    assert 5 <= len(before) < 16
    first.world.step(3.0)  # the vehicles keep flying while no station runs
    second = build_fast_station(s, db, world=first.world, vehicles=first.vehicles)
    m2 = second.station.mission
    assert set(m2.threats) == set(before)  # nothing reported was lost
    assert m2.phase.value == "escorting"
    await start_escort(second.station)  # a no-op: the mission already started
    await second.station.run()
    after = second.station.snapshot()
    assert len(after.threats) == 16  # scenario threats were not reported twice
    assert all(t.state == ThreatState.CLEARED for t in after.threats)
    kinds = [e.kind for e in second.station.events(limit=1000, offset=0)]
    assert kinds.count(EventKind.STATION_RESUMED) == 1
    assert after.phase.value == "complete"


async def test_a_command_cut_off_by_the_end_of_a_run_is_sent_by_the_next_run(
    tmp_path: Path,
) -> None:
    """The run that waits for the fleet ends in the tick where a resumed mission gives its
    first commands; a command under way then was cancelled and lost (a resumed safety hold was
    never sent, the convoy stayed held).  Now the next run sends it, and the mission hears how
    it went."""
    import asyncio

    from gcs.station.actions import Hold

    run = build_fast_station(shipped("figure12"), tmp_path / "m.sqlite")
    rover = run.vehicles["rover-1"]
    inner_hold = rover.hold
    release = asyncio.Event()
    calls: list[str] = []

    async def hold() -> None:
        calls.append("hold")
        await release.wait()  # the first run ends while this waits
        await inner_hold()

    rover.hold = hold  # type: ignore[method-assign]
    done: list[object] = []
    on_done = run.station.mission.on_command_done
    run.station.mission.on_command_done = lambda cmd: (done.append(cmd), on_done(cmd))[1]  # type: ignore[method-assign]
    ticks = [0]

    def give_hold(m: Mission, now: float) -> None:
        ticks[0] += 1
        if ticks[0] == 5:
            m.command(Hold("rover-1"))

    run.station.hooks.append(give_hold)
    run.station.stop_when = lambda m: ticks[0] >= 8
    await run.station.run()
    assert calls == ["hold"] and done == []  # under way when the run ended
    release.set()
    run.station.stop_when = lambda m: ticks[0] >= 20
    await run.station.run()
    assert calls == ["hold", "hold"]  # sent again by the next run
    assert done == [Hold("rover-1")]


async def test_a_link_lost_and_restored_on_the_ground_during_launch_launches_again(
        tmp_path: Path) -> None:
    """All links stall for a moment while the planes roll for take-off (seen on real ArduPlane
    at 5x): a UAV whose link comes back while it is still on the ground goes on launching
    (armed: its take-off goes on; disarmed: it is launched again) instead of staying lost."""
    run = build_fast_station(scenario_with("figure12"), tmp_path / "m.sqlite")
    log: dict[str, float] = {}
    uav = run.vehicles["uav-1"]

    uav.deny_commands = True  # its first Launch is refused: it is still parked when the link goes

    def stall(m: Mission, now: float) -> None:
        if "cut" not in log and m.uavs["uav-1"].launch_failures:
            log["cut"] = now
            uav.link_lost = True
        if "cut" in log and "restored" not in log and m.uavs["uav-1"].role == UavRole.LOST:
            log["restored"] = now
            log["armed"], log["on_ground"] = uav.armed, uav.state.on_ground
            uav.link_lost = uav.deny_commands = False

    run.station.hooks.append(stall)
    await start_escort(run.station)
    await run.station.run()
    events = run.station.events(limit=1000)
    assert [e.data["uav_id"] for e in events if e.kind == EventKind.LINK_LOST] == ["uav-1"]
    assert "restored" in log and log["on_ground"] and not log["armed"], log
    roles = [(e.data["old"], e.data["new"]) for e in events
             if e.kind == EventKind.ROLE_CHANGED and e.data["uav_id"] == "uav-1"]
    assert ("lost", "launching") in roles and ("launching", "escorting") in roles
    teams = [e.data["team"] for e in events if e.kind == EventKind.PROTECTION_REPLANNED]
    assert any("uav-1" in t and len(t) == 2 for t in teams)
    assert run.station.snapshot().phase.value == "complete"
