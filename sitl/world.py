"""A world of simulated vehicles in one asyncio loop: the shared clock, speed-up, fault switches.

::

    async with World(parse_vehicles("copter:3,rover:1"), home, speedup=10,
                     tcp_base_port=20760, udp_base_port=21550) as world:
        ...  # connect to world.vehicles[i].tcp_port / .udp_port (20760 + 10 i, 21550 + 10 i)
        world.drop_link(2); world.restore_link(2); world.set_packet_loss(1, 20, 20)

Every vehicle is stepped by one loop at ``physics_rate_hz`` of *simulated* time; the simulated
clock runs ``speedup`` times faster than the wall clock (all vehicles share it, so their
``time_boot_ms`` advance together).  When the process cannot keep up, the world runs slower than
asked rather than taking longer steps (``lag_s`` says by how much it fell behind).
:meth:`World.advance` steps it headless, as fast as the machine allows (benchmarks, tests).

Fault switches, per vehicle (by system id): :meth:`drop_link` / :meth:`restore_link`,
:meth:`set_packet_loss`, :meth:`set_latency`, :meth:`deny_commands` (every command DENIED),
:meth:`crash` (the vehicle's task ends: it stops and its sockets close) and :meth:`fail_battery`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
from collections.abc import Sequence
from types import TracebackType

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.failsafes import CRITICAL
from sitl.spec import DEFAULT_HOME, PORT_STRIDE, TCP_BASE_PORT, UDP_BASE_PORT, Home, VehicleSpec
from sitl.transport import LinkFaults
from sitl.vehicle import SimVehicle, VehicleConfig

log = logging.getLogger(__name__)

MIN_TICK_S = 0.005  # the wall-clock period of the loop at high speed-ups
MAX_STEPS_PER_TICK = 2000


class World:
    def __init__(
        self,
        specs: Sequence[VehicleSpec],
        home: Home = DEFAULT_HOME,
        *,
        speedup: float = 1.0,
        host: str = "127.0.0.1",
        tcp_base_port: int = TCP_BASE_PORT,
        udp_base_port: int | None = UDP_BASE_PORT,
        physics_rate_hz: float = 50.0,
        position_delay_s: float = 5.0,
        wait_for_client: bool = True,
        seed: int | None = None,
    ) -> None:
        if not 0.01 <= speedup <= 1000.0:
            raise ValueError(f"speed-up {speedup} is not in [0.01, 1000]")
        if not 10.0 <= physics_rate_hz <= 1000.0:
            raise ValueError(f"physics rate {physics_rate_hz} Hz is not in [10, 1000] Hz")
        if position_delay_s < 0:
            raise ValueError("position_delay_s must be >= 0 seconds")
        self.speedup = speedup
        self.dt_s = 1.0 / physics_rate_hz
        self.sim_time_s = 0.0
        self.steps = 0
        self.ticks = 0  # loop iterations (each runs the steps that are due)
        self.lag_s = 0.0
        rng = random.Random(seed)
        self.vehicles: list[SimVehicle] = []
        for spec in specs:
            config = VehicleConfig(
                tcp_port=_port(tcp_base_port, spec.instance),
                udp_port=None if udp_base_port is None else _port(udp_base_port, spec.instance),
                host=host, position_delay_s=position_delay_s, wait_for_client=wait_for_client,
            )
            faults = LinkFaults(rng=random.Random(rng.getrandbits(32)))
            self.vehicles.append(SimVehicle(spec, spec.home(home), config, faults))
        if any(not 1 <= v.sysid <= 254 for v in self.vehicles):
            raise ValueError("system ids must be in 1..254 (instances 0..253)")
        self._by_sysid = {v.sysid: v for v in self.vehicles}
        if len(self._by_sysid) != len(self.vehicles):
            raise ValueError("two vehicles share a system id")
        self._task: asyncio.Task[None] | None = None
        self._closing: set[asyncio.Task[None]] = set()

    # -- running ------------------------------------------------------------------------------

    async def start(self) -> None:
        """Open every vehicle's sockets (raises OSError when a port is taken; none stay open)."""
        opened: list[SimVehicle] = []
        try:
            for v in self.vehicles:
                await v.start()
                opened.append(v)
        except BaseException:
            for v in opened:
                await v.aclose()
            raise

    async def aclose(self) -> None:
        for v in self.vehicles:
            await v.aclose()

    async def __aenter__(self) -> World:
        await self.start()
        self._task = asyncio.create_task(self.run(), name="sitl-world")
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        await self.aclose()

    async def run(self) -> None:
        """Step the world in real time (times the speed-up) until cancelled."""
        loop = asyncio.get_running_loop()
        tick_s = max(self.dt_s / self.speedup, MIN_TICK_S)
        wall0, sim0 = loop.time(), self.sim_time_s
        next_tick = wall0
        while True:
            goal_s = sim0 + (loop.time() - wall0) * self.speedup
            n = 0
            while self.sim_time_s + self.dt_s <= goal_s + 1e-9 and n < MAX_STEPS_PER_TICK:
                self._step()
                n += 1
            if n == MAX_STEPS_PER_TICK:  # cannot keep up: run slower instead of jumping
                behind = goal_s - self.sim_time_s
                self.lag_s += behind
                wall0, sim0 = loop.time(), self.sim_time_s
            for v in self.vehicles:
                v.tick()
            self.ticks += 1
            next_tick += tick_s
            delay = next_tick - loop.time()
            if delay < -tick_s:
                next_tick = loop.time()
            await asyncio.sleep(max(delay, 0.0))

    def _step(self) -> None:
        self.sim_time_s += self.dt_s
        self.steps += 1
        now = self.sim_time_s
        for v in self.vehicles:
            v.step(now, self.dt_s)

    def advance(self, sim_s: float) -> None:
        """Step headless by ``sim_s`` simulated seconds, as fast as possible."""
        end = self.sim_time_s + sim_s
        while self.sim_time_s + self.dt_s <= end + 1e-9:
            self._step()
            for v in self.vehicles:
                v.tick()

    # -- vehicles and fault switches ----------------------------------------------------------

    def vehicle(self, sysid: int) -> SimVehicle:
        try:
            return self._by_sysid[sysid]
        except KeyError:
            raise ValueError(f"no vehicle with system id {sysid} in this world") from None

    def faults(self, sysid: int) -> LinkFaults:
        return self.vehicle(sysid).faults

    def drop_link(self, sysid: int) -> None:
        """The vehicle goes silent and deaf (it keeps flying)."""
        self.faults(sysid).link_up = False

    def restore_link(self, sysid: int) -> None:
        self.faults(sysid).link_up = True

    def set_packet_loss(self, sysid: int, in_pct: float, out_pct: float | None = None) -> None:
        """Drop ``in_pct`` % of packets to the vehicle and ``out_pct`` % of those it sends."""
        self.faults(sysid).set_loss(in_pct, in_pct if out_pct is None else out_pct)

    def set_latency(self, sysid: int, latency_s: float) -> None:
        self.faults(sysid).set_latency(latency_s)

    def deny_commands(self, sysid: int, on: bool = True) -> None:
        """The vehicle answers every command with DENIED (``on=False``: normal again)."""
        self.faults(sysid).deny_commands = on

    def crash(self, sysid: int) -> None:
        """The vehicle's task ends: it stops being simulated and its sockets close."""
        v = self.vehicle(sysid)
        if v.crashed:
            return
        v.crashed = True
        task = asyncio.get_running_loop().create_task(v.aclose())
        self._closing.add(task)  # keep a reference until it is done
        task.add_done_callback(self._closing.discard)

    def freeze(self, sysid: int) -> None:
        """The vehicle's process stopped (SIGSTOP of a real SITL instance): it is not simulated,
        its clock stands still, it sends nothing and what it is sent waits for it."""
        self.vehicle(sysid).freeze()

    def thaw(self, sysid: int) -> None:
        """Continued (SIGCONT): its clock goes on from where it stopped, what it was sent
        meanwhile is read at once."""
        self.vehicle(sysid).thaw()

    def fail_battery(self, sysid: int) -> None:
        """The battery reports critical (0 %, empty voltage) and the failsafe runs."""
        v = self.vehicle(sysid)
        v.failsafes.battery_level = CRITICAL
        v.battery.failed = True
        v.statustext(mav.MAV_SEVERITY_CRITICAL, "Battery 1 is critical")
        v.behaviour.battery_failsafe(v)

    def address_lines(self) -> list[str]:
        return [address_line(v) for v in self.vehicles]


def _port(base: int, instance: int) -> int:
    """ArduPilot's port convention; base 0 asks the OS for any free port (tests, benchmarks)."""
    return 0 if base == 0 else base + PORT_STRIDE * instance


def address_line(v: SimVehicle) -> str:
    """What the launcher prints for a vehicle: type, system id and MAVLink addresses."""
    host, t = v.config.host, v.transport
    line = f"{v.spec.type.value} sysid {v.sysid}: tcp://{host}:{t.tcp_port}"
    if t.udp_port is not None:
        line += f" udp://{host}:{t.udp_port}"
    return line
