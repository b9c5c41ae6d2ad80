"""Plane guidance: how a fixed-wing (ArduPlane in GUIDED) flies every role of the mission.

A plane cannot stop, hover or turn tighter than ``R_min = v^2 / (g tan(bank limit))``, so it is
not given a moving point to sit on (the copters' position + velocity setpoints) but *circles*:
ArduPlane's own GUIDED loiter (DO_REPOSITION with a signed radius) and an airspeed
(DO_CHANGE_SPEED).  That is the choice measured against real ArduPlane (docs/fixed-wing.md):
a look-ahead point on the reference, re-sent every tick, makes ArduPlane fly straight at it and
circle it, and its L1 controller then cuts the chapter's arcs short; its loiter controller holds
a commanded circle to a few metres.

* **escorting, static** (Definition 2.2, Theorem 2.2): the plane's protection orbit itself,
  centre ``sqrt(R^2 - r^2)`` from the convoy, radius ``R``, in the orbit's direction;
* **escorting, moving** (Lemma 2.4, Theorem 2.5, Corollary 2.6): every turn of the weave is an
  arc of radius ``R`` in the ground frame; the plane circles the centre of the arc its reference
  is on and is handed the next circle at each switch (the direction alternates).  On top of the
  convoy (``V_G >= v``, no arcs) it is sent to a point ahead of the convoy at the convoy's speed;
* in both, the commanded radius is trimmed so that the *flown* radius is ``R``
  (:class:`RadiusTrim`), and the **time slot** is held by airspeed: the along-track distance to
  the reference on that circle, divided by :data:`SLOT_TIME_CONSTANT_S`, is added to ``v``,
  within the airframe's
  airspeed limits (:class:`PlaneEnvelope`), and only once the plane is on the circle;
* **dispatched**: at ``Va`` to the threat, then an inspection loiter over it (radius
  :func:`inspection_loiter_radius_m`: inside the inspection radius, never tighter than the
  plane can fly); **inspecting**: the same circle, still at ``Va``; **returning**: at ``Va``
  to where the convoy will be (the planner's intercept with the plane's turns,
  :func:`plane_rejoin_point`), circling it inside the camera radius,
  until it is over the convoy, then back into a slot of the re-phased protection as an escort.

Nothing here reads a clock or talks to a vehicle: :func:`plane_setpoint` turns the mission's
state into one :class:`~gcs.vehicles.base.LoiterSetpoint` (or a point to fly to).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gcs.geo import EnuPoint
from gcs.planner import plane_speed, plane_times
from gcs.planner.dubins import Turn
from gcs.planner.moving import MovingSchedule
from gcs.planner.plane_times import PlaneTiming
from gcs.planner.static import StaticSchedule
from gcs.station import plane_l1
from gcs.station.state import UavRole
from gcs.vehicles.base import FlightLimits, LoiterSetpoint, PositionVelocitySetpoint, Setpoint

if TYPE_CHECKING:
    from gcs.station.config import MissionConfig
    from gcs.station.mission import Mission, UavRecord

SLOT_TIME_CONSTANT_S = 8.0  # airspeed change per metre of slot error: 1 / this
ON_CIRCLE_FRAC = 0.3  # the slot is held by airspeed within this fraction of R of the circle
FORMED_RADIUS_FRAC = 0.03  # formed: on the circle to this fraction of R (issue 10: within 5 %)
SPEED_MARGIN_M_S = 1.5  # commanded airspeeds keep this far inside the airframe's limits
INSPECTION_LOITER_FRAC = 0.7  # the inspection circle's radius as a share of the inspection radius
REJOIN_LOITER_FRAC = 0.6  # a returning plane circles the convoy's point at this share of r
INSPECTION_CLOCKWISE = False  # the inspection circle is flown counter-clockwise
RADIUS_MARGIN = 1.15  # never a circle tighter than this times R_min at its speed
AHEAD_S = 10.0  # on top of the convoy: the point flown to is this far ahead
RADIUS_TRIM_TIME_S = 15.0
RADIUS_TRIM_MAX_FRAC = 0.2
REJOIN_REFRESH_S = 1.0  # a returning plane's aim is recomputed this often (13 ms each)
RADIUS_RESEND_M = 1.0  # a trimmed radius is rounded to this (fewer repositions)
# ArduPlane's airspeed response (TECS, measured on real SITL; sitl.physics_model.PlaneParams)
AIRSPEED_ACCEL_M_S2 = 0.7
AIRSPEED_TAU_S = 3.0
INSPECTION_MIN_COMMAND_M = 2.0  # ArduPlane reads DO_REPOSITION's radius only when positive


@dataclass(frozen=True)
class PlaneEnvelope:
    """The airspeeds guidance may command and the bank it may assume."""

    min_speed_m_s: float
    max_speed_m_s: float
    limits: FlightLimits | None

    @classmethod
    def of(cls, config: MissionConfig, limits: FlightLimits | None) -> PlaneEnvelope:
        """From the vehicles' own limits (the tightest over the fleet) when known; otherwise
        the scenario's speeds: down to 0.75 v, up to Va."""
        v, va = config.cruise_speed_m_s, config.dash_speed_m_s
        if limits is None:
            return cls(0.75 * v, va, None)
        lo = min(v, limits.min_airspeed_m_s + SPEED_MARGIN_M_S)
        hi = max(va, limits.max_airspeed_m_s - SPEED_MARGIN_M_S)
        hi = min(hi, limits.max_airspeed_m_s)
        return cls(max(lo, limits.min_airspeed_m_s), hi, limits)

    def clamp(self, speed_m_s: float) -> float:
        return min(self.max_speed_m_s, max(self.min_speed_m_s, speed_m_s))

    def min_radius_m(self, speed_m_s: float) -> float:
        if self.limits is None:
            return 0.0
        return RADIUS_MARGIN * self.limits.min_turn_radius_m(speed_m_s)


