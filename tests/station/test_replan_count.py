"""One count of route re-plans, whatever caused them (issue 12): the snapshot's ``replans`` is
the number of ``route re-planned`` events in the log, each carrying its ``replan_count``."""

from __future__ import annotations

from pathlib import Path

from gcs.geo import EnuPoint
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind, ThreatState

from .conftest import scenario_with

# figure12 plus a threat that shows up 30 m ahead of the convoy (at 4 m/s it is at x = 90 m
# 20 s after setting off): too close for any UAV to inspect it before the convoy is there
TOO_CLOSE = """
[[threats]]
position = [120.0, 0.0]
appear_s = 20.0
persistent = false
"""


def _replanned(station) -> list:  # type: ignore[no-untyped-def]
    return [e for e in station.events(EventKind.REPLAN, limit=1000) if "replan_count" in e.data]


async def test_every_cause_of_a_replan_is_counted_once(tmp_path: Path) -> None:
    s = scenario_with("figure12", extra=TOO_CLOSE)
    run = build_fast_station(s, tmp_path / "m.sqlite")
    st = run.station
    await st.append_waypoint(EnuPoint(100.0, 500.0))  # an operator's edit before the start
    await start_escort(st)
    await st.run()
    snap = st.snapshot()
    replanned = _replanned(st)
    reasons = [e.data["reason"] for e in replanned]
    assert reasons[0] == "operator route edit (append)"
    assert "threats not inspected in time" in reasons
    persistent = [t for t in snap.threats if t.persistent]
    assert len(persistent) == 1 and persistent[0].state == ThreatState.AVOIDED_BY_REPLAN
    assert f"persistent threat {persistent[0].threat_id}" in reasons
    assert any(t.state == ThreatState.NOT_INSPECTED_IN_TIME for t in snap.threats)
    # one count: the snapshot's number is the number of those events, numbered 1..n in order
    assert snap.replans == len(replanned)
    assert [e.data["replan_count"] for e in replanned] == list(range(1, snap.replans + 1))
    assert all(f"(re-plan {e.data['replan_count']})" in e.message for e in replanned)
    # the other replan events (a stage of one, or a note) carry no count and are not counted
    others = [e for e in st.events(EventKind.REPLAN, limit=1000) if "replan_count" not in e.data]
    assert all(not e.message.startswith("route re-planned") for e in others)


async def test_a_failed_replan_is_not_counted_and_a_resumed_station_keeps_the_count(
        tmp_path: Path) -> None:
    # moving.toml in a 60 m wide corridor: no way around a keep-out circle on the road
    s = scenario_with("moving", {
        "vertices = [[-200.0, -200.0], [900.0, -200.0], [900.0, 200.0], [-200.0, 200.0]]":
        "vertices = [[-200.0, -30.0], [900.0, -30.0], [900.0, 30.0], [-200.0, 30.0]]"})
    db = tmp_path / "m.sqlite"
    st = build_fast_station(s, db).station
    await st.append_waypoint(EnuPoint(800.0, 0.0))
    await st.remove_waypoint(2)
    assert st.snapshot().replans == 2 == len(_replanned(st))
    t = await st.report_threat(EnuPoint(300.0, 0.0))
    await st.report_inspection(t.threat_id, persistent=True)
    failed = [e for e in st.events(EventKind.REPLAN, limit=100) if e.data.get("ok") is False]
    assert len(failed) == 1 and failed[0].message.startswith("re-plan failed")
    assert st.snapshot().replans == 2 == len(_replanned(st))  # no new route: not counted
    again = build_fast_station(s, db).station  # the same database: the count goes on
    assert again.snapshot().replans == 2
