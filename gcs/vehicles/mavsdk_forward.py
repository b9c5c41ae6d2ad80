"""Forward endpoints: QGroundControl or MAVProxy beside the station, through its own links.

``udpout://HOST:PORT`` (QGroundControl listens on 127.0.0.1:14550): every message the station
receives from any vehicle is sent there as it arrives (packed once by the
:class:`~gcs.vehicles.mavsdk_tlog.MessageTap`, with the vehicle's own system and component id),
so the client sees every vehicle live.  What the client sends back to the same socket is parsed,
and each message addressed to a vehicle (``target_system``) is sent to that vehicle through the
station's link to it (MAVSDK's MavlinkDirect): a safety pilot commands the vehicles from
QGroundControl.  The vehicle sees such a command as the station's (MAVSDK sends it with the
station's system id) and answers the station; the answer, like everything the vehicle sends,
is forwarded to the client.  Not forwarded to a client: what the station itself sends (its
setpoints and commands; they are in the ``.tlog``), messages without a target from the client
(its heartbeat), and messages to vehicles the station does not fly.

Why not MAVSDK's own forwarding (``ForwardingOption.ON``): it forwards every message received on
a forwarding connection to *every* other forwarding connection, vehicles included, so with N
vehicles each gets the other N - 1 vehicles' streams; with three copters and a rover on the
built-in simulator that overflowed MAVSDK's TCP send queues and the links dropped (measured).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import logging
import socket
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import InputError

logger = logging.getLogger(__name__)

FORWARD_SCHEMES = ("udpout://",)
Deliver = Callable[[int, str, dict[str, Any]], None]  # target sysid, name, fields


def check_forward_url(url: str) -> str:
    """A forward endpoint (``udpout://127.0.0.1:14550``), or InputError."""
    url = url.strip()
    rest = url.partition("://")[2]
    host, _, port = rest.rpartition(":")
    if not url.startswith(FORWARD_SCHEMES) or not host or not port.isdigit() or not (
            0 < int(port) < 65536):
        raise InputError(f"forward endpoint {url!r} is not a MAVLink UDP address like "
                         "udpout://127.0.0.1:14550 (where QGroundControl listens)")
    return url


class _Endpoint(asyncio.DatagramProtocol):
    def __init__(self, forwarder: MavlinkForwarder, url: str) -> None:
        self.forwarder, self.url = forwarder, url
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        try:
            messages = self.parser.parse_buffer(data) or []
        except mavlink.MAVError:
            return
        for msg in messages:
            self.forwarder.from_client(msg)


class MavlinkForwarder:
    """The forward endpoints of one hub (``start`` on the event loop, ``close`` at the end)."""

    def __init__(self, urls: Sequence[str]) -> None:
        self.urls = [check_forward_url(u) for u in urls]
        self._sockets: list[socket.socket] = []
        self._transports: list[asyncio.DatagramTransport] = []
        self._deliver: Deliver | None = None
        self.sent = 0
        self.received = 0
        self.delivered = 0

    async def start(self, deliver: Deliver) -> None:
        """Open the endpoints; ``deliver`` sends a client's message to a vehicle."""
        self._deliver = deliver
        loop = asyncio.get_running_loop()
        for url in self.urls:
            host, _, port = url.partition("://")[2].rpartition(":")
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else host, 0))
                sock.connect((host, int(port)))
            except OSError as exc:
                sock.close()
                raise InputError(f"cannot open the forward endpoint {url}: {exc.strerror}") from exc
            sock.setblocking(False)
            transport, _ = await loop.create_datagram_endpoint(
                functools.partial(_Endpoint, self, url), sock=sock)
            self._sockets.append(sock)
            self._transports.append(transport)
            logger.info("forwarding every vehicle's MAVLink traffic to %s", url)

    def __call__(self, outgoing: bool, vehicle_sysid: int, name: str, packet: bytes) -> None:
        """A :class:`~gcs.vehicles.mavsdk_tlog.MessageTap` sink (MAVSDK's threads)."""
        if outgoing:
            return
        for sock in self._sockets:
            with contextlib.suppress(OSError):  # nobody listening (yet): a UDP send is dropped
                sock.send(packet)
                self.sent += 1

    def from_client(self, msg: Any) -> None:
        self.received += 1
        target = getattr(msg, "target_system", None)
        if not target or self._deliver is None:
            return
        fields = {k: v for k, v in msg.to_dict().items() if k != "mavpackettype"}
        for k, v in fields.items():
            if isinstance(v, bytes):
                fields[k] = v.decode(errors="replace")
        self._deliver(int(target), msg.get_type(), fields)
        self.delivered += 1

    def close(self) -> None:
        for transport in self._transports:
            transport.close()
        self._transports.clear()
        self._sockets.clear()

