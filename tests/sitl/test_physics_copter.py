"""The copter: limits on speed, acceleration, climb and descent; position and velocity targets."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.physics import (
    CopterParams,
    GoTo,
    Hold,
    Idle,
    Land,
    Loiter,
    PosVelTarget,
    State,
    Takeoff,
    Target,
    VelocityTarget,
    parked_state,
    step,
)
from sitl.physics_copter import CATCH_UP_SPEED_FACTOR

PARAMS = CopterParams()


def hovering(x_m: float = 0.0, y_m: float = 0.0, alt_m: float = 20.0, ve: float = 0.0,
             vn: float = 0.0) -> State:
    return State(x_m, y_m, alt_m, ve, vn, 0.0, 0.0, airspeed_m_s=math.hypot(ve, vn),
                 on_ground=False)


def run(state: State, target: Target, dt_s: float, duration_s: float,
        params: CopterParams = PARAMS) -> list[State]:
    out = []
    for _ in range(round(duration_s / dt_s)):
        state = step(params, state, target, dt_s)
        out.append(state)
    return out


def test_takeoff_climbs_vertically_at_the_climb_limit_to_the_altitude() -> None:
    dt_s = 0.02
    states = run(parked_state(x_m=3.0, y_m=-2.0), Takeoff(25.0), dt_s, 20.0)
    assert max(s.vu_m_s for s in states) == pytest.approx(PARAMS.climb_m_s)
    assert all(s.x_m == 3.0 and s.y_m == -2.0 for s in states)
    assert all(not s.on_ground for s in states)
    assert states[-1].alt_m == pytest.approx(25.0, abs=0.05)
    # closed form: 25 m at 2.5 m/s takes at least 10 s plus the ramp v/a = 1 s
    reached = next(i for i, s in enumerate(states) if s.alt_m >= 24.5) * dt_s
    assert 10.0 <= reached <= 12.5


def test_goto_reaches_the_point_no_faster_than_bang_coast_bang_and_holds_it() -> None:
    dt_s = 0.02
    distance_m = 200.0
    states = run(hovering(), GoTo(distance_m * 0.6, distance_m * 0.8, 20.0), dt_s, 60.0)
    errors = [math.hypot(s.x_m - 120.0, s.y_m - 160.0) for s in states]
    arrived_s = next(i for i, e in enumerate(errors) if e < 0.5) * dt_s
    v, a = PARAMS.max_speed_m_s, PARAMS.max_accel_m_s2
    fastest_s = (distance_m - 0.5) / v + v / a  # accelerate, cruise, brake at the limits
    assert fastest_s <= arrived_s <= fastest_s + 3.0
    hold = errors[round(40.0 / dt_s):]
    assert max(hold) < 0.01
    assert all(abs(s.alt_m - 20.0) < 1e-6 for s in states)
    assert states[-1].ground_speed_m_s < 1e-3


def test_goto_speed_is_capped_by_the_commanded_and_the_maximum_speed() -> None:
    slow = run(hovering(), GoTo(300.0, 0.0, 20.0, speed_m_s=4.0), 0.05, 40.0)
    assert max(s.ground_speed_m_s for s in slow) == pytest.approx(4.0)
    fast = run(hovering(), GoTo(300.0, 0.0, 20.0, speed_m_s=40.0), 0.05, 40.0)
    assert max(s.ground_speed_m_s for s in fast) == pytest.approx(PARAMS.max_speed_m_s)


def test_hold_brakes_at_the_acceleration_limit() -> None:
    dt_s = 0.01
    states = run(hovering(ve=10.0), Hold(0.0, 0.0, 20.0), dt_s, 8.0)
    stopped = next(i for i, s in enumerate(states) if s.ground_speed_m_s == 0.0) * dt_s
    assert stopped == pytest.approx(10.0 / PARAMS.max_accel_m_s2, abs=2 * dt_s)
    # v^2 / 2a = 20 m braking distance, then it stays there
    assert states[-1].x_m == pytest.approx(100.0 / (2 * PARAMS.max_accel_m_s2), abs=0.05)
    assert states[-1].alt_m == pytest.approx(20.0)


def test_land_descends_fast_then_slow_and_touches_down() -> None:
    dt_s = 0.05
    states = run(hovering(alt_m=30.0), Land(), dt_s, 60.0)
    high = [s.vu_m_s for s in states if 12.0 < s.alt_m < 28.0]
    low = [s.vu_m_s for s in states if 0.5 < s.alt_m < 8.0]
    assert high and all(v == pytest.approx(-PARAMS.descent_m_s) for v in high)
    assert low and all(v == pytest.approx(-PARAMS.land_speed_m_s) for v in low)
    assert states[-1].on_ground and states[-1].alt_m == 0.0 and states[-1].vu_m_s == 0.0


def test_idle_on_the_ground_does_not_move_and_a_hold_does_not_lift_off() -> None:
    for target in (Idle(), Hold(0.0, 0.0, 0.0), Land(), VelocityTarget(3.0, 0.0, 0.0)):
        states = run(parked_state(heading_rad=0.4), target, 0.05, 5.0)
        last = states[-1]
        assert (last.x_m, last.y_m, last.alt_m, last.on_ground) == (0.0, 0.0, 0.0, True)


def test_velocity_target_is_flown_and_clamped_to_the_limits() -> None:
    states = run(hovering(alt_m=50.0), VelocityTarget(3.0, -4.0, 1.0), 0.05, 10.0)
    assert (states[-1].ve_m_s, states[-1].vn_m_s, states[-1].vu_m_s) == pytest.approx(
        (3.0, -4.0, 1.0))
    states = run(hovering(alt_m=50.0), VelocityTarget(30.0, 40.0, -9.0), 0.05, 10.0)
    s = states[-1]
    assert (s.ve_m_s, s.vn_m_s) == pytest.approx((6.0, 8.0))  # direction kept, 10 m/s
    assert s.vu_m_s == pytest.approx(-PARAMS.descent_m_s)
    # faces the direction of travel at the yaw-rate limit
    assert s.heading_rad == pytest.approx(math.atan2(8.0, 6.0))


def test_yaw_target_is_reached_at_the_yaw_rate_limit() -> None:
    dt_s = 0.02
    states = run(hovering(), GoTo(0.0, 0.0, 20.0, yaw_rad=1.5), dt_s, 3.0)
    reached = next(i for i, s in enumerate(states) if s.heading_rad == pytest.approx(1.5)) * dt_s
    assert reached == pytest.approx(1.5 / PARAMS.yaw_rate_rad_s, abs=2 * dt_s)


@pytest.mark.parametrize("feed_forward", [False, True])
@pytest.mark.parametrize("dt_s", [0.01, 0.02, 0.1])
def test_posvel_tracks_a_point_moving_on_a_circle_at_5_m_s(dt_s: float, feed_forward: bool
                                                           ) -> None:
    radius_m, speed_m_s = 40.0, 5.0
    omega = speed_m_s / radius_m
    a_m_s2 = speed_m_s**2 / radius_m
    a_ff = a_m_s2 if feed_forward else 0.0

    def reference(t_s: float) -> PosVelTarget:
        a = omega * t_s
        c, s = math.cos(a), math.sin(a)
        return PosVelTarget(radius_m * c, radius_m * s, 30.0, -speed_m_s * s, speed_m_s * c,
                            0.0, None, -a_ff * c, -a_ff * s)

    state = hovering(x_m=-10.0, y_m=15.0, alt_m=25.0)
    errors, radial = [], []
    for i in range(round(80.0 / dt_s)):
        t_s = i * dt_s
        state = step(PARAMS, state, reference(t_s), dt_s)
        ref = reference(t_s + dt_s)
        errors.append(math.dist((state.x_m, state.y_m, state.alt_m),
                                (ref.x_m, ref.y_m, ref.alt_m)))
        radial.append(math.hypot(state.x_m, state.y_m) - radius_m)
    settled = errors[round(30.0 / dt_s):]
    # The velocity feed-forward carries it; the acceleration the copter is not given (or, fed
    # forward, does not realise: ArduCopter realises ~0.6 of it) leaves it a constant distance
    # from the point, outside the circle (bench.bench_copter_tracking).  In the linear region,
    # in the frame turning with the point: (k^2 - w^2) e + k w J e = a_missing  (k = jerk /
    # accel, J a quarter turn), so |e| = a_missing / sqrt((k^2 - w^2)^2 + (k w)^2).
    k = PARAMS.jerk_xy_m_s3 / PARAMS.max_accel_m_s2
    missing = a_m_s2 - PARAMS.accel_ff_share * a_ff
    expected_m = missing / math.hypot(k * k - omega * omega, k * omega)
    slack_m = 0.01 + 0.25 * speed_m_s * dt_s  # a fraction of the sample-and-hold lag v dt
    assert expected_m - slack_m < min(settled) <= max(settled) < expected_m + slack_m
    assert min(radial[round(30.0 / dt_s):]) > 0.0  # outside the circle


@pytest.mark.parametrize("clockwise", [True, False])
def test_loiter_circle_settles_on_the_radius(clockwise: bool) -> None:
    states = run(hovering(x_m=5.0), Loiter(0.0, 0.0, 20.0, 50.0, clockwise), 0.05, 120.0)
    radii = [math.hypot(s.x_m, s.y_m) for s in states[-800:]]
    assert max(abs(r - 50.0) for r in radii) < 0.05 * 50.0
    s = states[-1]
    assert (s.x_m * s.vn_m_s - s.y_m * s.ve_m_s < 0.0) == clockwise


TARGETS = st.one_of(
    st.builds(GoTo, st.floats(-300, 300), st.floats(-300, 300), st.floats(0, 100),
              st.none() | st.floats(0.5, 30), st.none() | st.floats(-4, 4)),
    st.builds(VelocityTarget, st.floats(-30, 30), st.floats(-30, 30), st.floats(-10, 10)),
    st.builds(PosVelTarget, st.floats(-300, 300), st.floats(-300, 300), st.floats(0, 100),
              st.floats(-30, 30), st.floats(-30, 30), st.floats(-10, 10)),
    st.builds(Loiter, st.floats(-200, 200), st.floats(-200, 200), st.floats(1, 100),
              st.floats(0, 150), st.booleans(), st.none() | st.floats(0.5, 30)),
    st.builds(Hold, st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
    st.builds(Takeoff, st.floats(1, 100)),
    st.just(Land()),
)


@settings(max_examples=40, deadline=None)
@given(commands=st.lists(st.tuples(TARGETS, st.floats(0.5, 10.0)), min_size=1, max_size=5),
       dt_s=st.sampled_from([0.01, 0.02, 0.1]), airborne=st.booleans())
def test_speed_accel_climb_and_descent_limits_hold_for_any_commands(
        commands: list[tuple[Target, float]], dt_s: float, airborne: bool) -> None:
    p = PARAMS
    state = hovering(alt_m=40.0) if airborne else parked_state()
    tol = 1e-9
    for target, duration_s in commands:
        for _ in range(max(1, round(duration_s / dt_s))):
            new = step(p, state, target, dt_s)
            # WPNAV_SPEED, or the little more ArduCopter flies catching up a position +
            # velocity target (and may still carry into the next command)
            assert new.ground_speed_m_s <= p.max_speed_m_s * CATCH_UP_SPEED_FACTOR + tol
            assert -p.descent_m_s - tol <= new.vu_m_s <= p.climb_m_s + tol
            if new.on_ground and not state.on_ground:  # touch-down: the ground stops it
                assert new.ve_m_s == new.vn_m_s == new.vu_m_s == new.alt_m == 0.0
            else:
                dv_h = math.hypot(new.ve_m_s - state.ve_m_s, new.vn_m_s - state.vn_m_s)
                assert dv_h <= p.max_accel_m_s2 * dt_s + tol
                assert abs(new.vu_m_s - state.vu_m_s) <= p.accel_z_m_s2 * dt_s + tol
            assert new.alt_m >= 0.0
            turn = abs(math.remainder(new.heading_rad - state.heading_rad, 2 * math.pi))
            assert turn <= p.yaw_rate_rad_s * dt_s + tol
            assert all(math.isfinite(v) for v in (new.x_m, new.y_m, new.alt_m, new.roll_rad))
            state = new


def test_motors_off_in_the_air_falls_to_the_ground() -> None:
    states = run(hovering(alt_m=50.0), Idle(), 0.02, 10.0)
    assert states[-1].on_ground and states[-1].alt_m == 0.0
    assert min(s.vu_m_s for s in states) < -PARAMS.descent_m_s  # a fall, not a descent


def test_attitude_follows_the_acceleration() -> None:
    """Nose down to accelerate forward, bank into a sideways acceleration: tan = a / g."""
    forward = step(PARAMS, hovering(), VelocityTarget(10.0, 0.0, 0.0, yaw_rad=0.0), 0.02)
    assert forward.pitch_rad == pytest.approx(-math.atan(PARAMS.max_accel_m_s2 / 9.80665))
    assert forward.roll_rad == pytest.approx(0.0)
    left = step(PARAMS, hovering(), VelocityTarget(0.0, 10.0, 0.0, yaw_rad=0.0), 0.02)
    assert left.roll_rad == pytest.approx(-math.atan(PARAMS.max_accel_m_s2 / 9.80665))


def test_goto_from_a_hover_flies_the_straight_3d_line() -> None:
    states = run(hovering(alt_m=10.0), GoTo(100.0, 50.0, 40.0), 0.02, 60.0)
    for s in states:  # distance from the line through start and goal
        along = ((s.x_m * 100.0 + s.y_m * 50.0 + (s.alt_m - 10.0) * 30.0)
                 / (100.0**2 + 50.0**2 + 30.0**2))
        off = math.dist((s.x_m, s.y_m, s.alt_m), (100.0 * along, 50.0 * along, 10 + 30.0 * along))
        assert off < 0.01
    assert math.dist((states[-1].x_m, states[-1].y_m, states[-1].alt_m),
                     (100.0, 50.0, 40.0)) < 0.01
    # the climb limit binds: 30 m of climb for 111.8 m across takes >= 12 s at 2.5 m/s
    assert max(s.vu_m_s for s in states) == pytest.approx(PARAMS.climb_m_s)
