"""``/api/fleet``: the UAVs (position, heading, mode, role, link, fuel used and left)."""

from __future__ import annotations

from fastapi import APIRouter

from gcs.api.deps import FacadeDep, ReadAuth, ViewDep
from gcs.api.errors import NotFound
from gcs.api.schemas import UavPublic
from gcs.api.views import JsonBody, uav_view

router = APIRouter(prefix="/api/fleet", tags=["fleet"], dependencies=[ReadAuth])


@router.get("", response_model=list[UavPublic], summary="Every UAV of the fleet")
async def list_uavs(facade: FacadeDep, view: ViewDep) -> JsonBody:
    uavs = facade.snapshot().uavs
    coords = view.geo.coords([u.position for u in uavs])
    return JsonBody([uav_view(u, c) for u, c in zip(uavs, coords, strict=True)])


@router.get("/{uav_id}", response_model=UavPublic, summary="One UAV")
async def get_uav(uav_id: str, facade: FacadeDep, view: ViewDep) -> JsonBody:
    for u in facade.snapshot().uavs:
        if u.uav_id == uav_id:
            return JsonBody(uav_view(u, view.geo.coords([u.position])[0]))
    raise NotFound(f"there is no UAV {uav_id!r}; GET /api/fleet lists them")
