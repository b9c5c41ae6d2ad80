"""What the operator's dashboard needs beyond the station's snapshot, derived at the API's edge.

Read-only: nothing here changes the station.  :class:`StationFacts` holds the mission's fixed
numbers (detection range D, dash speed Va, fuel reserve, inspection time) and an id of this
station run (a restarted station has a new one: the page resets); :class:`CoverageWindow` keeps
whether the convoy was covered at each control-loop tick of the last minutes (fed by the
bridge on the station's thread, read on the API's); :func:`uav_task` and :func:`threat_wait`
put a UAV's task with its ETA and the reason a threat waits into plain fields.
"""

from __future__ import annotations

import math
import threading
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gcs.geo import EnuPoint
from gcs.planner import plane_speed, plane_times
from gcs.planner.plane_times import PlaneTiming
from gcs.planner.route import Route
from gcs.station.config import MissionConfig
from gcs.station.state import MissionPhase, MissionSnapshot, Threat, ThreatState, UavRole, UavState
from gcs.vehicles.base import VehicleKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission

COVERAGE_WINDOW_S = 60.0
_COUNTED_PHASES = frozenset({MissionPhase.ESCORTING, MissionPhase.HOLDING})


def new_mission_id() -> str:
    return uuid.uuid4().hex[:12]


@dataclass(frozen=True)
class StationFacts:
    """The numbers of the running mission the page shows (from its :class:`MissionConfig`)."""

    mission_id: str = field(default_factory=new_mission_id)
    detection_range_m: float = 300.0  # D
    dash_speed_m_s: float = 15.0  # Va
    fuel_reserve_frac: float = 0.2
    inspection_time_s: float = 10.0
    uav_kind: str = "copter"
    # planes: what they fly on a dispatch, now (their limits are read after take-off is asked)
    plane_timing: Callable[[], PlaneTiming | None] | None = None

    @classmethod
    def of(cls, cfg: MissionConfig | None,
           plane_timing: Callable[[], PlaneTiming | None] | None = None) -> StationFacts:
        if cfg is None:
            return cls()
        return cls(detection_range_m=cfg.detection_range_m, dash_speed_m_s=cfg.dash_speed_m_s,
                   fuel_reserve_frac=cfg.fuel_reserve_frac,
                   inspection_time_s=cfg.inspection_time_s, uav_kind=cfg.uav_kind.value,
                   plane_timing=plane_timing)

    @classmethod
    def of_mission(cls, mission: Mission) -> StationFacts:
        """From the mission's config; planes' dispatch timing read from the mission when asked
        (their limits are read from the vehicles after the station starts)."""
        cfg = getattr(mission, "config", None)
        if cfg is None or cfg.uav_kind != VehicleKind.PLANE:
            return cls.of(cfg)
        from gcs.station.plane_guidance import dispatch_timing

        return cls.of(cfg, lambda: dispatch_timing(cfg, mission.plane.limits))


class CoverageWindow:
    """Ticks of the last ``keep_s`` seconds (mission clock) with whether the convoy was covered;
    only ticks of a formed team escorting or holding the convoy count."""

    def __init__(self, keep_s: float = 2 * COVERAGE_WINDOW_S) -> None:
        self.keep_s = keep_s
        self._ticks: deque[tuple[float, bool]] = deque()
        self._lock = threading.Lock()

    def record(self, snap: MissionSnapshot) -> None:
        """(station thread) One tick's snapshot."""
        if snap.phase not in _COUNTED_PHASES or snap.convoy.arrived:
            return
        with self._lock:
            self._ticks.append((snap.time_s, snap.protection.covered_now))
            while self._ticks and self._ticks[0][0] < snap.time_s - self.keep_s:
                self._ticks.popleft()

    def fraction(self, now_s: float, window_s: float = COVERAGE_WINDOW_S) -> float | None:
        """Share of the counted ticks in ``[now_s - window_s, now_s]`` with the convoy covered;
        None when there is none (no team escorting in that time)."""
        with self._lock:
            flags = [c for t, c in self._ticks if now_s - window_s <= t <= now_s]
        return sum(flags) / len(flags) if flags else None


def _eta(distance_m: float, speed_m_s: float) -> float | None:
    return round(distance_m / speed_m_s, 1) if speed_m_s > 0 else None


def _plane_eta(u: UavState, snap: MissionSnapshot, va: float, timing: PlaneTiming,
               threat: Threat | None, route: Route | None) -> float | None:
    """A plane's ETA with its turns (:mod:`gcs.planner.plane_times`): to where its inspection
    starts, or until it is back over the convoy (the convoy driving on along ``route``)."""
    p, h = u.position, u.heading_rad
    if threat is not None:
        from gcs.station.plane_guidance import AIRSPEED_ACCEL_M_S2, AIRSPEED_TAU_S

        go = plane_times.outbound([[p.x_m, p.y_m]], [h],
                                  (threat.position.x_m, threat.position.y_m), timing)
        # still speeding up to Va: the distance that ramp loses (gcs.planner.plane_speed)
        lost = plane_speed.speed_up_lost_m(min(u.speed_m_s, va), va, AIRSPEED_ACCEL_M_S2,
                                           AIRSPEED_TAU_S)
        return round((float(go.length_m[0]) + lost) / va, 1)
    c = snap.convoy
    vg = c.cruise_speed_m_s
    if route is not None and not (c.holding or c.arrived) and 0.0 < vg < va:
        t = plane_times.intercept_times_s(route, p.x_m, p.y_m, h, c.progress_m, vg, va,
                                          timing.turn_radius_m, timing.capture_radius_m)
        return round(float(t[0]), 1)
    back = plane_times.to_disc(p.x_m, p.y_m, h, c.position.x_m, c.position.y_m,
                               timing.capture_radius_m, timing.turn_radius_m)
    return round(float(back.length_m) / va, 1)


