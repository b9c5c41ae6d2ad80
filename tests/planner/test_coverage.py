"""Coverage evaluation, and the property that the schedules of Sections 2.2/2.3 cover the convoy
at every sampled time with N UAVs while N - 1 UAVs leave a gap."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from gcs.planner.coverage import evaluate_coverage, schedule_coverage
from gcs.planner.dubins import Turn
from gcs.planner.moving import critical_convoy_speed, moving_schedule
from gcs.planner.static import StaticSchedule, min_uavs_static, static_schedule

PROPERTY = settings(max_examples=25, deadline=None)


def test_evaluate_coverage_by_hand() -> None:
    t = np.arange(10.0)
    convoy = np.zeros(10)
    # one UAV: in view at samples 0-2 and 6-9, out at 3-5 (3 samples -> gap 6 - 3 = 3 s)
    ux = np.array([[0, 0.5, 1.0, 2, 3, 2, 1.0, 0, 0, 0]], dtype=float)
    report = evaluate_coverage(t, ux, 0 * ux, convoy, convoy, camera_radius_m=1.0)
    assert report.fraction_covered == pytest.approx(0.7)
    assert report.longest_gap_s == pytest.approx(3.0)
    np.testing.assert_array_equal(report.covered, [1, 1, 1, 0, 0, 0, 1, 1, 1, 1])
    # a second UAV fills the gap; any UAV in view covers the sample
    both = np.vstack([ux, [[5, 5, 5, 0, 0, 0, 5, 5, 5, 5]]])
    report = evaluate_coverage(t, both, 0 * both, convoy, convoy, camera_radius_m=1.0)
    assert report.fraction_covered == 1.0 and report.longest_gap_s == 0.0
    # the convoy moves: distance is to the convoy, not to the origin
    moving = evaluate_coverage(t, t[None, :] + 0.5, 0 * t[None, :], t, 0 * t, camera_radius_m=1.0)
    assert moving.fraction_covered == 1.0
    # a gap that runs to the end is measured to the last sample
    tail = evaluate_coverage(t, np.where(t < 7, 0.0, 9.0)[None, :], 0 * ux, convoy, convoy,
                             camera_radius_m=1.0)
    assert tail.longest_gap_s == pytest.approx(2.0)


def test_evaluate_coverage_rejects_bad_input() -> None:
    t = np.arange(5.0)
    with pytest.raises(ValueError, match="shape"):
        evaluate_coverage(t, np.zeros((2, 4)), np.zeros((2, 4)), 0.0, 0.0, camera_radius_m=1.0)
    with pytest.raises(ValueError, match="increasing"):
        evaluate_coverage(t[::-1], np.zeros((1, 5)), np.zeros((1, 5)), 0.0, 0.0,
                          camera_radius_m=1.0)
    with pytest.raises(ValueError, match="camera_radius_m"):
        evaluate_coverage(t, np.zeros((1, 5)), np.zeros((1, 5)), 0.0, 0.0, camera_radius_m=-1.0)


static_cases = st.fixed_dictionaries({
    "ratio": st.floats(0.05, 0.95),
    "turn_radius_m": st.floats(20.0, 500.0),
    "speed_m_s": st.floats(5.0, 60.0),
    "start_time_s": st.floats(-100.0, 100.0),
    "diameter_angle_rad": st.floats(-math.pi, math.pi),
    "turn": st.sampled_from([Turn.LEFT, Turn.RIGHT]),
    "layout": st.sampled_from(["rotated", "shared"]),
    "convoy": st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
})


def _static(case: dict, n_uavs: int | None = None) -> StaticSchedule:
    return static_schedule(
        case["ratio"] * case["turn_radius_m"], case["turn_radius_m"], case["speed_m_s"],
        n_uavs=n_uavs, start_time_s=case["start_time_s"], turn=case["turn"],
        diameter_angle_rad=case["diameter_angle_rad"], layout=case["layout"],
    )


@PROPERTY
@given(static_cases)
def test_static_schedule_covers_every_sampled_time(case: dict) -> None:
    sched = _static(case)
    r = case["ratio"] * case["turn_radius_m"]
    assert sched.n_uavs == min_uavs_static(r, case["turn_radius_m"])
    t = sched.start_time_s + np.linspace(0.0, 2.0 * sched.period_s, 6001)
    cx, cy = case["convoy"]
    report = schedule_coverage(sched, t, cx, cy, camera_radius_m=r)
    assert report.fraction_covered == 1.0
    assert report.longest_gap_s == 0.0


@PROPERTY
@given(static_cases, st.data())
def test_static_team_one_short_leaves_a_gap(case: dict, data: st.DataObject) -> None:
    r = case["ratio"] * case["turn_radius_m"]
    n = min_uavs_static(r, case["turn_radius_m"]) - 1
    sched = _static(case, n_uavs=n)
    period, inside = sched.period_s, sched.time_inside_s
    uncovered_per_period = period - n * inside  # > 0: no phasing of n UAVs can avoid a gap
    assume(uncovered_per_period > 1e-3 * period)
    even_gap = period / n - inside
    dt = min(period / 4000, uncovered_per_period / (3 * n))
    t = sched.start_time_s + np.arange(0.0, period, dt)
    cx, cy = case["convoy"]
    report = schedule_coverage(sched, t, cx, cy, camera_radius_m=r)
    assert report.fraction_covered < 1.0
    assert report.longest_gap_s == pytest.approx(even_gap, abs=2 * dt)
    assert sched.longest_gap_s == pytest.approx(even_gap, rel=1e-9)
    # arbitrary (not evenly spaced) entry times of n UAVs leave a gap too
    offsets = data.draw(st.lists(st.floats(0.0, period), min_size=n, max_size=n))
    shuffled = StaticSchedule(sched.camera_radius_m, sched.orbits, tuple(offsets),
                              sched.altitudes_m, sched.start_time_s, sched.layer_spacing_m)
    assert schedule_coverage(shuffled, t, cx, cy, camera_radius_m=r).fraction_covered < 1.0


moving_cases = st.fixed_dictionaries({
    "ratio": st.floats(0.05, 0.9),
    "turn_radius_m": st.floats(20.0, 400.0),
    "speed_m_s": st.floats(5.0, 60.0),
    "convoy_fraction": st.floats(0.05, 0.97),  # of the critical speed V*_G
    "convoy_heading_rad": st.floats(-math.pi, math.pi),
    "start_time_s": st.floats(-50.0, 50.0),
    "first_turn": st.sampled_from([Turn.LEFT, Turn.RIGHT]),
    "convoy_start": st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
})


def _moving(case: dict, n_uavs: int | None = None):
    r = case["ratio"] * case["turn_radius_m"]
    vstar = critical_convoy_speed(r, case["turn_radius_m"], case["speed_m_s"])
    vg = case["convoy_fraction"] * vstar
    sched = moving_schedule(
        r, case["turn_radius_m"], case["speed_m_s"], convoy_speed_m_s=vg,
        convoy_heading_rad=case["convoy_heading_rad"], n_uavs=n_uavs,
        start_time_s=case["start_time_s"], first_turn=case["first_turn"],
    )
    return r, vg, sched


def _track(case: dict, vg: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x0, y0 = case["convoy_start"]
    phi = case["convoy_heading_rad"]
    return x0 + vg * t * math.cos(phi), y0 + vg * t * math.sin(phi)


@PROPERTY
@given(moving_cases)
def test_moving_schedule_covers_every_sampled_time(case: dict) -> None:
    r, vg, sched = _moving(case)
    period = sched.protection.meeting_period_s
    assert period is not None and sched.n_uavs == sched.protection.min_uavs
    t = sched.start_time_s + np.linspace(0.0, 2.0 * period, 6001)
    cx, cy = _track(case, vg, t)
    report = schedule_coverage(sched, t, cx, cy, camera_radius_m=r)
    assert report.fraction_covered == 1.0


@PROPERTY
@given(moving_cases)
def test_moving_team_one_short_leaves_a_gap(case: dict) -> None:
    r, vg, full = _moving(case)
    n = full.protection.min_uavs - 1
    assume(n >= 1)
    _, _, sched = _moving(case, n_uavs=n)
    period = sched.protection.meeting_period_s
    window = sched.protection.time_in_view_per_meeting_s
    assert period is not None and window is not None
    gap = period / n - window
    assume(gap > 1e-3 * period)
    dt = min(period / 4000, gap / 4)
    t = sched.start_time_s + np.arange(0.0, period, dt)
    cx, cy = _track(case, vg, t)
    report = schedule_coverage(sched, t, cx, cy, camera_radius_m=r)
    assert report.fraction_covered < 1.0
    assert report.longest_gap_s == pytest.approx(gap, abs=2 * dt)


@pytest.mark.parametrize("k", [3, 4, 6, 9])
def test_touching_windows_still_cover(k: int) -> None:
    """r/R = sin(pi/k): k UAVs hand over exactly at the circle's edge (r/R = 0.5 -> 6)."""
    big_r = 100.0
    r = big_r * math.sin(math.pi / k)
    sched = static_schedule(r, big_r, 20.0)
    assert sched.n_uavs == k
    t = np.linspace(0.0, sched.period_s, 20 * k * 100 + 1)  # includes every hand-over instant
    report = schedule_coverage(sched, t, 0.0, 0.0, camera_radius_m=r)
    assert report.fraction_covered == 1.0
