"""Sockets of one simulated vehicle: a TCP server and a UDP socket, with fault injection.

The transport knows nothing about MAVLink: it hands every chunk of received bytes, tagged with
the channel it came on (one per TCP client, one for the UDP socket), to a ``receive`` callback,
and sends each outgoing packet to one channel (:meth:`VehicleTransport.send_to`: a reply, or a
stream at that channel's rates) or to every channel (:meth:`VehicleTransport.send`).  As real
SITL: SERIAL0 on the TCP port takes one client at a time (a second one waits, connected but
not served, until the first has gone), SERIAL1 / SERIAL2 on TCP port + 2 / + 3 serve a second
and third ground station (each also one client at a time), and the UDP socket answers the last
peer that sent to it (ArduPilot's ``udpin``).

:class:`LinkFaults` are the fault switches of the link (all mutable at any time):

- ``link_up = False`` drops everything in both directions (the vehicle goes silent and deaf);
- ``loss_in_pct`` / ``loss_out_pct`` drop that share of packets to / from the vehicle (each
  packet independently);
- ``latency_s`` delays every packet in both directions by that many wall-clock seconds;
- ``deny_commands = True`` makes the vehicle answer every command with DENIED (the link works).
"""

from __future__ import annotations

import asyncio
import functools
import logging
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

log = logging.getLogger(__name__)

Receive = Callable[[object, bytes], None]



@dataclass
class LinkFaults:
    """Fault switches of one vehicle's link; change them at any time."""

    link_up: bool = True
    loss_in_pct: float = 0.0
    loss_out_pct: float = 0.0
    latency_s: float = 0.0
    deny_commands: bool = False  # every COMMAND_LONG / COMMAND_INT is acked DENIED, nothing done
    rng: random.Random = field(default_factory=random.Random, repr=False)
    dropped_in: int = 0
    dropped_out: int = 0

    def set_loss(self, in_pct: float, out_pct: float) -> None:
        for pct in (in_pct, out_pct):
            if not 0.0 <= pct <= 100.0:
                raise ValueError(f"packet loss {pct} % is not in [0, 100]")
        self.loss_in_pct, self.loss_out_pct = in_pct, out_pct

    def set_latency(self, latency_s: float) -> None:
        if not 0.0 <= latency_s <= 60.0:
            raise ValueError(f"latency {latency_s} s is not in [0, 60] seconds")
        self.latency_s = latency_s

    def passes_in(self) -> bool:
        """Whether one received packet gets through (TCP reads can hold several packets, so
        the receiver asks once per parsed packet)."""
        lost = self.loss_in_pct > 0 and self.rng.random() * 100 < self.loss_in_pct
        if not self.link_up or lost:
            self.dropped_in += 1
            return False
        return True

    def passes_out(self) -> bool:
        if not self.link_up:
            return False
        if self.loss_out_pct > 0 and self.rng.random() * 100 < self.loss_out_pct:
            self.dropped_out += 1
            return False
        return True


class _TcpClient(asyncio.Protocol):
    def __init__(self, owner: VehicleTransport, serial: int = 0) -> None:
        self._owner = owner
        self.serial = serial  # SERIALn: 0 on the TCP port, 1 / 2 on port + 2 / + 3
        self.transport: asyncio.Transport | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.Transport, transport)
        if any(c.serial == self.serial for c in self._owner.tcp_clients):
            # as real SITL: one client per serial port; a further one waits (connected, but
            # neither read nor written) until the one before it has gone
            log.debug("SERIAL%d of port %d is taken: a client waits", self.serial,
                      self._owner.tcp_port)
            self._owner.waiting.append(self)
            return
        self._accept()

    def _accept(self) -> None:
        self._owner.tcp_clients.append(self)
        log.debug("tcp client connected to port %d", self._owner.tcp_port)
        self._owner.on_connect()

    def data_received(self, data: bytes) -> None:
        if self in self._owner.tcp_clients:  # not a second client being closed
            self._owner.deliver(self, data)

    def connection_lost(self, exc: Exception | None) -> None:
        owner = self._owner
        if self in owner.waiting:
            owner.waiting.remove(self)
            return
        if self in owner.tcp_clients:
            owner.tcp_clients.remove(self)
            owner.channel_closed(self)
            nxt = next((c for c in owner.waiting if c.serial == self.serial), None)
            if nxt is not None:
                owner.waiting.remove(nxt)
                nxt._accept()

    def write(self, data: bytes) -> None:
        t = self.transport
        # A client that does not read must not make us buffer without bound.
        if t is not None and not t.is_closing() and t.get_write_buffer_size() < 1_000_000:
            t.write(data)


class _UdpSocket(asyncio.DatagramProtocol):
    def __init__(self, owner: VehicleTransport) -> None:
        self._owner = owner
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = cast(asyncio.DatagramTransport, transport)

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        if not self._owner.faults.link_up:
            return
        self.peer = addr
        self._owner.on_connect(udp=True)
        self._owner.deliver(self, data)

    def error_received(self, exc: Exception) -> None:
        log.debug("udp port %d: %s", self._owner.udp_port, exc)

    def write(self, data: bytes) -> None:
        if self.transport is not None and self.peer is not None:
            self.transport.sendto(data, self.peer)


