"""The station behind ``gcs serve``: built from the settings, opened and run in its own thread.

:func:`open_station` is an async context manager yielding a :class:`StationRuntime`: the
station (the :class:`~gcs.station.facade.MissionFacade` the routes call), how to run it, and
the control loop's timing as measured from outside (:class:`TickMonitor`).  Two sources:

* **built-in simulator** (no ``connect`` setting): the scenario's fleet as in-process simulated
  vehicles (:mod:`gcs.vehicles.simulated`), stepped on a clock paced to the wall clock
  times ``speedup`` (:class:`PacedSimulatedClock`);
* **attached** (``connect`` addresses): vehicles that already run (ArduPilot SITL or hardware)
  through MAVSDK, on the vehicles' clock; closing lands every command stream and MAVSDK.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import statistics
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Coroutine, Sequence
from dataclasses import dataclass, field
from typing import Any

from gcs.errors import InputError
from gcs.geo import EnuPoint
from gcs.scenario import Scenario
from gcs.settings import Settings
from gcs.station.clock import MissionClock, SimulatedClock, VehicleClock
from gcs.station.config import config_from_scenario
from gcs.station.mission import Mission
from gcs.station.scenario_run import ScenarioPlayer, start_escort, vehicle_homes
from gcs.station.station import Station
from gcs.station.store import MissionStore
from gcs.vehicles.base import Telemetry, Vehicle, VehicleKind
from gcs.vehicles.simulated import SimulatedVehicle, SimulatedWorld

log = logging.getLogger(__name__)


class PacedSimulatedClock(SimulatedClock):
    """The fast path's clock, but paced: one tick per ``period_s / speedup`` of wall time."""

    def __init__(self, world: SimulatedWorld, period_s: float = 0.1, speedup: float = 1.0):
        super().__init__(world, period_s)
        self.speedup = speedup
        self._next_wall = time.monotonic()

    async def next_tick(self) -> None:
        self._next_wall += self.period_s / self.speedup
        delay = self._next_wall - time.monotonic()
        if delay < -1.0:  # far behind: do not catch up in a burst
            self._next_wall = time.monotonic()
            delay = 0.0
        await asyncio.sleep(max(delay, 0.0))
        await super().next_tick()


