"""Flown runs: the scenario's fleet in a simulator, flown by the station through MAVSDK.

:func:`run_flown` starts the simulator as a child process (``python -m sitl``, the built-in one
or ``--backend ardupilot``) on free local ports, connects one MAVSDK vehicle per simulated
vehicle (copters ``uav-1..n`` are system ids ``1..n``, rovers follow), and runs the same
:class:`~gcs.station.station.Station` as the fast path on a :class:`~gcs.station.clock.
VehicleClock` (mission time = the vehicles' clock, so ``--speedup`` means the same as real
time).  Scenario faults are typed into the simulator's console (``drop:SYSID`` /
``restore:SYSID``).  Everything started here is stopped in ``finally``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.errors import ConnectionFailed, SimulatorError, VehicleTimeout
from gcs.scenario import FaultKind, Scenario
from gcs.station.clock import VehicleClock
from gcs.station.config import config_from_scenario
from gcs.station.mission import Mission
from gcs.station.plane_limits import apply_flight_limits
from gcs.station.scenario_run import Recorder, ScenarioPlayer, start_escort, stop_condition
from gcs.station.sim_process import (
    Simulator,
    SimulatorReport,
    free_port_base,
    ports_free,
    simulator,
)
from gcs.station.state import UavRole
from gcs.station.station import Station, TickHook
from gcs.station.store import MissionStore
from gcs.vehicles.base import Vehicle, VehicleKind

__all__ = ["Simulator", "flown_station", "free_port_base", "ports_free", "run_flown",
           "simulator", "wait_for_fleet"]

if TYPE_CHECKING:
    from gcs.vehicles.mavsdk_tlog import TlogRecorder

log = logging.getLogger(__name__)

CONNECT_TIMEOUT_S = 60.0
CONNECT_ATTEMPTS = 3
GONE_WAIT_S = 5.0  # wall seconds a run goes on after its simulator exited (links time out)


async def connect_vehicles(hub: Any, scenario: Scenario, ports: list[int]) -> dict[str, Vehicle]:
    """One MAVSDK vehicle per simulated vehicle, connected concurrently (each retried twice:
    a vehicle that is already flying can be discovered before its heartbeat says what it is)."""
    frame = scenario.frame()
    ids = [(uid, VehicleKind(scenario.fleet.uav_kind)) for uid in scenario.uav_ids()]
    ids += [(rid, VehicleKind.ROVER) for rid in scenario.rover_ids()]
    for port in ports:
        await hub.add_connection(f"tcpout://127.0.0.1:{port}")
    vehicles: dict[str, Any] = {}
    land = scenario.fleet.plane_return == "land"
    try:
        async with asyncio.TaskGroup() as tg:
            for sysid, (vid, kind) in enumerate(ids, start=1):
                tg.create_task(_connect_one(hub, frame, sysid, vid, kind, vehicles, land))
    except BaseExceptionGroup as eg:
        for v in vehicles.values():
            await v.aclose()
        first = eg.exceptions[0]
        raise ConnectionFailed(f"{len(eg.exceptions)} vehicles failed to connect; the first: "
                               f"{first}") from eg
    return {vid: vehicles[vid] for vid, _ in ids}


async def _connect_one(hub: Any, frame: Any, sysid: int, vid: str, kind: VehicleKind,
                       out: dict[str, Any], land_on_return: bool = False) -> None:
    from gcs.vehicles.mavsdk_driver import MavsdkVehicle

    for attempt in range(CONNECT_ATTEMPTS):
        vehicle = MavsdkVehicle(hub, sysid, frame, vehicle_id=vid, kind=kind,
                                land_on_return=land_on_return)
        try:
            await vehicle.connect(CONNECT_TIMEOUT_S / CONNECT_ATTEMPTS)
        except (ConnectionFailed, VehicleTimeout) as exc:
            await vehicle.aclose()
            if attempt == CONNECT_ATTEMPTS - 1:
                raise
            log.warning("%s: %s; trying again", vid, exc)
            await asyncio.sleep(1.0)
            continue
        out[vid] = vehicle
        return


@dataclass
class FlownRun:
    station: Station
    recorder: Recorder
    clock: VehicleClock
    console: list[str]  # lines for the simulator's console (fault switches), sent each tick


@contextlib.asynccontextmanager
async def flown_station(
    scenario: Scenario, sim: Simulator, db: Path, speedup: float, *,
    forward: Sequence[str] = (), tlog: TlogRecorder | None = None,
) -> AsyncIterator[FlownRun]:
    """One station session: a MAVSDK hub and vehicles on ``sim``, the station on ``db``.

    Leaving the block closes the vehicles and MAVSDK but leaves the simulator running (a
    station can be stopped and a new one started on the same database).
    """
    from gcs.vehicles.mavsdk_hub import MavsdkHub, transfer_timeout_s

    n = scenario.fleet.uav_count + scenario.convoy.rover_count
    async with MavsdkHub(max_workers=max(16, 8 + 4 * n), timeout_s=transfer_timeout_s(speedup),
                         forward=forward, tlog=tlog) as hub:
        vehicles = await connect_vehicles(hub, scenario, sim.tcp_ports)
        try:
            station, recorder, clock, console = _flown_station(scenario, vehicles, db, sim,
                                                               speedup)
            try:
                yield FlownRun(station, recorder, clock, console)
            finally:
                station.store.close()
        finally:
            for v in vehicles.values():
                with contextlib.suppress(Exception):
                    await v.aclose()


async def run_flown(
    scenario: Scenario, out: Path, db: Path, mode: str, progress: TickHook | None = None,
    *, backend: str = "builtin", speedup: float = 10.0,
    extra_hooks: tuple[TickHook, ...] = (), console: list[str] | None = None,
    forward: Sequence[str] = (), tlog: bool = False,
    on_simulator: Callable[[Simulator], None] | None = None,
) -> dict[str, Any]:
    """Start the simulator, fly the whole scenario, write the report to ``out``.

    The report is written however the run ends: the mission complete or out of time, the
    simulator gone (then :class:`SimulatorError` is raised after the report is written, which
    says how it ended in ``end_reason``), or cancelled (a signal: ``end_reason`` is the
    cancellation's message; the cancellation goes on after the report).

    With ``tlog``, every vehicle's MAVLink traffic is written as ``.tlog`` files beside the
    report; ``forward``: extra MAVLink endpoints (:class:`gcs.vehicles.mavsdk_hub.MavsdkHub`);
    ``on_simulator`` is told the simulator once it runs (its ports: a second ground station
    reaches a vehicle's SERIAL1 on its port + 2)."""
    from gcs.report import RunResult, write_report
    from gcs.vehicles.mavsdk_tlog import TlogRecorder

    async with simulator(scenario, backend, speedup) as sim, \
            flown_station(scenario, sim, db, speedup, forward=forward,
                          tlog=TlogRecorder(out) if tlog else None) as run:
        station = run.station
        if on_simulator is not None:
            on_simulator(sim)
        if console is not None:  # lines the caller adds while it runs go to the simulator
            station.hooks.insert(0, _Forward(console, run.console))
        station.hooks += [h for h in (progress, *extra_hooks) if h is not None]
        wall0 = time.monotonic()
        sim0: float | None = None
        reason: str | None = None
        cancelled: asyncio.CancelledError | None = None
        watch = asyncio.get_running_loop().create_task(sim.watch(), name="simulator-watch")
        try:
            await wait_for_fleet(station, gone=lambda: sim.gone is not None)
            run.clock.lag.reset()  # the loop's lag is measured over the mission only
            sim0 = run.clock.now_s()
            if sim.gone is None:
                await start_escort(station)
                await _fly_until_done_or_gone(station, sim)
        except asyncio.CancelledError as exc:
            cancelled = exc
            reason = str(exc.args[0]) if exc.args and exc.args[0] else "cancelled"
        except ConnectionFailed as exc:
            if sim.gone is None:
                raise
            log.debug("waiting for the fleet ended: %s", exc)
        finally:
            watch.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await watch
        if reason is None:
            reason = sim.gone or _normal_end(station)
        result = RunResult(
            snapshot=station.snapshot(), recorder=run.recorder,
            events=station.store.all_events(),
            sim_duration_s=run.clock.now_s() - (sim0 if sim0 is not None else run.clock.now_s()),
            wall_duration_s=time.monotonic() - wall0, mission_mode=mode, backend=backend,
            control_loop=run.clock.lag.summary(),
            end_reason=reason,
        )
        gone = sim.gone
    # the vehicles' streams, MAVSDK and the simulator are closed first; the report (plots take
    # seconds on a loaded machine) after
    summary = write_report(result, out)
    if cancelled is not None:
        raise cancelled
    if gone is not None:
        raise SimulatorError(f"{gone}; the run ended early, its report (so far) is in {out}")
    return summary


def _normal_end(station: Station) -> str:
    if station.finished:
        return "mission complete"
    return f"the scenario's time ran out ({station.mission.phase.value})"


async def _fly_until_done_or_gone(station: Station, sim: Simulator) -> None:
    """``station.run()`` until the scenario ends, or soon after the simulator exited: once every
    UAV's link is lost (the vehicles' clock moves on without them) or GONE_WAIT_S later."""
    scenario_done = station.stop_when

    def done(m: Mission) -> bool:
        if scenario_done is not None and scenario_done(m):
            return True
        if sim.gone_wall_s is None:
            return False
        all_lost = all(u.role == UavRole.LOST or not u.link_ok for u in m.uavs.values())
        return all_lost or time.monotonic() - sim.gone_wall_s >= GONE_WAIT_S

    station.stop_when = done
    try:
        await station.run()
    finally:
        station.stop_when = scenario_done


def _flown_station(scenario: Scenario, vehicles: dict[str, Vehicle], db: Path, sim: Simulator,
                   speedup: float) -> tuple[Station, Recorder, VehicleClock, list[str]]:
    sysid = {vid: i for i, vid in enumerate([*scenario.uav_ids(), *scenario.rover_ids()], 1)}
    pending: list[str] = []

    def set_fault(vid: str, kind: FaultKind, on: bool) -> None:
        if kind != FaultKind.LINK_LOSS:
            log.warning("fault %s is only simulated on the fast path", kind.value)
            return
        pending.append(f"{'drop' if on else 'restore'}:{sysid[vid]}")

    player = ScenarioPlayer(scenario, set_fault)
    recorder = Recorder()
    clock = VehicleClock(0.1, speedup)
    mission = Mission(config_from_scenario(scenario), oracle=player.oracle)
    station = Station(mission, vehicles, MissionStore(db), clock, scenario.frame(),
                      hooks=[player, recorder], stop_when=stop_condition(scenario, player))
    station.hooks.append(_FaultWriter(sim, pending))
    station.hooks.append(SimulatorReport(sim, {i: vid for vid, i in sysid.items()}))
    return station, recorder, clock, pending


class _Forward:
    def __init__(self, source: list[str], sink: list[str]) -> None:
        self.source, self.sink = source, sink

    def __call__(self, m: Mission, now_s: float) -> None:
        self.sink.extend(self.source)
        self.source.clear()


class _FaultWriter:
    """Hands fault lines to the simulator's console from the control loop (bounded, no tasks)."""

    def __init__(self, sim: Simulator, pending: list[str]) -> None:
        self.sim, self.pending = sim, pending

    def __call__(self, m: Mission, now_s: float) -> None:
        stdin = self.sim.process.stdin
        while self.pending and stdin is not None:
            stdin.write((self.pending.pop(0) + "\n").encode())


async def wait_for_fleet(station: Station, timeout_s: float = 30.0,
                         gone: Callable[[], bool] = lambda: False) -> None:
    """Let the telemetry readers see every vehicle once before the mission starts (or until
    ``gone()`` says the vehicles will not come)."""
    m = station.mission
    await _run_until(station, lambda: gone() or (all(u.tel is not None for u in m.uavs.values())
                                                 and m.convoy.has_telemetry), timeout_s)
    if not gone():
        await apply_flight_limits(station)  # planes: R >= R_min etc., before anything takes off


async def _run_until(station: Station, done: Any, timeout_s: float) -> None:
    old = station.stop_when
    station.stop_when = lambda _m: bool(done())
    try:
        async with asyncio.timeout(timeout_s):
            await station.run()
    except TimeoutError as exc:
        raise ConnectionFailed(f"not every vehicle sent telemetry within {timeout_s:g} s") from exc
    finally:
        station.stop_when = old
