"""What ArduPlane's L1 controller flies (gcs.station.plane_l1, FlightLimits' L1 turn) and how the
station uses it for a dispatched plane: closed forms against brute force and against the
simulator's fitted model, validation, and the planner's R_a."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gcs.station import plane_guidance as pg
from gcs.station import plane_l1
from gcs.station.config import config_from_scenario
from gcs.station.plane_limits import tightest
from gcs.vehicles.base import FlightLimits
from sitl.plane import l1_loiter_radius_m

from .conftest import shipped

L1_LIMITS = FlightLimits(10.0, 30.0, 65.0, 15.0, 0.75)  # ArduPlane SITL's own parameters


def test_l1_turn_radius_is_the_largest_acceleration_of_the_l1_law() -> None:
    """Brute force over the L1 law a = K_L1 v^2 / L1 sin(clip(Nu, +-pi/2)), K_L1 = 4 zeta^2,
    L1 = zeta T v / pi: the tightest turn v^2 / max|a| is v T / (4 pi zeta)."""
    for v, period, zeta in ((22.0, 15.0, 0.75), (18.0, 20.0, 0.8), (30.0, 10.0, 0.6)):
        nu = np.linspace(-math.pi, math.pi, 20001)
        l1 = zeta * period * v / math.pi
        a = 4.0 * zeta * zeta * v * v / l1 * np.sin(np.clip(nu, -math.pi / 2, math.pi / 2))
        lim = FlightLimits(10.0, 35.0, 65.0, period, zeta)
        assert lim.l1_turn_radius_m(v) == pytest.approx(v * v / float(np.max(np.abs(a))),
                                                        rel=1e-6)
    # 22 m/s, T = 15 s, zeta = 0.75: 330 / (3 pi) = 35.0 m, above R_min = 23.0 m at 65 deg
    assert L1_LIMITS.l1_turn_radius_m(22.0) == pytest.approx(35.01, abs=0.01)
    assert L1_LIMITS.min_turn_radius_m(22.0) == pytest.approx(23.0, abs=0.05)
    # as flown: the airframe achieves eta = 0.72 of the demand, 35.0 / 0.72 = 48.6 m
    cap = plane_l1.capture_turn_radius_m
    assert cap(L1_LIMITS, 22.0) == pytest.approx(35.01 / 0.72, abs=0.02)
    # no L1 (the in-process planes): the bank limit alone; a 15 deg bank is wider than L1's
    no_l1 = FlightLimits(10.0, 30.0, 65.0)
    assert no_l1.l1_turn_radius_m(22.0) == 0.0
    assert cap(no_l1, 22.0) == no_l1.min_turn_radius_m(22.0)
    shallow = FlightLimits(10.0, 30.0, 15.0, 15.0, 0.75)
    assert cap(shallow, 22.0) == shallow.min_turn_radius_m(22.0)


@pytest.mark.parametrize(("period", "damping"), [
    (15.0, None), (None, 0.75), (0.0, 0.75), (15.0, -1.0), (math.nan, 0.75), (15.0, math.inf)])
def test_flight_limits_refuse_half_or_bad_l1_tuning(period: float | None,
                                                   damping: float | None) -> None:
    with pytest.raises(ValueError, match=r"NAVL1|l1_"):
        FlightLimits(10.0, 30.0, 65.0, period, damping)


def test_fleet_envelope_keeps_the_widest_l1_turn() -> None:
    both = tightest({"a": FlightLimits(10.0, 30.0, 65.0, 15.0, 0.75),
                     "b": FlightLimits(12.0, 25.0, 45.0, 20.0, 0.8),
                     "c": FlightLimits(11.0, 28.0, 50.0)})
    assert (both.l1_period_s, both.l1_damping) == (20.0, 0.8)
    assert both.l1_turn_radius_m(22.0) == pytest.approx(22.0 * 20.0 / (4 * math.pi * 0.8))
    assert tightest({"c": FlightLimits(11.0, 28.0, 50.0)}).l1_period_s is None


def test_loiter_closed_form_is_the_simulators_fitted_model_and_inverts() -> None:
    """flown_radius_m is sitl.plane.l1_loiter_radius_m (fitted to real ArduPlane SITL);
    command_radius_m is its inverse wherever the circle can be flown."""
    for cmd, v, amsl, period in ((25.0, 22.0, 684.0, 15.0), (120.0, 18.0, 0.0, 15.0),
                                 (60.0, 28.0, 1500.0, 20.0), (3.0, 16.0, 684.0, 12.0)):
        flown = plane_l1.flown_radius_m(cmd, v, amsl, period)
        assert flown == pytest.approx(l1_loiter_radius_m(cmd, v, amsl, period), rel=1e-12)
        assert flown > plane_l1.min_flown_radius_m(v, period)
        back = plane_l1.command_radius_m(flown, v, amsl, period)
        assert back == pytest.approx(cmd, rel=1e-9)
    # the limit as the command goes to 0 (sqrt(c) v: 32.8 m at 22 m/s; real SITL flew 33 m)
    small = plane_l1.flown_radius_m(1e-9, 22.0, 684.0, 15.0)
    assert small == pytest.approx(plane_l1.min_flown_radius_m(22.0, 15.0), rel=1e-6)
    assert plane_l1.min_flown_radius_m(22.0, 15.0) == pytest.approx(32.8, abs=0.1)
    # figure12-plane's inspection circle: 49 m flown at 22 m/s, 684 m AMSL needs about 25 m
    assert plane_l1.command_radius_m(49.0, 22.0, 684.0, 15.0) == pytest.approx(25.4, abs=0.2)
    # a circle below that limit cannot be commanded
    assert plane_l1.command_radius_m(32.0, 22.0, 684.0, 15.0) is None
    assert plane_l1.eas2tas_squared(0.0) == pytest.approx(1.0)
    assert plane_l1.eas2tas_squared(684.0) == pytest.approx(1.068, abs=0.001)


@pytest.mark.parametrize("call", [
    lambda: plane_l1.flown_radius_m(-1.0, 22.0, 0.0, 15.0),
    lambda: plane_l1.flown_radius_m(10.0, 0.0, 0.0, 15.0),
    lambda: plane_l1.command_radius_m(math.nan, 22.0, 0.0, 15.0),
    lambda: plane_l1.command_radius_m(50.0, 22.0, math.inf, 15.0),
    lambda: plane_l1.min_flown_radius_m(22.0, 0.0),
])
def test_loiter_closed_form_refuses_bad_input(call: object) -> None:
    with pytest.raises(ValueError, match="must be"):
        call()  # type: ignore[operator]


def test_dispatched_plane_is_timed_with_l1s_turn_and_commanded_the_trimmed_circle() -> None:
    """With an L1 controller the planner's R_a is L1's turn at Va, and the inspection circle
    is commanded so that the loiter *flies* the planned one; without, both are as before."""
    config = config_from_scenario(shipped("figure12-plane"))
    alt = config.escort_altitude_m
    timing = pg.dispatch_timing(config, L1_LIMITS)
    assert timing.turn_radius_m == pytest.approx(L1_LIMITS.l1_turn_radius_m(22.0) / 0.72)
    env = pg.PlaneEnvelope.of(config, L1_LIMITS)
    cmd = pg.inspection_command_radius_m(config, env, 22.0, alt)
    assert timing.loiter_radius_m == pytest.approx(0.7 * config.inspection_radius_m)
    assert plane_l1.flown_radius_m(cmd, 22.0, config.home_alt_amsl_m + alt, 15.0) == (
        pytest.approx(timing.loiter_radius_m))
    assert cmd < 0.6 * timing.loiter_radius_m  # about 25 m for 49 m
    plain = FlightLimits(10.0, 30.0, 65.0)
    assert pg.dispatch_timing(config, plain).turn_radius_m == plain.min_turn_radius_m(22.0)
    assert pg.dispatch_timing(config, None).turn_radius_m == 0.0
    env0 = pg.PlaneEnvelope.of(config, plain)
    assert pg.inspection_command_radius_m(config, env0, 22.0, alt) == (
        pg.inspection_loiter_radius_m(config, env0, 22.0))
    # an inspection radius so small the L1 loiter cannot fly 0.7 of it: the circle is the
    # smallest it flies (with the margin), and that is what the planner times
    tiny = replace(config, inspection_radius_m=30.0)
    env_t = pg.PlaneEnvelope.of(tiny, L1_LIMITS)
    flown = pg.inspection_loiter_radius_m(tiny, env_t, 22.0)
    assert flown == pytest.approx(pg.RADIUS_MARGIN * plane_l1.min_flown_radius_m(22.0, 15.0))
    assert pg.dispatch_timing(tiny, L1_LIMITS).loiter_radius_m == flown
