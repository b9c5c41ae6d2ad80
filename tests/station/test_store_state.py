from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.geo import EnuPoint
from gcs.station.state import Event, EventKind, Geofence, Threat, ThreatState
from gcs.station.store import MissionStore

SQUARE = Geofence((EnuPoint(0, 0), EnuPoint(10, 0), EnuPoint(10, 10), EnuPoint(0, 10)))


def test_geofence_contains_and_clamps() -> None:
    assert SQUARE.contains(EnuPoint(5, 5))
    assert SQUARE.contains(EnuPoint(10, 5))  # the border is inside
    assert not SQUARE.contains(EnuPoint(11, 5))
    c = SQUARE.clamp(EnuPoint(15, 5, 500))
    assert (c.x_m, c.y_m, c.z_m) == pytest.approx((10, 5, 120))


@given(st.floats(-50, 50), st.floats(-50, 50))
def test_clamped_points_are_inside(x: float, y: float) -> None:
    c = SQUARE.clamp(EnuPoint(x, y))
    assert SQUARE.contains(c)
    if SQUARE.contains(EnuPoint(x, y)):
        assert (c.x_m, c.y_m) == (x, y)


def _threat(i: int, key: str | None = None) -> Threat:
    return Threat(f"T{i}", EnuPoint(i, 2 * i), ThreatState.REPORTED, "operator", 1.0, 1.0,
                  note="n", idempotency_key=key)


def test_store_round_trip_survives_reopen(tmp_path: Path) -> None:
    db = tmp_path / "m.sqlite"
    store = MissionStore(db)
    events = [Event(0, float(i), EventKind.THREAT_REPORTED, f"e{i}", {"i": i}) for i in range(5)]
    stored = store.write(events, [_threat(1, "k1"), _threat(2)], meta={"phase": "escorting"})
    assert [e.seq for e in stored] == [1, 2, 3, 4, 5]
    store.write(threats=[_threat(1, "k1").__class__(**{**_threat(1, "k1").__dict__,
                                                       "state": ThreatState.CLEARED})])
    store.close()
    again = MissionStore(db).load()
    assert [t.threat_id for t in again.threats] == ["T1", "T2"]
    assert again.threats[0].state == ThreatState.CLEARED
    assert again.meta["phase"] == "escorting"
    assert again.last_seq == 5


def test_events_filter_and_page(tmp_path: Path) -> None:
    store = MissionStore(tmp_path / "m.sqlite")
    kinds = [EventKind.LINK_LOST, EventKind.DECISION] * 5
    store.write([Event(0, float(i), k, "x") for i, k in enumerate(kinds)])
    lost = store.events(EventKind.LINK_LOST)
    assert [e.time_s for e in lost] == [0, 2, 4, 6, 8]
    assert [e.time_s for e in store.events(since_s=3, until_s=6)] == [3, 4, 5, 6]
    assert [e.seq for e in store.events(offset=8, limit=5)] == [9, 10]


def test_idempotency_key_lookup(tmp_path: Path) -> None:
    store = MissionStore(tmp_path / "m.sqlite")
    store.write(threats=[_threat(1, "abc")])
    found = store.threat_by_idempotency_key("abc")
    assert found is not None and found.threat_id == "T1"
    assert store.threat_by_idempotency_key("nope") is None