@dataclass(frozen=True)
class Circle:
    """A circle a plane flies: centre, radius and direction (counter-clockwise: a left turn)."""

    center_x_m: float
    center_y_m: float
    radius_m: float
    turn: Turn  # LEFT (counter-clockwise) or RIGHT

    def angle_of(self, x_m: float, y_m: float) -> float:
        return math.atan2(y_m - self.center_y_m, x_m - self.center_x_m)

    def along_track_m(self, ref_x_m: float, ref_y_m: float, x_m: float, y_m: float) -> float:
        """How far (arc length, m) the reference is ahead of the plane on this circle."""
        gap = math.remainder(self.angle_of(ref_x_m, ref_y_m) - self.angle_of(x_m, y_m),
                             2.0 * math.pi)
        return float(self.turn) * gap * self.radius_m


def arc_circle(x_m: float, y_m: float, heading_rad: float, radius_m: float, turn: Turn) -> Circle:
    """The circle of radius ``radius_m`` a vehicle at (x, y) heading ``heading_rad`` is on when
    it turns ``turn``: its centre is ``radius_m`` to the left (LEFT) or right of it."""
    s = float(turn)
    return Circle(x_m - s * radius_m * math.sin(heading_rad),
                  y_m + s * radius_m * math.cos(heading_rad), radius_m, turn)


def slot_speed_m_s(circle: Circle, ref: EnuPoint, here: EnuPoint, cruise_m_s: float,
                   envelope: PlaneEnvelope) -> float:
    """``v`` plus the along-track slot error over :data:`SLOT_TIME_CONSTANT_S`, within the
    envelope; plain ``v`` while the plane is not yet on the circle.  Far off its slot, the plane
    catches up or drops back, whichever takes less time with the envelope's airspeeds (the
    slot is a lap ahead as well as behind)."""
    if not on_circle(circle, here):
        return envelope.clamp(cruise_m_s)
    ahead_m = circle.along_track_m(ref.x_m, ref.y_m, here.x_m, here.y_m)
    lap_m = 2.0 * math.pi * circle.radius_m
    faster = max(envelope.max_speed_m_s - cruise_m_s, 1e-6)
    slower = max(cruise_m_s - envelope.min_speed_m_s, 1e-6)
    if ahead_m > 0 and (lap_m - ahead_m) / slower < ahead_m / faster:
        ahead_m -= lap_m
    elif ahead_m < 0 and (lap_m + ahead_m) / faster < -ahead_m / slower:
        ahead_m += lap_m
    return envelope.clamp(cruise_m_s + ahead_m / SLOT_TIME_CONSTANT_S)


def on_circle(circle: Circle, here: EnuPoint) -> bool:
    off_m = abs(math.hypot(here.x_m - circle.center_x_m, here.y_m - circle.center_y_m)
                - circle.radius_m)
    return off_m <= ON_CIRCLE_FRAC * circle.radius_m


