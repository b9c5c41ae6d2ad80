"""Plane dispatch times (gcs.planner.plane_times) against brute force, closed forms and the
chapter's straight lines (R -> 0)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner import dispatch as pd
from gcs.planner import plane_times as pt
from gcs.planner.dubins import Turn, propagate, propagate_path
from gcs.planner.fuel import ConstantRateFuelModel
from gcs.planner.route import Route

R = 50.0


def brute_to_disc(x: float, y: float, h: float, qx: float, qy: float, rho: float,
                  radius: float = R) -> tuple[float, float]:
    """Shortest sampled path (first turn for t1 on a grid, then straight or either turn, both
    sampled densely) until within ``rho`` of q; returns (length, resolution of the grids)."""
    n1, n2 = 721, 1200
    t1 = np.linspace(0.0, 2.0 * math.pi * radius, n1)
    far = math.hypot(qx - x, qy - y) + (2.0 * math.pi + 3.0) * radius
    t2 = np.linspace(0.0, far, n2)
    best = math.inf
    for s1 in (1, -1):
        first = propagate(x, y, h, s1, t1, speed_m_s=1.0, turn_radius_m=radius)
        for s2 in (0, 1, -1):
            st = propagate(first.x_m[:, None], first.y_m[:, None], first.heading_rad[:, None],
                           s2, t2[None, :], speed_m_s=1.0, turn_radius_m=radius)
            inside = np.hypot(st.x_m - qx, st.y_m - qy) <= rho
            hit = inside.any(axis=1)
            if hit.any():
                k = np.argmax(inside, axis=1)
                best = min(best, float(np.min((t1 + t2[k])[hit])))
    return best, (t1[1] - t1[0]) * 2.0 + (t2[1] - t2[0]) * 2.0


def _outside_both_turn_circles(x: float, y: float, h: float, qx: float, qy: float,
                               radius: float) -> bool:
    return all(math.hypot(qx - (x - s * radius * math.sin(h)), qy - (y + s * radius * math.cos(h)))
               > radius * 1.05 for s in (1, -1))


def test_to_disc_is_the_shortest_sampled_path_away_from_the_turn_circles() -> None:
    rng = np.random.default_rng(7)
    checked = 0
    while checked < 5:
        h = float(rng.uniform(-math.pi, math.pi))
        dist, bearing = float(rng.uniform(60.0, 350.0)), float(rng.uniform(-math.pi, math.pi))
        qx, qy, rho = dist * math.cos(bearing), dist * math.sin(bearing), float(rng.uniform(0, 70))
        if not _outside_both_turn_circles(0.0, 0.0, h, qx, qy, R) or dist <= rho:
            continue
        end = pt.to_disc(0.0, 0.0, h, qx, qy, rho, R)
        brute, res = brute_to_disc(0.0, 0.0, h, qx, qy, rho)
        closed = float(end.length_m)
        assert closed <= brute + 1e-6  # nothing sampled is shorter
        assert brute - closed <= res  # and the sampled optimum is it, to the grid's resolution
        assert math.hypot(float(end.x_m) - qx, float(end.y_m) - qy) == pytest.approx(rho,
                                                                                   abs=1e-6)
        checked += 1


def test_to_disc_near_the_vehicle_is_an_upper_bound_within_15_percent() -> None:
    """A centre inside a turn circle: the CC path cut at the disc is never shorter than the
    sampled optimum (it is a path), and not more than 15 % longer (the docstring's bound)."""
    rng = np.random.default_rng(3)
    for _ in range(4):
        a, rr = float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(0.0, 0.95 * R))
        qx, qy, rho = rr * math.cos(a), R + rr * math.sin(a), float(rng.uniform(0.0, 20.0))
        if math.hypot(qx, qy) <= rho:
            continue
        closed = float(pt.to_disc(0.0, 0.0, 0.0, qx, qy, rho, R).length_m)
        brute, res = brute_to_disc(0.0, 0.0, 0.0, qx, qy, rho)
        assert closed >= brute - res
        assert closed <= 1.15 * brute


