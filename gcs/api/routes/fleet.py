"""``/api/fleet``: the UAVs (position, heading, mode, role, link, fuel used and left)."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from gcs.api.deps import FacadeDep, ReadAuth, ViewDep
from gcs.api.errors import NotFound
from gcs.api.schemas import UavPublic
from gcs.api.views import JsonBody, uav_extras, uav_view

router = APIRouter(prefix="/api/fleet", tags=["fleet"], dependencies=[ReadAuth])


@router.get("", response_model=list[UavPublic], summary="Every UAV of the fleet")
async def list_uavs(facade: FacadeDep, request: Request) -> Response:
    # the snapshot's UAVs, serialised once per station tick (gcs.api.snapshot_cache)
    return Response(request.app.state.snapshot_cache.fleet_json(), media_type="application/json")


@router.get("/{uav_id}", response_model=UavPublic, summary="One UAV")
async def get_uav(uav_id: str, facade: FacadeDep, view: ViewDep) -> JsonBody:
    snap = facade.snapshot()
    for u in snap.uavs:
        if u.uav_id == uav_id:
            return JsonBody({**uav_view(u, view.geo.coords([u.position])[0]),
                             **uav_extras(u, snap, view.facts)})
    raise NotFound(f"there is no UAV {uav_id!r}; GET /api/fleet lists them")
