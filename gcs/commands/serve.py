"""``gcs serve``: the station, the operators' API and the dashboard in one process.

With no arguments: the built-in simulator with the default fleet (the chapter's minimum team
plus one rover), the station, and the API and dashboard on http://127.0.0.1:8000.  Every
option is also a setting (``GCS_*`` environment variables, or a TOML file given by
``--config`` / ``GCS_CONFIG``); see :mod:`gcs.settings`.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import errno
import logging
import signal
import socket
import sys
from typing import Any

from gcs.errors import InputError

SWITCH_INTERVAL_S = 0.0005


def register(subparsers: Any) -> None:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "serve",
        help="run the station with the operators' API and dashboard (the main job)",
        description="Run the station (built-in simulator, or --connect to running vehicles) "
                    "with the operators' REST API, WebSocket stream and web dashboard.",
    )
    p.add_argument("--config", metavar="FILE", help="settings TOML file (also GCS_CONFIG)")
    p.add_argument("--host", help="bind address (default 127.0.0.1; GCS_HOST)")
    p.add_argument("--port", type=int, help="port (default 8000; GCS_PORT)")
    p.add_argument("--database", metavar="PATH", help="mission database (GCS_DATABASE)")
    p.add_argument("--scenario", metavar="FILE", help="scenario TOML (GCS_SCENARIO)")
    p.add_argument("--fleet", help="e.g. copter:4,rover:1 (GCS_FLEET)")
    p.add_argument("--connect", metavar="ADDR", nargs="+",
                   help="attach to running vehicles (e.g. tcpout://127.0.0.1:5760) instead of "
                        "starting the simulator (GCS_CONNECT, comma-separated)")
    p.add_argument("--backend", choices=["builtin", "fast"],
                   help="without --connect: builtin = the MAVLink simulator flown through "
                        "MAVSDK (default); fast = in-process vehicles (GCS_BACKEND)")
    p.add_argument("--speedup", type=float,
                   help="the simulator's speed-up (builtin or fast backend); with --connect, "
                        "the speed-up the attached simulator runs at (1 for real vehicles); "
                        "MAVSDK's timeouts are scaled by it (GCS_SPEEDUP)")
    p.add_argument("--no-autostart", action="store_true",
                   help="wait for the start-escort command instead of starting at once")
    p.add_argument("--access-log", action="store_true", help="log every HTTP request")
    p.set_defaults(handler=run_serve)


def _check_port_free(host: str, port: int) -> None:
    if port == 0:
        return
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise InputError(f"port {port} on {host} is in use; stop the other server "
                                 "or pick another port with --port (GCS_PORT)") from None
            raise InputError(f"cannot listen on {host}:{port}: {exc.strerror}") from None


def run_serve(args: argparse.Namespace) -> int:
    import uvicorn

    from gcs.api.app import create_app
    from gcs.commands.serve_signals import StoppableServer, Terminated, signals_as_exceptions
    from gcs.settings import load_settings

    overrides: dict[str, Any] = {
        "host": args.host, "port": args.port, "database": args.database,
        "scenario": args.scenario, "fleet": args.fleet, "connect": args.connect,
        "speedup": args.speedup, "backend": args.backend,
    }
    if args.no_autostart:
        overrides["autostart"] = False
    settings = load_settings(args.config, **overrides)
    # The station runs in its own thread beside uvicorn's (gcs.api.bridge), and MAVSDK's calls in
    # worker threads that hold the GIL while they decode: a shorter switch interval keeps the
    # control loop from waiting 5 ms slices for the interpreter.
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    _check_port_free(settings.host, settings.port)
    app = create_app(settings)
    host = f"[{settings.host}]" if ":" in settings.host else settings.host
    print(f"gcs serve: dashboard at http://{host}:{settings.port}/ (API docs at /docs)")
    if settings.api_token is None:
        print(f"gcs serve: operator token (shown once): {app.state.token.get_secret_value()}")
    else:
        print("gcs serve: operator token: the one in GCS_API_TOKEN")
    if not settings.on_loopback:
        print("gcs serve: bound off loopback, so reads need the token too", file=sys.stderr)
    sys.stdout.flush()
    config = uvicorn.Config(app, host=settings.host, port=settings.port, lifespan="on",
                            access_log=args.access_log,
                            log_level="info" if args.access_log else "warning",
                            ws="websockets-sansio", timeout_graceful_shutdown=3)
    server = StoppableServer(config)
    quiet = _DropStartupTraceback(app, server)
    logging.getLogger("uvicorn.error").addFilter(quiet)
    try:
        # uvicorn re-raises the signal it stopped on after its shutdown: with these handlers
        # in place that ends here (SIGINT: KeyboardInterrupt; SIGTERM: _StoppedBy) instead of
        # killing the process before it says so
        with signals_as_exceptions(), contextlib.suppress(KeyboardInterrupt, Terminated):
            server.run()
    except SystemExit:  # uvicorn exits when the lifespan start-up failed
        if app.state.startup_error is None:
            raise
    except asyncio.CancelledError:  # a signal during the start-up (see _Server)
        pass
    if server.stopped_by is not None and not server.started:  # it never served
        name = signal.Signals(server.stopped_by).name
        print(f"gcs serve: stopped by {name} during its start-up (station and vehicles closed)")
        return 128 + server.stopped_by
    if app.state.startup_error is not None:  # the station could not start: one sentence
        raise app.state.startup_error
    print("gcs serve: stopped (station and vehicles closed)")
    return 0


class _DropStartupTraceback(logging.Filter):
    """uvicorn logs a failed lifespan start-up with a traceback; when the cause is one of ours
    (it has a sentence for the operator), or a signal that stopped the start-up (the CLI says
    so), drop those records and let the CLI print the sentence."""

    def __init__(self, app: Any, server: Any) -> None:
        super().__init__()
        self.app = app
        self.server = server

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.ERROR:
            return True
        stopped_starting = self.server.stopped_by is not None and not self.server.started
        return self.app.state.startup_error is None and not stopped_starting
