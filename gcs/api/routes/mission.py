"""``/api/mission``, ``/api/snapshot``, ``/api/protection``, ``/api/health``: the mission as a
whole, and mission commands (start the escort, hold / resume the convoy, return all UAVs)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, Request, Response

from gcs.api.deps import FacadeDep, ReadAuth, SettingsDep, ViewDep, WriteAuth
from gcs.api.schemas import (
    CommandCreate,
    HealthPublic,
    MissionPublic,
    ProtectionPublic,
    SnapshotPublic,
)
from gcs.api.views import JsonBody, geofence_view, protection_view

router = APIRouter(prefix="/api", tags=["mission"])


@router.get("/mission", response_model=MissionPublic, dependencies=[ReadAuth],
            summary="Mission phase, origin, geofence (GeoJSON) and the dashboard's settings")
async def get_mission(facade: FacadeDep, view: ViewDep, settings: SettingsDep,
                request: Request) -> JsonBody:
    s = facade.snapshot()
    o = facade.frame.origin
    fence = facade.geofence
    return JsonBody({
        "time_s": s.time_s, "phase": s.phase.value, "replans": s.replans,
        "origin": {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_m": o.alt_m},
        "geofence": geofence_view(view.geo, fence), "geofence_min_alt_m": fence.min_alt_m,
        "geofence_max_alt_m": fence.max_alt_m, "tile_url": settings.tile_url,
        "reads_need_token": settings.reads_require_token,
        "station": request.app.state.source,
        "mission_id": view.facts.mission_id, "detection_range_m": view.facts.detection_range_m,
    })


@router.get("/snapshot", response_model=SnapshotPublic, dependencies=[ReadAuth],
            summary="Everything at once: fleet, convoy, threats, protection, last decision "
                    "(what the stream sends)")
async def get_snapshot(facade: FacadeDep, request: Request) -> Response:
    # the bytes serialised once per station tick, shared by every reader and the stream
    return Response(request.app.state.snapshot_cache.snapshot_json(),
                    media_type="application/json")


@router.get("/protection", response_model=ProtectionPublic, dependencies=[ReadAuth],
            summary="The protection plan: team needed and present, schedule, covered now")
async def get_protection(facade: FacadeDep, view: ViewDep) -> JsonBody:
    p = facade.snapshot().protection
    return JsonBody(protection_view(p, view.geo.coords([sl.reference for sl in p.slots])))


@router.post("/mission/commands", response_model=SnapshotPublic, dependencies=[WriteAuth],
             summary="start-escort, hold-convoy, resume-convoy or return-all")
async def post_command(body: CommandCreate, facade: FacadeDep, view: ViewDep) -> JsonBody:
    return JsonBody(view.snapshot(await facade.command(body.command)))


@router.get("/token", status_code=204, dependencies=[WriteAuth],
            summary="Check an operator token without changing anything (204 accepted, 401 not)")
async def check_token() -> Response:
    return Response(status_code=204)


@router.get("/health", response_model=HealthPublic,
            summary="Is the station running; its control loop's rate and jitter")
async def get_health(
    request: Request,
    window_s: Annotated[float | None, Query(gt=0, le=3600, allow_inf_nan=False,
                                            description="jitter over the last seconds only")
                        ] = None,
) -> JsonBody:
    state = request.app.state
    facade = getattr(state, "facade", None)
    stopped = facade is None or getattr(state, "station_error", None) is not None
    monitor = getattr(state, "monitor", None)
    loop = monitor.stats(window_s) if monitor is not None else {}
    api_lag = getattr(state, "api_lag", None)  # the API thread's own event loop
    if api_lag is not None:
        loop.update({f"api_{k}": v for k, v in api_lag.stats(window_s).items()})
    return JsonBody({
        "status": "station-stopped" if stopped else "ok",
        "source": getattr(state, "source", "none"),
        "mission_time_s": 0.0 if facade is None else facade.snapshot().time_s,
        "control_loop": loop,
    })
