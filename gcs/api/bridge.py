"""The station in its own thread, and :class:`StationBridge`: the API's one way to reach it.

``gcs serve`` runs two event loops in two threads.  The **station thread** owns the station: its
10 Hz control loop, the vehicles (MAVSDK and its callbacks), the scenario player and the SQLite
store.  The **API thread** (uvicorn's) owns HTTP, the WebSocket stream and the snapshot cache.
A burst of requests can then delay a tick only by what the GIL lets the API thread run before it
must hand over (``sys.setswitchinterval``), not by a whole batch of ready callbacks, as when both
shared one loop.

Nothing of the station is touched from the API thread except through :class:`StationBridge`
(a :class:`~gcs.station.facade.MissionFacade`):

* **writes** go to one queue on the station's loop (``loop.call_soon_threadsafe``), are applied
  there one at a time under the station's lock, in the gaps between ticks (none starts within
  20 ms of the next tick, or a fifth of the period when the simulator runs faster than real
  time: :meth:`StationBridge.run_writes`), and
  are persisted in SQLite before the API thread sees their result (a ``concurrent.futures``
  future, awaited through ``asyncio.wrap_future``); a write that was handed over is finished
  even when its HTTP client goes away (shielded);
* **snapshots** are published by the station thread after every tick and every write (an
  immutable :class:`~gcs.station.state.MissionSnapshot` and a version number, one reference
  assignment); reads of the fleet, convoy, threats and protection use the newest one, so a
  client reads its own write;
* **the event log** is read on the API thread through its own SQLite connection (WAL: readers
  never block the station's writes, and see every committed write); **decisions** are a slice
  of the mission's append-only list;
* **events** reach WebSocket subscribers through one subscription on the station's loop that
  forwards each event with ``loop.call_soon_threadsafe`` to the API loop, where each subscriber
  has its own bounded queue (1,000 events behind: its iterator ends, as the station's own).

:class:`StationThread` starts the station thread and its loop, opens the runtime there
(:func:`gcs.api.runtime.open_station`: simulator, MAVSDK, vehicles), and on :meth:`stop` cancels
the station and closes the runtime *in that thread* (every vehicle's command stream landed,
MAVSDK closed) before it returns.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import logging
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from gcs.api.errors import StationUnavailable
from gcs.api.mission_facts import CoverageWindow, StationFacts
from gcs.api.runtime import StationRuntime
from gcs.geo import EnuPoint, LocalFrame
from gcs.scenario import Scenario
from gcs.settings import Settings
from gcs.station.mission import Mission
from gcs.station.state import (
    CommandKind,
    Decision,
    Event,
    EventKind,
    Geofence,
    MissionSnapshot,
    Threat,
)
from gcs.station.station import (
    SUBSCRIBER_BACKLOG,
    Station,
    check_page,
    fan_out,
    query_events,
)
from gcs.station.store import MissionStore

log = logging.getLogger(__name__)
T = TypeVar("T")
RuntimeFactory = Callable[[Settings, Scenario], AbstractAsyncContextManager[StationRuntime]]

STOP_TIMEOUT_S = 60.0  # landing the command streams and closing MAVSDK, at most
WRITE_GUARD_S = 0.02  # no write starts this close before the control loop's next tick is due
_STOPPED = "the station is not running; see the server's log for why and restart gcs serve"


class StationBridge:
    """A :class:`~gcs.station.facade.MissionFacade` for the API thread over a station that runs
    on ``station_loop`` in another thread.  Build it on the station thread (it takes the first
    snapshot there), then :meth:`attach` the API loop."""

    def __init__(self, station: Station, station_loop: asyncio.AbstractEventLoop,
                 period_s: float = 0.1) -> None:
        self._station = station
        self._loop = station_loop
        self._gate = _TickGate(period_s)
        self._writes: asyncio.Queue[_Write[Any]] = asyncio.Queue()  # on the station loop
        self._pending: set[_Write[Any]] = set()  # handed over, not yet answered (any thread)
        self._reader: MissionStore | None = None  # the API thread's own connection to the store
        self._api_loop: asyncio.AbstractEventLoop | None = None
        self._subscribers: list[asyncio.Queue[Event | None]] = []
        self._published: tuple[int, MissionSnapshot] = (0, station.mission.snapshot())
        self._threats: tuple[int, dict[str, Threat]] = (-1, {})
        self.closed = False
        # read-only: the dashboard's fixed numbers (defaults for a mission without a config)
        self.facts = StationFacts.of_mission(station.mission)
        self.coverage = CoverageWindow()  # covered or not at each tick (the last minute's share)

    # ---- the station thread's side --------------------------------------------------------

    def publish(self) -> None:
        """(station thread) Make the mission's state now what the API reads."""
        self._published = (self._published[0] + 1, self._station.mission.snapshot())

    def on_tick(self, mission: Mission, now_s: float) -> None:  # a station tick hook
        self._gate.ticked()
        self.publish()
        self.coverage.record(self._published[1])

    def _enqueue(self, item: _Write[Any]) -> None:  # on the station loop
        if self.closed:
            if item.done.set_running_or_notify_cancel():
                item.done.set_exception(StationUnavailable(_STOPPED))
        else:
            self._writes.put_nowait(item)

    def fail_pending(self) -> None:
        """(once the station's loop has ended) Answer every write still waiting: not applied."""
        for item in list(self._pending):
            with contextlib.suppress(concurrent.futures.InvalidStateError, RuntimeError):
                if item.done.running() or item.done.set_running_or_notify_cancel():
                    item.done.set_exception(StationUnavailable(_STOPPED))

    async def run_writes(self) -> None:
        """(station loop) Apply the API's writes one at a time, in the gaps between ticks.

        A write costs the station's thread far more wall time than CPU when the API's thread
        is busy: each SQLite call lets go of the GIL and the thread waits to get it back.  So
        no write starts within ``WRITE_GUARD_S`` of the next tick: the tick finds its loop
        free.  Every write that was handed over is applied (and persisted) or, if the station
        stops first, answered with :class:`~gcs.api.errors.StationUnavailable` without being
        applied."""
        try:
            while True:
                item = await self._writes.get()
                if not item.done.set_running_or_notify_cancel():
                    continue
                try:
                    await self._gate.wait_turn()
                    result = await item.work()
                    self.publish()
                except asyncio.CancelledError:
                    item.done.set_exception(StationUnavailable(_STOPPED))  # nothing applied
                    raise
                except BaseException as exc:  # handed to the API thread
                    item.done.set_exception(exc)
                else:
                    item.done.set_result(result)
        finally:
            self.closed = True
            while not self._writes.empty():
                left = self._writes.get_nowait()
                if left.done.set_running_or_notify_cancel():
                    left.done.set_exception(StationUnavailable(_STOPPED))

    async def forward_events(self) -> None:
        """(station loop) The one subscription on the station: each event to the API loop."""
        try:
            async for ev in self._station.subscribe():
                self._to_api(ev)
        finally:
            self._to_api(None)

    def _to_api(self, ev: Event | None) -> None:
        loop = self._api_loop
        if loop is not None:
            with contextlib.suppress(RuntimeError):  # the API loop is already closed
                loop.call_soon_threadsafe(self._fan_out, ev)

    # ---- the API thread's side ------------------------------------------------------------

    def attach(self, api_loop: asyncio.AbstractEventLoop) -> None:
        self._api_loop = api_loop

    def open_reader(self) -> None:
        """(API thread) Open the API thread's own connection to the mission's database (a
        SQLite connection belongs to the thread that opened it); none for an in-memory one."""
        path = str(self._station.store.path)
        if path != ":memory:" and self._reader is None:
            self._reader = MissionStore(path)

    def close_reader(self) -> None:
        """(API thread)"""
        reader, self._reader = self._reader, None
        if reader is not None:
            reader.close()

    def _fan_out(self, ev: Event | None) -> None:
        fan_out(self._subscribers, ev)
        if ev is None:
            self._subscribers.clear()

    @property
    def version(self) -> int:
        """Renewed by every tick and every write (the snapshot cache's key)."""
        return self._published[0]

    @property
    def frame(self) -> LocalFrame:
        return self._station.frame

    @property
    def geofence(self) -> Geofence:
        return self._station.geofence

    def snapshot(self) -> MissionSnapshot:
        return self._published[1]

    def threat(self, threat_id: str) -> Threat:
        version, snap = self._published
        if self._threats[0] != version:
            self._threats = (version, {t.threat_id: t for t in snap.threats})
        t = self._threats[1].get(threat_id)
        if t is None:
            from gcs.errors import InputError

            raise InputError(f"there is no threat {threat_id!r}")
        return t

    def decisions(self, *, offset: int = 0, limit: int = 100) -> Sequence[Decision]:
        check_page(offset, limit)
        # the mission only appends to it; a slice of a list is one step under the GIL
        return self._station.mission.decisions[offset : offset + limit]

    def events(self, kind: EventKind | None = None, since_s: float | None = None,
               until_s: float | None = None, offset: int = 0, limit: int = 100
               ) -> Sequence[Event]:
        if self._reader is not None:
            return query_events(self._reader, kind, since_s, until_s, offset, limit)
        # an in-memory store has no second connection: ask the station's thread, and wait
        done = concurrent.futures.Future[Sequence[Event]]()

        def there() -> None:
            try:
                done.set_result(self._station.events(kind, since_s, until_s, offset, limit))
            except BaseException as exc:
                done.set_exception(exc)

        if self.closed:
            raise StationUnavailable(_STOPPED)
        self._loop.call_soon_threadsafe(there)
        return done.result(timeout=5.0)

    async def subscribe(self) -> AsyncIterator[Event]:
        q: asyncio.Queue[Event | None] = asyncio.Queue(maxsize=SUBSCRIBER_BACKLOG)
        if self.closed:
            return
        self._subscribers.append(q)
        try:
            while (ev := await q.get()) is not None:
                yield ev
        finally:
            if q in self._subscribers:
                self._subscribers.remove(q)

    async def _on_station(self, work: Callable[[], Awaitable[T]]) -> T:
        """Hand ``work`` to the station's write queue (:meth:`run_writes`) and wait here."""
        if self.closed:
            raise StationUnavailable(_STOPPED)
        item = _Write(work, concurrent.futures.Future())
        self._pending.add(item)
        item.done.add_done_callback(lambda _: self._pending.discard(item))
        try:
            self._loop.call_soon_threadsafe(self._enqueue, item)
        except RuntimeError:  # the station's loop is closed
            self._pending.discard(item)
            raise StationUnavailable(_STOPPED) from None
        # shielded: a client that leaves does not cancel a write already handed over
        result: T = await asyncio.shield(asyncio.wrap_future(item.done))
        return result

    async def report_threat(self, position: EnuPoint, note: str | None = None,
                            idempotency_key: str | None = None) -> Threat:
        return await self._on_station(
            lambda: self._station.report_threat(position, note, idempotency_key))

    async def report_inspection(self, threat_id: str, persistent: bool) -> Threat:
        return await self._on_station(
            lambda: self._station.report_inspection(threat_id, persistent))

    async def withdraw_threat(self, threat_id: str) -> Threat:
        return await self._on_station(lambda: self._station.withdraw_threat(threat_id))

    async def append_waypoint(self, position: EnuPoint) -> tuple[EnuPoint, ...]:
        return await self._on_station(lambda: self._station.append_waypoint(position))

    async def insert_waypoint(self, index: int, position: EnuPoint) -> tuple[EnuPoint, ...]:
        return await self._on_station(lambda: self._station.insert_waypoint(index, position))

    async def replace_waypoint(self, index: int, position: EnuPoint) -> tuple[EnuPoint, ...]:
        return await self._on_station(lambda: self._station.replace_waypoint(index, position))

    async def remove_waypoint(self, index: int) -> tuple[EnuPoint, ...]:
        return await self._on_station(lambda: self._station.remove_waypoint(index))

    async def command(self, kind: CommandKind) -> MissionSnapshot:
        return await self._on_station(lambda: self._station.command(kind))

    async def release_uav(self, uav_id: str) -> MissionSnapshot:
        return await self._on_station(lambda: self._station.release_uav(uav_id))


