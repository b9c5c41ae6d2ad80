"""Every error as ``application/problem+json`` (RFC 9457), and the request body size limit.

A problem has ``type`` (``about:blank`` or a ``urn:gcs:problem:*`` name), ``title`` (the
status phrase), ``status``, ``detail`` (one sentence an operator can act on) and, for
validation errors, ``errors`` (``[{"loc": "body.lat_deg", "msg": ...}]``).  Mapping of the
project's errors: :class:`~gcs.errors.InputError` -> 422 (404 when the route says an id is
unknown), :class:`~gcs.errors.PlanningError` -> 409, :class:`~gcs.errors.StoreError` -> 503,
anything else -> 500 with a generic sentence (the traceback goes to the log, never the client).
"""

from __future__ import annotations

import json
import logging
from http import HTTPStatus
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from gcs.errors import GcsError, InputError, PlanningError, StoreError

log = logging.getLogger(__name__)

PROBLEM_JSON = "application/problem+json"


class NotFound(InputError):
    """An id the operator gave does not exist (-> 404)."""


class Conflict(InputError):
    """A request that contradicts an earlier one, e.g. a reused Idempotency-Key (-> 422)."""


class StationUnavailable(GcsError):
    """The station is not running (-> 503)."""


def problem(status: int, detail: str, *, type_: str = "about:blank", **extra: Any) -> JSONResponse:
    body: dict[str, Any] = {
        "type": type_,
        "title": HTTPStatus(status).phrase,
        "status": status,
        "detail": detail,
        **extra,
    }
    headers = {"WWW-Authenticate": "Bearer"} if status == 401 else None
    return JSONResponse(body, status_code=status, media_type=PROBLEM_JSON, headers=headers)


def _loc(loc: Any) -> str:
    return ".".join(str(p) for p in loc)


def _validation(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    errors = [{"loc": _loc(e.get("loc", ())), "msg": str(e.get("msg", ""))} for e in exc.errors()]
    first = errors[0] if errors else {"loc": "request", "msg": "is not valid"}
    msg = first["msg"].removeprefix("Value error, ")
    more = f" (and {len(errors) - 1} more problems)" if len(errors) > 1 else ""
    return problem(422, f"{first['loc']}: {msg}{more}", type_="urn:gcs:problem:invalid-input",
                   errors=errors)


_HTTP_DETAIL = {
    404: "there is nothing at this address; see /docs for the API",
    405: "this method is not allowed here; see /docs for the methods of this address",
}


def _http(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, StarletteHTTPException)
    detail = exc.detail if isinstance(exc.detail, str) and exc.detail else ""
    phrase = HTTPStatus(exc.status_code).phrase
    if not detail or detail == phrase:
        detail = _HTTP_DETAIL.get(exc.status_code, phrase)
    resp = problem(exc.status_code, detail)
    if exc.headers:
        resp.headers.update(exc.headers)
    return resp


def _gcs(_: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, GcsError)
    if isinstance(exc, NotFound):
        return problem(404, str(exc), type_="urn:gcs:problem:not-found")
    if isinstance(exc, InputError):
        return problem(422, str(exc), type_="urn:gcs:problem:invalid-input")
    if isinstance(exc, PlanningError):
        return problem(409, str(exc), type_="urn:gcs:problem:cannot-plan")
    if isinstance(exc, StoreError | StationUnavailable):
        return problem(503, str(exc), type_="urn:gcs:problem:unavailable")
    log.warning("request failed: %s", exc)
    return problem(500, str(exc), type_="urn:gcs:problem:station-error")


def _unexpected(_: Request, exc: Exception) -> JSONResponse:
    log.exception("unexpected error in a request", exc_info=exc)
    return problem(500, "the station hit an unexpected error; it is in the server's log")


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(StarletteHTTPException, _http)
    app.add_exception_handler(GcsError, _gcs)
    app.add_exception_handler(Exception, _unexpected)


class BodySizeLimit:
    """ASGI middleware: a request body over ``max_bytes`` gets 413 and never reaches a route
    (checked on ``Content-Length`` and again while the body streams in)."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    too_big = int(value) > self.max_bytes
                except ValueError:
                    too_big = False
                if too_big:
                    await self._reject(send)
                    return
        received = 0
        started = False

        async def limited_receive() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    raise HTTPException(413, self._detail())
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except HTTPException as exc:
            if exc.status_code != 413 or started:
                raise
            if not started:
                await self._reject(send)

    async def _reject(self, send: Send) -> None:
        body = json.dumps({
            "type": "about:blank", "title": "Content Too Large", "status": 413,
            "detail": self._detail(),
        }).encode()
        await send({"type": "http.response.start", "status": 413, "headers": [
            (b"content-type", PROBLEM_JSON.encode()), (b"content-length", str(len(body)).encode()),
        ]})
        await send({"type": "http.response.body", "body": body})

    def _detail(self) -> str:
        return f"the request body is larger than {self.max_bytes} bytes; send less"
