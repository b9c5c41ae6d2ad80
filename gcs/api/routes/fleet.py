"""``/api/fleet``: the UAVs (position, heading, mode, role, link, fuel used and left), and the
release of a UAV taken over from outside (:mod:`gcs.station.takeover`)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path, Request, Response

from gcs.api.deps import FacadeDep, ReadAuth, ViewDep, WriteAuth
from gcs.api.errors import Conflict, NotFound
from gcs.api.schemas import UavPublic
from gcs.api.views import JsonBody, uav_extras, uav_view
from gcs.station.state import UavRole

router = APIRouter(prefix="/api/fleet", tags=["fleet"])
UavId = Annotated[str, Path(min_length=1, max_length=100)]


@router.get("", response_model=list[UavPublic], dependencies=[ReadAuth],
            summary="Every UAV of the fleet")
async def list_uavs(facade: FacadeDep, request: Request) -> Response:
    # the snapshot's UAVs, serialised once per station tick (gcs.api.snapshot_cache)
    return Response(request.app.state.snapshot_cache.fleet_json(), media_type="application/json")


@router.get("/{uav_id}", response_model=UavPublic, dependencies=[ReadAuth], summary="One UAV")
async def get_uav(uav_id: UavId, facade: FacadeDep, view: ViewDep) -> JsonBody:
    snap = facade.snapshot()
    for u in snap.uavs:
        if u.uav_id == uav_id:
            return JsonBody({**uav_view(u, view.geo.coords([u.position])[0]),
                             **uav_extras(u, snap, view.facts)})
    raise NotFound(f"there is no UAV {uav_id!r}; GET /api/fleet lists them")


@router.post("/{uav_id}/release", response_model=UavPublic, dependencies=[WriteAuth],
             summary="Release a UAV taken over from outside back to the station (it rejoins)")
async def release_uav(uav_id: UavId, facade: FacadeDep, view: ViewDep) -> JsonBody:
    uav = next((u for u in facade.snapshot().uavs if u.uav_id == uav_id), None)
    if uav is None:
        raise NotFound(f"there is no UAV {uav_id!r}; GET /api/fleet lists them")
    if uav.role != UavRole.TAKEN_OVER:
        raise Conflict(f"{uav_id} is not taken over (it is {uav.role.value}); only a UAV "
                       "whose mode was changed from outside can be released")
    snapshot = await facade.release_uav(uav_id)
    released = next(u for u in snapshot.uavs if u.uav_id == uav_id)
    return JsonBody({**uav_view(released, view.geo.coords([released.position])[0]),
                     **uav_extras(released, snapshot, view.facts)})
