"""Fixed-wing physics: the chapter's Dubins vehicle with a roll axis and an airspeed loop.

In the air the plane flies coordinated turns: its turn rate is ``g tan(roll) / v`` (clockwise
for a positive roll, right wing down, as in ArduPilot's ATTITUDE); the roll
follows the guidance's command at no more than ``roll_rate_deg_s`` and never beyond
``bank_max_deg``, so every turn has a radius >= ``v^2 / (g tan(bank_max))``.  The airspeed
follows its target as a first-order lag (``airspeed_tau_s``) changing by at most ``accel_m_s2``
per second, and is clamped to ``[airspeed_min, airspeed_max]`` whenever the plane is airborne
(it cannot hover).  The horizontal speed is the airspeed (no wind; the
climb angle is small), so the radius bound holds exactly in the horizontal plane.

Guidance: a course-rate command ``omega``, turned into the bank of a coordinated turn
``atan(v omega / g)``.  Loiter uses a Lyapunov vector field about the centre (Nelson et al.,
"Vector field path following for miniature air vehicles", 2007) with its exact feed-forward
term, flown at ``max(radius, min turn radius)``; GoTo turns toward the point, or flies straight
on while the point is inside its turn circle (so it never orbits a point it cannot reach).
Altitude is a square-root climb-rate controller limited to ``[-sink_m_s, climb_m_s]``.
"""

from __future__ import annotations

import math

from sitl.physics_control import approach, clamp, sqrt_controller, wrap_pi
from sitl.physics_model import (
    GRAVITY_M_S2,
    GoTo,
    Hold,
    Idle,
    Land,
    Loiter,
    PlaneParams,
    PosVelTarget,
    State,
    Takeoff,
    Target,
    VelocityTarget,
)

LOITER_RADIUS_MARGIN = 1.03  # fly at least this times the minimum turn radius (bank headroom)
MIN_GUIDANCE_DIST_M = 1.0
GOTO_TURN_MARGIN = 1.2  # GoTo treats a point inside this times its turn radius as unreachable
AIRSPEED_SETTLED_M_S = 0.01
LAND_AIRSPEED_FACTOR = 1.2  # approach at this times airspeed_min (clamped to the range)


def plane_power_w(p: PlaneParams, airspeed_m_s: float, vu_m_s: float, roll_rad: float,
                  on_ground: bool) -> float:
    """Electrical power: base + propulsive power for drag (the polar, load factor from roll)
    and climb; a descent that pays for the drag (a glide) needs no motor power."""
    if on_ground or airspeed_m_s <= 0.0:
        return p.base_power_w
    cos_roll = math.cos(roll_rad)
    aero = (p.parasitic_coeff() * airspeed_m_s**3
            + p.induced_coeff() / (cos_roll * cos_roll * airspeed_m_s))
    shaft = aero + p.mass_kg * GRAVITY_M_S2 * vu_m_s
    return p.base_power_w + (shaft / p.propulsive_efficiency if shaft > 0.0 else 0.0)


def _clamp_speed(p: PlaneParams, speed: float | None) -> float:
    if speed is None:
        return p.airspeed_cruise_m_s
    return clamp(speed, p.airspeed_min_m_s, p.airspeed_max_m_s)


def _course_to_point(p: PlaneParams, s: State, px: float, py: float) -> float:
    """Turn-rate command toward a point: proportional on the bearing error plus the
    bearing's own rate of change (1-pursuit)."""
    dx, dy = px - s.x_m, py - s.y_m
    dist = math.hypot(dx, dy)
    if dist < MIN_GUIDANCE_DIST_M:
        return 0.0
    err = wrap_pi(math.atan2(dy, dx) - s.heading_rad)
    v = s.airspeed_m_s
    r_min = p.min_turn_radius_m(v)
    # a point inside the turn circle on its side cannot be reached by turning: fly straight on
    # until it is outside (a Dubins vehicle's way round), then turn onto it
    r_turn = GOTO_TURN_MARGIN * r_min
    side = 1.0 if err > 0.0 else -1.0
    tcx = s.x_m - side * r_turn * math.sin(s.heading_rad)
    tcy = s.y_m + side * r_turn * math.cos(s.heading_rad)
    if math.hypot(px - tcx, py - tcy) < r_turn:
        return 0.0
    return p.course_gain_1_s * err + v * math.sin(err) / max(dist, r_min)


def loiter_radius_flown_m(p: PlaneParams, radius_m: float, airspeed_m_s: float) -> float:
    """The radius a plane loiters at: the commanded one, or its minimum turn radius (with a
    small margin for the bank it needs to correct) when that is larger."""
    return max(radius_m, LOITER_RADIUS_MARGIN * p.min_turn_radius_m(airspeed_m_s))


