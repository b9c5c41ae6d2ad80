"""``/api/decisions`` and ``/api/events``: dispatch decisions and the event log (paged)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from gcs.api.deps import FacadeDep, ReadAuth, ViewDep
from gcs.api.schemas import DecisionPublic, EventPublic
from gcs.api.views import JsonBody, decision_view, event_views
from gcs.station.state import EventKind

router = APIRouter(prefix="/api", tags=["log"], dependencies=[ReadAuth])
Offset = Annotated[int, Query(ge=0, le=10**9)]
Limit = Annotated[int, Query(ge=1, le=1000)]
Seconds = Annotated[float | None, Query(allow_inf_nan=False, ge=-1e12, le=1e12)]


@router.get("/decisions", response_model=list[DecisionPublic],
            summary="Dispatch decisions, oldest first, each with every UAV's projected cost")
async def list_decisions(facade: FacadeDep, offset: Offset = 0, limit: Limit = 100
                   ) -> JsonBody:
    return JsonBody([decision_view(d) for d in facade.decisions(offset=offset, limit=limit)])


@router.get("/events", response_model=list[EventPublic],
            summary="The event log, oldest first, filtered by kind and mission time, paged")
async def list_events(facade: FacadeDep, view: ViewDep,
                      kind: Annotated[EventKind | None, Query()] = None,
                      since_s: Seconds = None, until_s: Seconds = None, offset: Offset = 0,
                limit: Limit = 100) -> JsonBody:
    events = facade.events(kind=kind, since_s=since_s, until_s=until_s, offset=offset,
                           limit=limit)
    return JsonBody(event_views(events, view.geo))
