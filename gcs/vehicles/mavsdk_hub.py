"""The fleet's one ``mavsdk.asyncio.Mavsdk`` instance, its connections, and its thread pool.

MAVSDK handles many systems on one instance; each vehicle gets its own connection (a TCP or UDP
address).  Its blocking C calls run on this hub's :class:`~concurrent.futures.ThreadPoolExecutor`
(sized for the fleet) instead of the event loop's small default pool.  MAVSDK's own log lines go
to the ``gcs.vehicles.mavsdk`` logger instead of stdout, a line that repeats (a dead link's
"Sending message failed", dozens a second) summarised by :class:`~gcs.vehicles.mavsdk_log.
RepeatSummary`: once when it starts, a count every 10 s while it lasts, once when it ends.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import functools
import logging
import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

import mavsdk.asyncio as mavsdk_aio
import mavsdk.logging as mavsdk_logging

from gcs.errors import ConnectionFailed
from gcs.vehicles.mavsdk_log import RepeatSummary

logger = logging.getLogger(__name__)
mavsdk_logger = logging.getLogger("gcs.vehicles.mavsdk")
T = TypeVar("T")

DEFAULT_WORKERS = 64
DISCOVERY_POLL_S = 0.1
# MAVSDK's timeout for one MAVLink exchange (a command's ACK, a mission item, a parameter),
# resent a few times before it gives up.  Its clock is the wall clock; a simulator run faster
# than real time runs the vehicle's own protocol timers faster (ArduPilot's re-request of a
# missing mission item after 1 s of vehicle time), so the hub scales it by the speed-up, with a
# floor that leaves room for a loaded machine's scheduling.
MAVSDK_TIMEOUT_S = 0.5
MIN_SCALED_TIMEOUT_S = 0.1


def transfer_timeout_s(speedup: float) -> float:
    """MAVSDK's exchange timeout for vehicles whose clock runs ``speedup`` x real time."""
    if not (math.isfinite(speedup) and speedup > 0):
        raise ValueError(f"speed-up {speedup} must be a positive number")
    return max(MAVSDK_TIMEOUT_S / speedup, MIN_SCALED_TIMEOUT_S)


_LOG_LEVELS = {
    mavsdk_logging.LogLevel.DEBUG: logging.DEBUG,
    mavsdk_logging.LogLevel.INFO: logging.DEBUG,  # MAVSDK's INFO is chatty; keep it at DEBUG
    mavsdk_logging.LogLevel.WARN: logging.WARNING,
    mavsdk_logging.LogLevel.ERROR: logging.ERROR,
}


_repeats = RepeatSummary()  # MAVSDK's log is one per process, and so is this
LOG_FLUSH_PERIOD_S = 1.0


def _route_mavsdk_log(level: Any, message: str, file: str | None, line: int) -> bool:
    for lvl, text in _repeats.feed(_LOG_LEVELS.get(level, logging.INFO), message,
                                   time.monotonic()):
        mavsdk_logger.log(lvl, "%s", text)
    return True  # suppress MAVSDK's own printing


def _flush_mavsdk_log(*, everything: bool = False) -> None:
    for lvl, text in _repeats.flush(time.monotonic(), everything=everything):
        mavsdk_logger.log(lvl, "%s", text)


async def _flush_mavsdk_log_periodically() -> None:
    """Says when a repeating MAVSDK line has stopped, also when MAVSDK says nothing else."""
    while True:
        await asyncio.sleep(LOG_FLUSH_PERIOD_S)
        _flush_mavsdk_log()


def normalize_url(url: str) -> str:
    """MAVSDK 4 deprecates ``tcp://`` (a client connection): spell it ``tcpout://``."""
    return "tcpout://" + url[len("tcp://"):] if url.startswith("tcp://") else url