def test_to_disc_closed_forms() -> None:
    # straight ahead: no turn
    assert float(pt.to_disc(0, 0, 0, 500, 0, 40, R).length_m) == pytest.approx(460.0)
    # a point abeam to the left: a left turn until the tangent points at q (heading
    # pi/2 + asin(R / d_c), d_c from the turn's centre (0, R)), then the tangent
    qx, qy = 0.0, 300.0
    d_c = 300.0 - R
    phi = math.pi / 2 + math.asin(R / d_c)
    assert float(pt.to_disc(0, 0, 0, qx, qy, 0.0, R).length_m) == pytest.approx(
        R * phi + math.sqrt(d_c**2 - R**2))
    # right behind it: more than a half turn either way (pi + 2 atan(R / 400)), then 400 m
    back = float(pt.to_disc(0, 0, 0, -400, 0, 0.0, R).length_m)
    assert back == pytest.approx(R * (math.pi + 2 * math.atan(R / 400)) + 400.0, rel=1e-9)
    # already inside the disc: nothing to fly
    assert float(pt.to_disc(0, 0, 1.0, 10, 0, 20, R).length_m) == 0.0


def test_to_disc_at_zero_radius_is_the_straight_line() -> None:
    rng = np.random.default_rng(1)
    x, y, h = rng.uniform(-500, 500, 20), rng.uniform(-500, 500, 20), rng.uniform(-3, 3, 20)
    qx, qy, rho = rng.uniform(-500, 500, 20), rng.uniform(-500, 500, 20), rng.uniform(0, 50, 20)
    line = np.maximum(np.hypot(qx - x, qy - y) - rho, 0.0)
    np.testing.assert_allclose(pt.to_disc(x, y, h, qx, qy, rho, 0.0).length_m, line)
    # and the turn's contribution vanishes with R (at most pi R + 2 R more)
    tiny = pt.to_disc(x, y, h, qx, qy, rho, 1e-3).length_m
    assert np.all(tiny >= line - 1e-9) and np.all(tiny <= line + (math.pi + 2) * 1e-3 + 1e-9)


def test_join_circle_path_ends_on_the_circle_in_its_direction() -> None:
    rng = np.random.default_rng(5)
    x, y, h = rng.uniform(-300, 300, 30), rng.uniform(-300, 300, 30), rng.uniform(-3, 3, 30)
    keep = np.hypot(x, y) > 130.0
    x, y, h = x[keep], y[keep], h[keep]
    for clockwise in (False, True):
        sign, turn, straight, at = pt.join_circle(x, y, h, 0.0, 0.0, 60.0, clockwise, 30.0)
        assert np.all(np.isfinite(turn))
        for i in range(x.shape[0]):
            end = propagate_path(x[i], y[i], h[i], [(Turn(int(sign[i])), 30.0 * turn[i]),
                                                    (Turn.STRAIGHT, straight[i])],
                                 speed_m_s=1.0, turn_radius_m=30.0)
            ex, ey = float(end.x_m), float(end.y_m)
            assert math.hypot(ex, ey) == pytest.approx(60.0, abs=1e-6)
            assert math.atan2(ey, ex) == pytest.approx(math.remainder(at[i], 2 * math.pi),
                                                       abs=1e-6)
            lam = -1.0 if clockwise else 1.0  # tangent, in the circle's direction
            assert math.remainder(float(end.heading_rad) - (at[i] + lam * math.pi / 2),
                                  2 * math.pi) == pytest.approx(0.0, abs=1e-6)


def test_inspection_exit_goes_round_the_loiter_circle() -> None:
    timing = pt.PlaneTiming(turn_radius_m=20.0, inspection_radius_m=70.0, loiter_radius_m=50.0)
    x, y, h = np.array([70.0]), np.array([0.0]), np.array([math.pi])  # radially inward
    sign, turn, straight, at = pt.join_circle(x, y, h, 0.0, 0.0, 50.0, False, 20.0)
    join_m = 20.0 * float(turn[0]) + float(straight[0])
    assert int(sign[0]) == -1  # a right turn onto the counter-clockwise circle
    extra = 100.0
    ex, ey, eh = pt.inspection_exit(x, y, h, (0.0, 0.0), timing, 10.0, (join_m + extra) / 10.0)
    beta = float(at[0]) + extra / 50.0
    assert (float(ex[0]), float(ey[0])) == pytest.approx((50 * math.cos(beta),
                                                         50 * math.sin(beta)))
    assert math.remainder(float(eh[0]) - beta - math.pi / 2, 2 * math.pi) == pytest.approx(0.0)