def _course_loiter(p: PlaneParams, s: State, cx: float, cy: float, radius_m: float,
                   clockwise: bool, speed_goal: float) -> float:
    """Turn-rate command from the circular vector field and its derivative along the path."""
    v = s.airspeed_m_s
    r = loiter_radius_flown_m(p, radius_m, max(v, speed_goal))
    rx, ry = s.x_m - cx, s.y_m - cy
    dist = math.hypot(rx, ry)
    if dist < MIN_GUIDANCE_DIST_M:  # on the centre: fly straight out, the field takes over
        return 0.0
    lam = -1.0 if clockwise else 1.0
    gamma = math.atan2(ry, rx)
    k = p.loiter_field_gain
    q = k * (dist - r) / r
    course_d = gamma + lam * (0.5 * math.pi + math.atan(q))
    rel = s.heading_rad - gamma
    gamma_rate = v * math.sin(rel) / dist
    dist_rate = v * math.cos(rel)
    course_d_rate = gamma_rate + lam * (k / r) / (1.0 + q * q) * dist_rate
    return course_d_rate + p.course_gain_1_s * wrap_pi(course_d - s.heading_rad)


def _ground(p: PlaneParams, s: State, t: Target, dt_s: float) -> State:
    """On the runway: TAKEOFF accelerates along the heading and lifts off at the rotate
    speed; everything else brakes to a stop."""
    taking_off = isinstance(t, Takeoff) and t.alt_m > 0.0
    if taking_off:
        v = s.airspeed_m_s + p.takeoff_accel_m_s2 * dt_s
    else:
        v = approach(s.airspeed_m_s, 0.0, p.ground_brake_m_s2 * dt_s)
    ch, sh = math.cos(s.heading_rad), math.sin(s.heading_rad)
    mean_v = 0.5 * (s.airspeed_m_s + v)
    x, y = s.x_m + mean_v * ch * dt_s, s.y_m + mean_v * sh * dt_s
    if taking_off and v >= p.rotate_speed_m_s:
        # lift off at the rotate speed, part way through the step; fly the rest of it
        f = (p.rotate_speed_m_s - s.airspeed_m_s) / max(v - s.airspeed_m_s, 1e-9)
        t_roll = min(max(f, 0.0), 1.0) * dt_s
        v = max(p.rotate_speed_m_s, s.airspeed_m_s)
        mean_v = 0.5 * (s.airspeed_m_s + v)
        x, y = s.x_m + mean_v * ch * t_roll, s.y_m + mean_v * sh * t_roll
        power = p.base_power_w + p.mass_kg * p.takeoff_accel_m_s2 * v / p.propulsive_efficiency
        lift = State(x, y, 0.0, v * ch, v * sh, 0.0, s.heading_rad, 0.0, 0.0, v, False,
                     s.energy_used_j + power * t_roll)
        return _air(p, lift, t, dt_s - t_roll) if dt_s - t_roll > 1e-9 else lift
    power = p.base_power_w + (p.mass_kg * p.takeoff_accel_m_s2 * v / p.propulsive_efficiency
                              if taking_off else 0.0)
    return State(x, y, 0.0, v * ch, v * sh, 0.0, s.heading_rad, 0.0, 0.0, v, True,
                 s.energy_used_j + power * dt_s)


def step_plane(p: PlaneParams, s: State, t: Target, dt_s: float) -> State:
    """One step of length dt_s (the caller keeps dt_s <= 0.1 s)."""
    if s.on_ground:
        return _ground(p, s, t, dt_s)
    return _air(p, s, t, dt_s)