class MavsdkHub:
    """Owns the Mavsdk instance; use ``async with MavsdkHub() as hub``."""

    def __init__(self, *, max_workers: int = DEFAULT_WORKERS,
                 timeout_s: float = MAVSDK_TIMEOUT_S) -> None:
        self.timeout_s = timeout_s  # see MAVSDK_TIMEOUT_S
        self._executor = ThreadPoolExecutor(max_workers, thread_name_prefix="mavsdk")
        self._sdk: mavsdk_aio.Mavsdk | None = None
        self._systems: dict[int, mavsdk_aio.System] = {}
        self._connections: dict[str, Any] = {}
        self._discovery_lock: asyncio.Lock | None = None
        self._log_flusher: asyncio.Task[None] | None = None

    async def __aenter__(self) -> MavsdkHub:
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()

    async def start(self) -> None:
        if self._sdk is not None:
            return
        mavsdk_logging.log_subscribe(_route_mavsdk_log)
        config = mavsdk_aio.Configuration.create_with_component_type(
            mavsdk_aio.ComponentType.GROUND_STATION)
        self._sdk = mavsdk_aio.Mavsdk(config)
        self._discovery_lock = asyncio.Lock()
        self._log_flusher = asyncio.get_running_loop().create_task(
            _flush_mavsdk_log_periodically(), name="mavsdk-log-flush")
        if self.timeout_s != MAVSDK_TIMEOUT_S:
            self._set_timeout(self._sdk, self.timeout_s)

    @staticmethod
    def _set_timeout(sdk: mavsdk_aio.Mavsdk, timeout_s: float) -> None:
        """MAVSDK's ``set_timeout_s`` (the C API has it; the Python wrapper does not expose
        it): called on the C library directly; if this MAVSDK lacks it, the default stays."""
        try:
            inner = sdk._mavsdk
            fn = inner._lib.mavsdk_set_timeout_s
            fn.argtypes = [ctypes.c_void_p, ctypes.c_double]
            fn.restype = None
            fn(inner._handle, float(timeout_s))
        except (AttributeError, TypeError, ctypes.ArgumentError) as exc:
            logger.warning("could not set MAVSDK's timeout to %g s (%s): it stays %g s",
                           timeout_s, exc, MAVSDK_TIMEOUT_S)
            return
        logger.info("MAVSDK's exchange timeout is %g s (wall clock)", timeout_s)

    @property
    def sdk(self) -> mavsdk_aio.Mavsdk:
        if self._sdk is None:
            raise RuntimeError("the MAVSDK hub is not started: use `async with MavsdkHub()`")
        return self._sdk

    async def call(self, fn: Callable[..., T], *args: Any) -> T:
        """Run one blocking MAVSDK call on the hub's pool."""
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._executor, functools.partial(fn, *args))

    async def add_connection(self, url: str) -> None:
        """Open a connection (``tcpout://host:port``, ``udpin://0.0.0.0:port``, ``serial://``)."""
        url = normalize_url(url)
        if url in self._connections:
            return
        try:
            handle = await self.sdk.add_any_connection(url)
        except mavsdk_aio.MavsdkConnectionError as exc:
            raise ConnectionFailed(
                f"could not open the MAVLink connection {url!r} ({exc}); check the address, "
                "e.g. tcpout://127.0.0.1:5760 or udpin://0.0.0.0:14550") from exc
        self._connections[url] = handle
        logger.info("opened MAVLink connection %s", url)

    async def remove_connection(self, url: str) -> None:
        handle = self._connections.pop(normalize_url(url), None)
        if handle is not None and self._sdk is not None:
            await self._sdk.remove_connection(handle)

    @staticmethod
    def raw_system(system: mavsdk_aio.System) -> Any:
        """The ctypes ``mavsdk.System`` behind an asyncio System (plugins are built on it)."""
        return system._system

    def system(self, system_id: int) -> mavsdk_aio.System:
        """The discovered asyncio System (for MAVSDK plugins the driver does not wrap)."""
        try:
            return self._systems[system_id]
        except KeyError:
            raise ConnectionFailed(f"system {system_id} has not been discovered") from None

    async def autopilot_ids(self) -> set[int]:
        """System ids of every autopilot discovered so far."""
        await self._refresh()
        return set(self._systems)

    async def wait_for_system(self, system_id: int, timeout_s: float) -> mavsdk_aio.System:
        """The autopilot with ``system_id``; ConnectionFailed if none appears in time."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            system = self._systems.get(system_id)
            if system is None:
                await self._refresh()  # one refresh serves every vehicle waiting meanwhile
                system = self._systems.get(system_id)
            if system is not None:
                return system
            if loop.time() >= deadline:
                raise ConnectionFailed(
                    f"no ArduPilot vehicle with system id {system_id} answered within "
                    f"{timeout_s:g} s; check that it is running, its address and its "
                    "MAV_SYSID (SYSID_THISMAV before ArduPilot 4.7)")
            await asyncio.sleep(DISCOVERY_POLL_S)

    async def wait_for_autopilots(
        self, count: int, timeout_s: float, exclude: set[int] | None = None
    ) -> list[int]:
        """Wait until ``count`` autopilots (not in ``exclude``) are known; their ids, sorted."""
        exclude = exclude or set()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            found = sorted(await self.autopilot_ids() - exclude)
            if len(found) >= count:
                return found[:count]
            if loop.time() >= deadline:
                raise ConnectionFailed(
                    f"only {len(found)} of {count} vehicles answered within {timeout_s:g} s "
                    f"(system ids found: {found or 'none'}); check that every vehicle is running "
                    "and that each has its own system id")
            await asyncio.sleep(DISCOVERY_POLL_S)

    async def _refresh(self) -> None:
        assert self._discovery_lock is not None
        async with self._discovery_lock:
            for system in await self.sdk.get_systems():
                sysid = await system.get_system_id()
                if sysid in self._systems or not await system.has_autopilot():
                    # Every handle MAVSDK hands out must be released exactly once.
                    self.raw_system(system).destroy()
                    continue
                self._systems[sysid] = system

    async def aclose(self) -> None:
        sdk, self._sdk = self._sdk, None
        if sdk is not None:
            for system in self._systems.values():
                with contextlib.suppress(Exception):
                    self.raw_system(system).destroy()
            self._systems.clear()
            self._connections.clear()
            await asyncio.get_running_loop().run_in_executor(self._executor, sdk.destroy)
        self._executor.shutdown(wait=False, cancel_futures=True)
        if self._log_flusher is not None:
            self._log_flusher.cancel()
            self._log_flusher = None
            _flush_mavsdk_log(everything=True)