CIRCLES = "circles"  # the chosen way: ArduPlane's loiter on the reference's circle
LOOK_AHEAD = "look-ahead"  # the measured alternative: a point LOOK_AHEAD_S ahead on it
LOOK_AHEAD_S = 3.0
MATCHED = "matched"  # a fresh static schedule's phase matched to the planes (plane_formation)
NEAREST = "nearest"  # the schedule started now, each slot to the nearest plane


@dataclass
class RadiusTrim:
    """How much larger or smaller than ``R`` a plane is told to circle so that it *flies* ``R``.

    ArduPlane's loiter flies a commanded radius scaled by EAS2TAS^2 (7 % larger at 700 m above
    sea level) plus its L1 controller's offset; the trim integrates the measured radius error
    (time constant :data:`RADIUS_TRIM_TIME_S`) while the plane is on the circle, bounded to
    :data:`RADIUS_TRIM_MAX_FRAC` of R."""

    trim_m: float = 0.0
    last_s: float | None = None

    def update(self, circle: Circle, here: EnuPoint, now_s: float) -> float:
        dt = 0.0 if self.last_s is None else min(max(now_s - self.last_s, 0.0), 1.0)
        self.last_s = now_s
        if on_circle(circle, here) and dt > 0:
            flown_m = math.hypot(here.x_m - circle.center_x_m, here.y_m - circle.center_y_m)
            bound = RADIUS_TRIM_MAX_FRAC * circle.radius_m
            self.trim_m += (circle.radius_m - flown_m) * dt / RADIUS_TRIM_TIME_S
            self.trim_m = min(bound, max(-bound, self.trim_m))
        return circle.radius_m + self.trim_m


def escort_circle(m: Mission, uav_id: str) -> tuple[Circle, EnuPoint] | None:
    """The circle the escort's reference is on now, and the reference point on it."""
    prot = m.protection
    ref = prot.reference(m, uav_id)
    schedule = prot.schedule
    if ref is None or schedule is None:
        return None
    k = prot.ids.index(uav_id)
    pos, _vel, heading = ref
    if isinstance(schedule, StaticSchedule):
        orbit = schedule.orbits[k]
        c = m.convoy.position
        return Circle(c.x_m + orbit.center_x_m, c.y_m + orbit.center_y_m, orbit.radius_m,
                      orbit.turn), pos
    if isinstance(schedule, MovingSchedule):
        turn = moving_turn(schedule, k, m.time_s)
        if turn is None:
            return None
        return arc_circle(pos.x_m, pos.y_m, heading, schedule.protection.turn_radius_m,
                          turn), pos
    return None


def formed_on_circle(m: Mission, uav_id: str, here: EnuPoint) -> bool:
    """A plane has formed only once it is on its reference's circle to
    :data:`FORMED_RADIUS_FRAC` of its radius: a plane matched to its slot
    (:mod:`gcs.station.plane_formation`) is within the formation tolerance of its reference
    while it is still converging onto the circle (6 m off a 120 m orbit, fast path)."""
    found = escort_circle(m, uav_id)
    if found is None:
        return True  # on top of the convoy: no circle
    circle = found[0]
    off_m = abs(math.hypot(here.x_m - circle.center_x_m, here.y_m - circle.center_y_m)
                - circle.radius_m)
    return off_m <= FORMED_RADIUS_FRAC * circle.radius_m


def moving_turn(schedule: MovingSchedule, k: int, t_s: float) -> Turn | None:
    """Which way UAV ``k``'s weave turns at ``t_s`` (None on top of the convoy: no turns)."""
    period = schedule.protection.meeting_period_s
    if period is None:
        return None
    elapsed = t_s - schedule.start_time_s - schedule.meeting_offsets_s[k]
    index = math.floor(elapsed / period)
    side = (1 if index % 2 == 0 else -1) * int(schedule.first_turn)
    return Turn.LEFT if side > 0 else Turn.RIGHT


def inspection_loiter_radius_m(config: MissionConfig, envelope: PlaneEnvelope,
                               speed_m_s: float) -> float:
    """A circle over the threat that stays inside the inspection radius (so the camera keeps
    the threat in view), but never tighter than the plane can fly at ``speed_m_s`` (its bank
    limit and, with an L1 controller, the smallest circle its loiter flies): the circle
    *flown* (:func:`inspection_command_radius_m` is the one to command for it)."""
    lim = envelope.limits
    l1_min = (0.0 if lim is None or lim.l1_period_s is None
              else RADIUS_MARGIN * plane_l1.min_flown_radius_m(speed_m_s, lim.l1_period_s))
    return max(INSPECTION_LOITER_FRAC * config.inspection_radius_m,
               envelope.min_radius_m(speed_m_s), l1_min)


