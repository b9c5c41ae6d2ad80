"""Small control laws shared by the vehicle models (plain floats, no allocation)."""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """The angle mapped to [-pi, pi)."""
    return (angle_rad + math.pi) % TWO_PI - math.pi


def clamp(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


def sqrt_controller(error: float, gain_1_s: float, accel: float, dt_s: float) -> float:
    """ArduPilot's square-root controller: the speed that closes ``error`` and can still stop
    at ``accel``; linear (``gain * error``) close in, and never more than ``|error| / dt``."""
    linear_dist = accel / (gain_1_s * gain_1_s)
    abs_err = error if error >= 0.0 else -error
    if abs_err <= linear_dist:
        speed = gain_1_s * abs_err
    else:
        speed = math.sqrt(2.0 * accel * (abs_err - 0.5 * linear_dist))
    limit = abs_err / dt_s
    if speed > limit:
        speed = limit
    return speed if error >= 0.0 else -speed


def sqrt_controller_rate(error: float, command: float, closing_state: float, gain_1_s: float,
                         accel: float) -> float:
    """How fast :func:`sqrt_controller`'s ``command`` for ``error`` changes while the state moves
    at ``closing_state`` (ArduPilot adds it, over the gain, to the command as a damping bias):
    ``-gain * rate`` in the linear region, ``-accel / |command| * rate`` beyond it."""
    if abs(command) < 1e-9:
        return 0.0
    if abs(error) <= accel / (gain_1_s * gain_1_s):
        return -gain_1_s * closing_state
    return -accel / abs(command) * closing_state


def approach(value: float, goal: float, max_change: float) -> float:
    """``value`` moved toward ``goal`` by at most ``max_change``."""
    delta = goal - value
    if delta > max_change:
        return value + max_change
    if delta < -max_change:
        return value - max_change
    return goal