def uav_task(u: UavState, snap: MissionSnapshot, facts: StationFacts,
             route: Route | None = None) -> tuple[str, str | None, float | None]:
    """``(task, target, eta_s)``: what the UAV does now in a few words, toward what (a threat
    id, "convoy" or "home"), and the seconds until it gets there (at Va for dashes, a plane's
    with its turns; the inspection's time left while inspecting), or None."""
    t = None
    if u.assigned_threat_id:
        t = next((x for x in snap.threats if x.threat_id == u.assigned_threat_id), None)
    timing = facts.plane_timing() if facts.plane_timing is not None else None
    va = facts.dash_speed_m_s
    if u.role == UavRole.DISPATCHED and t is not None:
        return (f"to threat {t.threat_id}", t.threat_id,
                _eta(u.position.distance_xy_m(t.position), va) if timing is None or va <= 0
                else _plane_eta(u, snap, va, timing, t, route))
    if u.role == UavRole.INSPECTING and t is not None:
        left = max(0.0, t.updated_at_s + facts.inspection_time_s - snap.time_s)
        return (f"inspecting {t.threat_id}", t.threat_id, round(left, 1))
    if u.role == UavRole.RETURNING:
        return ("back to the convoy", "convoy",
                _eta(u.position.distance_xy_m(snap.convoy.position), va)
                if timing is None or va <= 0 else _plane_eta(u, snap, va, timing, None, route))
    if u.role == UavRole.ESCORTING:
        return ("escorting the convoy", "convoy", None)
    if u.role == UavRole.LAUNCHING:
        return (f"climbing to {u.altitude_layer_m:.0f} m", None, None)
    if u.role == UavRole.RETURNING_TO_LAUNCH:
        return ("returning to launch", "home", None)
    if u.role == UavRole.LOST:
        return ("no link: out of the mission", None, None)
    return ("on the ground", None, None)


class RouteCache:
    """The planner's polyline of the convoy's route, rebuilt only when the route changes."""

    def __init__(self) -> None:
        self._key: tuple[EnuPoint, ...] | None = None
        self._route: Route | None = None

    def get(self, points: tuple[EnuPoint, ...]) -> Route | None:
        if points != self._key:
            self._key = points
            self._route = (Route.from_waypoints([[p.x_m, p.y_m] for p in points])
                           if len(points) >= 2 else None)
        return self._route


def distances_ahead_m(threats: list[Threat], snap: MissionSnapshot, route: Route | None
                      ) -> list[float | None]:
    """How far ahead of the convoy along its route each threat is (one vectorised projection);
    None behind it or without a route."""
    if route is None or not threats:
        return [None] * len(threats)
    arc, _off = route.project([[t.position.x_m, t.position.y_m] for t in threats])
    out: list[float | None] = []
    for a in arc.tolist():
        d = a - snap.convoy.progress_m
        out.append(round(d, 1) if d >= 0.0 and math.isfinite(d) else None)
    return out


def busy_threats(snap: MissionSnapshot) -> set[str]:
    """Threats a UAV is flying to or over now."""
    return {u.assigned_threat_id for u in snap.uavs if u.assigned_threat_id}


def threat_wait(t: Threat, snap: MissionSnapshot, facts: StationFacts, ahead: float | None,
                busy: set[str]) -> tuple[bool, str | None]:
    """``(awaiting_verdict, waiting_reason)`` of a threat ``ahead`` metres ahead of the convoy
    (:func:`distances_ahead_m`): whether the station waits for the operator's verdict on it
    (inspected, no UAV over it any more: not in ``busy``), and why an open threat waits, in
    the operator's words (None when it does not wait)."""
    awaiting = t.state == ThreatState.INSPECTING and t.threat_id not in busy
    d = facts.detection_range_m
    reason: str | None = None
    if awaiting:
        who = f" by {t.assigned_uav_id}" if t.assigned_uav_id else ""
        reason = f"inspected{who}: the station waits for your verdict (cleared or persistent)"
    elif t.state == ThreatState.REPORTED:
        if ahead is None:
            reason = f"not ahead of the convoy on its route (D = {d:.0f} m)"
        elif ahead > d:
            reason = f"beyond the detection range: {ahead:.0f} m ahead, D = {d:.0f} m"
        elif snap.phase in (MissionPhase.IDLE, MissionPhase.LAUNCHING):
            reason = "the team has not formed yet"
        else:
            reason = f"{ahead:.0f} m ahead, within D = {d:.0f} m: detected at the next tick"
    elif t.state == ThreatState.DETECTED:
        if snap.phase in (MissionPhase.IDLE, MissionPhase.LAUNCHING):
            reason = "the team has not formed yet: dispatched once it has"
        else:
            last = snap.last_decision
            why = last.reason if last is not None and last.threat_id == t.threat_id else None
            reason = f"waiting for a free UAV{': ' + why if why else ''}"
    return awaiting, reason