def _route() -> Route:
    return Route.from_waypoints([[0.0, 0.0], [600.0, 0.0], [600.0, 600.0]])


def test_intercept_closed_form_head_on_and_chasing() -> None:
    route = Route.from_waypoints([[0.0, 0.0], [5000.0, 0.0]])
    # a plane 100 m behind the convoy, heading along the road: (gap - r) / (Va - Vg)
    t = pt.intercept_times_s(route, -100.0, 0.0, 0.0, 0.0, 5.0, 20.0, R, 30.0)
    assert float(t[0]) == pytest.approx(70.0 / 15.0, rel=1e-9)
    # static convoy (Vg = 0): the path to the disc over Va
    t0 = pt.intercept_times_s(route, 300.0, 300.0, 2.0, 1000.0, 0.0, 20.0, R, 30.0)
    d = pt.to_disc(300.0, 300.0, 2.0, 1000.0, 0.0, 30.0, R)
    assert float(t0[0]) == pytest.approx(float(d.length_m) / 20.0, rel=1e-9)


def test_intercept_is_the_earliest_time_found_by_a_dense_scan() -> None:
    route = _route()
    rng = np.random.default_rng(11)
    x, y, h = rng.uniform(-200, 800, 5), rng.uniform(-200, 800, 5), rng.uniform(-3, 3, 5)
    arcs = rng.uniform(0, 900, 5)
    got = pt.intercept_times_s(route, x, y, h, arcs, 5.0, 22.0, 49.0, 73.0)
    for i in range(5):
        ts = np.arange(0.0, 200.0, 0.01)
        c = route.point_at(np.clip(arcs[i] + 5.0 * ts, 0, route.length_m))
        late = pt.to_disc(x[i], y[i], h[i], c[:, 0], c[:, 1], 73.0, 49.0).length_m / 22.0 - ts
        first = ts[int(np.argmax(late <= 0.0))]
        assert float(got[i]) == pytest.approx(first, abs=0.011)


def test_zero_radius_round_trip_and_rejoin_are_the_chapters_lines() -> None:
    route = _route()
    rng = np.random.default_rng(2)
    pos = rng.uniform(-100, 700, (6, 2))
    heads = rng.uniform(-3, 3, 6)
    zero = pt.PlaneTiming(turn_radius_m=0.0)
    np.testing.assert_allclose(
        pt.round_trip_times_s(route, pos, heads, (300.0, 80.0), 120.0, 4.0, 20.0, zero, 5.0),
        pd.round_trip_times_s(route, pos, (300.0, 80.0), 120.0, 4.0, 20.0, 5.0), rtol=1e-12)
    esc = np.array([True, False, False, True, False, False])
    np.testing.assert_allclose(
        pt.rejoin_times_s(route, pos, heads, esc, 120.0, 4.0, 20.0, zero),
        pd.rejoin_times_s(route, pos, esc, 120.0, 4.0, 20.0), rtol=1e-12)


def test_turns_only_add_time() -> None:
    route = _route()
    rng = np.random.default_rng(4)
    pos, heads = rng.uniform(-100, 700, (8, 2)), rng.uniform(-3, 3, 8)
    line = pd.round_trip_times_s(route, pos, (300.0, 80.0), 120.0, 4.0, 20.0, 5.0)
    turning = pt.round_trip_times_s(route, pos, heads, (300.0, 80.0), 120.0, 4.0, 20.0,
                                    pt.PlaneTiming(turn_radius_m=40.0), 5.0)
    assert np.all(turning >= line - 1e-9) and np.any(turning > line + 1.0)


def _decide(team: pd.Team, plane: pt.PlaneTiming | None) -> pd.DispatchDecision:
    return pd.decide_dispatch(
        Route.from_waypoints([[0.0, 0.0], [2000.0, 0.0]]), 0.0, 4.0, 20.0, team,
        [[400.0, 0.0]], ConstantRateFuelModel(1e-4), weight_kg=2.0, altitude_m=100.0,
        detection_range_m=600.0, max_threats=3, inspection_time_s=5.0, plane=plane)


