"""The station's plain data: UAVs, the convoy, threats, dispatch decisions, events, snapshots.

Everything here is a frozen dataclass or an enum, in the mission's local frame
(:class:`gcs.geo.EnuPoint`, metres east/north/up of the origin; headings in radians
counter-clockwise from east; times in seconds of the *mission clock*, which is the vehicles'
clock in flight and a simulated clock in tests).  The mission rules (:mod:`gcs.station.mission`)
produce new values of these types; the API (:mod:`gcs.api`) reads them through
:class:`gcs.station.facade.MissionFacade` and converts positions to WGS84 at its edge.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from gcs.geo import EnuPoint
from gcs.vehicles.base import VehicleKind


class UavRole(StrEnum):
    """What a UAV is doing for the mission."""

    STANDBY = "standby"  # on the ground / not yet part of the team
    LAUNCHING = "launching"  # arming and taking off
    ESCORTING = "escorting"  # flying its protection reference over the convoy
    DISPATCHED = "dispatched"  # flying at Va to a threat
    INSPECTING = "inspecting"  # within the inspection radius, dwelling for the inspection time
    RETURNING = "returning"  # flying at Va back to the convoy after an inspection
    LOST = "lost"  # link lost: out of protection and dispatch
    TAKEN_OVER = "taken-over"  # its mode was changed from outside: not commanded until released
    # fuel reserve reached, operator's return-all, or (planes) the mission complete
    RETURNING_TO_LAUNCH = "returning-to-launch"


class ThreatState(StrEnum):
    """Life cycle of a threat (terminal states: the last five)."""

    REPORTED = "reported"  # told by an operator, not yet seen by the team
    DETECTED = "detected"  # within the detection range D ahead of the convoy
    ASSIGNED = "assigned"  # a UAV is flying to it
    INSPECTING = "inspecting"  # a UAV is over it (or waits for the operator's verdict)
    CLEARED = "cleared"  # inspected, not persistent
    PERSISTENT = "persistent"  # inspected, persistent: the route is re-planned around it
    NOT_INSPECTED_IN_TIME = "not-inspected-in-time"  # no UAV could reach it before the convoy
    AVOIDED_BY_REPLAN = "avoided-by-replan"  # the new route keeps out of its keep-out circle
    WITHDRAWN = "withdrawn"  # the operator withdrew the report

    @property
    def is_open(self) -> bool:
        """Still waiting for the team (not yet resolved)."""
        return self in _OPEN_THREAT_STATES


_OPEN_THREAT_STATES = frozenset(
    {ThreatState.REPORTED, ThreatState.DETECTED, ThreatState.ASSIGNED, ThreatState.INSPECTING}
)


class ProtectionMode(StrEnum):
    STATIC = "static"  # convoy stopped: optimal protection orbits (Corollary 2.3)
    MOVING = "moving"  # convoy moving: alternating arcs (Section 2.3, Corollary 2.6)
    NONE = "none"  # no team in the air yet


class MissionPhase(StrEnum):
    IDLE = "idle"  # waiting for start-escort
    LAUNCHING = "launching"  # UAVs taking off and joining
    ESCORTING = "escorting"  # team formed; the convoy drives its route (or holds)
    HOLDING = "holding"  # operator's hold-convoy
    RETURNING = "returning"  # operator's return-all
    COMPLETE = "complete"  # the convoy reached the end of its route, no threat open


class CommandKind(StrEnum):
    """Mission commands an operator can give (``MissionFacade.command``)."""

    START_ESCORT = "start-escort"  # take off, form the team, then start the convoy's route
    HOLD_CONVOY = "hold-convoy"  # stop the convoy where it is (team switches to static orbits)
    RESUME_CONVOY = "resume-convoy"  # continue the route after a hold
    RETURN_ALL = "return-all"  # every UAV returns to launch


class EventKind(StrEnum):
    OPERATOR_INPUT = "operator-input"
    MISSION_PHASE = "mission-phase"
    THREAT_REPORTED = "threat-reported"
    THREAT_DETECTED = "threat-detected"
    THREAT_WITHDRAWN = "threat-withdrawn"
    DECISION = "decision"  # a dispatch decision with each UAV's projected cost
    INSPECTION_STARTED = "inspection-started"
    INSPECTION_RESULT = "inspection-result"  # cleared / persistent
    NOT_INSPECTED_IN_TIME = "not-inspected-in-time"
    REPLAN = "replan"  # the convoy's route was re-planned (and uploaded)
    ROUTE_EDITED = "route-edited"
    ROLE_CHANGED = "role-changed"
    LINK_LOST = "link-lost"
    LINK_RESTORED = "link-restored"
    FUEL_RESERVE = "fuel-reserve"  # a UAV reached its reserve and returns to launch
    PROTECTION_REPLANNED = "protection-replanned"  # static/moving switch or team re-phased
    TEAM_BELOW_MINIMUM = "team-below-minimum"  # fewer UAVs than the chapter's minimum
    TEAM_FORMED = "team-formed"
    GEOFENCE_CLAMPED = "geofence-clamped"
    VEHICLE_ERROR = "vehicle-error"
    STATION_RESUMED = "station-resumed"
    TAKEOVER = "takeover"  # a UAV's mode was changed from outside (gcs.station.takeover)
    RELEASED = "released"  # the operator released a taken-over UAV to the station
    LANDED = "landed"  # a UAV sent home landed and disarmed (gcs.station.homecoming)
    LOITERING_AT_HOME = "loitering-at-home"  # a plane sent home to loiter is over its home


@dataclass(frozen=True)
class Geofence:
    """The operating area: a simple polygon in the local frame (counter-clockwise or not)."""

    vertices: tuple[EnuPoint, ...]
    min_alt_m: float = 0.0
    max_alt_m: float = 120.0

    def __post_init__(self) -> None:
        if len(self.vertices) < 3:
            raise ValueError("a geofence needs at least three vertices")

    def contains(self, point: EnuPoint) -> bool:
        """True if ``point`` is inside the polygon (ray casting; the border counts as inside)."""
        x, y = point.x_m, point.y_m
        inside = False
        for ax, ay, bx, by, dx, dy, length_sq in self._edges:
            # _on_segment inlined (the station asks a few times per UAV per tick)
            t = 0.0 if length_sq == 0 else ((x - ax) * dx + (y - ay) * dy) / length_sq
            t = min(max(t, 0.0), 1.0)
            if math.hypot(ax + t * dx - x, ay + t * dy - y) < 1e-9:
                return True
            if (ay > y) != (by > y):
                x_cross = ax + (y - ay) * (bx - ax) / (by - ay)
                if x < x_cross:
                    inside = not inside
        return inside

    @functools.cached_property
    def _edges(self) -> list[tuple[float, float, float, float, float, float, float]]:
        """Each edge ``(a, b)`` of :meth:`contains` (``b`` the vertex before ``a``) with
        ``b - a`` and its squared length, computed as ``_closest_on_segment`` does."""
        out = []
        verts = self.vertices
        for i, a in enumerate(verts):
            b = verts[i - 1]
            dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
            out.append((a.x_m, a.y_m, b.x_m, b.y_m, dx, dy, dx * dx + dy * dy))
        return out

    def clamp(self, point: EnuPoint) -> EnuPoint:
        """``point`` if inside, else the nearest point on the border; altitude clamped too."""
        z = min(max(point.z_m, self.min_alt_m), self.max_alt_m)
        if self.contains(point):
            return EnuPoint(point.x_m, point.y_m, z)
        best: tuple[float, float, float] | None = None
        verts = self.vertices
        for i, a in enumerate(verts):
            b = verts[i - 1]
            px, py = _closest_on_segment(a, b, point.x_m, point.y_m)
            d = math.hypot(px - point.x_m, py - point.y_m)
            if best is None or d < best[0]:
                best = (d, px, py)
        assert best is not None
        return EnuPoint(best[1], best[2], z)


def _closest_on_segment(a: EnuPoint, b: EnuPoint, x: float, y: float) -> tuple[float, float]:
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    length_sq = dx * dx + dy * dy
    t = 0.0 if length_sq == 0 else ((x - a.x_m) * dx + (y - a.y_m) * dy) / length_sq
    t = min(max(t, 0.0), 1.0)
    return a.x_m + t * dx, a.y_m + t * dy


def _on_segment(a: EnuPoint, b: EnuPoint, x: float, y: float) -> bool:
    px, py = _closest_on_segment(a, b, x, y)
    return math.hypot(px - x, py - y) < 1e-9


@dataclass(frozen=True)
class UavState:
    uav_id: str
    kind: VehicleKind
    role: UavRole
    position: EnuPoint
    velocity_enu_m_s: tuple[float, float, float]
    heading_rad: float
    mode: str
    link_ok: bool
    in_air: bool
    altitude_layer_m: float  # the escort layer assigned to this UAV
    fuel_used: float  # the planner's fuel model integrated over telemetry (model units)
    fuel_capacity: float  # same units; the reserve is a fraction of it
    energy_used_wh: float | None = None  # what the vehicle itself reports, if anything
    battery_remaining_frac: float | None = None
    assigned_threat_id: str | None = None
    last_telemetry_s: float | None = None  # mission clock of the last snapshot
    armed: bool | None = None  # as the vehicle reports it (None before its first telemetry)

    @property
    def speed_m_s(self) -> float:
        return math.hypot(self.velocity_enu_m_s[0], self.velocity_enu_m_s[1])

    @property
    def fuel_left(self) -> float:
        return self.fuel_capacity - self.fuel_used


@dataclass(frozen=True)
class ConvoyState:
    """The ground convoy: the centroid of its rovers, its route and its progress along it."""

    rover_ids: tuple[str, ...]
    position: EnuPoint  # centroid of the rovers that report
    velocity_enu_m_s: tuple[float, float]
    heading_rad: float
    route: tuple[EnuPoint, ...]  # the route the rovers drive now (after any re-plan)
    original_route: tuple[EnuPoint, ...]  # the operator's route before detours
    progress_m: float  # distance along ``route`` of the centroid's projection
    route_length_m: float
    cruise_speed_m_s: float
    holding: bool  # the operator asked it to hold
    arrived: bool  # reached the last waypoint
    taken_over: tuple[str, ...] = ()  # rovers whose mode was changed from outside (takeover)

    @property
    def speed_m_s(self) -> float:
        return math.hypot(*self.velocity_enu_m_s)


@dataclass(frozen=True)
class Threat:
    threat_id: str
    position: EnuPoint
    state: ThreatState
    source: str  # "operator" or "scenario"
    reported_at_s: float
    updated_at_s: float
    note: str | None = None
    assigned_uav_id: str | None = None
    persistent: bool | None = None  # the inspection's verdict, when known
    keep_out_radius_m: float = 0.0  # radius the route keeps away from, once persistent
    idempotency_key: str | None = None


@dataclass(frozen=True)
class UavCost:
    """One UAV's projected fuel in a dispatch decision (Eqs. (24) and (27))."""

    uav_id: str
    fuel_now: float  # f_i(t)
    time_to_clear_s: float  # T_i(t): to the threat, inspect, back to the convoy at Va
    time_to_rejoin_s: float  # S_i(t): back to the convoy at Va if not chosen
    projected_fuel_if_chosen: float  # f_i + Q(Va) T_i  (policy P)
    projected_max_fuel_if_chosen: float  # the inner max of P1 if this UAV is chosen
    can_reach_in_time: bool  # reaches the threat before the convoy does


