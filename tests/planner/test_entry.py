"""Problem 2.1 / Theorem 2.1: optimal entry plans against brute force and Figure 3."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner.dubins import Turn, propagate, sample_path
from gcs.planner.entry import (
    is_inward_entry,
    optimal_entry,
    optimal_entry_batch,
    single_arc_time_inside,
)


def _entry_state(r: float, psi: float, alpha: float) -> tuple[float, float, float]:
    return r * math.cos(psi), r * math.sin(psi), psi + alpha


def _arc_exit_angle(qx, qy, th, sign, r, big_r):
    """Turn angle until an arc from interior points (qx, qy) first meets the circle |p| = r.

    Independent oracle: intersect the turn circle with the convoy circle (law of cosines).
    """
    cx = qx - sign * big_r * np.sin(th)
    cy = qy + sign * big_r * np.cos(th)
    dist = np.hypot(cx, cy)
    phi0 = np.arctan2(qy - cy, qx - cx)
    kappa = np.clip((r * r - dist * dist - big_r * big_r) / (2 * big_r * dist), -1, 1)
    best = np.full(np.shape(qx), np.inf)
    for root in (np.arctan2(cy, cx) + np.arccos(kappa), np.arctan2(cy, cx) - np.arccos(kappa)):
        gamma = np.mod(sign * (root - phi0), 2 * np.pi)
        gamma = np.where(gamma < 1e-7, 2 * np.pi, gamma)  # the start point itself
        best = np.minimum(best, gamma)
    # an arc that leaves the circle at once (start on the boundary heading out) stays 0 inside
    mid = phi0 + sign * 0.5 * best
    inside = np.hypot(cx + big_r * np.cos(mid), cy + big_r * np.sin(mid)) <= r
    return np.where(inside, best, 0.0)


def _brute_force(r, big_r, x, y, th, n_grid=4000):
    """Best total turn angle per sequence by a dense search over the switch angle."""
    results = {}
    for name, sign in (("L", 1.0), ("R", -1.0)):
        first = _arc_exit_angle(np.array([x]), np.array([y]), np.array([th]), sign, r, big_r)[0]
        results[name] = (first, None)
        a = np.linspace(0.0, first, n_grid)
        q = propagate(x, y, th, sign, a * big_r, speed_m_s=1.0, turn_radius_m=big_r)
        total = a + _arc_exit_angle(q.x_m, q.y_m, q.heading_rad, -sign, r, big_r)
        k = int(np.argmax(total))
        results[name + ("R" if sign > 0 else "L")] = (total[k], a[k])
    return results


@pytest.mark.parametrize(("r", "big_r", "v"), [(1.0, 1.5, 1.0), (50.0, 120.0, 17.0)])
def test_figure_3_regions_for_heading_pi_over_2(r: float, big_r: float, v: float) -> None:
    edge = r * r / big_r
    cases = {
        "LR": np.linspace(-edge, 0.0, 9)[1:-1],
        "RL": np.linspace(0.0, edge, 9)[1:-1],
        "L": np.append(np.linspace(edge, r, 9)[1:-1], edge),
        "R": np.append(np.linspace(-r, -edge, 9)[1:-1], -edge),
    }
    for expected, xs in cases.items():
        for x0 in xs:
            plan = optimal_entry(x0, -math.sqrt(r * r - x0 * x0), math.pi / 2,
                                 camera_radius_m=r, turn_radius_m=big_r, speed_m_s=v)
            assert plan.feasible
            assert plan.sequence == expected, (x0, plan)
            assert (plan.switch_time_s is None) == (len(expected) == 1)
    at_zero = optimal_entry(0.0, -r, math.pi / 2, camera_radius_m=r, turn_radius_m=big_r)
    assert at_zero.sequence in ("LR", "RL")  # both closed intervals of Figure 3 contain 0
    # the paths from x(0) = -r^2/R and r^2/R are equally long and the longest of all
    t_edge = [optimal_entry(s * edge, -math.sqrt(r * r - edge * edge), math.pi / 2,
                            camera_radius_m=r, turn_radius_m=big_r, speed_m_s=v).time_inside_s
              for s in (-1.0, 1.0)]
    xs = np.linspace(-r, r, 2001)[1:-1]
    batch = optimal_entry_batch(xs, -np.sqrt(r * r - xs * xs), math.pi / 2,
                                camera_radius_m=r, turn_radius_m=big_r, speed_m_s=v)
    assert t_edge[0] == pytest.approx(t_edge[1], rel=1e-12)
    assert batch.time_inside_s.max() <= t_edge[0] * (1 + 1e-12)


def test_feasibility_is_the_inward_half_plane_not_printed_eq8() -> None:
    rng = np.random.default_rng(3)
    psi = rng.uniform(-np.pi, np.pi, 2000)
    heading = rng.uniform(-np.pi, np.pi, 2000)
    x, y = 2.0 * np.cos(psi), 2.0 * np.sin(psi)
    batch = optimal_entry_batch(x, y, heading, camera_radius_m=2.0, turn_radius_m=5.0)
    velocity_dot_position = np.cos(heading) * x + np.sin(heading) * y
    np.testing.assert_array_equal(batch.feasible, velocity_dot_position < 0)
    np.testing.assert_array_equal(is_inward_entry(x, y, heading), batch.feasible)
    printed_eq8 = np.abs(np.mod(heading - np.arctan2(y, x) + np.pi, 2 * np.pi) - np.pi) < np.pi / 2
    assert not np.any(batch.feasible & printed_eq8)
    assert np.all(batch.time_inside_s[~batch.feasible] == 0.0)
    assert np.all(batch.time_inside_s[batch.feasible] > 0.0)
    # a feasible entry really goes inside: a short step along the first turn lands inside
    feasible = batch.feasible & (np.abs(velocity_dot_position) > 0.05)
    for sign in (1.0, -1.0):
        step = propagate(x, y, heading, sign, 1e-3, speed_m_s=1.0, turn_radius_m=5.0)
        inside = np.hypot(step.x_m, step.y_m) < 2.0
        np.testing.assert_array_equal(inside[feasible], True)
        np.testing.assert_array_equal(inside[~batch.feasible & (np.abs(velocity_dot_position)
                                                                > 0.05)], False)


@pytest.mark.parametrize(("r", "big_r"), [(1.0, 1.5), (1.0, 4.0), (3.0, 3.3)])
def test_optimal_entry_matches_brute_force_over_switch_times(r: float, big_r: float) -> None:
    rng = np.random.default_rng(int(10 * big_r))
    for _ in range(60):
        psi = rng.uniform(-np.pi, np.pi)
        alpha = rng.uniform(np.pi / 2 + 1e-3, 3 * np.pi / 2 - 1e-3)
        x, y, th = _entry_state(r, psi, alpha)
        plan = optimal_entry(x, y, th, camera_radius_m=r, turn_radius_m=big_r, speed_m_s=2.0)
        brute = _brute_force(r, big_r, x, y, th)
        best_name = max(brute, key=lambda k: brute[k][0])
        best_angle = brute[best_name][0]
        plan_angle = plan.time_inside_s * 2.0 / big_r
        # closed form is never worse than the grid and within its resolution
        assert plan_angle >= best_angle - 1e-9
        assert plan_angle == pytest.approx(best_angle, abs=2e-6)
        runner_up = max(v[0] for k, v in brute.items() if k != best_name)
        if best_angle - runner_up > 1e-4:
            assert plan.sequence == best_name
        if plan.sequence in ("LR", "RL") and best_name == plan.sequence:
            switch_angle = plan.switch_time_s * 2.0 / big_r
            assert switch_angle == pytest.approx(brute[best_name][1], abs=5e-3)


def test_switched_plans_are_collinear_and_stay_inside() -> None:
    r, big_r, v = 40.0, 90.0, 15.0
    rng = np.random.default_rng(4)
    checked = 0
    while checked < 40:
        x, y, th = _entry_state(r, rng.uniform(-np.pi, np.pi), rng.uniform(1.6, 4.6))
        plan = optimal_entry(x, y, th, camera_radius_m=r, turn_radius_m=big_r, speed_m_s=v)
        t = np.linspace(0.0, plan.time_inside_s, 4001)
        path = sample_path(x, y, th, plan.segments, t, speed_m_s=v, turn_radius_m=big_r)
        distance = np.hypot(path.x_m, path.y_m)
        assert distance[1:-1].max() <= r * (1 + 1e-9)
        assert distance[-1] == pytest.approx(r, rel=1e-7)
        after = sample_path(x, y, th, plan.segments, [plan.time_inside_s + 1e-3 * big_r / v],
                            speed_m_s=v, turn_radius_m=big_r)
        assert math.hypot(float(after.x_m[0]), float(after.y_m[0])) > r
        if plan.switch_time_s is not None:
            switch = sample_path(x, y, th, plan.segments, [plan.switch_time_s],
                                 speed_m_s=v, turn_radius_m=big_r)
            sx, sy = float(switch.x_m[0]), float(switch.y_m[0])
            ex, ey = float(path.x_m[-1]), float(path.y_m[-1])
            assert abs(sx * ey - sy * ex) <= 1e-7 * r * r  # switch, centre, exit collinear
            assert sx * ex + sy * ey < 0  # with the centre between them
            checked += 1


def test_global_optimum_is_the_diameter_arc() -> None:
    r, big_r, v = 30.0, 75.0, 12.0
    alpha = np.linspace(np.pi / 2, 3 * np.pi / 2, 200001)[1:-1]
    batch = optimal_entry_batch(r * np.ones_like(alpha), 0 * alpha, alpha,
                                camera_radius_m=r, turn_radius_m=big_r, speed_m_s=v)
    best = float(batch.time_inside_s.max())
    assert best == pytest.approx(2 * big_r * math.asin(r / big_r) / v, rel=1e-9)
    arg = float(alpha[int(np.argmax(batch.time_inside_s))])
    assert min(abs(arg - (math.pi - math.asin(r / big_r))),
               abs(arg - (math.pi + math.asin(r / big_r)))) < 1e-4
    single = single_arc_time_inside(math.pi - math.asin(r / big_r), Turn.LEFT,
                                    camera_radius_m=r, turn_radius_m=big_r, speed_m_s=v)
    assert float(single) == pytest.approx(best, rel=1e-9)


def test_batch_equals_scalar_and_is_rotation_invariant() -> None:
    rng = np.random.default_rng(5)
    psi, heading = rng.uniform(-np.pi, np.pi, 300), rng.uniform(-np.pi, np.pi, 300)
    kw = {"camera_radius_m": 1.0, "turn_radius_m": 2.2, "speed_m_s": 3.0}
    batch = optimal_entry_batch(np.cos(psi), np.sin(psi), heading, **kw)
    turned = optimal_entry_batch(np.cos(psi + 1.0), np.sin(psi + 1.0), heading + 1.0, **kw)
    np.testing.assert_allclose(turned.time_inside_s, batch.time_inside_s, atol=1e-12)
    for i in range(0, 300, 7):
        assert optimal_entry(math.cos(psi[i]), math.sin(psi[i]), heading[i], **kw) == batch.plan(i)


def test_off_circle_and_bad_radii() -> None:
    kw = {"camera_radius_m": 10.0, "turn_radius_m": 20.0}
    near = optimal_entry(0.0, -10.0 * (1 + 5e-7), math.pi / 2, **kw)
    assert near == optimal_entry(0.0, -10.0, math.pi / 2, **kw)
    with pytest.raises(ValueError, match="not on the convoy circle"):
        optimal_entry(0.0, -10.0 * (1 + 2e-6), math.pi / 2, **kw)
    with pytest.raises(ValueError, match="circling the convoy centroid"):
        optimal_entry(0.0, -10.0, math.pi / 2, camera_radius_m=10.0, turn_radius_m=10.0)
    with pytest.raises(ValueError, match="speed_m_s"):
        optimal_entry(0.0, -10.0, math.pi / 2, speed_m_s=-1.0, **kw)
