"""Browser-facing hardening: the dashboard's CSP, loopback Host checks, WebSocket origins.

* :class:`SecurityHeaders`: ``nosniff`` on every answer; the dashboard (``/``, ``/static/``)
  gets a Content-Security-Policy that allows only this server (and the tile server when one is
  configured): no CDN, no inline script.
* :class:`LoopbackHostGuard` (only when bound to loopback, where reads are open): a request
  whose ``Host`` is not a loopback name is refused with a 400 problem, so a web page cannot
  reach the open reads through DNS rebinding.
* :func:`origin_allowed`: a browser's WebSocket (which CORS does not cover) is accepted only
  from this server's own pages or a configured CORS origin; tools that send no ``Origin``
  are accepted.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

LOOPBACK_NAMES = frozenset({"127.0.0.1", "localhost", "::1", "[::1]"})


def dashboard_csp(tile_url: str | None) -> str:
    img_src = "'self' data:"
    if tile_url:
        parts = urlsplit(tile_url.replace("{", "").replace("}", ""))
        if parts.scheme and parts.netloc:
            img_src += f" {parts.scheme}://{parts.netloc}"
    return (f"default-src 'self'; img-src {img_src}; connect-src 'self' ws: wss:; "
            "frame-ancestors 'none'")


def _host_name(host: str) -> str:
    """``127.0.0.1:8000`` -> ``127.0.0.1``; ``[::1]:8000`` -> ``::1``."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:host.find("]")] if "]" in host else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def origin_allowed(origin: str | None, host: str | None, cors_origins: Sequence[str]) -> bool:
    if not origin:
        return True  # not a browser
    if origin in cors_origins:
        return True
    parts = urlsplit(origin)
    return bool(host) and parts.netloc.lower() == (host or "").strip().lower()


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers", ()):
        if key == name:
            return bytes(value).decode("latin-1")
    return None


class SecurityHeaders:
    def __init__(self, app: ASGIApp, csp: str) -> None:
        self.app = app
        self.csp = csp.encode()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope.get("path", "")
        dashboard = path == "/" or path.startswith("/static/")

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                headers.append((b"x-content-type-options", b"nosniff"))
                if dashboard:
                    headers.append((b"content-security-policy", self.csp))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, with_headers)


class LoopbackHostGuard:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        host = _header(scope, b"host")
        if host is None or _host_name(host) in LOOPBACK_NAMES:
            await self.app(scope, receive, send)
            return
        if scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 4400})
            return
        body = json.dumps({
            "type": "about:blank", "title": "Bad Request", "status": 400,
            "detail": f"this server answers only on loopback addresses, not {host!r}; "
                      "use http://127.0.0.1:<port>/",
        }).encode()
        await send({"type": "http.response.start", "status": 400, "headers": [
            (b"content-type", b"application/problem+json"),
            (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})
