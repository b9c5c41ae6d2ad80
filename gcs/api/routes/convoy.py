"""``/api/convoy``: the convoy and its route; route edits (append, insert, replace, remove); the
release of a rover taken over from outside (:mod:`gcs.station.takeover`)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path

from gcs.api.deps import FacadeDep, ReadAuth, ViewDep, WriteAuth
from gcs.api.errors import Conflict, NotFound
from gcs.api.schemas import ConvoyPublic, PositionCreate, RoutePublic, WaypointCreate
from gcs.api.views import JsonBody, SnapshotView, convoy_view, route_view
from gcs.station.state import ConvoyState

router = APIRouter(prefix="/api/convoy", tags=["convoy"])
Index = Annotated[int, Path(ge=0, le=10_000, description="0-based waypoint index")]
RoverId = Annotated[str, Path(min_length=1, max_length=100)]


@router.get("", response_model=ConvoyPublic, dependencies=[ReadAuth],
            summary="The convoy: position, speed, route with progress")
async def get_convoy(facade: FacadeDep, view: ViewDep) -> JsonBody:
    return _convoy_body(facade.snapshot().convoy, view)


@router.get("/route", response_model=RoutePublic, dependencies=[ReadAuth],
            summary="The operator's route, and the route driven now (after re-plans)")
async def get_route(facade: FacadeDep, view: ViewDep) -> JsonBody:
    convoy = facade.snapshot().convoy
    return JsonBody(route_view(view.geo, convoy.original_route, convoy.route))


@router.post("/route/waypoints", response_model=RoutePublic, status_code=201,
             dependencies=[WriteAuth], summary="Append a waypoint, or insert it before `index`")
async def add_waypoint(body: WaypointCreate, facade: FacadeDep, view: ViewDep) -> JsonBody:
    point = view.geo.to_enu(body.lat_deg, body.lon_deg)
    if body.index is None:
        route = await facade.append_waypoint(point)
    else:
        route = await facade.insert_waypoint(body.index, point)
    return JsonBody(route_view(view.geo, route, facade.snapshot().convoy.route), status_code=201)


@router.put("/route/waypoints/{index}", response_model=RoutePublic, dependencies=[WriteAuth],
            summary="Move waypoint `index`")
async def replace_waypoint(index: Index, body: PositionCreate, facade: FacadeDep,
                           view: ViewDep) -> JsonBody:
    route = await facade.replace_waypoint(index, view.geo.to_enu(body.lat_deg, body.lon_deg))
    return JsonBody(route_view(view.geo, route, facade.snapshot().convoy.route))


@router.delete("/route/waypoints/{index}", response_model=RoutePublic,
               dependencies=[WriteAuth], summary="Remove waypoint `index`")
async def remove_waypoint(index: Index, facade: FacadeDep, view: ViewDep) -> JsonBody:
    route = await facade.remove_waypoint(index)
    return JsonBody(route_view(view.geo, route, facade.snapshot().convoy.route))


@router.post("/rovers/{rover_id}/release", response_model=ConvoyPublic, dependencies=[WriteAuth],
             summary="Release a rover taken over from outside back to the station (it is put "
                     "back to what the convoy does: held, or driving the rest of the route)")
async def release_rover(rover_id: RoverId, facade: FacadeDep, view: ViewDep) -> JsonBody:
    cv = facade.snapshot().convoy
    if rover_id not in cv.rover_ids:
        raise NotFound(f"there is no rover {rover_id!r}; GET /api/convoy lists them")
    if rover_id not in cv.taken_over:
        raise Conflict(f"the rover {rover_id} is not taken over; only a vehicle whose mode was "
                       "changed from outside can be released")
    return _convoy_body((await facade.release_uav(rover_id)).convoy, view)


def _convoy_body(cv: ConvoyState, view: SnapshotView) -> JsonBody:
    cs = view.geo.coords([cv.position, *cv.route, *cv.original_route])
    n = len(cv.route)
    return JsonBody(convoy_view(cv, cs[0], cs[1:1 + n], cs[1 + n:]))
