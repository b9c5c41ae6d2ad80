"""Guidance: each UAV's reference turned into one setpoint per control tick.

* escorting: the protection schedule's reference (position + velocity feed-forward + heading),
  so a copter flies the Dubins arcs at speed ``v`` and radius ``R``;
* dispatched / returning: straight at ``Va`` toward the threat / the convoy's intercept point
  (velocity command with the position on the UAV itself, then a position hold near the end so
  the vehicle brakes onto the point);
* inspecting: hold over the threat.

Every setpoint is at the UAV's own altitude layer and clamped into the geofence; when the point
where the vehicle would stop (braking from the setpoint's velocity) is outside, the UAV holds
where it is instead, so the vehicle too stays inside.  A clamp is reported
(``geofence-clamped``, at most once per UAV per ten seconds).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from gcs.geo import EnuPoint
from gcs.planner.route import intercept_times_s
from gcs.station import plane_guidance
from gcs.station.actions import Follow
from gcs.station.state import EventKind, ProtectionMode, UavRole
from gcs.vehicles.base import LoiterSetpoint, PositionVelocitySetpoint, VehicleKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission, UavRecord

BRAKE_ACCEL_M_S2 = 2.0  # planned braking for the approach to a point
# A copter's braking builds up at a limited jerk (ArduCopter 4.7 SITL: ~2.5 m/s^3, measured by
# bench.bench_copter_tracking): until it reaches BRAKE_ACCEL it keeps almost its speed.
BRAKE_JERK_M_S3 = 2.5
CARROT_STALE_S = 1.0  # a dash carrot not moved for this long starts again at the UAV
CARROT_SLACK_M = 6.0  # ... as does one this much further from the UAV than its lead
CLAMP_WARN_EVERY_S = 10.0


def team_tracking(m: Mission) -> bool:
    """All escorts within the formation tolerance of their references (and planes on their
    circle, :func:`plane_guidance.formed_on_circle`)."""
    tol = m.config.formation_tolerance_m
    planes = m.config.uav_kind == VehicleKind.PLANE
    for uav in m.escorts():
        ref = m.protection.reference(m, uav.uav_id)
        if ref is None or uav.tel is None or uav.tel.position.distance_xy_m(ref[0]) > tol:
            return False
        if planes and not plane_guidance.formed_on_circle(m, uav.uav_id, uav.tel.position):
            return False
    return True


def dash_setpoint(uav: UavRecord, target: EnuPoint, speed_m_s: float,
                  now_s: float | None = None) -> PositionVelocitySetpoint:
    """Straight at ``speed_m_s`` toward ``target``: the position is a carrot that moves along
    the line at exactly that speed (re-aimed at the target every tick), the velocity its
    feed-forward.  The vehicle's mean speed is then the carrot's, whatever the age of its
    telemetry (a position taken from telemetry each tick made a vehicle's speed depend on it:
    9.5 m/s on the fast path, 8.6 m/s flown at 10x, for Va = 9)."""
    assert uav.tel is not None
    pos = uav.tel.position
    dx, dy = target.x_m - pos.x_m, target.y_m - pos.y_m
    dist = math.hypot(dx, dy)
    aim = EnuPoint(target.x_m, target.y_m, uav.layer_alt_m)
    brake_m = speed_m_s * speed_m_s / (2.0 * BRAKE_ACCEL_M_S2) + 2.0
    if dist <= brake_m:
        uav.dash_carrot = None
        heading = math.atan2(dy, dx) if dist > 0.5 else None
        return PositionVelocitySetpoint(aim, (0.0, 0.0, 0.0), heading)
    carrot = uav.dash_carrot
    lead_m = speed_m_s * 0.1
    if now_s is None or carrot is None or not 0.0 <= now_s - carrot[2] <= CARROT_STALE_S or (
        math.hypot(carrot[0] - pos.x_m, carrot[1] - pos.y_m) > lead_m + CARROT_SLACK_M
    ):
        cx, cy = pos.x_m + dx / dist * lead_m, pos.y_m + dy / dist * lead_m
    else:
        ex, ey = target.x_m - carrot[0], target.y_m - carrot[1]
        edist = max(math.hypot(ex, ey), 1e-9)
        step = min(speed_m_s * (now_s - carrot[2]), edist)
        cx, cy = carrot[0] + ex / edist * step, carrot[1] + ey / edist * step
    if now_s is not None:
        uav.dash_carrot = (cx, cy, now_s)
    ux, uy = target.x_m - cx, target.y_m - cy
    un = max(math.hypot(ux, uy), 1e-9)
    ux, uy = ux / un, uy / un
    return PositionVelocitySetpoint(EnuPoint(cx, cy, uav.layer_alt_m),
                                    (ux * speed_m_s, uy * speed_m_s, 0.0), math.atan2(uy, ux))


def rejoin_point(m: Mission, uav: UavRecord) -> EnuPoint:
    """Where the convoy will be when a UAV flying at Va meets it (the planner's intercept)."""
    assert uav.tel is not None
    route = m.convoy.planner
    if route is None or not m.convoy.driving:
        return m.convoy.position
    p = uav.tel.position
    t = intercept_times_s(route, [[p.x_m, p.y_m]], m.convoy.progress_m,
                          m.config.convoy_speed_m_s, m.config.dash_speed_m_s)
    x, y = route.convoy_position(m.convoy.progress_m, m.config.convoy_speed_m_s, float(t[0]))
    return EnuPoint(float(x), float(y))


def setpoint_for(m: Mission, uav: UavRecord) -> PositionVelocitySetpoint | None:
    cfg = m.config
    threat = m.threats.get(uav.threat_id) if uav.threat_id else None
    if uav.role == UavRole.ESCORTING:
        ref = m.protection.reference(m, uav.uav_id)
        if ref is None:
            return None
        # On a static protection orbit the arc's centripetal acceleration is fed forward: real
        # ArduCopter then flies 0.43 m outside the 30 m orbit instead of 1.11 m (the orbit's
        # radius R is what the team's coverage rests on).  On the moving convoy's alternating
        # arcs it is not: flown on real ArduCopter it left figure14's coverage where it was
        # (0.638 / 0.648 against 0.638-0.661 without), so there is nothing to gain (session 5).
        accel = (m.protection.reference_accel(m, uav.uav_id)
                 if m.protection.mode == ProtectionMode.STATIC else (0.0, 0.0, 0.0))
        return PositionVelocitySetpoint(ref[0], ref[1], ref[2], accel)
    if uav.role == UavRole.DISPATCHED and threat is not None:
        return dash_setpoint(uav, threat.position, cfg.dash_speed_m_s, m.time_s)
    if uav.role == UavRole.INSPECTING and threat is not None:
        p = threat.position
        return PositionVelocitySetpoint(EnuPoint(p.x_m, p.y_m, uav.layer_alt_m))
    if uav.role == UavRole.RETURNING:
        return dash_setpoint(uav, rejoin_point(m, uav), cfg.dash_speed_m_s, m.time_s)
    return None


def send_setpoints(m: Mission) -> None:
    if m.config.uav_kind == VehicleKind.PLANE:
        _send_plane_setpoints(m)
        return
    fence = m.config.geofence
    for uav in m.uavs.values():
        if uav.tel is None or not uav.link_ok or not uav.tel.in_air:
            continue
        sp = setpoint_for(m, uav)
        if sp is None:
            continue
        clamped = fence.clamp(sp.position)
        vx, vy, _vz = sp.velocity_enu_m_s
        speed = math.hypot(vx, vy)
        # where it would stop if it braked now: the jerk-limited build-up, then the braking
        lead_s = speed / (2.0 * BRAKE_ACCEL_M_S2) + BRAKE_ACCEL_M_S2 / BRAKE_JERK_M_S3
        stop = EnuPoint(sp.position.x_m + vx * lead_s, sp.position.y_m + vy * lead_s)
        braking = not fence.contains(stop) and fence.contains(sp.position)
        if braking:
            # brake now so the vehicle itself stays inside, not just its setpoint
            clamped = fence.clamp(EnuPoint(uav.tel.position.x_m, uav.tel.position.y_m,
                                           sp.position.z_m))
        if clamped.distance_xy_m(sp.position) > 1e-6 or abs(clamped.z_m - sp.position.z_m) > 1e-6:
            last = m._clamp_warned.get(uav.uav_id, -math.inf)
            if m.time_s - last >= CLAMP_WARN_EVERY_S:
                m._clamp_warned[uav.uav_id] = m.time_s
                m.emit(EventKind.GEOFENCE_CLAMPED,
                       f"{uav.uav_id} would have overshot the geofence at its speed: it was "
                       "stopped inside" if braking else
                       f"{uav.uav_id}'s setpoint was outside the geofence and was pulled inside",
                       uav_id=uav.uav_id, x_m=sp.position.x_m, y_m=sp.position.y_m,
                       braking=braking)
            sp = PositionVelocitySetpoint(clamped, (0.0, 0.0, 0.0), sp.heading_rad)
        m.command(Follow(uav.uav_id, sp))


def _send_plane_setpoints(m: Mission) -> None:
    """Planes (:mod:`gcs.station.plane_guidance`): a circle or a point per role; a circle's
    centre (or the point) is pulled into the geofence."""
    fence = m.config.geofence
    envelope = plane_guidance.PlaneEnvelope.of(m.config, m.plane.limits)
    for uav in m.uavs.values():
        if uav.tel is None or not uav.link_ok or not uav.tel.in_air:
            continue
        sp = plane_guidance.plane_setpoint(m, uav, envelope)
        if sp is None:
            continue
        where = sp.center if isinstance(sp, LoiterSetpoint) else sp.position
        clamped = fence.clamp(where)
        if clamped.distance_xy_m(where) > 1e-6 or abs(clamped.z_m - where.z_m) > 1e-6:
            last = m._clamp_warned.get(uav.uav_id, -math.inf)
            if m.time_s - last >= CLAMP_WARN_EVERY_S:
                m._clamp_warned[uav.uav_id] = m.time_s
                m.emit(EventKind.GEOFENCE_CLAMPED,
                       f"{uav.uav_id}'s setpoint was outside the geofence and was pulled inside",
                       uav_id=uav.uav_id, x_m=where.x_m, y_m=where.y_m)
            if isinstance(sp, LoiterSetpoint):
                sp = LoiterSetpoint(clamped, sp.radius_m, sp.clockwise, sp.speed_m_s)
            else:
                sp = PositionVelocitySetpoint(clamped, sp.velocity_enu_m_s, sp.heading_rad)
        m.command(Follow(uav.uav_id, sp))