def _air(p: PlaneParams, s: State, t: Target, dt_s: float) -> State:
    omega_cmd = 0.0
    alt_goal: float | None = None
    vz_goal = 0.0
    vz_low, vz_high = -p.sink_m_s, p.climb_m_s
    speed_goal = p.airspeed_cruise_m_s
    accel, vert_accel = p.accel_m_s2, p.vert_accel_m_s2
    if isinstance(t, Loiter):
        speed_goal = _clamp_speed(p, t.speed_m_s)
        omega_cmd = _course_loiter(p, s, t.cx_m, t.cy_m, t.radius_m, t.clockwise, speed_goal)
        alt_goal = t.alt_m
    elif isinstance(t, Hold):
        omega_cmd = _course_loiter(p, s, t.center_x_m, t.center_y_m, p.loiter_radius_m, True,
                                   speed_goal)
        alt_goal = t.alt_m
    elif isinstance(t, GoTo):
        speed_goal = _clamp_speed(p, t.speed_m_s)
        omega_cmd = _course_to_point(p, s, t.x_m, t.y_m)
        alt_goal = t.alt_m
    elif isinstance(t, PosVelTarget):
        speed_h = math.hypot(t.ve_m_s, t.vn_m_s)
        speed_goal = _clamp_speed(p, speed_h if speed_h > 0.0 else None)
        omega_cmd = _course_to_point(p, s, t.x_m, t.y_m)
        alt_goal = t.alt_m
    elif isinstance(t, VelocityTarget):
        speed_h = math.hypot(t.ve_m_s, t.vn_m_s)
        speed_goal = _clamp_speed(p, speed_h if speed_h > 0.0 else None)
        if speed_h > 0.1:
            course = math.atan2(t.vn_m_s, t.ve_m_s)
            omega_cmd = p.course_gain_1_s * wrap_pi(course - s.heading_rad)
        vz_goal = t.vu_m_s
    elif isinstance(t, Takeoff):  # full throttle: climb steeper and speed up faster
        vz_goal = sqrt_controller(t.alt_m - s.alt_m, 2.0, p.takeoff_vert_accel_m_s2, dt_s)
        vz_high = max(vz_high, p.takeoff_climb_m_s)
        vert_accel = max(vert_accel, p.takeoff_vert_accel_m_s2)
        speed_goal = p.takeoff_airspeed_m_s(p.airspeed_cruise_m_s)
        accel = max(accel, p.takeoff_accel_m_s2)
    elif isinstance(t, Land):
        speed_goal = _clamp_speed(p, LAND_AIRSPEED_FACTOR * p.airspeed_min_m_s)
        vz_goal = -(t.sink_m_s or p.land_sink_m_s)
    elif isinstance(t, Idle):  # motor off: wings level, glide at the best-glide speed
        speed_goal = _clamp_speed(p, p.best_glide_airspeed_m_s())
        cos_r = math.cos(s.roll_rad)
        v = max(s.airspeed_m_s, p.airspeed_min_m_s)
        aero = p.parasitic_coeff() * v**3 + p.induced_coeff() / (cos_r * cos_r * v)
        vz_goal = -aero / (p.mass_kg * GRAVITY_M_S2)
        vz_low = min(vz_low, vz_goal)

    # airspeed: toward its goal, never outside [min, max] in the air
    # (a first-order lag, rate limited: ArduPlane's TECS as measured on real SITL; the lag is
    # integrated exactly, so the result does not depend on the step)
    lagged = speed_goal + (s.airspeed_m_s - speed_goal) * math.exp(-dt_s / p.airspeed_tau_s)
    v = approach(s.airspeed_m_s, lagged, accel * dt_s)
    if abs(speed_goal - v) < AIRSPEED_SETTLED_M_S:  # settled: no endless exponential tail
        v = speed_goal
    v = clamp(v, p.airspeed_min_m_s, p.airspeed_max_m_s)
    # roll: toward the coordinated-turn bank for omega_cmd, rate and angle limited
    bank_max = math.radians(p.bank_max_deg)
    # (roll > 0 is right wing down, ArduPilot's sign: a clockwise turn, omega < 0)
    roll_cmd = clamp(math.atan(-v * omega_cmd / GRAVITY_M_S2), -bank_max, bank_max)
    roll = approach(s.roll_rad, roll_cmd, math.radians(p.roll_rate_deg_s) * dt_s)
    roll = clamp(roll, -bank_max, bank_max)
    mean_roll = 0.5 * (s.roll_rad + roll)
    mean_v = 0.5 * (s.airspeed_m_s + v)
    turn_rate = -GRAVITY_M_S2 * math.tan(mean_roll) / mean_v
    heading_mid = s.heading_rad + 0.5 * turn_rate * dt_s
    heading = wrap_pi(s.heading_rad + turn_rate * dt_s)
    x = s.x_m + mean_v * math.cos(heading_mid) * dt_s
    y = s.y_m + mean_v * math.sin(heading_mid) * dt_s
    # climb rate
    if alt_goal is not None:
        vz_goal = sqrt_controller(alt_goal - s.alt_m, p.alt_gain_1_s, p.vert_accel_m_s2, dt_s)
    vz = approach(s.vu_m_s, clamp(vz_goal, vz_low, vz_high), vert_accel * dt_s)
    alt = s.alt_m + 0.5 * (s.vu_m_s + vz) * dt_s
    if alt <= 0.0:  # touch-down: the ground roll takes over from the next step
        return State(x, y, 0.0, v * math.cos(heading), v * math.sin(heading), 0.0, heading,
                     0.0, 0.0, v, True, s.energy_used_j + p.base_power_w * dt_s)
    power = plane_power_w(p, v, vz, roll, False)
    return State(x, y, alt, v * math.cos(heading), v * math.sin(heading), vz, heading, roll,
                 math.atan2(vz, v), v, False, s.energy_used_j + power * dt_s)
