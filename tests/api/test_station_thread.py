"""The station in its own thread (gcs.api.bridge): writes from the API's loop run on the
station's loop and are persisted before they return, reads see them at once, concurrent writes
keep idempotency, events cross to subscribers, and stopping closes the vehicles in the station's
thread.  The fast backend (in-process vehicles), no HTTP."""

from __future__ import annotations

import asyncio
import contextlib
import sqlite3
import threading
from collections.abc import AsyncIterator
from pathlib import Path

import pytest

from gcs.api.bridge import StationBridge, StationThread
from gcs.api.errors import StationUnavailable
from gcs.api.runtime import StationRuntime, open_station
from gcs.api.serve_scenario import serve_scenario
from gcs.errors import InputError
from gcs.geo import EnuPoint
from gcs.scenario import Scenario
from gcs.settings import Settings, load_settings
from gcs.station.state import EventKind, ThreatState


class Probe:
    """Wraps open_station: which thread opened and closed it, and were the vehicles closed."""

    def __init__(self) -> None:
        self.opened_in: str | None = None
        self.closed_in: str | None = None
        self.vehicles_closed: list[bool] = []

    @contextlib.asynccontextmanager
    async def factory(self, settings: Settings, scenario: Scenario
                      ) -> AsyncIterator[StationRuntime]:
        self.opened_in = threading.current_thread().name
        vehicles: list[object] = []
        try:
            async with open_station(settings, scenario) as runtime:
                vehicles = list(runtime.station.vehicles.values())
                yield runtime
        finally:  # the station is cancelled: this runs with the CancelledError going through
            self.closed_in = threading.current_thread().name
            self.vehicles_closed = [bool(getattr(v, "_closed", False)) for v in vehicles]


def _settings(tmp: Path, autostart: bool = False) -> Settings:
    return load_settings(backend="fast", database=tmp / "m.db", speedup=5.0,
                         autostart=autostart)


@contextlib.asynccontextmanager
async def _running(tmp: Path, probe: Probe, autostart: bool = False
                   ) -> AsyncIterator[StationBridge]:
    settings = _settings(tmp, autostart)
    stopped: list[BaseException | None] = []
    thread = StationThread(probe.factory, settings, serve_scenario(settings), stopped.append)
    async with asyncio.timeout(60):
        _, bridge = await thread.start()
    try:
        yield bridge
    finally:
        async with asyncio.timeout(60):
            await thread.stop()
    assert stopped == []  # it did not stop by itself


def _stored_threats(db: Path) -> dict[str, str]:
    with contextlib.closing(sqlite3.connect(db)) as c:
        return {tid: key for tid, key in c.execute("SELECT threat_id, idempotency_key "
                                                   "FROM threats")}


async def test_a_write_from_the_api_loop_is_persisted_and_visible_at_once(tmp_path: Path
                                                                          ) -> None:
    probe = Probe()
    async with _running(tmp_path, probe) as bridge:
        assert probe.opened_in == "station" != threading.current_thread().name
        before = bridge.version
        threat = await bridge.report_threat(EnuPoint(-150.0, -150.0), "crate", "k-1")
        # persisted before it returned: another connection sees it now
        assert _stored_threats(tmp_path / "m.db") == {threat.threat_id: "k-1"}
        # and the reads of this thread see it without waiting for a tick
        assert bridge.version > before  # (a tick may have moved the threat on since)
        assert bridge.threat(threat.threat_id).idempotency_key == "k-1"
        assert threat.threat_id in {t.threat_id for t in bridge.snapshot().threats}
        kinds = [e.kind for e in bridge.events(kind=EventKind.THREAT_REPORTED)]
        assert kinds == [EventKind.THREAT_REPORTED]
        withdrawn = await bridge.withdraw_threat(threat.threat_id)
        assert withdrawn.state == ThreatState.WITHDRAWN
        assert bridge.threat(threat.threat_id).state == ThreatState.WITHDRAWN
        with pytest.raises(InputError, match="already"):  # the station's errors cross as such
            await bridge.withdraw_threat(threat.threat_id)
        with pytest.raises(InputError, match="limit"):
            bridge.events(limit=0)


async def test_concurrent_writes_each_persist_once_and_keys_stay_idempotent(tmp_path: Path
                                                                            ) -> None:
    probe = Probe()
    async with _running(tmp_path, probe) as bridge:
        points = [EnuPoint(-120.0 - i, -150.0) for i in range(20)]
        # 20 distinct reports and each of them sent three times at once under the same key
        results = await asyncio.gather(*(bridge.report_threat(p, None, f"key-{i}")
                                         for i, p in enumerate(points) for _ in range(3)))
        by_key: dict[str, set[str]] = {}
        for t in results:
            assert t.idempotency_key is not None
            by_key.setdefault(t.idempotency_key, set()).add(t.threat_id)
        assert all(len(ids) == 1 for ids in by_key.values()) and len(by_key) == 20
        stored = _stored_threats(tmp_path / "m.db")
        assert sorted(stored.values()) == sorted(by_key)
        assert {t.threat_id for t in bridge.snapshot().threats} >= set(stored)


