"""Connect a list of MAVLink addresses and get one :class:`MavsdkVehicle` per vehicle.

::

    frame = LocalFrame(GeoPoint(-35.363261, 149.165230, 584.0))
    async with open_fleet(["tcpout://127.0.0.1:5760", "tcpout://127.0.0.1:5770"], frame) as fleet:
        for vehicle in fleet.vehicles:           # sorted by system id
            await vehicle.arm()

Each address is one vehicle.  When the system ids are not given they are discovered: all
connections are opened and the fleet waits until as many autopilots as addresses have answered.
All vehicles connect (discovery, telemetry rates, health) concurrently.

The lines ``python -m sitl`` prints (built-in or real ArduPilot SITL), such as
``copter sysid 1: tcp://127.0.0.1:5760 udp://127.0.0.1:14550``, give addresses and system ids
through :func:`parse_address_line`.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
from collections.abc import AsyncIterator, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from gcs.errors import ConnectionFailed, GcsError, InputError
from gcs.geo import LocalFrame
from gcs.vehicles.base import VehicleKind
from gcs.vehicles.mavsdk_driver import MavsdkVehicle
from gcs.vehicles.mavsdk_hub import DEFAULT_WORKERS, MavsdkHub, normalize_url, transfer_timeout_s
from gcs.vehicles.mavsdk_tlog import TlogRecorder

_ADDRESS_LINE = re.compile(
    r"^\s*(?P<kind>[a-z]+)\s+sysid\s+(?P<sysid>\d+):\s+(?P<tcp>tcp://\S+)"
    r"(?:\s+udp://(?P<udp>\S+))?\s*$")


@dataclass(frozen=True)
class AnnouncedVehicle:
    """One vehicle as the simulator launcher announced it."""

    kind: VehicleKind
    system_id: int
    url: str  # the MAVSDK connection URL of its TCP address (tcpout://...)
    udp_url: str | None = None  # its own UDP socket, if it has one (udpout://...)


def parse_address_line(line: str) -> AnnouncedVehicle:
    """``copter sysid 1: tcp://127.0.0.1:5760 [udp://...]`` -> kind, system id and URL."""
    match = _ADDRESS_LINE.match(line)
    if match is None:
        raise InputError(f"{line.strip()!r} is not a simulator address line like "
                         "'copter sysid 1: tcp://127.0.0.1:5760'")
    try:
        kind = VehicleKind(match["kind"])
    except ValueError:
        raise InputError(f"unknown vehicle type {match['kind']!r} in {line.strip()!r}") from None
    udp = f"udpout://{match['udp']}" if match["udp"] else None
    return AnnouncedVehicle(kind, int(match["sysid"]), normalize_url(match["tcp"]), udp)


class Fleet:
    """The connected vehicles of one hub, by system id order and by vehicle id."""

    def __init__(self, hub: MavsdkHub, vehicles: Sequence[MavsdkVehicle]) -> None:
        self.hub = hub
        self.vehicles = list(vehicles)
        self._by_id = {v.vehicle_id: v for v in self.vehicles}

    def __getitem__(self, vehicle_id: str) -> MavsdkVehicle:
        try:
            return self._by_id[vehicle_id]
        except KeyError:
            raise InputError(f"no vehicle {vehicle_id!r} in the fleet; it has "
                             f"{', '.join(self._by_id) or 'none'}") from None

    def __iter__(self) -> Iterator[MavsdkVehicle]:
        return iter(self.vehicles)

    def __len__(self) -> int:
        return len(self.vehicles)


async def connect_fleet(
    hub: MavsdkHub,
    addresses: Sequence[str],
    frame: LocalFrame,
    *,
    system_ids: Sequence[int] | None = None,
    timeout_s: float = 60.0,
    **vehicle_options: Any,
) -> list[MavsdkVehicle]:
    """Open every address on ``hub`` and connect a vehicle per address (sorted by system id).

    ``vehicle_options`` go to :class:`MavsdkVehicle` (``telemetry_rate_hz``, ...).  On failure
    every vehicle already set up is closed and one :class:`ConnectionFailed` (or the single
    vehicle's error) is raised.
    """
    if not addresses:
        raise InputError("no vehicle addresses given: pass at least one, e.g. "
                         "tcpout://127.0.0.1:5760")
    if system_ids is not None and len(system_ids) != len(addresses):
        raise InputError(f"{len(system_ids)} system ids for {len(addresses)} addresses: give "
                         "one per address or none")
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    known = await hub.autopilot_ids()
    for url in addresses:
        await hub.add_connection(url)
    if system_ids is None:
        ids = await hub.wait_for_autopilots(len(addresses), timeout_s, exclude=known)
    else:
        ids = sorted(system_ids)
    vehicles = [MavsdkVehicle(hub, sysid, frame, **vehicle_options) for sysid in ids]
    remaining_s = max(1.0, deadline - loop.time())
    try:
        async with asyncio.TaskGroup() as group:
            for vehicle in vehicles:
                group.create_task(vehicle.connect(remaining_s))
    except BaseExceptionGroup as group_error:
        for vehicle in vehicles:
            await vehicle.aclose()
        failures = [e for e in group_error.exceptions if isinstance(e, GcsError)]
        if not failures:
            raise
        if len(group_error.exceptions) == 1:
            raise failures[0] from group_error
        raise ConnectionFailed(f"{len(group_error.exceptions)} of {len(vehicles)} vehicles "
                               f"failed to connect; the first: {failures[0]}") from group_error
    return vehicles


@contextlib.asynccontextmanager
async def open_fleet(
    addresses: Sequence[str],
    frame: LocalFrame,
    *,
    system_ids: Sequence[int] | None = None,
    timeout_s: float = 60.0,
    max_workers: int | None = None,
    speedup: float = 1.0,
    forward: Sequence[str] = (),
    tlog: TlogRecorder | None = None,
    **vehicle_options: Any,
) -> AsyncIterator[Fleet]:
    """A hub and its connected fleet, closed (vehicles, then MAVSDK) on exit; ``speedup``: how
    much faster than real time the vehicles' clock runs (a simulator's; scales MAVSDK's
    timeouts, see :data:`gcs.vehicles.mavsdk_hub.MAVSDK_TIMEOUT_S`); ``forward`` and ``tlog``: see
    :class:`~gcs.vehicles.mavsdk_hub.MavsdkHub`."""
    workers = max_workers or max(DEFAULT_WORKERS, 8 + 4 * len(addresses))
    async with MavsdkHub(max_workers=workers, timeout_s=transfer_timeout_s(speedup),
                         forward=forward, tlog=tlog) as hub:
        vehicles = await connect_fleet(hub, addresses, frame, system_ids=system_ids,
                                       timeout_s=timeout_s, **vehicle_options)
        try:
            yield Fleet(hub, vehicles)
        finally:
            for vehicle in vehicles:
                await vehicle.aclose()
