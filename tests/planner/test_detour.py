"""Route re-planning: keep out of every circle, rejoin the route, match the closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner.detour import OperatingArea, plan_detour
from gcs.planner.route import Route

WIDE = OperatingArea.rectangle(-5000, -5000, 5000, 5000)


def _dense(route: Route, step_m: float = 0.5) -> np.ndarray:
    return route.point_at(np.arange(0.0, route.length_m + step_m, step_m))


def _assert_keeps_out(route: Route, centres: np.ndarray, radii: np.ndarray) -> None:
    pts = _dense(route)
    dist = np.hypot(pts[:, None, 0] - centres[None, :, 0], pts[:, None, 1] - centres[None, :, 1])
    assert np.all(dist >= radii[None, :] * (1.0 - 1e-9))


def _tangent_arc_length(d_m: float, r_m: float) -> float:
    """Shortest path between two points at distance d on opposite sides of a circle's centre,
    on a line through it: two tangent segments and the arc between the tangent points."""
    return 2.0 * math.sqrt(d_m * d_m - r_m * r_m) + r_m * (math.pi - 2.0 * math.acos(r_m / d_m))


@pytest.mark.parametrize("sides", [32, 64, 128])
def test_single_circle_on_a_straight_road_matches_tangents_plus_arc(sides: int) -> None:
    r, half = 100.0, 1000.0
    route = Route.from_waypoints([[-half, 0], [half, 0]])
    d = plan_detour(route, [[0.0, 0.0]], r, WIDE, window_m=5000.0, polygon_sides=sides)
    exact = _tangent_arc_length(half, r)
    assert exact - 1e-9 <= d.route.length_m <= exact / math.cos(math.pi / sides)
    assert d.leave_arc_m == (0.0,) and d.rejoin_arc_m == (2 * half,)
    assert d.added_length_m == pytest.approx(d.route.length_m - 2 * half)


def test_polygon_error_shrinks_with_more_sides() -> None:
    route = Route.from_waypoints([[-1000, 0], [1000, 0]])
    exact = _tangent_arc_length(1000.0, 100.0)
    errs = [
        plan_detour(route, [[0, 0]], 100.0, WIDE, window_m=5000.0, polygon_sides=n).route.length_m
        - exact
        for n in (16, 64)
    ]
    assert 0.0 <= errs[1] < errs[0] / 8.0  # error ~ 1/n^2


def test_default_window_leaves_and_rejoins_three_radii_out() -> None:
    r, half = 100.0, 1000.0
    route = Route.from_waypoints([[-half, 0], [half, 0]])
    d = plan_detour(route, [[0.0, 0.0]], r, WIDE)
    # Leaves at x = -4r (3r of window before the circle's edge), rejoins at x = +4r.
    assert d.leave_arc_m[0] == pytest.approx(half - 4 * r)
    assert d.rejoin_arc_m[0] == pytest.approx(half + 4 * r)
    expected = 2 * (half - 4 * r) + _tangent_arc_length(4 * r, r)
    assert expected - 1e-9 <= d.route.length_m <= expected / math.cos(math.pi / 64)
    # Outside the detour the new route is the old one.
    np.testing.assert_allclose(d.route.point_at(0.0), route.point_at(0.0))
    np.testing.assert_allclose(d.route.point_at(d.route.length_m), route.point_at(2 * half))
    before = d.route.point_at(np.linspace(0.0, d.leave_arc_m[0], 50))
    after = d.route.point_at(np.linspace(d.route.length_m - (half - 4 * r), d.route.length_m, 50))
    assert np.all(route.project(np.vstack((before, after)))[1] < 1e-6)


def test_several_circles_on_a_bent_road_are_all_avoided_and_the_end_is_kept() -> None:
    route = Route.from_waypoints([[0, 0], [1500, 0], [1500, 1200], [3000, 1200]])
    centres = np.array([[700.0, 20.0], [820.0, -40.0], [1490.0, 600.0], [2400.0, 1230.0]])
    radii = np.array([60.0, 60.0, 80.0, 50.0])
    d = plan_detour(route, centres, radii, WIDE)
    _assert_keeps_out(d.route, centres, radii)
    np.testing.assert_allclose(d.route.waypoints_m[-1], [3000.0, 1200.0])
    np.testing.assert_allclose(d.route.waypoints_m[0], [0.0, 0.0])
    assert len(d.leave_arc_m) == 3  # the two overlapping circles need one detour
    assert all(a < b for a, b in zip(d.leave_arc_m, d.rejoin_arc_m, strict=True))
    assert d.added_length_m > 0.0


def test_geofence_forces_the_detour_to_one_side() -> None:
    route = Route.from_waypoints([[-1000, 0], [1000, 0]])
    area = OperatingArea.rectangle(-2000, -2000, 2000, 60)  # no room to pass north
    d = plan_detour(route, [[0.0, 0.0]], 100.0, area, window_m=5000.0)
    pts = _dense(d.route)
    assert np.all(pts[:, 1] <= 60.0 + 1e-9)
    assert np.min(pts[:, 1]) < -99.0
    _assert_keeps_out(d.route, np.array([[0.0, 0.0]]), np.array([100.0]))


def test_non_convex_geofence_is_respected() -> None:
    # The circle sits south of the road, so the short way round is north; a U-shaped area whose
    # notch (x in -50..50, y > 60) covers the circle's north side forces the detour south.
    area = OperatingArea.polygon(
        [
            [-2000, -2000],
            [2000, -2000],
            [2000, 2000],
            [50, 2000],
            [50, 60],
            [-50, 60],
            [-50, 2000],
            [-2000, 2000],
        ]
    )
    route = Route.from_waypoints([[-1000, 0], [1000, 0]])
    centre, radius = np.array([[0.0, -20.0]]), np.array([100.0])
    free = plan_detour(route, centre, radius, WIDE, window_m=5000.0)
    assert np.max(_dense(free.route)[:, 1]) > 79.0
    fenced = plan_detour(route, centre, radius, area, window_m=5000.0)
    pts = _dense(fenced.route)
    assert np.min(pts[:, 1]) < -119.0 and np.max(pts[:, 1]) < 1e-6
    assert area.contains(pts).all()
    _assert_keeps_out(fenced.route, centre, radius)


def test_circle_spanning_the_corridor_has_no_detour() -> None:
    route = Route.from_waypoints([[-1000, 0], [1000, 0]])
    corridor = OperatingArea.rectangle(-2000, -80, 2000, 80)
    with pytest.raises(ValueError, match="No detour"):
        plan_detour(route, [[0.0, 0.0]], 100.0, corridor)


def test_chain_of_circles_across_the_area_has_no_detour() -> None:
    route = Route.from_waypoints([[-1000, 0], [1000, 0]])
    area = OperatingArea.rectangle(-2000, -500, 2000, 500)
    centres = [[0.0, y] for y in np.arange(-450.0, 451.0, 150.0)]
    with pytest.raises(ValueError, match="No detour"):
        plan_detour(route, centres, 100.0, area)


def test_convoy_inside_a_keep_out_circle_is_an_error() -> None:
    route = Route.from_waypoints([[0, 0], [1000, 0]])
    with pytest.raises(ValueError, match="start"):
        plan_detour(route, [[10.0, 0.0]], 50.0, WIDE)


def test_threats_off_the_road_leave_the_route_unchanged() -> None:
    route = Route.from_waypoints([[0, 0], [1000, 0]])
    d = plan_detour(route, [[500.0, 300.0]], 100.0, WIDE)
    np.testing.assert_allclose(d.route.waypoints_m, route.waypoints_m)
    assert d.leave_arc_m == () and d.added_length_m == pytest.approx(0.0)


def test_operating_area_rejects_degenerate_bounds() -> None:
    with pytest.raises(ValueError):
        OperatingArea.rectangle(0, 0, 0, 10)
    with pytest.raises(ValueError):
        OperatingArea.polygon([[0, 0], [1, 1]])


def test_off_road_weight_trades_corner_cutting_for_road() -> None:
    route = Route.from_waypoints([[0, 0], [1000, 0], [1000, 1000]])
    centre, radius = np.array([[960.0, 40.0]]), np.array([50.0])
    shortest = plan_detour(route, centre, radius, WIDE)
    roadish = plan_detour(route, centre, radius, WIDE, off_road_weight=3.0)
    for d in (shortest, roadish):
        _assert_keeps_out(d.route, centre, radius)
        np.testing.assert_allclose(d.route.waypoints_m[-1], [1000.0, 1000.0])
    assert shortest.added_length_m < 0.0  # the geometric shortest path cuts the corner
    assert shortest.route.length_m <= roadish.route.length_m
    off_shortest = shortest.rejoin_arc_m[0] - shortest.leave_arc_m[0]
    off_roadish = roadish.rejoin_arc_m[0] - roadish.leave_arc_m[0]
    assert off_roadish < off_shortest
    with pytest.raises(ValueError, match="off_road_weight"):
        plan_detour(route, centre, radius, WIDE, off_road_weight=0.5)


@pytest.mark.parametrize("seed", range(4))
def test_random_threat_fields_are_avoided(seed: int) -> None:
    route = Route.from_waypoints([[0, 0], [1500, 0], [1500, 1200], [3000, 1200], [3000, 3000]])
    rng = np.random.default_rng(seed)
    centres = route.point_at(rng.uniform(200, route.length_m - 200, 12))
    centres = centres + rng.normal(0, 30, (12, 2))
    radii = rng.uniform(20, 60, 12)
    d = plan_detour(route, centres, radii, OperatingArea.rectangle(-1000, -1000, 4000, 4000))
    _assert_keeps_out(d.route, centres, radii)
    np.testing.assert_allclose(d.route.waypoints_m[[0, -1]], [[0, 0], [3000, 3000]])
    assert len(d.leave_arc_m) == len(d.rejoin_arc_m) >= 1
    assert all(a < b for a, b in zip(d.leave_arc_m, d.rejoin_arc_m, strict=True))
    assert all(b < a for a, b in zip(d.leave_arc_m[1:], d.rejoin_arc_m[:-1], strict=True))