@dataclass(eq=False)
class _Write(Generic[T]):
    work: Callable[[], Awaitable[T]]
    done: concurrent.futures.Future[T]


class _TickGate:
    """(station loop) When a write may start: not close before a tick."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.guard_s = min(WRITE_GUARD_S, 0.2 * period_s)  # a simulator sped up ticks faster
        self._last_tick: float | None = None
        self._ticked: asyncio.Event | None = None

    def ticked(self) -> None:
        self._last_tick = time.perf_counter()
        if self._ticked is not None:
            self._ticked.set()

    async def wait_turn(self) -> None:
        if self._ticked is None:
            self._ticked = asyncio.Event()
        while self._last_tick is not None:
            now = time.perf_counter()
            due = self._last_tick + self.period_s
            if due - now > self.guard_s:
                return
            if now > due + self.period_s:  # the control loop is not ticking: do not wait for it
                return
            self._ticked.clear()
            try:
                async with asyncio.timeout(max(due - now, 0.0) + self.period_s):
                    await self._ticked.wait()
            except TimeoutError:
                return


class StationThread:
    """The station's thread and event loop; ``await start()`` from the API loop, then
    ``await stop()``.  ``on_stopped(exc)`` is called on the API loop if the station's run ends
    by itself (``exc`` is None when it simply returned)."""

    def __init__(self, factory: RuntimeFactory, settings: Settings, scenario: Scenario,
                 on_stopped: Callable[[BaseException | None], None]) -> None:
        self._factory = factory
        self._settings = settings
        self._scenario = scenario
        self._on_stopped = on_stopped
        self._ready: concurrent.futures.Future[tuple[StationRuntime, StationBridge]] = (
            concurrent.futures.Future())
        self._done: concurrent.futures.Future[None] = concurrent.futures.Future()
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._main: asyncio.Task[None] | None = None
        self._api_loop: asyncio.AbstractEventLoop | None = None
        self._stop_asked = False
        self.bridge: StationBridge | None = None

    async def start(self) -> tuple[StationRuntime, StationBridge]:
        """Start the thread; returns once the runtime is open (vehicles connected), or raises
        what opening it raised.  Cancelled (Ctrl-C during start-up): the thread is stopped."""
        self._api_loop = asyncio.get_running_loop()
        self._thread = threading.Thread(target=self._run, name="station", daemon=True)
        self._thread.start()
        ready = asyncio.wrap_future(self._ready)
        # cancelled while starting, nobody awaits it any more: what the start-up ended with
        # (its own cancellation) is not an error to log
        ready.add_done_callback(lambda f: f.cancelled() or f.exception())
        try:
            runtime, bridge = await asyncio.shield(ready)
        except asyncio.CancelledError:
            await self.stop()
            raise
        bridge.open_reader()
        return runtime, bridge

    async def stop(self) -> None:
        """Cancel the station and close the runtime in its thread; wait for both (bounded)."""
        self._stop_asked = True
        loop, main = self._loop, self._main
        if loop is not None and main is not None:
            with contextlib.suppress(RuntimeError):  # the loop already ended
                loop.call_soon_threadsafe(main.cancel)
        try:
            await asyncio.wait_for(asyncio.shield(asyncio.wrap_future(self._done)),
                                   STOP_TIMEOUT_S)
        except TimeoutError:
            log.error("the station did not stop within %g s", STOP_TIMEOUT_S)
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 5.0)
        if self.bridge is not None:
            self.bridge.close_reader()

    # ---- the station thread ---------------------------------------------------------------

    def _run(self) -> None:
        try:
            asyncio.run(self._amain())
        except BaseException as exc:
            if not self._ready.done():
                self._ready.set_exception(exc)
            elif not isinstance(exc, asyncio.CancelledError):
                log.error("the station thread ended: %s", exc, exc_info=exc)
        finally:
            if not self._ready.done():
                self._ready.set_exception(StationUnavailable(_STOPPED))
            if self.bridge is not None:
                self.bridge.closed = True
                self.bridge.fail_pending()
            self._done.set_result(None)

    async def _amain(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._main = asyncio.current_task()
        if self._stop_asked:
            return
        async with self._factory(self._settings, self._scenario) as runtime:
            station = runtime.station
            bridge = StationBridge(station, self._loop, runtime.monitor.expected_period_s)
            assert self._api_loop is not None
            bridge.attach(self._api_loop)
            station.hooks.append(bridge.on_tick)
            self.bridge = bridge
            try:
                async with asyncio.TaskGroup() as tg:
                    tg.create_task(bridge.forward_events(), name="events-to-api")
                    tg.create_task(bridge.run_writes(), name="api-writes")
                    run = tg.create_task(self._supervise(runtime, bridge), name="station")
                    await asyncio.sleep(0)  # the event subscription is in place before a tick
                    self._ready.set_result((runtime, bridge))
                    await run
                    await asyncio.Event().wait()  # stopped by itself: serve 503s until stop()
            finally:
                bridge.closed = True

    async def _supervise(self, runtime: StationRuntime, bridge: StationBridge) -> None:
        try:
            await runtime.run()
            log.warning("the station's run ended; the API now answers 503")
            self._report(None)
        except Exception as exc:  # logged once, shown to operators as 503
            log.error("the station stopped: %s", exc, exc_info=exc)
            self._report(exc)
        bridge.closed = True

    def _report(self, exc: BaseException | None) -> None:
        assert self._api_loop is not None
        with contextlib.suppress(RuntimeError):
            self._api_loop.call_soon_threadsafe(self._on_stopped, exc)
