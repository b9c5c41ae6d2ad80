"""``/api/threats``: report (idempotent), inspection results, withdrawals, reads by state."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Path, Query

from gcs.api.deps import FacadeDep, ReadAuth, ViewDep, WriteAuth
from gcs.api.errors import Conflict, NotFound
from gcs.api.schemas import InspectionCreate, ThreatCreate, ThreatPublic
from gcs.api.views import JsonBody, threat_view
from gcs.errors import InputError
from gcs.station.facade import MissionFacade
from gcs.station.state import Threat, ThreatState

router = APIRouter(prefix="/api/threats", tags=["threats"])
ThreatId = Annotated[str, Path(min_length=1, max_length=100)]
IdempotencyKey = Annotated[str | None, Header(
    alias="Idempotency-Key", min_length=1, max_length=200,
    description="a retried report with the same key returns the first report's threat")]
POSITION_MATCH_M = 0.5


def _known(facade: MissionFacade, threat_id: str) -> Threat:
    try:
        return facade.threat(threat_id)
    except InputError:
        raise NotFound(f"there is no threat {threat_id!r}; GET /api/threats lists them") from None


def _one(t: Threat, view: ViewDep, facade: MissionFacade) -> dict[str, Any]:
    return {**threat_view(t, view.geo.coords([t.position])[0]),
            **view.threat_extras(t, facade.snapshot())}


@router.get("", response_model=list[ThreatPublic], dependencies=[ReadAuth],
            summary="Threats with their state, oldest first (filter by state; paged)")
async def list_threats(facade: FacadeDep, view: ViewDep,
                       state: Annotated[ThreatState | None, Query()] = None,
                       offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
                       limit: Annotated[int, Query(ge=1, le=1000)] = 100) -> JsonBody:
    snap = facade.snapshot()
    threats = [t for t in snap.threats if state is None or t.state == state]
    threats = threats[offset:offset + limit]
    coords = view.geo.coords([t.position for t in threats])
    return JsonBody([{**threat_view(t, c), **x} for t, c, x in zip(
        threats, coords, view.threats_extras(threats, snap), strict=True)])


@router.get("/{threat_id}", response_model=ThreatPublic, dependencies=[ReadAuth],
            summary="One threat")
async def get_threat(threat_id: ThreatId, facade: FacadeDep, view: ViewDep) -> JsonBody:
    return JsonBody(_one(_known(facade, threat_id), view, facade))


@router.post("", response_model=ThreatPublic, status_code=201, dependencies=[WriteAuth],
             summary="Report a threat (persisted before the answer; idempotent with a key)")
async def report_threat(body: ThreatCreate, facade: FacadeDep, view: ViewDep,
                        idempotency_key: IdempotencyKey = None
                        ) -> JsonBody:
    point = view.geo.to_enu(body.lat_deg, body.lon_deg)
    if idempotency_key is not None:
        for t in facade.snapshot().threats:
            if t.idempotency_key == idempotency_key and (
                t.position.distance_xy_m(point) > POSITION_MATCH_M or t.note != body.note
            ):
                raise Conflict(f"Idempotency-Key {idempotency_key!r} was used for a different "
                               f"report (threat {t.threat_id}); use a new key for a new report")
    threat = await facade.report_threat(point, body.note, idempotency_key)
    return JsonBody(_one(threat, view, facade), status_code=201,
                    headers={"Location": f"/api/threats/{threat.threat_id}"})


@router.post("/{threat_id}/inspection", response_model=ThreatPublic, dependencies=[WriteAuth],
             summary="What the inspection found: cleared, or persistent (re-plan around it)")
async def report_inspection(threat_id: ThreatId, body: InspectionCreate, facade: FacadeDep,
                            view: ViewDep) -> JsonBody:
    _known(facade, threat_id)
    threat = await facade.report_inspection(threat_id, body.persistent)
    return JsonBody(_one(threat, view, facade))


@router.delete("/{threat_id}", response_model=ThreatPublic, dependencies=[WriteAuth],
               summary="Withdraw a report (a UAV flying to it returns to the convoy)")
async def withdraw_threat(threat_id: ThreatId, facade: FacadeDep, view: ViewDep
                          ) -> JsonBody:
    _known(facade, threat_id)
    return JsonBody(_one(await facade.withdraw_threat(threat_id), view, facade))
