"""Malformed MAVLink from a vehicle towards the station, over real sockets.

Two simulated copters; the station side is one MAVSDK hub with the project's driver. Copter 1
is connected directly. Copter 2 is connected through a proxy that forwards every real packet
and, between them, injects junk at about 200 packets a second: random bytes, frames with a bad
CRC, wrong length fields, truncated frames, and well-formed messages *from copter 2* with
out-of-range values (positions beyond the poles, extreme speeds and clocks, unknown modes and
vehicle types, non-UTF-8 status texts, NaN attitudes, spurious command acks).

The station process must not crash, copter 1 must carry on (telemetry at its rate, commands
answered, a take-off flown), copter 2's real packets must still get through, and no snapshot the
mission's rules must take every snapshot the driver handed over without failing.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import time
from collections.abc import AsyncIterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from gcs.geo import GeoPoint, LocalFrame
from gcs.vehicles.base import Telemetry, VehicleKind
from gcs.vehicles.mavsdk_driver import MavsdkVehicle
from gcs.vehicles.mavsdk_hub import MavsdkHub
from sitl.spec import DEFAULT_HOME, parse_vehicles
from sitl.world import World

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

FRAME = LocalFrame(GeoPoint(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m))
JUNK_PERIOD_S = 0.005
INJECT_S = 10.0
MAX_ABS_M = 1.0e7  # a position farther than this from home cannot be a real one


class JunkMaker:
    def __init__(self, sysid: int, seed: int) -> None:
        self.rng = random.Random(seed)
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.kinds: dict[str, int] = {}

    def _pack(self, msg: Any) -> bytes:
        return bytes(msg.pack(self.mav))

    def _odd_message(self) -> Any:
        r = self.rng
        i32 = r.choice([2**31 - 1, -(2**31), 0, 900_000_000, -1_800_000_001])
        choices = [
            lambda: mav.MAVLink_global_position_int_message(
                r.choice([0, 2**32 - 1, r.randrange(2**32)]), i32, r.choice([i32, 2**31 - 1]),
                r.choice([2**31 - 1, -(2**31)]), r.choice([2**31 - 1, -(2**31)]),
                r.choice([32767, -32768]), r.choice([32767, -32768]), r.choice([32767, -32768]),
                r.choice([36000, 65534, 65535, 40000])),
            lambda: mav.MAVLink_heartbeat_message(
                r.randrange(256), r.randrange(256), r.randrange(256), r.randrange(2**32),
                r.randrange(256), r.randrange(256)),
            lambda: mav.MAVLink_battery_status_message(
                0, 0, 0, 32767, [65535] * 10, -1, -1, r.choice([-1, 2**31 - 1]),
                r.choice([-1, 127, 101]), 0, 0, [0] * 4, 0, 0),
            lambda: mav.MAVLink_extended_sys_state_message(r.randrange(256), r.randrange(256)),
            lambda: mav.MAVLink_home_position_message(
                i32, i32, i32, math.nan, math.inf, -math.inf, [math.nan] * 4, 0.0, 0.0, 0.0),
            lambda: mav.MAVLink_statustext_message(
                r.randrange(256), bytes(r.randrange(256) for _ in range(50))),
            lambda: mav.MAVLink_attitude_message(
                0, math.nan, math.inf, -math.inf, math.nan, 1e38, -1e38),
            lambda: mav.MAVLink_command_ack_message(
                r.choice([22, 176, 400, 511, 512, 192]), r.randrange(256), 0, 0, 255, 190),
            lambda: mav.MAVLink_mission_ack_message(255, 190, r.randrange(256), 0),
            lambda: mav.MAVLink_mission_current_message(r.randrange(65536)),
        ]
        return r.choice(choices)()

    def one(self) -> bytes:
        r = self.rng
        kind = r.choice(["bytes", "crc", "length", "truncated", "values", "values"])
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        if kind == "bytes":
            n = r.randrange(1, 300)
            return bytes(r.choice([0xFD, 0xFE, r.randrange(256)]) for _ in range(n))
        frame = bytearray(self._pack(self._odd_message()))
        if kind == "crc":
            frame[-1] ^= 0xFF
        elif kind == "length":
            frame[1] = (frame[1] + r.choice([-3, -1, 1, 7, 200])) % 256
        elif kind == "truncated":
            frame = frame[: r.randrange(1, len(frame))]
        return bytes(frame)


class JunkProxy:
    """TCP proxy to one simulated vehicle: forwards whole packets, injects junk between them
    (towards the station only) while ``injecting`` is set."""

    def __init__(self, target_port: int, junk: JunkMaker) -> None:
        self.target_port, self.junk = target_port, junk
        self.injecting = asyncio.Event()
        self.injected = 0
        self.forwarded = 0
        self.port = 0
        self._server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._client, "127.0.0.1", 0)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        up_r, up_w = await asyncio.open_connection("127.0.0.1", self.target_port)
        write_lock = asyncio.Lock()
        for coro in (self._pump(reader, up_w), self._downstream(up_r, writer, write_lock),
                     self._inject(writer, write_lock)):
            task = asyncio.create_task(coro)
            self._tasks.add(task)

    async def _pump(self, r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        with contextlib.suppress(OSError, asyncio.CancelledError):
            while data := await r.read(65536):
                w.write(data)
                await w.drain()

    async def _downstream(self, r: asyncio.StreamReader, w: asyncio.StreamWriter,
                          lock: asyncio.Lock) -> None:
        parser = mav.MAVLink(None)
        parser.robust_parsing = True
        with contextlib.suppress(OSError, asyncio.CancelledError):
            while data := await r.read(65536):
                msgs = parser.parse_buffer(data) or []
                async with lock:
                    for m in msgs:
                        w.write(bytes(m.get_msgbuf()))
                        self.forwarded += 1
                    await w.drain()

    async def _inject(self, w: asyncio.StreamWriter, lock: asyncio.Lock) -> None:
        with contextlib.suppress(asyncio.CancelledError):
            while True:
                await self.injecting.wait()
                async with lock:
                    w.write(self.junk.one())
                    self.injected += 1
                    await w.drain()
                await asyncio.sleep(JUNK_PERIOD_S)

    async def aclose(self) -> None:
        for t in self._tasks:
            t.cancel()
        if self._server is not None:
            self._server.close()


@contextlib.asynccontextmanager
async def two_copters() -> AsyncIterator[tuple[World, JunkProxy]]:
    async with World(parse_vehicles("copter:2"), DEFAULT_HOME, speedup=3.0, tcp_base_port=0,
                     udp_base_port=None, position_delay_s=0.5) as world:
        proxy = JunkProxy(world.vehicle(2).transport.tcp_port, JunkMaker(2, seed=6))
        await proxy.start()
        try:
            yield world, proxy
        finally:
            await proxy.aclose()


def _sane(tel: Telemetry) -> bool:
    p = tel.position
    values = (p.x_m, p.y_m, p.z_m, *tel.velocity_enu_m_s, tel.heading_rad, tel.time_s)
    return all(math.isfinite(v) for v in values) and max(abs(p.x_m), abs(p.y_m),
                                                         abs(p.z_m)) < MAX_ABS_M


async def _collect(v: MavsdkVehicle, out: list[Telemetry], stop: asyncio.Event) -> None:
    async for tel in v.telemetry():
        out.append(tel)
        if stop.is_set():
            return


async def test_junk_from_one_vehicle_crashes_nothing_and_the_other_carries_on() -> None:
    from gcs.station.config import config_from_scenario
    from gcs.station.mission import Mission
    from tests.station.conftest import shipped

    async with two_copters() as (world, proxy), MavsdkHub(max_workers=16) as hub:
        good_port = world.vehicle(1).transport.tcp_port
        await hub.add_connection(f"tcpout://127.0.0.1:{good_port}")
        await hub.add_connection(f"tcpout://127.0.0.1:{proxy.port}")
        good = MavsdkVehicle(hub, 1, FRAME, vehicle_id="uav-1", kind=VehicleKind.COPTER)
        bad = MavsdkVehicle(hub, 2, FRAME, vehicle_id="uav-2", kind=VehicleKind.COPTER)
        await asyncio.gather(good.connect(30.0), bad.connect(30.0))
        good_tel: list[Telemetry] = []
        bad_tel: list[Telemetry] = []
        stop = asyncio.Event()
        tasks = [asyncio.create_task(_collect(good, good_tel, stop)),
                 asyncio.create_task(_collect(bad, bad_tel, stop))]
        await asyncio.sleep(2.0)
        before = len(good_tel) / 2.0  # snapshots per wall second without junk
        proxy.injecting.set()
        t0 = time.monotonic()
        await good.arm()  # commands to the good vehicle are answered meanwhile
        await good.takeoff(8.0)
        await asyncio.sleep(max(0.0, INJECT_S - (time.monotonic() - t0)))
        n_good = sum(1 for t in good_tel if t.time_s > 0)
        proxy.injecting.clear()
        wall = time.monotonic() - t0
        stop.set()
        await asyncio.sleep(0.5)
        for t in tasks:
            t.cancel()
        during = (len(good_tel) - 2.0 * before) / wall
        assert proxy.injected > 0.5 * INJECT_S / JUNK_PERIOD_S / 2, proxy.injected
        assert set(proxy.junk.kinds) == {"bytes", "crc", "length", "truncated", "values"}
        assert good.latest is not None and good.latest.in_air
        assert good.latest.position.z_m > 6.0
        assert during >= 0.8 * before, (during, before)
        assert n_good > 0
        # the junk vehicle's real packets still arrive: its clock kept going
        late = [t for t in bad_tel if _sane(t)]
        assert late and late[-1].time_s > bad_tel[0].time_s + 0.5 * INJECT_S
        # (whether an impossible snapshot reaches the station depends on timing here; it is
        # checked deterministically in test_impossible_telemetry.py)
        # the mission's rules take every snapshot as it came, without failing
        mission = Mission(config_from_scenario(shipped("figure12")))
        for tel in [*good_tel, *bad_tel]:
            mission.on_telemetry(tel)
            mission.tick(tel.time_s)
        await good.aclose()
        await bad.aclose()
