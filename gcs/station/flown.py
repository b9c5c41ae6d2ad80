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
import random
import socket
import sys
import time
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.errors import ConnectionFailed, SimulatorError, VehicleTimeout
from gcs.scenario import FaultKind, Scenario
from gcs.station.clock import VehicleClock
from gcs.station.config import config_from_scenario
from gcs.station.mission import Mission
from gcs.station.plane_limits import apply_flight_limits
from gcs.station.scenario_run import Recorder, ScenarioPlayer, start_escort, stop_condition
from gcs.station.station import Station, TickHook
from gcs.station.store import MissionStore
from gcs.vehicles.base import Vehicle, VehicleKind

log = logging.getLogger(__name__)

SIM_START_TIMEOUT_S = 30.0
CONNECT_TIMEOUT_S = 60.0
CONNECT_ATTEMPTS = 3


def free_port_base(count: int, stride: int = 10) -> int:
    """A base port with ``count`` free TCP ports ``base + stride * i`` on 127.0.0.1."""
    rng = random.Random()
    for _ in range(50):
        base = rng.randrange(40000, 60000 - stride * count, stride)
        if ports_free([base + stride * i for i in range(count)]):
            return base
    raise SimulatorError("no free local ports for the simulator; close other simulators")


def ports_free(ports: list[int]) -> bool:
    """Whether the simulator could listen on every one of ``ports`` on 127.0.0.1.

    Probed as the simulator binds them (``SO_REUSEADDR``, as asyncio's servers do), so a port
    left in TIME_WAIT by an earlier run counts as free, and one somebody listens on does not."""
    try:
        for port in ports:
            with socket.socket() as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("127.0.0.1", port))
                s.listen()
    except OSError:
        return False
    return True


@dataclass
class Simulator:
    process: asyncio.subprocess.Process
    tcp_ports: list[int]

    async def fault(self, line: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write((line + "\n").encode())
        await self.process.stdin.drain()


@contextlib.asynccontextmanager
async def simulator(scenario: Scenario, backend: str, speedup: float) -> AsyncIterator[Simulator]:
    n = scenario.fleet.uav_count + scenario.convoy.rover_count
    kinds = (f"{scenario.fleet.uav_kind}:{scenario.fleet.uav_count},"
             f"rover:{scenario.convoy.rover_count}")
    base = free_port_base(n)
    h = scenario.home
    args = [sys.executable, "-m", "sitl", "--vehicles", kinds,
            f"--home={h.lat_deg},{h.lon_deg},{h.alt_m},{h.heading_deg}",
            "--speedup", f"{speedup:g}", "--tcp-base-port", str(base),
            "--udp-base-port", str(base + 5), "--backend", backend]
    if backend == "builtin":
        args += ["--position-delay", "1"]
    try:
        proc = await asyncio.create_subprocess_exec(
            *args, stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.DEVNULL)
    except OSError as exc:
        raise SimulatorError(f"cannot start the simulator: {exc}") from exc
    try:
        ports: list[int] = []
        assert proc.stdout is not None
        async with asyncio.timeout(SIM_START_TIMEOUT_S):
            while len(ports) < n:
                line = (await proc.stdout.readline()).decode()
                if not line:
                    raise SimulatorError("the simulator stopped before it printed its addresses")
                for word in line.split():
                    if word.startswith("tcp://"):
                        ports.append(int(word.rsplit(":", 1)[1]))
        yield Simulator(proc, ports)
    except TimeoutError as exc:
        raise SimulatorError(
            f"the simulator did not print its {n} addresses within {SIM_START_TIMEOUT_S:g} s"
        ) from exc
    finally:
        if proc.returncode is None:
            proc.terminate()
            try:
                async with asyncio.timeout(10.0):
                    await proc.wait()
            except TimeoutError:
                proc.kill()
                await proc.wait()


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
    scenario: Scenario, sim: Simulator, db: Path, speedup: float
) -> AsyncIterator[FlownRun]:
    """One station session: a MAVSDK hub and vehicles on ``sim``, the station on ``db``.

    Leaving the block closes the vehicles and MAVSDK but leaves the simulator running (a
    station can be stopped and a new one started on the same database).
    """
    from gcs.vehicles.mavsdk_hub import MavsdkHub, transfer_timeout_s

    n = scenario.fleet.uav_count + scenario.convoy.rover_count
    async with MavsdkHub(max_workers=max(16, 8 + 4 * n),
                         timeout_s=transfer_timeout_s(speedup)) as hub:
        vehicles = await connect_vehicles(hub, scenario, sim.tcp_ports)
        try:
            station, recorder, clock, console = _flown_station(scenario, vehicles, db, sim,
                                                               speedup)
            yield FlownRun(station, recorder, clock, console)
            station.store.close()
        finally:
            for v in vehicles.values():
                with contextlib.suppress(Exception):
                    await v.aclose()


async def run_flown(
    scenario: Scenario, out: Path, db: Path, mode: str, progress: TickHook | None = None,
    *, backend: str = "builtin", speedup: float = 10.0,
    extra_hooks: tuple[TickHook, ...] = (), console: list[str] | None = None,
) -> dict[str, Any]:
    """Start the simulator, fly the whole scenario, write the report to ``out``."""
    from gcs.commands.run import all_events
    from gcs.report import RunResult, write_report

    async with simulator(scenario, backend, speedup) as sim, \
            flown_station(scenario, sim, db, speedup) as run:
        station = run.station
        if console is not None:  # lines the caller adds while it runs go to the simulator
            station.hooks.insert(0, _Forward(console, run.console))
        station.hooks += [h for h in (progress, *extra_hooks) if h is not None]
        wall0 = time.monotonic()
        await wait_for_fleet(station)
        sim0 = run.clock.now_s()
        await start_escort(station)
        await station.run()
        result = RunResult(
            snapshot=station.snapshot(), recorder=run.recorder, events=all_events(station),
            sim_duration_s=run.clock.now_s() - sim0,
            wall_duration_s=time.monotonic() - wall0, mission_mode=mode, backend=backend,
        )
    return write_report(result, out)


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


async def wait_for_fleet(station: Station, timeout_s: float = 30.0) -> None:
    """Let the telemetry readers see every vehicle once before the mission starts."""
    m = station.mission
    await _run_until(station, lambda: all(u.tel is not None for u in m.uavs.values())
                     and m.convoy.has_telemetry, timeout_s)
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
