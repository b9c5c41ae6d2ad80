"""Load shedding: past its capacity the API answers a cheap 503 instead of queueing work.

HTTP handling runs on the API's event loop, the station's 10 Hz control loop on its own in
another thread (:mod:`gcs.api.bridge`); both share the interpreter.  A request that is answered
late is worse than one refused at once: it still costs the CPU its full price, and a client
that already gave up does not read the answer.  :class:`LoadShedder` (the outermost ASGI
middleware) refuses a request *before* it reaches routing when

* more than ``max_in_flight`` requests are already in the app, or
* the API's event loop is lagging more than ``max_loop_lag_s`` (the lag monitor's median over
  the last half second: sustained overload, not one slow request) *and* the API is what keeps
  it busy (requests took more than ``BUSY_SHARE`` of the loop's recent time; a loop made late
  by something else is not the API's to shed),

with ``503`` problem+json and ``Retry-After``.  Reads are shed first: a write (POST, PUT,
DELETE) is refused only at twice both limits, and a request that was let in, read or write, is
always served to the end (an accepted write is persisted and answered, never dropped).
``/api/health`` is never shed (it is how one sees the overload), nor the WebSocket stream (a
subscriber costs one shared serialisation per tick, :mod:`gcs.api.snapshot_cache`), nor the
page's own files (``/``, ``/static/...``, ``/docs`` and its assets, the schema): static bytes,
and a browser does not retry a script it was refused, so a shed one left the page dead.
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

log = logging.getLogger(__name__)

READ_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
NEVER_SHED = frozenset({"/api/health", "/", "/docs", "/openapi.json"})
NEVER_SHED_PREFIXES = ("/static/", "/docs-assets/")
WRITE_FACTOR = 2.0  # writes are shed only at this multiple of both limits
BUSY_SHARE = 0.25  # the loop-lag limit applies once requests take this share of the loop
BUSY_TAU_S = 0.5  # the time constant of that share (an exponentially decaying sum)


class LoadShedder:
    def __init__(
        self,
        app: ASGIApp,
        *,
        max_in_flight: int,
        max_loop_lag_s: float,
        loop_lag_s: Callable[[], float] = lambda: 0.0,
        after_write: Callable[[], None] = lambda: None,
        retry_after_s: int = 1,
    ) -> None:
        self.app = app
        self.max_in_flight = max_in_flight
        self.max_loop_lag_s = max_loop_lag_s
        self.loop_lag_s = loop_lag_s
        self.after_write = after_write
        self.retry_after = str(retry_after_s).encode()
        self.in_flight = 0
        self.shed = 0  # how many requests were refused (diagnostics, tests)
        self._busy_s = 0.0  # decaying sum of the time requests spent in the app
        self._busy_at = time.perf_counter()

    def busy_share(self) -> float:
        """The share of the recent wall time spent serving requests (~ the last 0.5 s)."""
        now = time.perf_counter()
        self._busy_s *= math.exp(-(now - self._busy_at) / BUSY_TAU_S)
        self._busy_at = now
        return self._busy_s / BUSY_TAU_S

    def _refusal(self, write: bool) -> str | None:
        factor = WRITE_FACTOR if write else 1.0
        if self.in_flight >= self.max_in_flight * factor:
            return f"{self.in_flight} requests are already being served"
        lag_s = self.loop_lag_s()
        if lag_s > self.max_loop_lag_s * factor and self.busy_share() > BUSY_SHARE:
            return f"the station's event loop runs {lag_s * 1000:.0f} ms late"
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "")
        if scope["type"] != "http" or path in NEVER_SHED or path.startswith(NEVER_SHED_PREFIXES):
            await self.app(scope, receive, send)
            return
        write = scope.get("method", "GET") not in READ_METHODS
        why = self._refusal(write)
        if why is not None:
            self.shed += 1
            await self._reject(send, why)
            return
        self.in_flight += 1
        started = time.perf_counter()
        try:
            await self.app(scope, receive, send)
        finally:
            self.in_flight -= 1
            self.busy_share()  # decay to now, then add this request's time
            self._busy_s += time.perf_counter() - started
            if write:
                self.after_write()

    async def _reject(self, send: Send, why: str) -> None:
        body = json.dumps({
            "type": "urn:gcs:problem:overloaded", "title": "Service Unavailable",
            "status": 503,
            "detail": f"the station is busy ({why}); retry after {self.retry_after.decode()} s",
        }).encode()
        start: Message = {"type": "http.response.start", "status": 503, "headers": [
            (b"content-type", b"application/problem+json"),
            (b"content-length", str(len(body)).encode()),
            (b"retry-after", self.retry_after),
            (b"x-content-type-options", b"nosniff"),
        ]}
        await send(start)
        await send({"type": "http.response.body", "body": body})
