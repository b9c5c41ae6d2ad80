"""``WS /api/stream``: fleet snapshots at ``stream_rate_hz`` (>= 5 Hz) and events as they happen.

Every message is one JSON text frame ``{"type": ..., "data": ...}``:

* ``{"type": "snapshot", "data": <SnapshotPublic>}``: first right after connecting, then every
  ``1 / stream_rate_hz`` seconds (the same shape as ``GET /api/snapshot``);
* ``{"type": "event", "data": <EventPublic>}``: each event as the station stores it;
* ``{"type": "lagged", "data": {"last_seq": N}}``: this client fell more than 1,000 events
  behind (or the station stopped); the server closes (code 1013) and the client catches up
  with ``GET /api/events?offset=N`` before reconnecting.

A browser page from another origin (not this server, not a configured CORS origin) is refused
at the handshake.  When reads need the token (server bound off loopback), the client's first
frame must be ``{"type": "auth", "token": "<token>"}`` within 5 s, or the server closes with
code 4401.  The token is never taken from the URL (URLs end up in logs).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from gcs.api.auth import TokenCheck
from gcs.api.security import origin_allowed
from gcs.api.snapshot_cache import SnapshotCache
from gcs.api.views import event_view
from gcs.station.facade import MissionFacade

log = logging.getLogger(__name__)
router = APIRouter(tags=["stream"])

AUTH_TIMEOUT_S = 5.0
CLOSE_UNAUTHORIZED = 4401
CLOSE_TRY_AGAIN = 1013
CLOSE_FORBIDDEN_ORIGIN = 4403
QUEUE_SIZE = 256


async def _authorized(ws: WebSocket, check: TokenCheck) -> bool:
    try:
        async with asyncio.timeout(AUTH_TIMEOUT_S):
            first = await ws.receive_text()
        msg = json.loads(first)
        token = msg.get("token") if isinstance(msg, dict) and msg.get("type") == "auth" else None
    except (TimeoutError, ValueError, KeyError, RuntimeError, WebSocketDisconnect):
        return False
    return check.matches(token if isinstance(token, str) else None)


@router.websocket("/api/stream")
async def stream(ws: WebSocket) -> None:
    state = ws.app.state
    if not origin_allowed(ws.headers.get("origin"), ws.headers.get("host"),
                          state.settings.cors_origins):
        await ws.close(code=CLOSE_FORBIDDEN_ORIGIN)  # before accepting: a handshake 403
        return
    await ws.accept()
    facade: MissionFacade | None = getattr(state, "facade", None)
    if facade is None:
        await ws.close(code=CLOSE_TRY_AGAIN, reason="the station is not running")
        return
    if state.settings.reads_require_token and not await _authorized(ws, state.token_check):
        await ws.close(code=CLOSE_UNAUTHORIZED, reason="send {type: auth, token} first")
        return
    cache: SnapshotCache = state.snapshot_cache
    period_s = 1.0 / state.settings.stream_rate_hz
    outbox: asyncio.Queue[str | None] = asyncio.Queue(maxsize=QUEUE_SIZE)

    async def snapshots() -> None:
        while True:
            if not outbox.full():
                outbox.put_nowait(cache.message())
            await asyncio.sleep(period_s)

    async def events() -> None:
        last_seq = 0
        async for ev in facade.subscribe():
            last_seq = ev.seq
            await outbox.put(json.dumps({"type": "event", "data": event_view(ev, cache.view.geo)}))
        await outbox.put(json.dumps({"type": "lagged", "data": {"last_seq": last_seq}}))
        await outbox.put(None)

    async def sender() -> None:
        while (text := await outbox.get()) is not None:
            await ws.send_text(text)
        with contextlib.suppress(Exception):
            await ws.close(code=CLOSE_TRY_AGAIN)
        raise _Closed

    async def receiver() -> None:  # notices the client leaving; ignores what it sends
        while True:
            message = await ws.receive()
            if message["type"] == "websocket.disconnect":
                raise _Closed

    try:
        async with asyncio.TaskGroup() as tg:
            tg.create_task(snapshots())
            tg.create_task(events())
            tg.create_task(sender())
            tg.create_task(receiver())
    except* (_Closed, WebSocketDisconnect, RuntimeError, OSError):
        pass
    except* Exception as group:  # a send on a half-closed socket and the like
        log.debug("stream ended: %r", group.exceptions)


class _Closed(Exception):
    pass