@dataclass(frozen=True)
class Decision:
    decision_id: str
    time_s: float
    threat_id: str
    chosen_uav_id: str | None  # None: no UAV can inspect it in time
    policy: str  # "P" (Lemma 3.1) or "P1" (Eq. (24))
    costs: tuple[UavCost, ...]
    reason: str  # one sentence: why this UAV (or why none)


@dataclass(frozen=True)
class Event:
    seq: int  # 1, 2, ... in the order the station wrote them (0 before it is stored)
    time_s: float  # mission clock
    kind: EventKind
    message: str  # a sentence an operator can read
    data: dict[str, Any] = field(default_factory=dict)  # JSON-serialisable details


@dataclass(frozen=True)
class ProtectionSlot:
    uav_id: str
    phase_s: float  # this UAV's offset in the schedule (its entry / meeting time)
    reference: EnuPoint  # where its reference is now
    in_convoy_circle: bool  # this UAV is within r of the convoy now
    # the circle its reference is on now (static: its orbit; moving: the arc's turn); planes
    # fly it as a GUIDED loiter (gcs.station.plane_guidance)
    orbit_center: EnuPoint | None = None
    orbit_radius_m: float | None = None
    orbit_clockwise: bool | None = None


@dataclass(frozen=True)
class ProtectionStatus:
    mode: ProtectionMode
    team_needed: int  # the chapter's minimum N for the current mode (0 if none applies)
    team_present: int  # escorting UAVs in the schedule
    covered_now: bool  # some UAV is within r of the convoy's centroid
    period_s: float  # the schedule's period
    slots: tuple[ProtectionSlot, ...]
    camera_radius_m: float  # r
    turn_radius_m: float  # R


@dataclass(frozen=True)
class MissionSnapshot:
    """Everything an operator sees at one instant."""

    time_s: float
    phase: MissionPhase
    uavs: tuple[UavState, ...]
    convoy: ConvoyState
    threats: tuple[Threat, ...]
    protection: ProtectionStatus
    last_decision: Decision | None
    geofence: Geofence
    replans: int  # route re-plans, whatever caused them: the log's "route re-planned" events
