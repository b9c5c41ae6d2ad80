"""The plane: a Dubins vehicle that cannot hover (issue 3's loiter test and its invariants)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.physics import (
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
    energy_rate_w,
    min_turn_radius_m,
    parked_state,
    step,
)

PARAMS = PlaneParams()


def flying(x_m: float = 0.0, y_m: float = 0.0, heading_rad: float = 0.0,
           airspeed_m_s: float = 16.0, alt_m: float = 100.0) -> State:
    return State(x_m, y_m, alt_m, airspeed_m_s * math.cos(heading_rad),
                 airspeed_m_s * math.sin(heading_rad), 0.0, heading_rad,
                 airspeed_m_s=airspeed_m_s, on_ground=False)


def run(state: State, target: Target, dt_s: float, duration_s: float,
        params: PlaneParams = PARAMS) -> list[State]:
    out = []
    for _ in range(round(duration_s / dt_s)):
        state = step(params, state, target, dt_s)
        out.append(state)
    return out


def settled_radii(states: list[State], cx: float, cy: float, settle_s: float, laps: float,
                  radius_m: float, airspeed_m_s: float, dt_s: float) -> list[float]:
    """Distances to the centre over `laps` laps after `settle_s`."""
    start = round(settle_s / dt_s)
    count = round(laps * 2.0 * math.pi * radius_m / airspeed_m_s / dt_s)
    window = states[start:start + count]
    assert len(window) == count, "simulation too short for the measured laps"
    return [math.hypot(s.x_m - cx, s.y_m - cy) for s in window]


def test_min_turn_radius_closed_form() -> None:
    assert min_turn_radius_m(PARAMS, 16.0) == pytest.approx(16.0**2 / GRAVITY_M_S2)  # tan 45 = 1
    steep = PlaneParams(bank_max_deg=60.0)
    assert steep.min_turn_radius_m(20.0) == pytest.approx(400.0 / (GRAVITY_M_S2 * math.sqrt(3)))


# --- issue 3: the loiter test --------------------------------------------------------------

@pytest.mark.parametrize("clockwise", [True, False])
@pytest.mark.parametrize(("radius_factor", "speed_m_s"),
                         [(1.0, 16.0), (1.5, 16.0), (2.3, 16.0), (6.0, 16.0),
                          (1.0, 22.0), (1.0, 10.0), (3.0, 22.0)])
def test_loiter_settles_within_5_percent_of_a_feasible_radius(
        radius_factor: float, speed_m_s: float, clockwise: bool) -> None:
    r_min = PARAMS.min_turn_radius_m(speed_m_s)
    radius_m = radius_factor * r_min
    dt_s = 0.05
    cx, cy = 400.0, -250.0
    settle_s = 120.0
    lap_s = 2.0 * math.pi * radius_m / speed_m_s
    states = run(flying(heading_rad=2.0), Loiter(cx, cy, 120.0, radius_m, clockwise, speed_m_s),
                 dt_s, settle_s + 3.2 * lap_s)
    radii = settled_radii(states, cx, cy, settle_s, 3.0, radius_m, speed_m_s, dt_s)
    mean_radius = sum(radii) / len(radii)
    assert abs(mean_radius - radius_m) <= 0.05 * radius_m
    assert max(abs(r - radius_m) for r in radii) <= 0.05 * radius_m
    # it goes round the right way: the angular momentum about the centre has the right sign
    last = states[-1]
    moment = (last.x_m - cx) * last.vn_m_s - (last.y_m - cy) * last.ve_m_s
    assert (moment < 0.0) == clockwise


@pytest.mark.parametrize("asked_factor", [0.0, 0.2, 0.6, 0.95])
@pytest.mark.parametrize("speed_m_s", [10.0, 16.0, 22.0])
def test_loiter_below_the_minimum_turn_radius_flies_the_minimum(
        asked_factor: float, speed_m_s: float) -> None:
    r_min = PARAMS.min_turn_radius_m(speed_m_s)
    asked_m = asked_factor * r_min
    dt_s = 0.05
    states = run(flying(heading_rad=-1.0), Loiter(0.0, 150.0, 100.0, asked_m, False, speed_m_s),
                 dt_s, 180.0)
    radii = settled_radii(states, 0.0, 150.0, 90.0, 3.0, r_min, speed_m_s, dt_s)
    assert min(radii) >= r_min
    assert sum(radii) / len(radii) <= 1.05 * r_min  # and not much wider than it must be


@settings(max_examples=12, deadline=None)
@given(x=st.floats(-600, 600), y=st.floats(-600, 600), heading=st.floats(-math.pi, math.pi),
       radius_factor=st.floats(1.0, 5.0), clockwise=st.booleans())
def test_loiter_settles_from_any_start(x: float, y: float, heading: float,
                                       radius_factor: float, clockwise: bool) -> None:
    radius_m = radius_factor * PARAMS.min_turn_radius_m(PARAMS.airspeed_cruise_m_s)
    dt_s = 0.1
    settle_s = 150.0
    lap_s = 2.0 * math.pi * radius_m / PARAMS.airspeed_cruise_m_s
    states = run(flying(x, y, heading), Loiter(0.0, 0.0, 80.0, radius_m, clockwise), dt_s,
                 settle_s + 2.1 * lap_s)
    radii = settled_radii(states, 0.0, 0.0, settle_s, 2.0, radius_m,
                          PARAMS.airspeed_cruise_m_s, dt_s)
    assert max(abs(r - radius_m) for r in radii) <= 0.05 * radius_m


def test_hold_loiters_clockwise_at_wp_loiter_rad() -> None:
    states = run(flying(heading_rad=0.5), Hold(0.0, 0.0, 100.0), 0.05, 200.0)
    radii = [math.hypot(s.x_m, s.y_m) for s in states[-600:]]
    assert all(abs(r - PARAMS.loiter_radius_m) <= 0.05 * PARAMS.loiter_radius_m for r in radii)
    s = states[-1]
    assert s.x_m * s.vn_m_s - s.y_m * s.ve_m_s < 0.0


# --- invariants under arbitrary command sequences --------------------------------------------

TARGETS = st.one_of(
    st.builds(Loiter, st.floats(-500, 500), st.floats(-500, 500), st.floats(20, 200),
              st.floats(0, 300), st.booleans(), st.none() | st.floats(1, 40)),
    st.builds(GoTo, st.floats(-800, 800), st.floats(-800, 800), st.floats(20, 200),
              st.none() | st.floats(1, 40)),
    st.builds(Hold, st.floats(-300, 300), st.floats(-300, 300), st.floats(20, 200)),
    st.builds(VelocityTarget, st.floats(-30, 30), st.floats(-30, 30), st.floats(-10, 10)),
    st.builds(PosVelTarget, st.floats(-300, 300), st.floats(-300, 300), st.floats(20, 200),
              st.floats(-30, 30), st.floats(-30, 30), st.floats(-5, 5)),
    st.builds(Takeoff, st.floats(20, 200)),
    st.just(Idle()),
    st.just(Land()),
)


@settings(max_examples=40, deadline=None)
@given(commands=st.lists(st.tuples(TARGETS, st.floats(1.0, 30.0)), min_size=1, max_size=6),
       dt_s=st.sampled_from([0.01, 0.02, 0.1]), heading=st.floats(-math.pi, math.pi),
       speed=st.floats(10.0, 22.0))
def test_airborne_limits_hold_for_any_commands(commands: list[tuple[Target, float]],
                                               dt_s: float, heading: float, speed: float) -> None:
    p = PARAMS
    bank_max = math.radians(p.bank_max_deg)
    max_roll_step = math.radians(p.roll_rate_deg_s) * dt_s + 1e-9
    state = flying(heading_rad=heading, airspeed_m_s=speed, alt_m=150.0)
    for target, duration_s in commands:
        for _ in range(max(1, round(duration_s / dt_s))):
            new = step(p, state, target, dt_s)
            if not new.on_ground:
                assert p.airspeed_min_m_s <= new.airspeed_m_s <= p.airspeed_max_m_s
                assert abs(new.roll_rad) <= bank_max + 1e-12
                assert abs(new.roll_rad - state.roll_rad) <= max_roll_step
                climb_max = p.takeoff_climb_m_s if isinstance(target, Takeoff) else p.climb_m_s
                # within the climb limits, or (the vertical acceleration is limited) coming
                # back toward them after a command with wider ones, e.g. TAKEOFF's full-throttle
                # climb followed by any other command: never moving further out
                high = max(climb_max, state.vu_m_s) if not state.on_ground else climb_max
                low = min(-p.sink_m_s, state.vu_m_s) if not state.on_ground else -p.sink_m_s
                assert low - 1e-9 <= new.vu_m_s <= high + 1e-9 or isinstance(target, Idle)
                turn = abs(math.remainder(new.heading_rad - state.heading_rad, 2 * math.pi))
                if turn > 1e-12:  # the horizontal radius of this step's arc
                    v = 0.5 * (state.airspeed_m_s + new.airspeed_m_s)
                    assert v * dt_s / turn >= p.min_turn_radius_m(v) * (1.0 - 1e-9)
            state = new
        if state.on_ground:
            break


# --- take-off, go-to, land, glide --------------------------------------------------------------

def test_takeoff_rolls_rotates_and_climbs_to_altitude() -> None:
    dt_s = 0.02
    states = run(parked_state(heading_rad=1.0), Takeoff(60.0), dt_s, 60.0)
    lift = next(i for i, s in enumerate(states) if not s.on_ground)
    # ground roll: v = a t until the rotate speed, along the heading, on the ground
    t_rotate = PARAMS.rotate_speed_m_s / PARAMS.takeoff_accel_m_s2
    assert lift * dt_s == pytest.approx(t_rotate, abs=2 * dt_s)
    assert all(s.alt_m == 0.0 for s in states[:lift])
    assert states[lift].airspeed_m_s >= PARAMS.airspeed_min_m_s
    assert all(not s.on_ground for s in states[lift:])
    # the take-off climb is at full throttle (ArduPlane's TAKEOFF), steeper than TECS_CLMB_MAX
    assert all(s.vu_m_s <= PARAMS.takeoff_climb_m_s + 1e-9 for s in states)
    assert max(s.vu_m_s for s in states) > PARAMS.climb_m_s
    assert states[-1].alt_m == pytest.approx(60.0, abs=0.5)
    assert states[-1].heading_rad == pytest.approx(1.0)  # straight out
    assert states[-1].airspeed_m_s == pytest.approx(
        PARAMS.takeoff_airspeed_m_s(PARAMS.airspeed_cruise_m_s))


def test_plane_on_the_ground_ignores_goto_and_loiter() -> None:
    for target in (GoTo(100.0, 0.0, 50.0), Loiter(0.0, 0.0, 50.0, 60.0), Hold(0.0, 0.0, 50.0)):
        states = run(parked_state(), target, 0.02, 5.0)
        assert states[-1] == State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                   energy_used_j=states[-1].energy_used_j)


@pytest.mark.parametrize(("px", "py"), [(800.0, 100.0), (-400.0, 30.0), (0.0, -500.0)])
def test_goto_turns_toward_the_point_and_passes_over_it(px: float, py: float) -> None:
    states = run(flying(heading_rad=0.0), GoTo(px, py, 100.0), 0.05, 120.0)
    closest = min(math.hypot(s.x_m - px, s.y_m - py) for s in states)
    assert closest < 2.0


def test_land_descends_straight_touches_down_and_stops() -> None:
    dt_s = 0.05
    states = run(flying(heading_rad=0.3, alt_m=30.0), Land(), dt_s, 60.0)
    touch = next(i for i, s in enumerate(states) if s.on_ground)
    # straight in: heading unchanged; the descent rate settles at land_sink_m_s
    assert all(s.heading_rad == pytest.approx(0.3) for s in states)
    assert states[touch // 2].vu_m_s == pytest.approx(-PARAMS.land_sink_m_s)
    assert touch * dt_s == pytest.approx(30.0 / PARAMS.land_sink_m_s, rel=0.05)
    assert states[-1].on_ground and states[-1].alt_m == 0.0 and states[-1].airspeed_m_s == 0.0


def test_idle_in_the_air_glides_at_best_glide_with_the_motor_off() -> None:
    states = run(flying(alt_m=500.0), Idle(), 0.05, 60.0)
    s = states[-1]
    v = PARAMS.best_glide_airspeed_m_s()
    assert s.airspeed_m_s == pytest.approx(v)
    aero_w = PARAMS.parasitic_coeff() * v**3 + PARAMS.induced_coeff() / v
    assert s.vu_m_s == pytest.approx(-aero_w / (PARAMS.mass_kg * GRAVITY_M_S2), rel=1e-6)
    assert energy_rate_w(PARAMS, s) == pytest.approx(PARAMS.base_power_w)


def test_change_of_speed_in_loiter_keeps_the_radius_feasible() -> None:
    """Asked for the minimum radius at 10 m/s but flown at 22 m/s: it flies the 22 m/s one."""
    r_fast = PARAMS.min_turn_radius_m(22.0)
    states = run(flying(), Loiter(0.0, 200.0, 100.0, PARAMS.min_turn_radius_m(10.0), True, 22.0),
                 0.05, 150.0)
    radii = [math.hypot(s.x_m, s.y_m - 200.0) for s in states[-400:]]
    assert min(radii) >= r_fast
    assert max(radii) <= 1.05 * r_fast


def test_velocity_target_sets_course_airspeed_and_climb_rate() -> None:
    states = run(flying(heading_rad=0.0), VelocityTarget(-30.0, 30.0, 2.0), 0.05, 30.0)
    s = states[-1]
    assert s.heading_rad == pytest.approx(3 * math.pi / 4, abs=1e-3)
    assert s.airspeed_m_s == PARAMS.airspeed_max_m_s  # |v| = 42 m/s is clamped to the maximum
    assert s.vu_m_s == pytest.approx(2.0)
    slow = run(flying(), VelocityTarget(1.0, 0.0, 0.0), 0.05, 30.0)[-1]
    assert slow.airspeed_m_s == PARAMS.airspeed_min_m_s  # it cannot slow below stall


@pytest.mark.parametrize("clockwise", [True, False])
def test_roll_sign_is_right_wing_down_for_a_clockwise_turn(clockwise: bool) -> None:
    s = run(flying(), Loiter(0.0, -100.0 if clockwise else 100.0, 100.0, 100.0, clockwise),
            0.05, 60.0)[-1]
    assert (s.roll_rad > 0.0) == clockwise
    assert s.roll_rad == pytest.approx((1 if clockwise else -1) * math.atan(
        s.airspeed_m_s**2 / (GRAVITY_M_S2 * 100.0)), rel=0.02)


@settings(max_examples=25, deadline=None)
@given(distance_m=st.floats(5.0, 400.0), bearing=st.floats(-math.pi, math.pi),
       speed_m_s=st.sampled_from([10.0, 16.0, 22.0]))
def test_goto_reaches_any_point_even_inside_its_turn_circle(
        distance_m: float, bearing: float, speed_m_s: float) -> None:
    """A point inside the turn circle cannot be reached by turning at once: the plane flies
    on until it can (the Dubins way), instead of orbiting the point for ever."""
    px, py = distance_m * math.cos(bearing), distance_m * math.sin(bearing)
    r_min = PARAMS.min_turn_radius_m(speed_m_s)
    # straight out of the circle, a full turn, and the distance, at the commanded speed
    budget_s = (distance_m + 2.0 * math.pi * 1.2 * r_min + 4.0 * r_min) / speed_m_s + 20.0
    states = run(flying(airspeed_m_s=speed_m_s), GoTo(px, py, 100.0, speed_m_s), 0.05, budget_s)
    assert min(math.hypot(s.x_m - px, s.y_m - py) for s in states) < 2.0
