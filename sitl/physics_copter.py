"""Multirotor physics: a velocity-controlled point mass with ArduCopter's limits.

Each step turns the target into a desired velocity (square-root position controllers, like
ArduPilot's AC_PosControl), then moves the velocity toward it at no more than the horizontal
and vertical acceleration limits.  The desired velocity is limited to ``max_speed_m_s``
horizontally and to ``[-descent_m_s, climb_m_s]`` vertically, so the flown velocity is too
(it moves along a straight segment toward the desired one).  Attitude is derived from the
acceleration (pitch forward to accelerate, roll into a turn).
"""

from __future__ import annotations

import math

from sitl.physics_control import (
    clamp,
    sqrt_controller,
    sqrt_controller_rate,
    wrap_pi,
)
from sitl.physics_model import (
    GRAVITY_M_S2,
    CopterParams,
    GoTo,
    Idle,
    Land,
    Loiter,
    PosVelTarget,
    State,
    Takeoff,
    Target,
    VelocityTarget,
)

TERMINAL_FALL_M_S = 15.0  # motors off (Idle) in the air
FACE_TRAVEL_MIN_SPEED_M_S = 1.0  # below this the copter keeps its heading
LOITER_ACCEL_SHARE = 0.8  # loiter speed keeps the centripetal acceleration below this share
# Real ArduCopter 4.7 SITL flies 10.3 m/s while it catches up a position + velocity target with
# WPNAV_SPEED = 10 m/s (bench.bench_copter_tracking, three runs): its speed limit, as flown.
CATCH_UP_SPEED_FACTOR = 1.03


def copter_power_w(p: CopterParams, speed_h_m_s: float, vu_m_s: float, on_ground: bool) -> float:
    if on_ground:
        return p.base_power_w
    climb = p.mass_kg * GRAVITY_M_S2 * vu_m_s / p.propulsive_efficiency if vu_m_s > 0.0 else 0.0
    return p.base_power_w + p.hover_power_w + p.speed2_power_w_s2_m2 * speed_h_m_s**2 + climb


def _to_point(p: CopterParams, dx: float, dy: float, speed_limit: float, dt_s: float
              ) -> tuple[float, float]:
    """Horizontal velocity toward a point (dx, dy) away: square-root braking profile."""
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return 0.0, 0.0
    speed = sqrt_controller(dist, p.pos_gain_1_s, p.max_accel_m_s2, dt_s)
    speed = min(speed, speed_limit)
    return speed * dx / dist, speed * dy / dist


def _straight_to(p: CopterParams, s: State, t: GoTo, dt_s: float) -> tuple[float, float, float]:
    """Velocity along the straight 3-D line to the point (like AC_WPNav): the speed and the
    braking acceleration are those the line allows in both axes."""
    dx, dy, dz = t.x_m - s.x_m, t.y_m - s.y_m, t.alt_m - s.alt_m
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist < 1e-9:
        return 0.0, 0.0, 0.0
    share_h = math.hypot(dx, dy) / dist
    share_z = abs(dz) / dist
    limit_h = p.max_speed_m_s if t.speed_m_s is None else min(t.speed_m_s, p.max_speed_m_s)
    limit_z = p.climb_m_s if dz > 0.0 else p.descent_m_s
    speed_limit = accel = math.inf
    if share_h > 1e-9:
        speed_limit, accel = limit_h / share_h, p.max_accel_m_s2 / share_h
    if share_z > 1e-9:
        speed_limit = min(speed_limit, limit_z / share_z)
        accel = min(accel, p.accel_z_m_s2 / share_z)
    speed = min(sqrt_controller(dist, p.pos_gain_1_s, accel, dt_s), speed_limit)
    return speed * dx / dist, speed * dy / dist, speed * dz / dist


def _loiter_velocity(p: CopterParams, s: State, t: Loiter, dt_s: float) -> tuple[float, float]:
    rx = s.x_m - t.cx_m
    ry = s.y_m - t.cy_m
    dist = math.hypot(rx, ry)
    if t.radius_m < 1.0 or dist < 1e-6:
        return _to_point(p, -rx, -ry, p.max_speed_m_s, dt_s)
    ux, uy = rx / dist, ry / dist
    speed = min(p.max_speed_m_s, math.sqrt(LOITER_ACCEL_SHARE * p.max_accel_m_s2 * t.radius_m))
    if t.speed_m_s is not None:
        speed = min(speed, t.speed_m_s)
    sign = -1.0 if t.clockwise else 1.0
    radial = sqrt_controller(t.radius_m - dist, p.pos_gain_1_s, p.max_accel_m_s2, dt_s)
    vx = sign * speed * -uy + radial * ux
    vy = sign * speed * ux + radial * uy
    mag = math.hypot(vx, vy)
    if mag > p.max_speed_m_s:
        vx, vy = vx * p.max_speed_m_s / mag, vy * p.max_speed_m_s / mag
    return vx, vy


