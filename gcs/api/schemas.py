"""The API's pydantic models: ``*Create`` for what operators send, ``*Public`` for answers.

Positions are WGS84: inputs as ``lat_deg`` / ``lon_deg``; geometries in answers as GeoJSON
(RFC 7946: ``[lon, lat, alt_m]``, altitude metres above mean sea level).  Headings are compass
degrees (clockwise from north); times are seconds of the mission clock.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from gcs.station.state import (
    CommandKind,
    EventKind,
    MissionPhase,
    ProtectionMode,
    ThreatState,
    UavRole,
)

Latitude = Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False,
                                  description="WGS84 latitude, degrees")]
Longitude = Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False,
                                   description="WGS84 longitude, degrees")]


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class PositionCreate(_In):
    lat_deg: Latitude
    lon_deg: Longitude


class ThreatCreate(PositionCreate):
    note: str | None = Field(default=None, max_length=500)


class WaypointCreate(PositionCreate):
    index: int | None = Field(default=None, ge=0, le=10_000,
                              description="insert before this waypoint; omit to append")


class InspectionCreate(_In):
    persistent: bool = Field(strict=True, description="true: the threat stays (re-plan around "
                             "it); false: the inspection cleared it")


class CommandCreate(_In):
    command: CommandKind


# ---- GeoJSON -----------------------------------------------------------------------------

class PointGeometry(BaseModel):
    type: Literal["Point"] = "Point"
    coordinates: list[float]  # [lon, lat, alt_m]


class LineStringGeometry(BaseModel):
    type: Literal["LineString"] = "LineString"
    coordinates: list[list[float]]


class PolygonGeometry(BaseModel):
    type: Literal["Polygon"] = "Polygon"
    coordinates: list[list[list[float]]]


class GeoPointPublic(BaseModel):
    lat_deg: float
    lon_deg: float
    alt_m: float


# ---- answers -----------------------------------------------------------------------------

class UavPublic(BaseModel):
    id: str
    kind: str
    role: UavRole
    position: PointGeometry
    altitude_m: float  # above the mission origin
    heading_deg: float
    speed_m_s: float
    mode: str
    link_ok: bool
    in_air: bool
    altitude_layer_m: float
    fuel_used: float
    fuel_left: float
    fuel_capacity: float
    energy_used_wh: float | None
    battery_remaining_frac: float | None
    assigned_threat_id: str | None
    armed: bool | None = Field(default=None, description="as the vehicle reports it")
    last_telemetry_s: float | None = Field(
        default=None, description="mission clock of the UAV's last telemetry")
    telemetry_age_s: float | None = Field(
        default=None, description="seconds since that telemetry (the link's age)")
    fuel_reserve: float | None = Field(
        default=None, description="fuel left at which the UAV returns to launch (same units "
        "as fuel_left)")
    task: str | None = Field(default=None, description="what the UAV does now, in words")
    task_target: str | None = Field(
        default=None, description="toward what: a threat id, 'convoy' or 'home'")
    task_eta_s: float | None = Field(
        default=None, description="seconds until it gets there (dash at Va; the inspection's "
        "time left while inspecting)")
    taken_over: bool  # its mode was changed from outside; POST /api/fleet/{id}/release


class ConvoyPublic(BaseModel):
    rover_ids: list[str]
    position: PointGeometry
    speed_m_s: float
    heading_deg: float
    cruise_speed_m_s: float
    route: LineStringGeometry
    original_route: LineStringGeometry
    progress_m: float
    route_length_m: float
    holding: bool
    arrived: bool
    taken_over: list[str] = Field(
        default_factory=list, description="rovers whose mode was changed from outside (their "
        "driver, another ground station, a failsafe): not commanded until released with POST "
        "/api/convoy/rovers/{rover_id}/release")


class RoutePublic(BaseModel):
    waypoints: list[GeoPointPublic]  # the operator's route (what the edits change)
    geometry: LineStringGeometry  # the same as a line
    driven: LineStringGeometry  # what the rovers drive now (with re-planned detours)


class ThreatPublic(BaseModel):
    id: str
    position: PointGeometry
    state: ThreatState
    source: str
    reported_at_s: float
    updated_at_s: float
    note: str | None
    assigned_uav_id: str | None
    persistent: bool | None
    keep_out_radius_m: float
    awaiting_verdict: bool = Field(
        default=False, description="inspected, no UAV over it: the station waits for the "
        "operator's verdict (POST .../inspection)")
    ahead_m: float | None = Field(
        default=None, description="distance ahead of the convoy along its route (None: "
        "behind it or not on the route's span)")
    waiting_reason: str | None = Field(
        default=None, description="why an open threat waits, in the operator's words")


NOT_FINITE = ("JSON has no infinity or NaN: a number that is not finite (an unreachable or busy "
              "UAV's cost is infinite) is sent as null")
MaybeFinite = Annotated[float | None, Field(description=NOT_FINITE)]


class UavCostPublic(BaseModel):
    uav_id: str
    fuel_now: MaybeFinite
    time_to_clear_s: MaybeFinite
    time_to_rejoin_s: MaybeFinite
    projected_fuel_if_chosen: MaybeFinite
    projected_max_fuel_if_chosen: MaybeFinite
    can_reach_in_time: bool


class DecisionPublic(BaseModel):
    id: str
    time_s: float
    threat_id: str
    chosen_uav_id: str | None
    policy: str
    reason: str
    costs: list[UavCostPublic]


class EventPublic(BaseModel):
    seq: int
    time_s: float
    kind: EventKind
    message: str
    data: dict[str, Any] = Field(description="what the station logged with the event; a "
                                 "number in it that is not finite is sent as null")


class ProtectionSlotPublic(BaseModel):
    uav_id: str
    phase_s: float
    reference: PointGeometry
    in_convoy_circle: bool
    orbit_center_m: tuple[float, float] | None = Field(
        default=None, description="centre of the circle the slot's reference is on now (static: "
        "the protection orbit; moving: the current turn of the weave), [east, north] metres from "
        "the mission origin; a plane flies it as its GUIDED loiter")
    orbit_radius_m: float | None = None
    orbit_clockwise: bool | None = None


class ProtectionPublic(BaseModel):
    mode: ProtectionMode
    team_needed: int
    team_present: int
    covered_now: bool
    period_s: float
    camera_radius_m: float
    turn_radius_m: float
    slots: list[ProtectionSlotPublic]
    covered_last_min_frac: float | None = Field(
        default=None, description="share of the last 60 s (escorting or holding) with the "
        "convoy covered; None before a team escorted")


REPLANS_DOC = ("route re-plans so far, whatever caused them (operator route edits, persistent "
               "threats, threats not inspected in time): the number of 'route re-planned' "
               "events (kind replan, data.replan_count) in the log")


class SnapshotPublic(BaseModel):
    time_s: float
    phase: MissionPhase
    replans: int = Field(description=REPLANS_DOC)
    mission_id: str | None = Field(
        default=None, description="this station run's id: a new one after a restart")
    detection_range_m: float | None = Field(default=None, description="D ahead of the convoy")
    uavs: list[UavPublic]
    convoy: ConvoyPublic
    threats: list[ThreatPublic]
    protection: ProtectionPublic
    last_decision: DecisionPublic | None


class MissionPublic(BaseModel):
    time_s: float
    phase: MissionPhase
    replans: int = Field(description=REPLANS_DOC)
    origin: GeoPointPublic
    geofence: PolygonGeometry
    geofence_min_alt_m: float
    geofence_max_alt_m: float
    tile_url: str | None
    reads_need_token: bool
    station: str
    mission_id: str | None = Field(
        default=None, description="this station run's id: a new one after a restart")
    detection_range_m: float | None = Field(default=None, description="D ahead of the convoy")


class HealthPublic(BaseModel):
    status: Literal["ok", "station-stopped"]
    source: str
    mission_time_s: float
    control_loop: dict[str, float | int]
