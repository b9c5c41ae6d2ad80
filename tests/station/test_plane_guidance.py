"""Plane guidance (gcs.station.plane_guidance) and the flight-limit check (plane_limits):
the geometry against closed forms, the slot law's choices, and the fast path flying the plane
scenarios on in-process simulated planes (the same station code as flown runs)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.errors import ScenarioError
from gcs.geo import EnuPoint
from gcs.planner.dubins import Turn
from gcs.planner.moving import moving_schedule
from gcs.planner.static import static_schedule
from gcs.station import plane_guidance as pg
from gcs.station.config import config_from_scenario
from gcs.station.plane_limits import check_flyable, tightest
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import UavRole
from gcs.vehicles.base import FlightLimits, LoiterSetpoint

from .conftest import scenario_with, shipped

LIMITS = FlightLimits(10.0, 30.0, 65.0)


def envelope(v: float = 18.0, va: float = 22.0, limits: FlightLimits | None = LIMITS
             ) -> pg.PlaneEnvelope:
    config = config_from_scenario(shipped("static-plane"))
    from dataclasses import replace
    return pg.PlaneEnvelope.of(replace(config, cruise_speed_m_s=v, dash_speed_m_s=va), limits)


def test_arc_circle_centre_is_r_to_the_left_or_right_of_the_heading() -> None:
    left = pg.arc_circle(10.0, 20.0, math.pi / 2, 100.0, Turn.LEFT)  # heading north
    assert (left.center_x_m, left.center_y_m) == pytest.approx((-90.0, 20.0))
    right = pg.arc_circle(10.0, 20.0, math.pi / 2, 100.0, Turn.RIGHT)
    assert (right.center_x_m, right.center_y_m) == pytest.approx((110.0, 20.0))


def test_static_escort_circle_is_the_protection_orbit_and_holds_every_reference() -> None:
    """Definition 2.2: the orbit's centre is sqrt(R^2 - r^2) from the convoy; every reference
    point of the schedule over a lap lies on that circle."""
    s = static_schedule(95.0, 120.0, 18.0, n_uavs=4, start_time_s=0.0)
    t = np.linspace(0.0, s.period_s, 50)
    refs = s.reference(t, 30.0, -40.0)
    for k, orbit in enumerate(s.orbits):
        assert math.hypot(orbit.center_x_m, orbit.center_y_m) == pytest.approx(
            math.sqrt(120.0**2 - 95.0**2))
        d = np.hypot(refs.x_m[k] - (30.0 + orbit.center_x_m),
                     refs.y_m[k] - (-40.0 + orbit.center_y_m))
        assert np.allclose(d, 120.0)


def test_moving_arc_circle_holds_the_reference_until_the_next_meeting() -> None:
    """Each turn of the weave (Lemma 2.4) is an arc of radius R in the ground frame: the circle
    taken at a time inside a turn contains the reference (the convoy driving straight at V_G)
    for the whole turn, and the turn direction alternates at each meeting."""
    s = moving_schedule(95.0, 120.0, 18.0, convoy_speed_m_s=9.0, n_uavs=3)
    period = s.protection.meeting_period_s
    assert period is not None
    for k in range(3):
        t0 = s.meeting_offsets_s[k] + 0.3 * period
        r0 = s.reference(t0, 9.0 * t0, 0.0)
        turn = pg.moving_turn(s, k, t0)
        assert turn is not None
        circle = pg.arc_circle(float(r0.x_m[k]), float(r0.y_m[k]), float(r0.heading_rad[k]),
                               120.0, turn)
        start = s.meeting_offsets_s[k] + 0.01 * period
        for t in np.linspace(start, start + 0.98 * period, 25):
            r = s.reference(float(t), 9.0 * float(t), 0.0)
            d = math.hypot(float(r.x_m[k]) - circle.center_x_m,
                           float(r.y_m[k]) - circle.center_y_m)
            assert d == pytest.approx(120.0, abs=1e-6)
        assert pg.moving_turn(s, k, t0 + period) == Turn(-int(turn))


def test_slot_speed_speeds_up_behind_slows_ahead_and_stays_in_the_envelope() -> None:
    env = envelope()
    circle = pg.Circle(0.0, 0.0, 120.0, Turn.LEFT)  # counter-clockwise
    here = EnuPoint(120.0, 0.0)
    ahead = EnuPoint(120.0 * math.cos(0.2), 120.0 * math.sin(0.2))  # 24 m ahead (CCW)
    behind = EnuPoint(120.0 * math.cos(-0.2), 120.0 * math.sin(-0.2))
    assert pg.slot_speed_m_s(circle, ahead, here, 18.0, env) == pytest.approx(
        18.0 + 24.0 / pg.SLOT_TIME_CONSTANT_S)
    assert pg.slot_speed_m_s(circle, behind, here, 18.0, env) == pytest.approx(
        18.0 - 24.0 / pg.SLOT_TIME_CONSTANT_S)
    assert pg.slot_speed_m_s(circle, here, here, 18.0, env) == pytest.approx(18.0)
    far_ahead = EnuPoint(120.0 * math.cos(1.5), 120.0 * math.sin(1.5))
    assert pg.slot_speed_m_s(circle, far_ahead, here, 18.0, env) == env.max_speed_m_s
    assert env.min_speed_m_s >= LIMITS.min_airspeed_m_s + pg.SPEED_MARGIN_M_S - 1e-9
    off = EnuPoint(400.0, 0.0)  # not on the circle yet: plain v
    assert pg.slot_speed_m_s(circle, far_ahead, off, 18.0, env) == 18.0


def test_a_slot_far_ahead_is_reached_by_dropping_back_when_that_is_quicker() -> None:
    """With v = 18 in [11.5, 22] dropping back (6.5 m/s) beats catching up (4 m/s) once the slot
    is more than 4 / 10.5 of a lap ahead."""
    env = envelope(limits=FlightLimits(10.0, 23.5, 45.0))
    assert (env.min_speed_m_s, env.max_speed_m_s) == (11.5, 22.0)
    circle = pg.Circle(0.0, 0.0, 120.0, Turn.RIGHT)  # clockwise: ahead is a negative angle
    here = EnuPoint(120.0, 0.0)
    slot_at = EnuPoint(120.0 * math.cos(-0.9 * math.pi), 120.0 * math.sin(-0.9 * math.pi))
    assert pg.slot_speed_m_s(circle, slot_at, here, 18.0, env) == 11.5
    near = EnuPoint(120.0 * math.cos(-0.6 * math.pi), 120.0 * math.sin(-0.6 * math.pi))
    assert pg.slot_speed_m_s(circle, near, here, 18.0, env) == 22.0


def test_radius_trim_makes_a_plane_that_flies_wide_fly_r() -> None:
    """A plane that flies its commanded radius 7 % wide (ArduPlane's EAS2TAS^2 at 700 m): the
    trim converges to a command of R / 1.07."""
    trim = pg.RadiusTrim()
    circle = pg.Circle(0.0, 0.0, 120.0, Turn.LEFT)
    command = 120.0
    for i in range(600):
        flown = 1.07 * command
        command = trim.update(circle, EnuPoint(flown, 0.0), 0.5 * i)
    assert command == pytest.approx(120.0 / 1.07, rel=0.01)
    assert abs(trim.trim_m) <= pg.RADIUS_TRIM_MAX_FRAC * 120.0


def test_inspection_circle_is_inside_the_inspection_radius_but_never_below_r_min() -> None:
    config = config_from_scenario(shipped("figure12-plane"))
    env = pg.PlaneEnvelope.of(config, FlightLimits(10.0, 22.0, 45.0))
    at_v = pg.inspection_loiter_radius_m(config, env, 18.0)
    at_va = pg.inspection_loiter_radius_m(config, env, 22.0)
    assert at_v < config.inspection_radius_m and at_va < config.inspection_radius_m
    assert at_va >= FlightLimits(10.0, 22.0, 45.0).min_turn_radius_m(22.0)


def test_r_below_r_min_fails_before_take_off_with_the_numbers() -> None:
    config = config_from_scenario(scenario_with("static-plane", {
        "turn_radius_m = 120.0": "turn_radius_m = 40.0",
        "camera_radius_m = 95.0": "camera_radius_m = 30.0"}))
    limits = {"uav-1": FlightLimits(10.0, 22.0, 45.0)}
    # R_min = 18^2 / (9.80665 tan 45) = 33.0 m < 40: flyable
    check_flyable(config, limits)
    tight = {"uav-1": FlightLimits(10.0, 22.0, 30.0)}  # 18^2 / (g tan 30) = 57.2 m
    with pytest.raises(ScenarioError, match=r"R = 40 m is below uav-1's minimum turn radius "
                       r"R_min = v\^2 / \(g tan 30 deg\) = 57\.2 m at v = 18 m/s"):
        check_flyable(config, tight)
    with pytest.raises(ScenarioError, match="Va = 22 m/s is above uav-1's maximum airspeed 20"):
        check_flyable(config, {"uav-1": FlightLimits(10.0, 20.0, 45.0)})
    with pytest.raises(ScenarioError, match="v = 18 m/s is below uav-1's minimum airspeed 19"):
        check_flyable(config, {"uav-1": FlightLimits(19.0, 30.0, 45.0)})
    both = tightest({"a": FlightLimits(10.0, 30.0, 65.0), "b": FlightLimits(12.0, 25.0, 45.0)})
    assert both == FlightLimits(12.0, 25.0, 45.0)


async def test_fast_path_refuses_a_tight_scenario_before_any_plane_takes_off(
        tmp_path: Path) -> None:
    s = scenario_with("static-plane", {"turn_radius_m = 120.0": "turn_radius_m = 100.0",
                                        "cruise_speed_m_s = 18.0": "cruise_speed_m_s = 21.0",
                                        "dash_speed_m_s = 22.0": "dash_speed_m_s = 21.5"})
    run = build_fast_station(s, tmp_path / "m.sqlite")
    for v in run.vehicles.values():  # a 10 deg bank limit: R_min at 21 m/s is 255 m
        if v.kind.value == "plane":
            from dataclasses import replace
            v.params = replace(v.params, bank_max_deg=10.0)  # type: ignore[type-var]
    with pytest.raises(ScenarioError, match=r"R = 100 m is below uav-1's minimum turn radius"):
        await start_escort(run.station)
    assert all(not v.armed for v in run.vehicles.values())
    assert run.station.mission.phase.value == "idle"
    run.station.store.close()


async def test_fast_static_planes_fly_their_orbits_and_hold_their_slots(tmp_path: Path) -> None:
    """The whole mission on in-process planes: every escort's setpoint is its orbit (a
    LoiterSetpoint at R in the orbit's direction) and, once formed, the planes fly R and sit
    within 2 s of their slots, and the convoy is always in view."""
    from bench.bench_plane import PlaneSampler

    s = shipped("static-plane")
    run = build_fast_station(s, tmp_path / "m.sqlite")
    sampler = PlaneSampler()
    run.station.hooks.append(sampler)
    await start_escort(run.station)
    await run.station.run()
    m = run.station.mission
    assert m.formed_time_s is not None and m.team_formed
    assert m.plane.limits is not None  # read from the simulated planes
    sps = [pg.plane_setpoint(m, u, pg.PlaneEnvelope.of(m.config, m.plane.limits))
           for u in m.uavs.values()]
    assert all(isinstance(sp, LoiterSetpoint) for sp in sps)
    status = m.protection.status(m)
    for slot in status.slots:
        assert slot.orbit_radius_m == 120.0 and slot.orbit_clockwise is False
        assert slot.orbit_center is not None
        assert slot.orbit_center.distance_xy_m(m.convoy.position) == pytest.approx(
            math.sqrt(120.0**2 - 95.0**2), abs=0.5)
    assert sampler.radius_err_m and max(abs(e) for e in sampler.radius_err_m) <= 0.05 * 120.0
    assert max(abs(e) for e in sampler.slot_err_s) <= 2.0
    assert all(u.role == UavRole.ESCORTING for u in m.uavs.values())
    run.station.store.close()
