"""The operators' web app: :func:`create_app` (factory) and its lifespan, which runs the station.

::

    app = create_app(load_settings(), token=SecretStr("..."))
    uvicorn.run(app, host="127.0.0.1", port=8000)

The lifespan starts the station in its own thread and event loop (:mod:`gcs.api.bridge`: the
control loop never waits behind a batch of HTTP work) and opens it there
(:func:`gcs.api.runtime.open_station`: built-in simulator or attached vehicles) for as long as
the server serves; the routes reach it only through the bridge.  On shutdown (Ctrl-C) the
station is cancelled and its vehicles closed, in its thread, before the lifespan ends.  If the
station stops on its own (an error), the error is logged and every request gets a 503 problem.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
from collections.abc import AsyncIterator

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.staticfiles import StaticFiles
from pydantic import SecretStr

from gcs import __version__
from gcs.api.auth import TokenCheck, generate_token
from gcs.api.bridge import RuntimeFactory, StationThread
from gcs.api.errors import BodySizeLimit, install_error_handlers
from gcs.api.routes import convoy, dashboard, fleet, log, mission, threats
from gcs.api.routes.docs import install_docs
from gcs.api.runtime import LoopLagMonitor, open_station
from gcs.api.security import LoopbackHostGuard, SecurityHeaders, dashboard_csp
from gcs.api.serve_scenario import serve_scenario
from gcs.api.shedding import LoadShedder
from gcs.api.snapshot_cache import SnapshotCache
from gcs.api.stream import router as stream_router
from gcs.api.views import GeoView, SnapshotView
from gcs.errors import GcsError
from gcs.scenario import Scenario
from gcs.settings import Settings

logger = logging.getLogger(__name__)
__all__ = ["RuntimeFactory", "create_app"]


def create_app(
    settings: Settings,
    *,
    token: SecretStr | None = None,
    scenario: Scenario | None = None,
    runtime_factory: RuntimeFactory = open_station,
) -> FastAPI:
    """The app for ``settings``; the token is ``token``, else ``settings.api_token``, else a
    new one (read it back from ``app.state.token``)."""
    the_token = token or settings.api_token or generate_token()
    the_scenario = scenario or serve_scenario(settings)

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        def stopped(exc: BaseException | None) -> None:  # on this (the API's) loop
            app.state.station_error = exc or RuntimeError("the station stopped")

        thread = StationThread(runtime_factory, settings, the_scenario, stopped)
        try:
            runtime, bridge = await thread.start()
        except GcsError as exc:  # gcs serve reports it in one sentence
            app.state.startup_error = exc
            await thread.stop()
            raise
        except BaseException:
            await thread.stop()
            raise
        view = SnapshotView(GeoView(bridge.frame), bridge.facts, bridge.coverage)
        api_lag = LoopLagMonitor()
        app.state.view = view
        app.state.monitor = runtime
        app.state.api_lag = api_lag
        app.state.source = runtime.source
        app.state.snapshot_cache = SnapshotCache(bridge, view)
        app.state.station_error = None
        app.state.facade = bridge
        gc.freeze()  # what exists now lives as long as the server: keep it out of GC passes
        lag_task = asyncio.create_task(api_lag.run(), name="api-loop-lag")
        try:
            yield
        finally:
            app.state.facade = None
            lag_task.cancel()
            await thread.stop()  # lands every command stream and closes MAVSDK, in its thread

    app = FastAPI(
        title="Convoy-protection ground station",
        version=__version__,
        summary="Operators' API: fleet, convoy, protection, threats, decisions, events.",
        lifespan=lifespan,
        docs_url=None,  # served offline by gcs.api.routes.docs (no CDN)
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.token = the_token
    app.state.token_check = TokenCheck(the_token)
    app.state.facade = None
    app.state.source = "starting"
    app.state.startup_error = None
    install_error_handlers(app)
    for router in (fleet.router, convoy.router, threats.router, log.router, mission.router,
                   stream_router, dashboard.router):
        app.include_router(router)
    from gcs.api.routes.dashboard import STATIC_DIR

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    install_docs(app)
    app.add_middleware(SecurityHeaders, csp=dashboard_csp(settings.tile_url))
    if settings.on_loopback:
        app.add_middleware(LoopbackHostGuard)
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins,
                           allow_methods=["GET", "POST", "PUT", "DELETE"],
                           allow_headers=["Authorization", "Content-Type", "Idempotency-Key"])
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    # outermost: an overloaded server refuses before any other work (gcs.api.shedding)
    app.add_middleware(LoadShedder, max_in_flight=settings.max_requests_in_flight,
                       max_loop_lag_s=settings.max_loop_lag_ms / 1000.0,
                       loop_lag_s=lambda: _loop_lag_s(app), after_write=lambda: _wrote(app))
    return app


def _loop_lag_s(app: FastAPI) -> float:
    lag: LoopLagMonitor | None = getattr(app.state, "api_lag", None)  # the API's own loop
    return lag.recent_lag_s() if lag is not None else 0.0


def _wrote(app: FastAPI) -> None:
    cache: SnapshotCache | None = getattr(app.state, "snapshot_cache", None)
    if cache is not None:
        cache.invalidate()
