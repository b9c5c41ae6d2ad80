"""Route (A2): polyline geometry, threats ahead (A1), the convoy's motion and the intercept."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.planner.route import Route, intercept_times_s, threats_ahead

L_ROUTE = Route.from_waypoints([[0, 0], [100, 0], [100, 100], [0, 100]])


def test_arc_length_point_and_heading() -> None:
    assert L_ROUTE.length_m == pytest.approx(300.0)
    np.testing.assert_allclose(
        L_ROUTE.point_at([0, 50, 100, 150, 250, 400]),
        [[0, 0], [50, 0], [100, 0], [100, 50], [50, 100], [0, 100]],
    )
    np.testing.assert_allclose(L_ROUTE.heading_at([10, 150, 250]), [0, math.pi / 2, math.pi])


def test_projection_matches_a_dense_brute_force_search() -> None:
    rng = np.random.default_rng(3)
    pts = rng.uniform(-50, 150, (200, 2))
    arc, dist = L_ROUTE.project(pts)
    samples = np.linspace(0.0, L_ROUTE.length_m, 300_001)
    dense = L_ROUTE.point_at(samples)
    for p, a, d in zip(pts, arc, dist, strict=True):
        gaps = np.hypot(*(dense - p).T)
        assert d == pytest.approx(gaps.min(), abs=1e-3)
        assert np.hypot(*(L_ROUTE.point_at(a) - p)) == pytest.approx(d, abs=1e-9)


def test_convoy_moves_at_vg_and_stops_at_the_end() -> None:
    np.testing.assert_allclose(
        L_ROUTE.convoy_arc_m(20.0, 5.0, [0.0, 10.0, 100.0]), [20.0, 70.0, 300.0]
    )
    np.testing.assert_allclose(L_ROUTE.convoy_position(20.0, 5.0, 16.0), [100.0, 0.0])


def test_sub_route_keeps_the_geometry() -> None:
    sub = L_ROUTE.sub_route(50.0, 250.0)
    assert sub.length_m == pytest.approx(200.0)
    np.testing.assert_allclose(sub.waypoints_m, [[50, 0], [100, 0], [100, 100], [50, 100]])


def test_threats_ahead_are_within_d_at_most_m_and_ordered_along_the_route() -> None:
    threats = [[100, 80], [10, 0], [60, 2], [95, 20], [30, 100], [5, 100]]
    found = threats_ahead(
        L_ROUTE, threats, convoy_arc_m=20.0, detection_range_m=200.0, max_threats=3
    )
    # arcs: 180, 10 (behind), 60, 120, 270 (beyond D), 295 (beyond D)
    assert [t.index for t in found] == [2, 3, 0]
    assert [t.ahead_m for t in found] == pytest.approx([40.0, 100.0, 160.0])
    two = threats_ahead(L_ROUTE, threats, 20.0, 200.0, max_threats=2)
    assert [t.index for t in two] == [2, 3]
    narrow = threats_ahead(L_ROUTE, threats, 20.0, 200.0, 3, corridor_half_width_m=3.0)
    assert [t.index for t in narrow] == [2, 0]
    assert threats_ahead(L_ROUTE, np.zeros((0, 2)), 0.0, 10.0, 1) == ()


def test_intercept_on_a_straight_route_matches_the_closed_form() -> None:
    route = Route.from_waypoints([[0, 0], [10_000, 0]])
    va, vg = 20.0, 6.0
    rng = np.random.default_rng(5)
    p = rng.uniform(-500, 2000, (100, 2))
    s0 = rng.uniform(0, 1000, 100)
    t = intercept_times_s(route, p, s0, vg, va)
    # (x0 - s0 - vg t)^2 + y0^2 = va^2 t^2
    dx, dy = p[:, 0] - s0, p[:, 1]
    a, b, c = va**2 - vg**2, 2 * vg * dx, -(dx**2 + dy**2)
    expected = (-b + np.sqrt(b**2 - 4 * a * c)) / (2 * a)
    np.testing.assert_allclose(t, expected, rtol=1e-10)


def test_intercept_when_the_convoy_has_stopped_at_the_end() -> None:
    t = intercept_times_s(L_ROUTE, [[500.0, 500.0]], 290.0, 5.0, 20.0)
    assert t[0] == pytest.approx(math.hypot(500.0, 400.0) / 20.0)


def test_intercept_of_a_uav_already_over_the_convoy_is_zero() -> None:
    assert intercept_times_s(L_ROUTE, [[100.0, 30.0]], 130.0, 5.0, 20.0)[0] == 0.0


def _brute_force_intercept(
    route: Route, p: np.ndarray, s0: float, vg: float, va: float
) -> tuple[float, float]:
    """Dense time sampling up to the bound |p - c(0)| / (Va - Vg): (time, sampling step)."""
    horizon = 1.01 * math.hypot(*(p - route.point_at(s0))) / (va - vg) + 1e-9
    times = np.linspace(0.0, horizon, 400_001)
    gap = np.hypot(*(p - route.convoy_position(s0, vg, times)).T) - va * times
    return float(times[np.argmax(gap <= 0.0)]), horizon / 400_000


@settings(max_examples=40, deadline=None)
@given(
    x=st.floats(-100, 200),
    y=st.floats(-100, 200),
    s0=st.floats(0, 300),
    vg=st.floats(0.5, 15.0),
    ratio=st.floats(1.2, 5.0),
)
def test_intercept_is_the_earliest_meeting_time(
    x: float, y: float, s0: float, vg: float, ratio: float
) -> None:
    va = vg * ratio
    p = np.array([x, y])
    t = float(intercept_times_s(L_ROUTE, p, s0, vg, va)[0])
    met = L_ROUTE.convoy_position(s0, vg, t)
    assert math.hypot(*(p - met)) == pytest.approx(va * t, abs=1e-7)
    brute, step = _brute_force_intercept(L_ROUTE, p, s0, vg, va)
    assert brute - step <= t <= brute + 1e-12


def test_intercept_rejects_a_uav_no_faster_than_the_convoy() -> None:
    with pytest.raises(ValueError, match="below the UAV speed"):
        intercept_times_s(L_ROUTE, [[0.0, 0.0]], 0.0, 20.0, 20.0)


@pytest.mark.parametrize(
    "waypoints", [[[0, 0]], [[0, 0], [0, 0], [1, 1]], [[0, 0], [math.inf, 1]], [[0, 0, 0]]]
)
def test_route_rejects_bad_waypoints(waypoints: list[list[float]]) -> None:
    with pytest.raises(ValueError):
        Route.from_waypoints(waypoints)


def test_intercept_on_a_long_winding_route_is_the_earliest_meeting() -> None:
    # More than 64 waypoints ahead: the solver only scans up to the latest possible meeting.
    rng = np.random.default_rng(3)
    route = Route.from_waypoints(np.cumsum(rng.uniform(-50, 100, (300, 2)), axis=0))
    starts = rng.uniform(-200, 3000, (40, 2))
    arcs = rng.uniform(0, route.length_m, 40)
    t = intercept_times_s(route, starts, arcs, 7.0, 20.0)
    met = route.convoy_position(arcs, 7.0, t)
    np.testing.assert_allclose(np.hypot(*(starts - met).T), 20.0 * t, atol=1e-7)
    for i in range(0, 40, 8):
        brute, step = _brute_force_intercept(route, starts[i], float(arcs[i]), 7.0, 20.0)
        assert brute - step <= t[i] <= brute + 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_intercept_from_one_start_equals_the_general_solver(seed: int) -> None:
    # One start and many convoy arcs (a threat, UAVs leaving it at different times) takes the
    # linear-in-arc shortcut; repeating the start forces the general per-waypoint scan.
    rng = np.random.default_rng(seed)
    route = Route.from_waypoints(np.cumsum(rng.uniform(-50, 100, (120, 2)), axis=0))
    start = rng.uniform(0, 3000, 2)
    arcs = np.concatenate((rng.uniform(0, route.length_m, 500), route.cumulative_m))
    shortcut = intercept_times_s(route, start, arcs, 6.0, 21.0)
    general = intercept_times_s(route, np.tile(start, (arcs.size, 1)), arcs, 6.0, 21.0)
    np.testing.assert_allclose(shortcut, general, rtol=1e-12, atol=1e-12)
    met = route.convoy_position(arcs, 6.0, shortcut)
    np.testing.assert_allclose(np.hypot(*(start - met).T), 21.0 * shortcut, atol=1e-7)