def _accel_now(s: State) -> tuple[float, float]:
    """The horizontal acceleration the copter's lean gives it (east, north), from its attitude
    (the inverse of the attitude this module derives from the acceleration)."""
    if s.on_ground:
        return 0.0, 0.0
    fwd, right = -GRAVITY_M_S2 * math.tan(s.pitch_rad), GRAVITY_M_S2 * math.tan(s.roll_rad)
    ch, sh = math.cos(s.heading_rad), math.sin(s.heading_rad)
    return ch * fwd + sh * right, sh * fwd - ch * right


def _shaped_accel(p: CopterParams, s: State, t: PosVelTarget, dt_s: float
                  ) -> tuple[float, float]:
    """Horizontal acceleration toward a position + velocity target, shaped as ArduCopter's
    position controller shapes it: a square-root correction of the position error (with the
    damping bias of its rate) on top of the velocity feed-forward, the total speed limited, an
    acceleration demand from the velocity error, both at gain jerk / accel, limited to the
    acceleration limit, and its change jerk-limited.  Fitted to real ArduCopter 4.7 SITL by
    bench.bench_copter_tracking (the same setpoints replayed: a circle, a dash, a corner)."""
    accel_max = p.max_accel_m_s2
    gain = p.jerk_xy_m_s3 / accel_max
    speed_max = p.max_speed_m_s * CATCH_UP_SPEED_FACTOR
    ex, ey = t.x_m - s.x_m, t.y_m - s.y_m
    err = math.hypot(ex, ey)
    ve_t, vn_t = t.ve_m_s, t.vn_m_s
    if err > 1e-9:
        closing = ((s.ve_m_s - t.ve_m_s) * ex + (s.vn_m_s - t.vn_m_s) * ey) / err
        corr = sqrt_controller(err, gain, accel_max, dt_s)
        corr += sqrt_controller_rate(err, corr, closing, gain, accel_max) / gain
        corr = clamp(corr, -speed_max, speed_max)
        ve_t, vn_t = ve_t + ex * corr / err, vn_t + ey * corr / err
    speed_t = math.hypot(ve_t, vn_t)
    if speed_t > speed_max:
        ve_t, vn_t = ve_t * speed_max / speed_t, vn_t * speed_max / speed_t
    ae_d, an_d = gain * (ve_t - s.ve_m_s), gain * (vn_t - s.vn_m_s)
    demand = math.hypot(ae_d, an_d)
    if demand > accel_max:
        ae_d, an_d = ae_d * accel_max / demand, an_d * accel_max / demand
    if t.ae_m_s2 or t.an_m_s2:  # the target's own acceleration, fed forward (total limited)
        share = p.accel_ff_share
        ae_d, an_d = ae_d + share * t.ae_m_s2, an_d + share * t.an_m_s2
        demand = math.hypot(ae_d, an_d)
        if demand > accel_max:
            ae_d, an_d = ae_d * accel_max / demand, an_d * accel_max / demand
    ae, an = _accel_now(s)
    de, dn = ae_d - ae, an_d - an
    change = math.hypot(de, dn)
    max_change = p.jerk_xy_m_s3 * dt_s
    if change > max_change:
        de, dn = de * max_change / change, dn * max_change / change
    return ae + de, an + dn


