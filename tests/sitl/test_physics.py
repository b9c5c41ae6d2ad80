"""The physics entry point: energy model, time-step stability, substeps, bad input."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl.physics import (
    GRAVITY_M_S2,
    CopterParams,
    GoTo,
    Hold,
    Idle,
    Land,
    Loiter,
    PlaneParams,
    PosVelTarget,
    RoverParams,
    State,
    Takeoff,
    Target,
    VehicleParams,
    VelocityTarget,
    default_params,
    energy_rate_w,
    parked_state,
    step,
)
from sitl.spec import VehicleType

COPTER, PLANE, ROVER = CopterParams(), PlaneParams(), RoverParams()


def cruising(speed_m_s: float, on_ground: bool = False, vu_m_s: float = 0.0,
             roll_rad: float = 0.0) -> State:
    return State(0.0, 0.0, 0.0 if on_ground else 50.0, speed_m_s, 0.0, vu_m_s, 0.0,
                 roll_rad=roll_rad, airspeed_m_s=speed_m_s, on_ground=on_ground)


def run(params: VehicleParams, state: State, target: Target, dt_s: float,
        duration_s: float) -> State:
    for _ in range(round(duration_s / dt_s)):
        state = step(params, state, target, dt_s)
    return state


# --- energy ------------------------------------------------------------------------------------

def test_copter_power_is_hover_plus_a_speed_squared_term_plus_climb() -> None:
    p = COPTER
    hover = energy_rate_w(p, cruising(0.0))
    assert hover == pytest.approx(p.base_power_w + p.hover_power_w)
    for v in (2.0, 5.0, 10.0):
        assert energy_rate_w(p, cruising(v)) - hover == pytest.approx(p.speed2_power_w_s2_m2 * v**2)
    climb = energy_rate_w(p, cruising(0.0, vu_m_s=2.0)) - hover
    assert climb == pytest.approx(p.mass_kg * GRAVITY_M_S2 * 2.0 / p.propulsive_efficiency)
    assert energy_rate_w(p, cruising(0.0, vu_m_s=-1.0)) == pytest.approx(hover)
    assert energy_rate_w(p, parked_state()) == pytest.approx(p.base_power_w)


def test_plane_power_has_its_minimum_at_the_minimum_power_speed() -> None:
    p = PlaneParams(airspeed_min_m_s=5.0, rotate_speed_m_s=6.0)
    speeds = [5.0 + 0.01 * i for i in range(1701)]  # brute force over 5..22 m/s
    powers = [energy_rate_w(p, cruising(v)) for v in speeds]
    best = speeds[powers.index(min(powers))]
    assert best == pytest.approx(p.min_power_airspeed_m_s(), abs=0.01)
    assert 10.0 < p.min_power_airspeed_m_s() < 14.0  # inside the default flight envelope
    # the parasitic branch grows like v^3, the induced one like 1/v
    a, b = p.parasitic_coeff(), p.induced_coeff()
    shaft = [(w - p.base_power_w) * p.propulsive_efficiency for w in powers]
    assert shaft[-1] == pytest.approx(a * 22.0**3 + b / 22.0)
    assert shaft[0] == pytest.approx(a * 5.0**3 + b / 5.0)


def test_plane_power_grows_in_a_banked_turn_and_in_a_climb() -> None:
    level = energy_rate_w(PLANE, cruising(16.0))
    banked = energy_rate_w(PLANE, cruising(16.0, roll_rad=math.radians(45.0)))
    induced_w = PLANE.induced_coeff() / 16.0 / PLANE.propulsive_efficiency
    assert banked - level == pytest.approx(induced_w)  # load factor n^2 = 2 at 45 degrees
    climbing = energy_rate_w(PLANE, cruising(16.0, vu_m_s=3.0))
    assert climbing - level == pytest.approx(
        PLANE.mass_kg * GRAVITY_M_S2 * 3.0 / PLANE.propulsive_efficiency)


def test_rover_power_is_a_small_base_plus_a_linear_speed_term() -> None:
    p = ROVER
    base = energy_rate_w(p, cruising(0.0, on_ground=True))
    assert base == pytest.approx(p.base_power_w)
    slope = p.rolling_resistance * p.mass_kg * GRAVITY_M_S2 / p.drivetrain_efficiency
    for v in (1.0, 2.0, 5.0):
        assert energy_rate_w(p, cruising(v, on_ground=True)) == pytest.approx(base + slope * v)


@pytest.mark.parametrize(("params", "start", "target"), [
    (COPTER, cruising(0.0), Hold(0.0, 0.0, 50.0)),
    (PLANE, cruising(16.0), Loiter(0.0, 60.0, 50.0, 60.0, False)),
    (ROVER, cruising(2.0, on_ground=True), VelocityTarget(2.0, 0.0, 0.0)),
])
def test_energy_integrates_the_power_in_steady_state(params: VehicleParams, start: State,
                                                     target: Target) -> None:
    state = run(params, start, target, 0.02, 20.0)  # settle
    before = state.energy_used_j
    power = energy_rate_w(params, state)
    state = run(params, state, target, 0.02, 10.0)
    assert state.energy_used_j - before == pytest.approx(power * 10.0, rel=1e-3)


@pytest.mark.parametrize("params", [COPTER, ROVER])
def test_a_faster_leg_costs_more_power(params: VehicleParams) -> None:
    target_slow = GoTo(2000.0, 0.0, 50.0, speed_m_s=2.0)
    target_fast = GoTo(2000.0, 0.0, 50.0, speed_m_s=4.0)
    start = parked_state() if isinstance(params, RoverParams) else cruising(0.0)
    slow = run(params, start, target_slow, 0.05, 30.0)
    fast = run(params, start, target_fast, 0.05, 30.0)
    assert energy_rate_w(params, fast) > energy_rate_w(params, slow)
    assert fast.energy_used_j > slow.energy_used_j


@settings(max_examples=30, deadline=None)
@given(kind=st.sampled_from([COPTER, PLANE, ROVER]), dt_s=st.sampled_from([0.01, 0.02, 0.1]),
       x=st.floats(-300, 300), y=st.floats(-300, 300))
def test_energy_never_decreases(kind: VehicleParams, dt_s: float, x: float, y: float) -> None:
    state = cruising(16.0) if isinstance(kind, PlaneParams) else parked_state()
    targets: list[Target] = [Takeoff(30.0), GoTo(x, y, 40.0), Loiter(x, y, 40.0, 50.0, True)]
    for target in targets:
        for _ in range(round(5.0 / dt_s)):
            new = step(kind, state, target, dt_s)
            assert new.energy_used_j >= state.energy_used_j + kind.base_power_w * dt_s * 0.999
            state = new


# --- time step -----------------------------------------------------------------------------

SCENARIOS: list[tuple[VehicleParams, State, Target]] = [
    (COPTER, parked_state(), GoTo(80.0, -40.0, 25.0)),
    (COPTER, cruising(0.0), Loiter(0.0, 30.0, 50.0, 30.0, True)),
    (PLANE, cruising(16.0), Loiter(200.0, 0.0, 80.0, 60.0, False)),
    (PLANE, parked_state(), Takeoff(40.0)),
    (ROVER, parked_state(heading_rad=2.0), GoTo(30.0, 20.0, 0.0)),
]


@pytest.mark.parametrize(("params", "start", "target"), SCENARIOS)
def test_results_agree_across_time_steps(params: VehicleParams, start: State,
                                         target: Target) -> None:
    finals = {dt: run(params, start, target, dt, 60.0) for dt in (0.01, 0.02, 0.1)}
    ref = finals[0.01]
    for dt, s in finals.items():
        assert all(math.isfinite(v) for v in (s.x_m, s.y_m, s.alt_m, s.heading_rad))
        # a loitering vehicle's phase drifts with dt; its distance to the centre must not
        if isinstance(target, Loiter):
            d = math.hypot(s.x_m - target.cx_m, s.y_m - target.cy_m)
            d_ref = math.hypot(ref.x_m - target.cx_m, ref.y_m - target.cy_m)
            assert d == pytest.approx(d_ref, rel=0.01), dt
        else:
            assert math.dist((s.x_m, s.y_m, s.alt_m), (ref.x_m, ref.y_m, ref.alt_m)) < (
                0.5 if isinstance(target, Takeoff) else 0.05), dt
        assert s.energy_used_j == pytest.approx(ref.energy_used_j, rel=0.02), dt


def test_a_long_step_equals_its_substeps() -> None:
    target = GoTo(50.0, 50.0, 20.0)
    state = cruising(0.0)
    one = step(COPTER, state, target, 0.5)
    five = state
    for _ in range(5):
        five = step(COPTER, five, target, 0.1)
    assert one == five


def test_step_is_deterministic_and_leaves_its_inputs_alone() -> None:
    state = cruising(16.0)
    target = Loiter(10.0, 10.0, 60.0, 40.0, True)
    first = step(PLANE, state, target, 0.02)
    assert step(PLANE, state, target, 0.02) == first
    assert state == cruising(16.0)


# --- bad input -----------------------------------------------------------------------------

@pytest.mark.parametrize("dt_s", [0.0, -0.01, math.nan, math.inf])
def test_bad_time_step_is_refused(dt_s: float) -> None:
    with pytest.raises(ValueError, match="dt_s"):
        step(COPTER, cruising(0.0), Hold(0.0, 0.0, 0.0), dt_s)


def test_unknown_params_are_refused() -> None:
    with pytest.raises(ValueError, match="CopterParams"):
        step("copter", cruising(0.0), Hold(0.0, 0.0, 0.0), 0.02)  # type: ignore[arg-type]


@pytest.mark.parametrize("make", [
    lambda: GoTo(math.nan, 0.0, 10.0),
    lambda: GoTo(0.0, 0.0, 10.0, speed_m_s=0.0),
    lambda: Loiter(0.0, 0.0, 10.0, -5.0),
    lambda: Loiter(0.0, 0.0, 10.0, 50.0, speed_m_s=-1.0),
    lambda: VelocityTarget(math.inf, 0.0, 0.0),
    lambda: Takeoff(math.nan),
    lambda: CopterParams(max_speed_m_s=0.0),
    lambda: CopterParams(propulsive_efficiency=1.5),
    lambda: PlaneParams(airspeed_min_m_s=25.0),
    lambda: PlaneParams(bank_max_deg=90.0),
    lambda: PlaneParams(mass_kg=math.nan),
    lambda: RoverParams(cruise_speed_m_s=25.0),  # above its top speed of 20 m/s
    lambda: RoverParams(min_turn_radius_m=-1.0),
])
def test_bad_targets_and_params_raise_a_clear_value_error(make: object) -> None:
    with pytest.raises(ValueError, match=r"must"):
        make()  # type: ignore[operator]


def test_default_params_per_vehicle_type() -> None:
    assert default_params(VehicleType.COPTER) == CopterParams()
    assert default_params(VehicleType.PLANE) == PlaneParams()
    assert default_params(VehicleType.ROVER) == RoverParams()


ANY_TARGET = st.one_of(
    st.builds(GoTo, st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-100, 1e3),
              st.none() | st.floats(0.01, 100)),
    st.builds(VelocityTarget, st.floats(-100, 100), st.floats(-100, 100), st.floats(-50, 50)),
    st.builds(Loiter, st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-100, 1e3),
              st.floats(0, 1e3), st.booleans(), st.none() | st.floats(0.01, 100)),
    st.builds(Hold, st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-100, 1e3)),
    st.builds(Takeoff, st.floats(-100, 1e3)),
    st.sampled_from([Idle(), Land()]),
)
ODD_STATES = st.builds(
    State, st.floats(-1e4, 1e4), st.floats(-1e4, 1e4), st.floats(-50, 1e3),
    st.floats(-50, 50), st.floats(-50, 50), st.floats(-20, 20), st.floats(-10, 10),
    st.floats(-1.5, 1.5), st.floats(-1.5, 1.5), st.floats(0, 50), st.booleans(),
    st.floats(0, 1e6))


@settings(max_examples=300, deadline=None)
@given(params=st.sampled_from([COPTER, PLANE, ROVER]), state=ODD_STATES, target=ANY_TARGET,
       dt_s=st.floats(1e-4, 0.5))
def test_step_never_fails_on_odd_states_and_returns_finite_numbers(
        params: VehicleParams, state: State, target: Target, dt_s: float) -> None:
    """The endpoint may hand over any state (a crash, a reset): step() must stay finite."""
    for _ in range(5):
        state = step(params, state, target, dt_s)
        values = (state.x_m, state.y_m, state.alt_m, state.ve_m_s, state.vn_m_s, state.vu_m_s,
                  state.heading_rad, state.roll_rad, state.pitch_rad, state.airspeed_m_s,
                  state.energy_used_j)
        assert all(math.isfinite(v) for v in values)
        assert state.alt_m >= 0.0 or (isinstance(params, CopterParams) and state.alt_m >= -50)


@pytest.mark.parametrize("params", [COPTER, PLANE, ROVER])
@pytest.mark.parametrize("target", [
    Idle(), Land(), Hold(0.0, 0.0, 10.0), Takeoff(10.0), GoTo(0.0, 0.0, 10.0),
    Loiter(0.0, 0.0, 10.0, 0.0), VelocityTarget(0.0, 0.0, 0.0),
    PosVelTarget(0.0, 0.0, 10.0, 0.0, 0.0, 0.0)])
@pytest.mark.parametrize("start", [
    State(0.0, 0.0, 100.0, 0.0, 0.0, 0.0, 0.0, on_ground=False),  # airborne, no speed at all
    State(0.0, 0.0, -5.0, 0.0, 0.0, -3.0, 0.0, on_ground=False),  # below the ground
    State(0.0, 0.0, 30.0, 0.0, 0.0, 0.0, 0.0, on_ground=True),  # "on the ground" in the air
])
def test_degenerate_states_step_to_finite_sane_states(params: VehicleParams, target: Target,
                                                      start: State) -> None:
    state = start
    for _ in range(50):
        state = step(params, state, target, 0.02)
    values = (state.x_m, state.y_m, state.alt_m, state.ve_m_s, state.vn_m_s, state.vu_m_s,
              state.heading_rad, state.roll_rad, state.pitch_rad, state.airspeed_m_s)
    assert all(math.isfinite(v) for v in values)
    assert state.alt_m >= 0.0
