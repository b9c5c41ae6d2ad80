"""A mission database that cannot be written for a while (a full disk, a failing card): the
station flies on, an operator's write is not acknowledged but not forgotten either, and what
could not be saved is saved, in order, as soon as the database can be written again."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from gcs.errors import StoreError
from gcs.geo import EnuPoint
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind
from gcs.station.store import MissionStore

from .conftest import shipped


class FailingWrites:
    """Makes ``store.write`` raise StoreError while ``failing`` is set."""

    def __init__(self, store: MissionStore) -> None:
        self.failing = False
        self.refused = 0
        self._write = store.write

        def write(*args: Any, **kw: Any) -> Any:
            if self.failing:
                self.refused += 1
                raise StoreError(f"cannot write to the mission database {store.path}: disk full")
            return self._write(*args, **kw)

        store.write = write  # type: ignore[method-assign]


async def test_an_operator_write_during_an_outage_is_refused_kept_and_saved_after(
    tmp_path: Path,
) -> None:
    run = build_fast_station(shipped("figure12"), tmp_path / "m.sqlite")
    st = run.station
    disk = FailingWrites(st.store)
    disk.failing = True
    with pytest.raises(StoreError, match="disk full"):
        await st.report_threat(EnuPoint(100, 50), "smoke", idempotency_key="k-1")
    assert MissionStore(tmp_path / "m.sqlite").load().threats == []  # not saved: not acked
    with pytest.raises(StoreError):  # a retry while it lasts: still not acknowledged
        await st.report_threat(EnuPoint(100, 50), "smoke", idempotency_key="k-1")
    assert len(st.mission.threats) == 1  # kept once, not twice

    disk.failing = False
    again = await st.report_threat(EnuPoint(100, 50), "smoke", idempotency_key="k-1")
    stored = MissionStore(tmp_path / "m.sqlite").load()
    assert [t.threat_id for t in stored.threats] == [again.threat_id]
    assert [e.data.get("threat_id") for e in st.events(EventKind.THREAT_REPORTED)] == [
        again.threat_id]


async def test_the_control_loop_flies_on_through_an_outage_and_saves_what_it_missed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture,
) -> None:
    """Writes fail from 20 s to 60 s of mission time (the team launches, forms, the convoy
    sets off): the mission goes on as without the outage, and afterwards the log holds every
    event of those 40 s, in order."""
    (tmp_path / "clean").mkdir()
    clean = build_fast_station(shipped("figure12"), tmp_path / "clean" / "m.sqlite").station
    await start_escort(clean)
    await clean.run()
    run = build_fast_station(shipped("figure12"), tmp_path / "m.sqlite")
    st = run.station
    disk = FailingWrites(st.store)

    def outage(m, now_s: float) -> None:  # type: ignore[no-untyped-def]
        disk.failing = 20.0 <= now_s < 60.0

    st.hooks.insert(0, outage)
    await start_escort(st)
    await st.run()
    assert disk.refused > 100  # about every tick of those 40 s
    assert sum("cannot write to the mission database" in r.message
               for r in caplog.records) == 1  # said once for the outage
    snap = st.snapshot()
    assert snap.phase.value == "complete"
    events = st.events(limit=1000)
    during = [e for e in events if 20.0 <= e.time_s < 60.0]
    assert any(e.kind == EventKind.TEAM_FORMED for e in during)  # formed during the outage
    times = [e.time_s for e in events]
    assert times == sorted(times)
    assert [e.seq for e in events] == list(range(1, len(events) + 1))
    # the same mission as without the outage, event for event
    assert [(e.time_s, e.kind, e.message) for e in events] == [
        (e.time_s, e.kind, e.message) for e in clean.events(limit=1000)]