def step_copter(p: CopterParams, s: State, t: Target, dt_s: float) -> State:
    """One step of length dt_s (the caller keeps dt_s <= 0.1 s)."""
    yaw_goal: float | None = None
    accel_h = p.max_accel_m_s2
    accel_z = p.accel_z_m_s2
    vz_low, vz_high = -p.descent_m_s, p.climb_m_s
    vx_d = vy_d = vz_d = 0.0
    coupled = False
    shaped: tuple[float, float] | None = None  # a horizontal acceleration already shaped
    if isinstance(t, Idle):
        if s.on_ground and s.alt_m <= 0.0:
            return State(s.x_m, s.y_m, s.alt_m, 0.0, 0.0, 0.0, s.heading_rad, 0.0, 0.0, 0.0,
                         True, s.energy_used_j + p.base_power_w * dt_s)
        vz_d, vz_low, accel_z = -TERMINAL_FALL_M_S, -TERMINAL_FALL_M_S, GRAVITY_M_S2
    elif isinstance(t, Takeoff):
        vz_d = sqrt_controller(t.alt_m - s.alt_m, p.pos_z_gain_1_s, accel_z, dt_s)
    elif isinstance(t, Land):
        vz_d = -(p.descent_m_s if s.alt_m > p.land_alt_low_m else p.land_speed_m_s)
    elif isinstance(t, GoTo):
        vx_d, vy_d, vz_d = _straight_to(p, s, t, dt_s)
        yaw_goal = t.yaw_rad
        coupled = True
    elif isinstance(t, PosVelTarget):
        shaped = _shaped_accel(p, s, t, dt_s)
        vz_d = t.vu_m_s + sqrt_controller(t.alt_m - s.alt_m, p.pos_z_gain_1_s, accel_z, dt_s)
        yaw_goal = t.yaw_rad
    elif isinstance(t, VelocityTarget):
        vx_d, vy_d, vz_d = t.ve_m_s, t.vn_m_s, t.vu_m_s
        yaw_goal = t.yaw_rad
    elif isinstance(t, Loiter):
        vx_d, vy_d = _loiter_velocity(p, s, t, dt_s)
        vz_d = sqrt_controller(t.alt_m - s.alt_m, p.pos_z_gain_1_s, accel_z, dt_s)
    # Hold: brake to zero velocity in all axes (the defaults above).

    # limit the desired velocity, then the change of velocity (per axis; for a GoTo by one
    # common factor, so that a velocity along the line stays on it)
    speed_d = math.hypot(vx_d, vy_d)
    if speed_d > p.max_speed_m_s:
        vx_d, vy_d = vx_d * p.max_speed_m_s / speed_d, vy_d * p.max_speed_m_s / speed_d
    vz_d = clamp(vz_d, vz_low, vz_high)
    dvx, dvy, dvz = vx_d - s.ve_m_s, vy_d - s.vn_m_s, vz_d - s.vu_m_s
    dv_h, dv_z = math.hypot(dvx, dvy), abs(dvz)
    scale_h = 1.0 if dv_h <= accel_h * dt_s else accel_h * dt_s / dv_h
    scale_z = 1.0 if dv_z <= accel_z * dt_s else accel_z * dt_s / dv_z
    if coupled:
        scale_h = scale_z = min(scale_h, scale_z)
    vz = s.vu_m_s + dvz * scale_z
    alt = s.alt_m + 0.5 * (s.vu_m_s + vz) * dt_s
    on_ground = False
    if alt <= 0.0 and (s.on_ground or vz <= 0.0):
        alt, vz, on_ground = 0.0, max(vz, 0.0), vz <= 0.0
    if on_ground:
        vx = vy = 0.0
    elif shaped is not None:
        vx, vy = s.ve_m_s + shaped[0] * dt_s, s.vn_m_s + shaped[1] * dt_s
    else:
        vx, vy = s.ve_m_s + dvx * scale_h, s.vn_m_s + dvy * scale_h
    x = s.x_m + 0.5 * (s.ve_m_s + vx) * dt_s
    y = s.y_m + 0.5 * (s.vn_m_s + vy) * dt_s
    speed_h = math.hypot(vx, vy)

    heading = s.heading_rad
    if yaw_goal is None and speed_h > FACE_TRAVEL_MIN_SPEED_M_S:
        yaw_goal = math.atan2(vy, vx)
    if yaw_goal is not None:
        max_turn = p.yaw_rate_rad_s * dt_s
        heading = wrap_pi(heading + clamp(wrap_pi(yaw_goal - heading), -max_turn, max_turn))

    # attitude from the horizontal acceleration in the body frame
    ax, ay = (vx - s.ve_m_s) / dt_s, (vy - s.vn_m_s) / dt_s
    ch, sh = math.cos(heading), math.sin(heading)
    pitch = -math.atan((ax * ch + ay * sh) / GRAVITY_M_S2)
    roll = math.atan((ax * sh - ay * ch) / GRAVITY_M_S2)
    if on_ground:
        roll = pitch = 0.0
    power = copter_power_w(p, speed_h, vz, on_ground)
    return State(x, y, alt, vx, vy, vz, heading, roll, pitch, speed_h, on_ground,
                 s.energy_used_j + power * dt_s)