def inspection_command_radius_m(config: MissionConfig, envelope: PlaneEnvelope,
                                speed_m_s: float, alt_m: float) -> float:
    """The radius to command for the inspection circle: with an L1 controller (ArduPlane)
    the one its loiter flies as :func:`inspection_loiter_radius_m` at ``alt_m`` above home
    (the closed form of :mod:`gcs.station.plane_l1`: about 25 m for 49 m at 22 m/s, 684 m
    above sea level); the circle itself for a plane that flies what it is told."""
    flown = inspection_loiter_radius_m(config, envelope, speed_m_s)
    lim = envelope.limits
    if lim is None or lim.l1_period_s is None:
        return flown
    cmd = plane_l1.command_radius_m(flown, speed_m_s, config.home_alt_amsl_m + alt_m,
                                    lim.l1_period_s)
    return flown if cmd is None else max(cmd, INSPECTION_MIN_COMMAND_M)


def dispatch_timing(config: MissionConfig, limits: FlightLimits | None) -> PlaneTiming:
    """What a plane flies on a dispatch, for the planner's ``T_i`` / ``S_j``
    (:mod:`gcs.planner.plane_times`): its tightest turn at ``Va`` from its own limits (the
    larger of ``R_min`` at its bank limit and its L1 controller's turn as flown,
    :func:`gcs.station.plane_l1.capture_turn_radius_m`; 0 when it reports none), the
    inspection radius and loiter circle flown by :func:`plane_setpoint`, the camera radius
    within which it is back over the convoy, and the distance an escort at ``v`` loses
    speeding up to ``Va`` (:mod:`gcs.planner.plane_speed`)."""
    envelope = PlaneEnvelope.of(config, limits)
    speed = envelope.clamp(config.dash_speed_m_s)
    return PlaneTiming(
        turn_radius_m=0.0 if limits is None else plane_l1.capture_turn_radius_m(limits, speed),
        inspection_radius_m=config.inspection_radius_m,
        loiter_radius_m=inspection_loiter_radius_m(config, envelope, speed),
        loiter_clockwise=INSPECTION_CLOCKWISE,
        capture_radius_m=config.camera_radius_m,
        speed_up_lost_m=plane_speed.speed_up_lost_m(
            min(config.cruise_speed_m_s, speed), speed, AIRSPEED_ACCEL_M_S2, AIRSPEED_TAU_S),
    )


def plane_setpoint(m: Mission, uav: UavRecord, envelope: PlaneEnvelope) -> Setpoint | None:
    """One setpoint for a plane in its current role (None: nothing to fly now)."""
    cfg = m.config
    tel = uav.tel
    if tel is None:
        return None
    alt = uav.layer_alt_m
    threat = m.threats.get(uav.threat_id) if uav.threat_id else None
    if uav.role == UavRole.ESCORTING:
        found = escort_circle(m, uav.uav_id)
        if found is None:
            return _on_top(m, alt, envelope)
        circle, ref = found
        speed = slot_speed_m_s(circle, ref, tel.position, cfg.cruise_speed_m_s, envelope)
        if m.plane.escort == LOOK_AHEAD:
            return _look_ahead(m, uav.uav_id, alt, speed)
        trim = m.plane.trims.setdefault(uav.uav_id, RadiusTrim())
        radius = trim.update(circle, tel.position, m.time_s)
        radius = max(RADIUS_RESEND_M * round(radius / RADIUS_RESEND_M),
                     envelope.min_radius_m(speed))
        return LoiterSetpoint(EnuPoint(circle.center_x_m, circle.center_y_m, alt), radius,
                              circle.turn == Turn.RIGHT, speed)
    if uav.role in (UavRole.DISPATCHED, UavRole.INSPECTING) and threat is not None:
        # at Va also while it inspects: it leaves at Va (no slowing down and speeding up again)
        speed = envelope.clamp(cfg.dash_speed_m_s)
        radius = inspection_command_radius_m(cfg, envelope, speed, alt)
        p = threat.position
        return LoiterSetpoint(EnuPoint(p.x_m, p.y_m, alt), radius, INSPECTION_CLOCKWISE, speed)
    if uav.role == UavRole.RETURNING:
        aim = plane_rejoin_point(m, uav)
        speed = envelope.clamp(cfg.dash_speed_m_s)
        # a circle inside the camera radius, so that circling the convoy's point it is over the
        # convoy (and an escort again) at once; never tighter than it can fly at Va
        radius = max(REJOIN_LOITER_FRAC * cfg.camera_radius_m, envelope.min_radius_m(speed))
        return LoiterSetpoint(EnuPoint(aim.x_m, aim.y_m, alt), radius, False, speed)
    return None