class TickMonitor:
    """A tick hook: the wall-clock spacing of the control loop's ticks (its jitter)."""

    def __init__(self, expected_period_s: float, keep: int = 20_000) -> None:
        self.expected_period_s = expected_period_s
        self.intervals_s: deque[float] = deque(maxlen=keep)
        self._last: float | None = None
        self.ticks = 0

    def __call__(self, mission: Mission, now_s: float) -> None:  # on the station's thread
        wall = time.perf_counter()
        if self._last is not None:
            self.intervals_s.append(wall - self._last)
        self._last = wall
        self.ticks += 1

    def reset(self) -> None:
        self.intervals_s.clear()

    def stats(self, window_s: float | None = None) -> dict[str, float | int]:
        """Tick count, rate and jitter (|interval - period|, ms) over the kept intervals (or
        the last ``window_s`` of wall time)."""
        xs = list(self.intervals_s)  # one step under the GIL: read from the API's thread
        if window_s is not None:
            keep = max(2, int(window_s / self.expected_period_s))
            xs = xs[-keep:]
        if len(xs) < 2:
            return {"ticks": self.ticks, "samples": len(xs)}
        dev = sorted(abs(x - self.expected_period_s) * 1000.0 for x in xs)
        return {
            "ticks": self.ticks,
            "samples": len(xs),
            "rate_hz": 1.0 / statistics.fmean(xs),
            "expected_rate_hz": 1.0 / self.expected_period_s,
            "jitter_p50_ms": dev[len(dev) // 2],
            "jitter_p99_ms": dev[min(len(dev) - 1, int(0.99 * len(dev)))],
            "jitter_max_ms": dev[-1],
        }


class LoopLagMonitor:
    """How late the event loop wakes a 10 ms sleeper: anything that blocks the loop (a long
    tick, a slow request) shows up here, for the API and the station alike."""

    PERIOD_S = 0.01

    def __init__(self, keep: int = 60_000) -> None:
        self.lags_s: deque[tuple[float, float]] = deque(maxlen=keep)  # (wall time, lag)
        self._recent = 0.0
        self._recent_at = -1.0

    async def run(self) -> None:
        while True:
            t0 = time.perf_counter()
            await asyncio.sleep(self.PERIOD_S)
            now = time.perf_counter()
            self.lags_s.append((now, max(0.0, now - t0 - self.PERIOD_S)))

    def recent_lag_s(self, window_s: float = 0.5) -> float:
        """The median lag over the last ``window_s``: sustained overload, not one long tick (a
        single 100 ms stall in half a second leaves it unchanged; a saturated loop, whose every
        wake-up is late, shows its whole lag).  Recomputed at most once per sleeper period."""
        now = time.perf_counter()
        if now - self._recent_at < self.PERIOD_S / 2:
            return self._recent
        cut = now - window_s
        lags = []
        for at, lag in reversed(list(self.lags_s)):  # a copy: another thread may append
            if at < cut:
                break
            lags.append(lag)
        lags.sort()
        self._recent = lags[len(lags) // 2] if lags else 0.0
        self._recent_at = now
        return self._recent

    def stats(self, window_s: float | None = None) -> dict[str, float]:
        cut = -1.0 if window_s is None else time.perf_counter() - window_s
        # list() copies in one step: the station's monitor is read from the API's thread
        lags = sorted(lag * 1000.0 for t, lag in list(self.lags_s) if t >= cut)
        if not lags:
            return {}
        return {"loop_lag_p50_ms": lags[len(lags) // 2],
                "loop_lag_p99_ms": lags[min(len(lags) - 1, int(0.99 * len(lags)))],
                "loop_lag_max_ms": lags[-1]}


@dataclass
class StationRuntime:
    station: Station
    monitor: TickMonitor
    source: str  # "built-in simulator" or "attached: N vehicles"
    autostart: bool
    lag: LoopLagMonitor = field(default_factory=LoopLagMonitor)
    # run beside the station for as long as it runs (the simulator's watch: a vehicle's process
    # or the whole simulator that exits becomes an event, and the station serves on)
    beside: tuple[Callable[[], Coroutine[Any, Any, None]], ...] = ()

    def stats(self, window_s: float | None = None) -> dict[str, float | int]:
        return {**self.monitor.stats(window_s), **self.lag.stats(window_s)}

    async def run(self) -> None:
        """The station's loops; starts the escort first when asked (and not resumed)."""
        async with asyncio.TaskGroup() as tg:
            tg.create_task(self.station.run(), name="station")
            tg.create_task(self.lag.run(), name="loop-lag")
            for job in self.beside:
                tg.create_task(job(), name=getattr(job, "__name__", "beside"))
            if self.autostart:
                await asyncio.sleep(0)
                await start_escort(self.station)


class _Renamed:
    """A vehicle under the mission's id (``uav-1``, ``rover-1``): attach by address order."""

    def __init__(self, inner: Vehicle, vehicle_id: str) -> None:
        self._inner = inner
        self._id = vehicle_id

    @property
    def vehicle_id(self) -> str:
        return self._id

    def __getattr__(self, name: str) -> object:
        return getattr(self._inner, name)

    async def telemetry(self) -> AsyncIterator[Telemetry]:
        async for tel in self._inner.telemetry():
            yield dataclasses.replace(tel, vehicle_id=self._id)


def _name_attached(vehicles: Sequence[Vehicle], scenario: Scenario) -> dict[str, Vehicle]:
    uavs = [v for v in vehicles if v.kind != VehicleKind.ROVER]
    rovers = [v for v in vehicles if v.kind == VehicleKind.ROVER]
    want_u, want_r = scenario.uav_ids(), scenario.rover_ids()
    if len(uavs) != len(want_u) or len(rovers) != len(want_r):
        raise InputError(
            f"the attached vehicles are {len(uavs)} UAVs and {len(rovers)} rovers, but the "
            f"scenario asks for {len(want_u)} and {len(want_r)}: set GCS_FLEET or the scenario "
            "to match"
        )
    named: dict[str, Vehicle] = {}
    for vid, v in [*zip(want_u, uavs, strict=True), *zip(want_r, rovers, strict=True)]:
        named[vid] = _Renamed(v, vid)  # type: ignore[assignment]
    return named


def _build(
    scenario: Scenario, settings: Settings, vehicles: dict[str, Vehicle], clock: MissionClock
) -> StationRuntime:
    config = config_from_scenario(scenario)
    player = ScenarioPlayer(scenario)
    monitor = TickMonitor(clock.period_s / getattr(clock, "speedup", 1.0))
    mission = Mission(config, oracle=player.oracle if scenario.threats else None)
    store = MissionStore(settings.database)
    station = Station(mission, vehicles, store, clock, scenario.frame(), hooks=[player, monitor])
    source = "built-in simulator" if not settings.connect else (
        f"attached: {len(vehicles)} vehicles")
    return StationRuntime(station, monitor, source, settings.autostart)


@contextlib.asynccontextmanager
async def open_station(settings: Settings, scenario: Scenario) -> AsyncIterator[StationRuntime]:
    """The station for ``settings`` (simulated or attached), vehicles closed on exit."""
    if not settings.connect and settings.backend == "builtin":
        async with _builtin_simulator(settings, scenario) as runtime:
            yield runtime
        return
    if not settings.connect:
        world = SimulatedWorld()
        sim: dict[str, Vehicle] = {}
        for vid, (kind, home) in vehicle_homes(scenario).items():
            sim[vid] = SimulatedVehicle(world, vid, kind, EnuPoint(home.x_m, home.y_m))
        clock = PacedSimulatedClock(world, 0.1, settings.speedup)
        runtime = _build(scenario, settings, sim, clock)
        try:
            yield runtime
        finally:
            for v in sim.values():
                await v.aclose()
            runtime.station.store.close()
        return
    from gcs.station.flown import wait_for_fleet
    from gcs.vehicles.fleet import open_fleet  # MAVSDK only when attaching

    async with open_fleet(settings.connect, scenario.frame(), speedup=settings.speedup) as fleet:
        named = _name_attached(list(fleet.vehicles), scenario)
        # The vehicles' clock runs at the attached simulator's speed-up (1 for real vehicles):
        # the control loop ticks at 10 Hz of vehicle time and a vehicle clock that runs ahead
        # of the wall clock times it is taken for a corrupt one (re-anchored).
        runtime = _build(scenario, settings, named, VehicleClock(0.1, settings.speedup))
        try:
            await wait_for_fleet(runtime.station)
            yield runtime
        finally:
            runtime.station.store.close()


@contextlib.asynccontextmanager
async def _builtin_simulator(settings: Settings, scenario: Scenario
                             ) -> AsyncIterator[StationRuntime]:
    """The built-in MAVLink simulator (``python -m sitl``, a child process) flown through MAVSDK:
    the same path as real vehicles.  Closing lands the command streams and MAVSDK, then stops
    the simulator."""
    from gcs.station.flown import flown_station, simulator, wait_for_fleet

    async with simulator(scenario, "builtin", settings.speedup) as sim, \
            flown_station(scenario, sim, settings.database, settings.speedup) as run:
        station = run.station
        station.stop_when = None  # serve until stopped
        monitor = TickMonitor(run.clock.period_s / settings.speedup)
        station.hooks.append(monitor)
        runtime = StationRuntime(station, monitor, "built-in simulator (MAVLink via MAVSDK)",
                                 settings.autostart, beside=(sim.watch,))
        await wait_for_fleet(station)
        yield runtime
