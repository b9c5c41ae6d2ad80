"""Test support for the built-in simulator: free port blocks and an asyncio pymavlink client.

The client is pymavlink's ardupilotmega parser and encoder on an asyncio stream, so it runs in
the same event loop as the simulated world (a blocking ``mavutil`` connection would stall it).
"""

from __future__ import annotations

import asyncio
import contextlib
import random
import socket
import time
from collections.abc import AsyncIterator, Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.spec import DEFAULT_HOME, PORT_STRIDE, Home, VehicleSpec
from sitl.world import World

HOME = DEFAULT_HOME
GCS_SYSID = 255


def _port_free(port: int) -> bool:
    for kind in (socket.SOCK_STREAM, socket.SOCK_DGRAM):
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return False
    return True


def free_port_block(count: int) -> int:
    """A base port B with B + 10*i free for TCP and B + 5 + 10*i free for UDP, i < count."""
    rng = random.Random()
    for _ in range(200):
        base = rng.randrange(40000, 60000 - PORT_STRIDE * count, 2)
        ports = [base + PORT_STRIDE * i + off for i in range(count) for off in (0, 5)]
        if all(_port_free(p) for p in ports):
            return base
    raise RuntimeError("no free block of ports found")


@contextlib.asynccontextmanager
async def running_world(specs: list[VehicleSpec], home: Home = HOME, *, udp: bool = True,
                        **kwargs: Any) -> AsyncIterator[World]:
    """A started world on random free ports (UDP port = TCP port + 5)."""
    base = free_port_block(len(specs))
    async with World(specs, home, tcp_base_port=base, udp_base_port=base + 5 if udp else None,
                     **kwargs) as world:
        yield world


class MavClient:
    """A ground station over TCP: send messages, wait for matching ones."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 sysid: int = GCS_SYSID) -> None:
        self._reader, self._writer = reader, writer
        self.mav = mav.MAVLink(None, srcSystem=sysid, srcComponent=190)
        self.mav.robust_parsing = True
        self.queue: asyncio.Queue[Any] = asyncio.Queue()
        self.received: list[tuple[float, Any]] = []
        self._task = asyncio.create_task(self._read())

    @classmethod
    async def connect(cls, port: int, sysid: int = GCS_SYSID) -> MavClient:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        return cls(reader, writer, sysid)

    async def _read(self) -> None:
        while True:
            data = await self._reader.read(65536)
            if not data:
                return
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                self.received.append((time.monotonic(), msg))
                self.queue.put_nowait(msg)

    def send(self, msg: Any) -> None:
        self._writer.write(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256

    def send_raw(self, data: bytes) -> None:
        self._writer.write(data)

    async def recv(self, mtype: str | tuple[str, ...], timeout_s: float = 5.0,
                   where: Callable[[Any], bool] = lambda m: True,
                   ever: bool = False) -> Any:
        """The next message of that type (and condition); TimeoutError after timeout_s.
        ``ever``: a matching message received at any time since connecting will do (for
        messages sent once, such as HOME_POSITION when home is set)."""
        types = (mtype,) if isinstance(mtype, str) else mtype
        if ever:
            for _, msg in self.received:
                if msg.get_type() in types and where(msg):
                    return msg
        deadline = time.monotonic() + timeout_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError(f"no {types} within {timeout_s} s")
            msg = await asyncio.wait_for(self.queue.get(), remaining)
            if msg.get_type() in types and where(msg):
                return msg

    def drain(self) -> None:
        while not self.queue.empty():
            self.queue.get_nowait()

    async def command(self, target: int, command: int, *params: float,
                      timeout_s: float = 2.0) -> int:
        """COMMAND_LONG and its COMMAND_ACK's result."""
        p = [*params, *[0.0] * (7 - len(params))]
        self.send(self.mav.command_long_encode(target, 1, command, 0, *p))
        ack = await self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == command)
        return int(ack.result)

    async def command_int(self, target: int, command: int, frame: int, params: list[float],
                          lat_deg: float, lon_deg: float, alt_m: float,
                          timeout_s: float = 2.0) -> int:
        p = [*params, *[0.0] * (4 - len(params))]
        self.send(self.mav.command_int_encode(target, 1, frame, command, 0, 0, *p,
                                              round(lat_deg * 1e7), round(lon_deg * 1e7), alt_m))
        ack = await self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == command)
        return int(ack.result)

    async def set_interval(self, target: int, msg_id: int, rate_hz: float) -> int:
        return await self.command(target, mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id,
                                  1e6 / rate_hz)

    async def set_mode(self, target: int, mode: int) -> int:
        return await self.command(target, mav.MAV_CMD_DO_SET_MODE,
                                  mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    async def aclose(self) -> None:
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task
        self._writer.close()
        with contextlib.suppress(Exception):
            await self._writer.wait_closed()
