"""The operator-facing facade (what the API calls), against a fast station."""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from gcs.errors import InputError, PlanningError
from gcs.geo import EnuPoint
from gcs.station.facade import MissionFacade
from gcs.station.scenario_run import build_fast_station
from gcs.station.state import CommandKind, EventKind, MissionPhase, ThreatState
from gcs.station.store import MissionStore

from .conftest import shipped


@pytest.fixture
def station(tmp_path: Path):  # type: ignore[no-untyped-def]
    return build_fast_station(shipped("figure12"), tmp_path / "m.sqlite").station


def test_station_implements_the_facade(station) -> None:  # type: ignore[no-untyped-def]
    assert isinstance(station, MissionFacade)
    assert station.frame.origin.lat_deg == pytest.approx(-35.363261)
    assert station.geofence.contains(EnuPoint(0, 0))


async def test_report_is_idempotent_and_persisted_before_it_returns(station, tmp_path) -> None:  # type: ignore[no-untyped-def]
    a = await station.report_threat(EnuPoint(100, 50), "smoke", idempotency_key="k-1")
    b = await station.report_threat(EnuPoint(300, 80), "retry", idempotency_key="k-1")
    assert a.threat_id == b.threat_id and b.note == "smoke"
    stored = MissionStore(tmp_path / "m.sqlite").load()  # a second connection sees it at once
    assert [t.threat_id for t in stored.threats] == [a.threat_id]
    assert len(station.events(EventKind.THREAT_REPORTED)) == 1


async def test_bad_inputs_change_nothing(station) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError, match="outside the geofence"):
        await station.report_threat(EnuPoint(5000, 0))
    with pytest.raises(InputError, match="finite"):
        await station.report_threat(EnuPoint(float("nan"), 0))
    with pytest.raises(InputError, match="no threat 'T9'"):
        await station.report_inspection("T9", persistent=True)
    with pytest.raises(InputError, match="no threat"):
        await station.withdraw_threat("nope")
    with pytest.raises(InputError, match="index 9"):
        await station.replace_waypoint(9, EnuPoint(1, 1))
    with pytest.raises(InputError, match="outside the geofence"):
        await station.append_waypoint(EnuPoint(0, 5000))
    with pytest.raises(InputError, match="limit"):
        station.events(limit=0)
    with pytest.raises(InputError, match="unknown event kind 'bogus'"):
        station.events(kind="bogus")
    with pytest.raises(InputError, match="since_s"):
        station.events(since_s=float("nan"))
    assert station.events() == []
    assert station.snapshot().threats == ()


async def test_route_edits_and_verdicts(station) -> None:  # type: ignore[no-untyped-def]
    route = await station.append_waypoint(EnuPoint(100, 500))
    assert route[-1] == EnuPoint(100, 500) and len(route) == 5
    route = await station.insert_waypoint(1, EnuPoint(200, 0))
    assert route[1] == EnuPoint(200, 0)
    route = await station.replace_waypoint(1, EnuPoint(250, 0))
    route = await station.remove_waypoint(1)
    assert len(route) == 5
    t = await station.report_threat(EnuPoint(400, 200))
    t = await station.report_inspection(t.threat_id, persistent=True)
    assert t.state == ThreatState.AVOIDED_BY_REPLAN and t.persistent
    snap = station.snapshot()
    # every re-plan is counted, whatever caused it: four route edits and the persistent threat
    replanned = [e for e in station.events(EventKind.REPLAN) if "replan_count" in e.data]
    assert snap.replans == 5 == len(replanned)
    assert [e.data["replan_count"] for e in replanned] == [1, 2, 3, 4, 5]
    assert [e.data["reason"] for e in replanned] == [
        "operator route edit (append)", "operator route edit (insert)",
        "operator route edit (replace)", "operator route edit (remove)",
        f"persistent threat {t.threat_id}"]
    assert all(p.distance_xy_m(t.position) >= t.keep_out_radius_m - 1e-6
               for p in snap.convoy.route)
    t2 = await station.report_threat(EnuPoint(100, 30))
    assert (await station.withdraw_threat(t2.threat_id)).state == ThreatState.WITHDRAWN
    with pytest.raises(InputError, match="already withdrawn"):
        await station.report_inspection(t2.threat_id, persistent=False)


async def test_cannot_remove_below_two_waypoints(tmp_path: Path) -> None:
    st = build_fast_station(shipped("moving"), tmp_path / "m.sqlite").station
    with pytest.raises(PlanningError):
        await st.remove_waypoint(0)


async def test_commands_and_subscription(station) -> None:  # type: ignore[no-untyped-def]
    seen: list = []

    async def listen() -> None:
        async for ev in station.subscribe():
            seen.append(ev)
            if ev.kind == EventKind.TEAM_FORMED:
                return

    listener = asyncio.create_task(listen())
    await asyncio.sleep(0)
    snap = await station.command(CommandKind.START_ESCORT)
    assert snap.phase == MissionPhase.LAUNCHING
    with pytest.raises(InputError, match="already started"):
        await station.command(CommandKind.START_ESCORT)
    station.stop_when = lambda m: listener.done() or m.time_s > 120
    await station.run()
    await asyncio.wait_for(listener, 1.0)
    assert [e.seq for e in seen] == sorted(e.seq for e in seen)
    assert seen[0].kind == EventKind.OPERATOR_INPUT
    await station.command(CommandKind.HOLD_CONVOY)
    assert station.snapshot().convoy.holding
    await station.command(CommandKind.RETURN_ALL)
    assert all(u.role.value == "returning-to-launch" for u in station.snapshot().uavs)


async def test_a_subscriber_that_falls_behind_is_ended(station) -> None:  # type: ignore[no-untyped-def]
    from gcs.station import station as station_module

    station_module.SUBSCRIBER_BACKLOG = 3
    try:
        sub = station.subscribe()
        first = asyncio.ensure_future(sub.__anext__())
        await asyncio.sleep(0)
        for i in range(6):  # nobody reads: the backlog overflows
            await station.report_threat(EnuPoint(10 + i, 10))
        got = [await first]
        async for ev in sub:
            got.append(ev)
        assert 1 <= len(got) <= 4  # it ended instead of hanging
        assert len(station.events(EventKind.THREAT_REPORTED)) == 6  # all still in the store
    finally:
        station_module.SUBSCRIBER_BACKLOG = 1000
