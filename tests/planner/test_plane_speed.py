"""The distance a dispatched plane loses speeding up to Va (gcs.planner.plane_speed): the closed
form against the ODE integrated by brute force and against the built-in plane's physics
(flown straight, 18 -> 22 m/s), and how the planner's plane T_i counts it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner import plane_times as pt
from gcs.planner.plane_speed import speed_up_lost_m
from gcs.planner.route import Route
from sitl.physics import GoTo, PlaneParams, State, step


def _integrated_lost_m(v0: float, va: float, a: float, tau: float) -> float:
    """de/dt = -min(a, e / tau), lost = integral of e, by small explicit steps."""
    e, lost, dt = va - v0, 0.0, 1e-4
    while e > 1e-7:
        de = min(a, e / tau) * dt
        lost += (e - 0.5 * de) * dt
        e -= de
    return lost


@pytest.mark.parametrize(("v0", "va", "a", "tau"), [
    (18.0, 22.0, 0.7, 3.0), (20.0, 21.0, 0.7, 3.0), (12.0, 28.0, 1.5, 2.0), (15.0, 16.0, 0.2, 4.0)])
def test_lost_distance_is_the_integrated_ramp(v0: float, va: float, a: float, tau: float) -> None:
    assert speed_up_lost_m(v0, va, a, tau) == pytest.approx(
        _integrated_lost_m(v0, va, a, tau), rel=2e-3)


def test_lost_distance_closed_forms_and_validation() -> None:
    # 18 -> 22 m/s at 0.7 m/s^2, tau 3 s: (16 - 4.41) / 1.4 + 0.7 * 9 = 14.58 m (0.66 s at 22)
    assert speed_up_lost_m(18.0, 22.0, 0.7, 3.0) == pytest.approx(14.579, abs=1e-3)
    assert speed_up_lost_m(22.0, 22.0, 0.7, 3.0) == 0.0
    assert speed_up_lost_m(25.0, 22.0, 0.7, 3.0) == 0.0  # already faster: nothing lost
    assert speed_up_lost_m(21.0, 22.0, 0.7, 3.0) == pytest.approx(3.0)  # lag only: e0 tau
    for bad in ((-1.0, 22.0, 0.7, 3.0), (18.0, math.nan, 0.7, 3.0), (18.0, 22.0, 0.0, 3.0),
                (18.0, 22.0, 0.7, -3.0)):
        with pytest.raises(ValueError, match="must be"):
            speed_up_lost_m(*bad)


def test_the_built_in_plane_loses_that_distance_speeding_up() -> None:
    """The built-in plane (sitl.physics, fitted to ArduPlane's TECS) flown straight from 18 to
    22 m/s: the distance it falls behind a plane at 22 m/s throughout."""
    p = PlaneParams()
    s = State(0.0, 0.0, 100.0, 18.0, 0.0, 0.0, 0.0, airspeed_m_s=18.0, on_ground=False)
    dt, duration = 0.02, 40.0
    for _ in range(round(duration / dt)):
        s = step(p, s, GoTo(1e5, 0.0, 100.0, 22.0), dt)
    lost = 22.0 * duration - s.x_m
    assert lost == pytest.approx(speed_up_lost_m(18.0, 22.0, p.accel_m_s2, p.airspeed_tau_s),
                                 abs=0.3)


def test_round_trip_counts_the_ramp_as_time_only() -> None:
    """T_i and A3's reach grow by lost / Va; where the inspection ends (hence the return) is
    the same path, so the rest of T_i only changes by the convoy having driven on."""
    route = Route.from_waypoints([[0.0, 0.0], [2000.0, 0.0]])
    base = pt.PlaneTiming(turn_radius_m=35.0, inspection_radius_m=70.0, loiter_radius_m=49.0,
                          capture_radius_m=73.0)
    ramp = pt.PlaneTiming(turn_radius_m=35.0, inspection_radius_m=70.0, loiter_radius_m=49.0,
                          capture_radius_m=73.0, speed_up_lost_m=14.6)
    pos, head, threat = [[0.0, 100.0]], [0.0], (400.0, 300.0)
    t0 = pt.round_trip_times_s(route, pos, head, threat, 0.0, 0.0, 22.0, base, 5.0)
    t1 = pt.round_trip_times_s(route, pos, head, threat, 0.0, 0.0, 22.0, ramp, 5.0)
    assert t1[0] - t0[0] == pytest.approx(14.6 / 22.0, abs=1e-6)  # a static convoy
    r0 = pt.inspected_by_s(pos, head, [threat], base, 22.0, 5.0)
    r1 = pt.inspected_by_s(pos, head, [threat], ramp, 22.0, 5.0)
    assert np.allclose(r1 - r0, 14.6 / 22.0)
    with pytest.raises(ValueError, match="speed_up_lost_m"):
        pt.PlaneTiming(turn_radius_m=1.0, speed_up_lost_m=-1.0)