async def test_events_reach_a_subscriber_on_the_api_loop(tmp_path: Path) -> None:
    probe = Probe()
    async with _running(tmp_path, probe) as bridge:
        got: list[EventKind] = []

        async def listen() -> None:
            async for ev in bridge.subscribe():
                got.append(ev.kind)
                if ev.kind == EventKind.THREAT_REPORTED:
                    return

        listener = asyncio.create_task(listen())
        await asyncio.sleep(0.05)  # subscribed
        await bridge.report_threat(EnuPoint(-150.0, -150.0))
        async with asyncio.timeout(5):
            await listener
        assert EventKind.THREAT_REPORTED in got


async def test_stop_closes_the_vehicles_in_the_station_thread_and_then_writes_503(
        tmp_path: Path) -> None:
    probe = Probe()
    async with _running(tmp_path, probe, autostart=True) as bridge:
        async with asyncio.timeout(30):  # the station ticks on its own thread meanwhile
            while bridge.snapshot().time_s < 1.0:
                await asyncio.sleep(0.05)
        ended: list[bool] = []

        async def listen() -> None:
            async for _ in bridge.subscribe():
                pass
            ended.append(True)

        listener = asyncio.create_task(listen())
        await asyncio.sleep(0.05)
    assert probe.closed_in == "station"
    assert probe.vehicles_closed and all(probe.vehicles_closed)
    async with asyncio.timeout(5):
        await listener  # the subscriber's iterator ended with the station
    assert ended == [True]
    with pytest.raises(StationUnavailable):
        await bridge.report_threat(EnuPoint(-150.0, -150.0))


async def test_a_failing_start_is_raised_on_the_api_loop(tmp_path: Path) -> None:
    @contextlib.asynccontextmanager
    async def broken(settings: Settings, scenario: Scenario) -> AsyncIterator[StationRuntime]:
        raise InputError("the attached vehicles are 0 UAVs")
        yield  # pragma: no cover

    settings = _settings(tmp_path)
    thread = StationThread(broken, settings, serve_scenario(settings), lambda exc: None)
    with pytest.raises(InputError, match="0 UAVs"):
        async with asyncio.timeout(10):
            await thread.start()
    await thread.stop()


async def test_the_write_gate_keeps_writes_out_of_the_last_20_ms_before_a_tick() -> None:
    from gcs.api.bridge import _TickGate

    gate = _TickGate(0.1)
    await asyncio.wait_for(gate.wait_turn(), 0.01)  # no tick seen yet: at once
    gate.ticked()
    await asyncio.wait_for(gate.wait_turn(), 0.01)  # right after a tick: at once
    assert gate._last_tick is not None
    gate._last_tick -= 0.09  # the next tick is due in 10 ms
    waiting = asyncio.create_task(gate.wait_turn())
    await asyncio.sleep(0.005)
    assert not waiting.done()
    gate.ticked()  # the tick ran: the write may go
    await asyncio.wait_for(waiting, 0.05)
    gate._last_tick -= 0.5  # the control loop stopped ticking: writes do not wait for it
    await asyncio.wait_for(gate.wait_turn(), 0.01)


class _FakeMission:
    def snapshot(self) -> object:
        return object()


class _FakeStation:
    def __init__(self) -> None:
        self.mission = _FakeMission()
        self.reports = 0

    async def report_threat(self, *args: object) -> str:
        self.reports += 1
        return "T1"


async def test_a_write_waiting_for_its_turn_when_the_station_stops_is_refused_not_lost(
) -> None:
    loop = asyncio.get_running_loop()
    station = _FakeStation()
    bridge = StationBridge(station, loop, 0.1)  # type: ignore[arg-type]
    bridge.attach(loop)
    writes = asyncio.create_task(bridge.run_writes())
    first: object = await asyncio.wait_for(bridge.report_threat(EnuPoint(0.0, 0.0)), 1.0)
    assert first == "T1"
    bridge._gate.ticked()
    assert bridge._gate._last_tick is not None
    bridge._gate._last_tick -= 0.09  # a tick is due in 10 ms: the next write waits for it
    write = asyncio.ensure_future(bridge.report_threat(EnuPoint(0.0, 0.0)))
    await asyncio.sleep(0.005)
    assert not write.done()
    writes.cancel()  # the station stops
    with pytest.raises(StationUnavailable):
        await asyncio.wait_for(write, 1.0)
    assert station.reports == 1  # the refused write was not applied
    with pytest.raises(StationUnavailable):  # and later ones are refused at once
        await asyncio.wait_for(bridge.report_threat(EnuPoint(0.0, 0.0)), 1.0)