def test_a_plane_heading_away_is_not_sent_when_one_heads_there() -> None:
    # two escorts the same distance from the threat: the copter model cannot tell them apart
    # (it sends the first); with headings, the one flying towards the threat is sent
    pos, fuel, roles = [[0.0, 100.0], [0.0, -100.0]], [0.0, 0.0], [0, 0]
    copter = _decide(pd.Team.from_arrays(pos, fuel, roles), None)
    assert copter.round_trip_times_s[0] == pytest.approx(copter.round_trip_times_s[1])
    team = pd.Team.from_arrays(pos, fuel, roles, headings_rad=[math.pi, 0.0])
    plane = _decide(team, pt.PlaneTiming(turn_radius_m=60.0, inspection_radius_m=70.0,
                                         loiter_radius_m=50.0, capture_radius_m=73.0))
    assert plane.chosen_uav == 1
    assert plane.round_trip_times_s[0] > plane.round_trip_times_s[1] + 3.0


def test_bad_input_is_refused_in_one_sentence() -> None:
    with pytest.raises(ValueError, match="headings_rad"):
        pd.Team.from_arrays([[0, 0], [1, 1]], [0, 0], [0, 0], headings_rad=[0.0])
    with pytest.raises(ValueError, match="headings_rad"):
        pd.Team.from_arrays([[0, 0]], [0], [0], headings_rad=[math.nan])
    with pytest.raises(ValueError, match="headings_rad"):
        _decide(pd.Team.from_arrays([[0, 0]], [0], [0]), pt.PlaneTiming(turn_radius_m=10.0))
    with pytest.raises(ValueError, match="turn_radius_m"):
        pt.PlaneTiming(turn_radius_m=-1.0)
    with pytest.raises(ValueError, match="capture_radius_m"):
        pt.PlaneTiming(turn_radius_m=1.0, capture_radius_m=math.inf)
    with pytest.raises(ValueError, match="disc_radius_m"):
        pt.to_disc(0, 0, 0, 1, 1, -1.0, R)
    with pytest.raises(ValueError, match="finite"):
        pt.to_disc(0, 0, math.nan, 1, 1, 1.0, R)
    with pytest.raises(ValueError, match="convoy_speed_m_s"):
        pt.intercept_times_s(_route(), 0, 0, 0, 0, 25.0, 20.0, R)


def test_outbound_is_the_joining_path_up_to_the_inspection_radius() -> None:
    """Far from the threat the outbound path is join_circle's turn and tangent onto the
    inspection loiter circle: after its length the plane is exactly at the inspection radius,
    a metre earlier outside it; it is never shorter than the shortest path to that disc."""
    timing = pt.PlaneTiming(turn_radius_m=30.0, inspection_radius_m=70.0, loiter_radius_m=50.0)
    rng = np.random.default_rng(9)
    pos, head = rng.uniform(-600, 600, (12, 2)), rng.uniform(-3, 3, 12)
    keep = np.hypot(pos[:, 0], pos[:, 1]) > 200.0
    pos, head = pos[keep], head[keep]
    go = pt.outbound(pos, head, (0.0, 0.0), timing)
    sign, turn, _straight, _at = pt.join_circle(pos[:, 0], pos[:, 1], head, 0.0, 0.0, 50.0,
                                                False, 30.0)
    shortest = pt.to_disc(pos[:, 0], pos[:, 1], head, 0.0, 0.0, 70.0, 30.0).length_m
    for i in range(pos.shape[0]):
        arc = 30.0 * float(turn[i])
        for back, want in ((0.0, 70.0), (1.0, None)):
            run = float(go.length_m[i]) - back
            segs = [(Turn(int(sign[i])), min(run, arc)), (Turn.STRAIGHT, max(run - arc, 0.0))]
            end = propagate_path(pos[i, 0], pos[i, 1], head[i], segs, speed_m_s=1.0,
                                 turn_radius_m=30.0)
            d = math.hypot(float(end.x_m), float(end.y_m))
            if want is None:
                assert d > 70.0
            else:
                assert d == pytest.approx(want, abs=1e-6)
        assert float(go.length_m[i]) >= float(shortest[i]) - 1e-9
