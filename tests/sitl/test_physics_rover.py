"""The rover: on the ground, speed/acceleration/turn-rate limited, drives to GoTo points."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.physics import (
    GoTo,
    Hold,
    Loiter,
    RoverParams,
    State,
    Target,
    VelocityTarget,
    parked_state,
    step,
)

PARAMS = RoverParams()


def run(state: State, target: Target, dt_s: float, duration_s: float,
        params: RoverParams = PARAMS) -> list[State]:
    out = []
    for _ in range(round(duration_s / dt_s)):
        state = step(params, state, target, dt_s)
        out.append(state)
    return out


@settings(max_examples=30, deadline=None)
@given(x=st.floats(-60, 60), y=st.floats(-60, 60), heading=st.floats(-math.pi, math.pi),
       speed=st.none() | st.floats(0.5, 8.0), dt_s=st.sampled_from([0.01, 0.02, 0.1]))
def test_goto_reaches_the_point_within_limits_and_stays_on_the_ground(
        x: float, y: float, heading: float, speed: float | None, dt_s: float) -> None:
    p = PARAMS
    state = parked_state(heading_rad=heading)
    target = GoTo(x, y, 30.0, speed)  # the altitude is ignored
    distance_m = math.hypot(x, y)
    cruise = p.cruise_speed_m_s if speed is None else min(speed, p.max_speed_m_s)
    # generous bound: pivot up to half a turn, then drive at no less than 1/3 of cruise
    budget_s = math.pi / p.turn_rate_max_rad_s + 3.0 * distance_m / cruise + 10.0
    tol = 1e-9
    for _ in range(round(budget_s / dt_s)):
        new = step(p, state, target, dt_s)
        assert new.alt_m == 0.0 and new.vu_m_s == 0.0 and new.on_ground
        assert 0.0 <= new.airspeed_m_s <= min(cruise, p.max_speed_m_s) + tol
        assert abs(new.airspeed_m_s - state.airspeed_m_s) <= p.accel_m_s2 * dt_s + tol
        turn = abs(math.remainder(new.heading_rad - state.heading_rad, 2 * math.pi))
        assert turn <= p.turn_rate_max_rad_s * dt_s + tol
        state = new
    assert math.hypot(state.x_m - x, state.y_m - y) < 0.05
    assert state.airspeed_m_s < 0.05


def test_drives_a_long_leg_at_cruise_speed() -> None:
    states = run(parked_state(), GoTo(200.0, 0.0, 0.0), 0.05, 60.0)
    assert max(s.airspeed_m_s for s in states) == pytest.approx(PARAMS.cruise_speed_m_s)
    # closed form: reaches cruise after v / a seconds, covering v^2 / 2a
    at_cruise = next(i for i, s in enumerate(states)
                     if s.airspeed_m_s == pytest.approx(PARAMS.cruise_speed_m_s)) * 0.05
    assert at_cruise == pytest.approx(PARAMS.cruise_speed_m_s / PARAMS.accel_m_s2, abs=0.1)


def test_hold_brakes_to_a_stop_at_the_acceleration_limit() -> None:
    moving = State(0.0, 0.0, 0.0, 4.0, 0.0, 0.0, 0.0, airspeed_m_s=4.0)
    states = run(moving, Hold(0.0, 0.0, 0.0), 0.01, 6.0)
    stop = next(i for i, s in enumerate(states) if s.airspeed_m_s == 0.0) * 0.01
    assert stop == pytest.approx(4.0 / PARAMS.accel_m_s2, abs=0.02)
    assert states[-1].x_m == pytest.approx(16.0 / (2 * PARAMS.accel_m_s2), abs=0.05)


def test_ackermann_rover_never_turns_tighter_than_its_radius() -> None:
    p = RoverParams(min_turn_radius_m=4.0)
    state = State(0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, airspeed_m_s=2.0)
    for _ in range(2000):
        new = step(p, state, VelocityTarget(0.0, -2.0, 0.0), 0.02)
        turn = abs(math.remainder(new.heading_rad - state.heading_rad, 2 * math.pi))
        v = 0.5 * (state.airspeed_m_s + new.airspeed_m_s)
        if turn > 0.0:
            assert v * 0.02 / turn >= p.min_turn_radius_m * (1 - 1e-9)
        state = new
    assert state.heading_rad == pytest.approx(-math.pi / 2)


def test_loiter_means_drive_to_the_centre_and_stop() -> None:
    states = run(parked_state(), Loiter(10.0, 10.0, 0.0, 30.0, True), 0.05, 60.0)
    assert math.hypot(states[-1].x_m - 10.0, states[-1].y_m - 10.0) < 0.05