def plane_rejoin_point(m: Mission, uav: UavRecord) -> EnuPoint:
    """Where a returning plane aims: the convoy's position when the plane, with its turns, is
    first within the camera radius of it (the planner's intercept,
    :func:`gcs.planner.plane_times.intercept_times_s`, the one its ``T_i`` and ``S_j`` count),
    recomputed every :data:`REJOIN_REFRESH_S`; the convoy itself when it is not driving."""
    assert uav.tel is not None
    route = m.convoy.planner
    if route is None or not m.convoy.driving:
        return m.convoy.position
    cached = m.plane.rejoin_aims.get(uav.uav_id)
    if cached is not None and 0.0 <= m.time_s - cached[0] < REJOIN_REFRESH_S:
        return cached[1]
    cfg = m.config
    timing = dispatch_timing(cfg, m.plane.limits)
    p = uav.tel.position
    arc = min(max(m.convoy.progress_m, 0.0), route.length_m)
    t = plane_times.intercept_times_s(route, p.x_m, p.y_m, uav.tel.heading_rad, arc,
                                      cfg.convoy_speed_m_s, cfg.dash_speed_m_s,
                                      timing.turn_radius_m, timing.capture_radius_m)
    x, y = route.convoy_position(arc, cfg.convoy_speed_m_s, float(t[0]))
    aim = EnuPoint(float(x), float(y))
    m.plane.rejoin_aims[uav.uav_id] = (m.time_s, aim)
    return aim


def _on_top(m: Mission, alt_m: float, envelope: PlaneEnvelope) -> Setpoint:
    """V_G >= v: no weave; fly to a point ahead of the convoy at the convoy's speed."""
    c = m.convoy.position
    vx, vy = m.convoy.velocity
    speed = envelope.clamp(max(math.hypot(vx, vy), m.config.cruise_speed_m_s))
    phi = m.convoy.heading_rad
    ahead = speed * AHEAD_S
    point = EnuPoint(c.x_m + ahead * math.cos(phi), c.y_m + ahead * math.sin(phi), alt_m)
    return PositionVelocitySetpoint(point, (speed * math.cos(phi), speed * math.sin(phi), 0.0))


@dataclass
class PlaneState:
    """What plane guidance keeps between ticks (on ``Mission.plane``)."""

    limits: FlightLimits | None = None  # the fleet's tightest (gcs.station.plane_limits)
    trims: dict[str, RadiusTrim] = field(default_factory=dict)
    rejoin_aims: dict[str, tuple[float, EnuPoint]] = field(default_factory=dict)  # (when, aim)
    escort: str = CIRCLES  # or LOOK_AHEAD (bench_plane measures both on real ArduPlane)
    # a fresh static schedule: started to match where the planes are (plane_formation), or
    # NEAREST (each slot to the nearest plane, as copters; bench_plane's baseline)
    formation: str = MATCHED


def _look_ahead(m: Mission, uav_id: str, alt_m: float, speed_m_s: float) -> Setpoint:
    """The alternative to the circles: a reposition to the reference :data:`LOOK_AHEAD_S`
    ahead, re-sent as it moves (ArduPlane flies straight at it), at the slot's airspeed."""
    prot = m.protection
    schedule = prot.schedule
    assert schedule is not None
    k = prot.ids.index(uav_id)
    c = m.convoy.position
    vx, vy = m.convoy.velocity
    t = m.time_s + LOOK_AHEAD_S
    if isinstance(schedule, MovingSchedule):
        phi = m.convoy.heading_rad
        vg = max(0.0, vx * math.cos(phi) + vy * math.sin(phi))
        refs = schedule.reference(t, c.x_m + vx * LOOK_AHEAD_S, c.y_m + vy * LOOK_AHEAD_S,
                                  convoy_heading_rad=phi, convoy_speed_m_s=vg)
    else:
        refs = schedule.reference(t, c.x_m, c.y_m)
    point = EnuPoint(float(refs.x_m[k]), float(refs.y_m[k]), alt_m)
    h = float(refs.heading_rad[k])
    return PositionVelocitySetpoint(
        point, (speed_m_s * math.cos(h), speed_m_s * math.sin(h), 0.0), h)
