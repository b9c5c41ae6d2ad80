"""Ground-vehicle physics: a unicycle on the plane (alt 0) with speed, acceleration and
turn-rate limits.

The forward speed moves toward its goal at ``accel_m_s2`` (also the braking rate) and stays in
``[0, max_speed_m_s]``; the turn rate is proportional to the heading error, limited to
``turn_rate_max_rad_s`` (and to ``v / min_turn_radius_m`` for an Ackermann rover).  Driving to a
point slows down with the heading error (so a skid-steer rover pivots toward a point behind it
instead of circling it) and with a square-root braking profile so it stops on the point.
"""

from __future__ import annotations

import math

from sitl.physics_control import approach, clamp, sqrt_controller, wrap_pi
from sitl.physics_model import (
    GRAVITY_M_S2,
    GoTo,
    Loiter,
    PosVelTarget,
    RoverParams,
    State,
    Target,
    VelocityTarget,
)

ARRIVED_M = 0.01  # closer than this the rover does not steer any more
STOP_GAIN_1_S = 1.0


def rover_power_w(p: RoverParams, speed_m_s: float) -> float:
    rolling = p.rolling_resistance * p.mass_kg * GRAVITY_M_S2 * speed_m_s
    return p.base_power_w + rolling / p.drivetrain_efficiency


def step_rover(p: RoverParams, s: State, t: Target, dt_s: float) -> State:
    """One step of length dt_s (the caller keeps dt_s <= 0.1 s)."""
    speed_goal = 0.0
    heading_goal: float | None = None
    point: tuple[float, float, float | None] | None = None
    if isinstance(t, GoTo):
        point = (t.x_m, t.y_m, t.speed_m_s)
    elif isinstance(t, PosVelTarget):
        speed_ff = math.hypot(t.ve_m_s, t.vn_m_s)
        point = (t.x_m, t.y_m, speed_ff if speed_ff > 0.0 else None)
    elif isinstance(t, Loiter):
        point = (t.cx_m, t.cy_m, t.speed_m_s)
    elif isinstance(t, VelocityTarget):
        speed_goal = math.hypot(t.ve_m_s, t.vn_m_s)
        if speed_goal > 0.05:
            heading_goal = math.atan2(t.vn_m_s, t.ve_m_s)
    # Idle, Hold, Takeoff, Land: brake to a stop
    if point is not None:
        dx, dy = point[0] - s.x_m, point[1] - s.y_m
        dist = math.hypot(dx, dy)
        if dist > ARRIVED_M:
            heading_goal = math.atan2(dy, dx)
            cruise = p.cruise_speed_m_s if point[2] is None else point[2]
            stop = sqrt_controller(dist, STOP_GAIN_1_S, p.accel_m_s2, dt_s)
            alignment = math.cos(wrap_pi(heading_goal - s.heading_rad))
            speed_goal = min(cruise, stop) * max(alignment, 0.0)
    speed_goal = clamp(speed_goal, 0.0, p.max_speed_m_s)
    v = approach(s.airspeed_m_s, speed_goal, p.accel_m_s2 * dt_s)

    turn_rate = 0.0
    if heading_goal is not None:
        err = wrap_pi(heading_goal - s.heading_rad)
        limit = p.turn_rate_max_rad_s
        if p.min_turn_radius_m > 0.0:
            limit = min(limit, v / p.min_turn_radius_m)
        limit = min(limit, abs(err) / dt_s)
        turn_rate = clamp(p.heading_gain_1_s * err, -limit, limit)
    heading_mid = s.heading_rad + 0.5 * turn_rate * dt_s
    heading = wrap_pi(s.heading_rad + turn_rate * dt_s)
    mean_v = 0.5 * (s.airspeed_m_s + v)
    x = s.x_m + mean_v * math.cos(heading_mid) * dt_s
    y = s.y_m + mean_v * math.sin(heading_mid) * dt_s
    return State(x, y, 0.0, v * math.cos(heading), v * math.sin(heading), 0.0, heading, 0.0,
                 0.0, v, True, s.energy_used_j + rover_power_w(p, v) * dt_s)
