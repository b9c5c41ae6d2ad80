"""How ``gcs serve`` stops on SIGINT and SIGTERM, in any state, within a few seconds.

* uvicorn handles both once it runs (a graceful shutdown: the lifespan stops the station in its
  thread, which lands the vehicles' command streams, closes MAVSDK and then the simulator), and
  re-raises the signal afterwards: :func:`signals_as_exceptions` makes that re-raise end in the
  CLI (SIGINT: ``KeyboardInterrupt``, SIGTERM: :class:`Terminated`), so the process says how it
  stopped instead of dying of the default action; SIGINT also when the shell had it ignored.
* During the start-up (the simulator starting, the vehicles connecting, the fleet's first
  telemetry: up to a minute) uvicorn only sets its exit flag and waits for the start-up to
  finish; :class:`StoppableServer` cancels the start-up instead (the lifespan then stops the
  station thread, bounded), and ``serve`` raises ``CancelledError``.
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
from collections.abc import Iterator
from types import FrameType
from typing import Any

import uvicorn


class Terminated(Exception):
    """SIGTERM re-raised by uvicorn after its graceful shutdown."""


@contextlib.contextmanager
def signals_as_exceptions() -> Iterator[None]:
    def terminated(signum: int, frame: FrameType | None) -> None:
        raise Terminated

    old = {signal.SIGTERM: signal.signal(signal.SIGTERM, terminated),
           signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler)}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


class StoppableServer(uvicorn.Server):
    """uvicorn's server; a signal during its start-up cancels the start-up."""

    def __init__(self, config: uvicorn.Config) -> None:
        super().__init__(config)
        self.stopped_by: int | None = None  # the first signal that stopped it
        self._serving: asyncio.Task[Any] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None

    async def serve(self, sockets: Any = None) -> None:
        self._serving = asyncio.current_task()
        self._loop = asyncio.get_running_loop()
        await super().serve(sockets)

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        if self.stopped_by is None:
            self.stopped_by = sig
        super().handle_exit(sig, frame)
        if not self.started and self._serving is not None and self._loop is not None:
            self._loop.call_soon_threadsafe(self._serving.cancel)