class VehicleTransport:
    """One vehicle's TCP server and UDP socket; call :meth:`start` then :meth:`aclose`."""

    def __init__(
        self,
        host: str,
        tcp_port: int,
        udp_port: int | None,
        receive: Receive,
        faults: LinkFaults,
        on_first_client: Callable[[], None],
        channel_closed: Callable[[object], None] = lambda channel: None,
        start_on_udp: bool = True,
    ) -> None:
        self.host, self.tcp_port, self.udp_port = host, tcp_port, udp_port
        self.requested_tcp_port = tcp_port
        self.faults = faults
        self.tcp_clients: list[_TcpClient] = []
        self.waiting: list[_TcpClient] = []  # connected to a taken serial port, not yet served
        self._receive = receive
        self._on_first_client = on_first_client
        self._closed_cb = channel_closed
        self._start_on_udp = start_on_udp
        self._server: asyncio.Server | None = None
        self._udp: _UdpSocket | None = None
        self._serial_servers: list[asyncio.Server] = []
        self.serial_ports: list[int] = []  # SERIAL1, SERIAL2 (those that could be bound)
        self._connected = False
        self._loop: asyncio.AbstractEventLoop | None = None

    async def start(self) -> None:
        self._loop = asyncio.get_running_loop()
        self._server = await self._loop.create_server(
            lambda: _TcpClient(self), self.host, self.tcp_port, reuse_address=True
        )
        self.tcp_port = self._server.sockets[0].getsockname()[1]  # the real one if 0 was asked
        for serial, offset in ((1, 2), (2, 3)):
            port = self.tcp_port + offset if tcp_port_asked(self) else 0
            try:
                server = await self._loop.create_server(
                    functools.partial(_TcpClient, self, serial), self.host, port,
                    reuse_address=True)
            except OSError as exc:  # a busy neighbour port costs the extra ground station only
                log.warning("SERIAL%d on port %d not served: %s", serial, port, exc)
                continue
            self._serial_servers.append(server)
            self.serial_ports.append(server.sockets[0].getsockname()[1])
        if self.udp_port is not None:
            try:
                transport, proto = await self._loop.create_datagram_endpoint(
                    lambda: _UdpSocket(self), local_addr=(self.host, self.udp_port)
                )
            except OSError:
                self._server.close()
                raise
            self._udp = proto
            self.udp_port = transport.get_extra_info("sockname")[1]

    async def aclose(self) -> None:
        if self._udp is not None and self._udp.transport is not None:
            self._udp.transport.close()
        for client in [*self.tcp_clients, *self.waiting]:
            if client.transport is not None:
                client.transport.abort()
        for server in [*self._serial_servers, self._server]:
            if server is not None:
                server.close()
                await server.wait_closed()

    def on_connect(self, udp: bool = False) -> None:
        if not self._connected and (not udp or self._start_on_udp):
            self._connected = True
            self._on_first_client()

    def channel_closed(self, channel: object) -> None:
        self._closed_cb(channel)

    def deliver(self, channel: object, data: bytes) -> None:
        if not self.faults.link_up:  # loss is applied per parsed packet, by the receiver
            return
        if self.faults.latency_s > 0 and self._loop is not None:
            self._loop.call_later(self.faults.latency_s, self._receive, channel, data)
        else:
            self._receive(channel, data)

    @property
    def has_peer(self) -> bool:
        return bool(self.tcp_clients) or (self._udp is not None and self._udp.peer is not None)

    def send(self, data: bytes) -> None:
        if not self.faults.passes_out():
            return
        if self.faults.latency_s > 0 and self._loop is not None:
            self._loop.call_later(self.faults.latency_s, self._send_now, data)
        else:
            self._send_now(data)

    def _send_now(self, data: bytes) -> None:
        for client in self.tcp_clients:
            client.write(data)
        if self._udp is not None:
            self._udp.write(data)

    def channels(self) -> list[object]:
        """The channels that can be written to now: TCP clients, the UDP socket with a peer."""
        found: list[object] = list(self.tcp_clients)
        if self._udp is not None and self._udp.peer is not None:
            found.append(self._udp)
        return found

    def send_to(self, channel: object, data: bytes) -> None:
        """One packet to one channel (a reply, or a stream at that channel's rates)."""
        if not isinstance(channel, _TcpClient | _UdpSocket) or not self.faults.passes_out():
            return
        if self.faults.latency_s > 0 and self._loop is not None:
            self._loop.call_later(self.faults.latency_s, channel.write, data)
        else:
            channel.write(data)


def tcp_port_asked(transport: VehicleTransport) -> bool:
    """Whether fixed ports are in use (SERIAL1/2 follow the TCP port), not OS-chosen ones."""
    return transport.requested_tcp_port != 0
