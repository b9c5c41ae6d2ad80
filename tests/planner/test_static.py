"""Section 2.2: protection orbits, Theorem 2.2, Corollary 2.3 and the team schedule."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from gcs.planner.dubins import Turn
from gcs.planner.entry import optimal_entry
from gcs.planner.static import (
    min_uavs_static,
    overhead_orbit,
    protection_orbit,
    static_protection,
    static_schedule,
)


@pytest.mark.parametrize(("r", "big_r", "v"), [(1.0, 2.0, 1.0), (50.0, 130.0, 22.0)])
def test_closed_forms(r: float, big_r: float, v: float) -> None:
    p = static_protection(r, big_r, v)
    assert p.orbit_center_distance_m == pytest.approx(math.sqrt(big_r**2 - r**2))
    assert p.time_inside_s == pytest.approx(2 * big_r * math.asin(r / big_r) / v)
    assert p.orbit_period_s == pytest.approx(2 * math.pi * big_r / v)
    assert p.coverage_ratio == pytest.approx(p.time_inside_s / p.orbit_period_s)
    assert p.min_uavs * p.time_inside_s >= p.orbit_period_s * (1 - 1e-12)
    assert (p.min_uavs - 1) * p.time_inside_s < p.orbit_period_s


@pytest.mark.parametrize("turn", [Turn.LEFT, Turn.RIGHT])
@pytest.mark.parametrize("psi", [0.0, 1.0, -2.5])
def test_protection_orbit_enters_and_leaves_on_a_diameter(turn: Turn, psi: float) -> None:
    r, big_r, v = 40.0, 100.0, 18.0
    orbit = protection_orbit(r, big_r, v, diameter_angle_rad=psi, turn=turn)
    assert math.hypot(orbit.center_x_m, orbit.center_y_m) == pytest.approx(
        math.sqrt(big_r**2 - r**2))
    x, y, h, vx, vy = orbit.state(np.array([0.0, orbit.time_inside_s]))
    np.testing.assert_allclose([x[0], y[0]], [r * math.cos(psi), r * math.sin(psi)], atol=1e-9)
    np.testing.assert_allclose([x[1], y[1]], [-r * math.cos(psi), -r * math.sin(psi)], atol=1e-9)
    np.testing.assert_allclose(np.hypot(vx, vy), v)
    # the entry state is a globally optimal entry (Problem 2.2): one arc of the orbit's turn
    plan = optimal_entry(float(x[0]), float(y[0]), float(h[0]), camera_radius_m=r,
                         turn_radius_m=big_r, speed_m_s=v)
    assert plan.sequence == turn.letter and plan.switch_time_s is None
    assert plan.time_inside_s == pytest.approx(orbit.time_inside_s, rel=1e-9)
    t = np.linspace(0.0, orbit.period_s, 20001)
    xs, ys, *_ = orbit.state(t)
    inside = np.hypot(xs, ys) <= r * (1 + 1e-12)
    assert np.mean(inside) == pytest.approx(orbit.time_inside_s / orbit.period_s, abs=2e-4)
    assert inside[t < orbit.time_inside_s * 0.999].all()
    assert not inside[(t > orbit.time_inside_s * 1.001) & (t < orbit.period_s * 0.999)].any()


def _inside_fraction(xs: np.ndarray, ys: np.ndarray, r: float) -> float:
    """Length inside the circle over total length of a closed polyline (sampled path)."""
    seg = np.hypot(np.diff(xs), np.diff(ys))
    mid_inside = np.hypot(0.5 * (xs[1:] + xs[:-1]), 0.5 * (ys[1:] + ys[:-1])) <= r
    return float(seg[mid_inside].sum() / seg.sum())


def test_theorem_2_2_no_sampled_closed_path_beats_the_protection_orbit() -> None:
    r, big_r = 1.0, 2.5
    bound = math.asin(r / big_r) / math.pi
    u = np.linspace(0, 2 * np.pi, 4001)
    best = 0.0
    # circles of radius >= R at every centre distance
    for radius, dist in itertools.product(np.linspace(big_r, 3 * big_r, 9),
                                          np.linspace(0, 4 * big_r, 161)):
        best = max(best, _inside_fraction(dist + radius * np.cos(u), radius * np.sin(u), r))
    # stadiums (two half circles of radius R joined by straights) in many positions
    for length, dx, dy in itertools.product(np.linspace(0.1, 4, 8), np.linspace(-4, 4, 17),
                                            np.linspace(-4, 4, 17)):
        half = np.linspace(-np.pi / 2, np.pi / 2, 800)
        line = np.linspace(length / 2, -length / 2, 400)
        xs = np.concatenate([length / 2 + big_r * np.cos(half), line,
                             -length / 2 - big_r * np.cos(half), -line])
        ys = np.concatenate([big_r * np.sin(half), np.full(400, big_r),
                             -big_r * np.sin(half), np.full(400, -big_r)])
        xs, ys = np.append(xs, xs[0]) + dx, np.append(ys, ys[0]) + dy
        best = max(best, _inside_fraction(xs, ys, r))
    assert best <= bound + 2e-3
    orbit = protection_orbit(r, big_r, 1.0)
    xs, ys, *_ = orbit.state(np.linspace(0, orbit.period_s, 40001))
    assert _inside_fraction(xs, ys, r) == pytest.approx(bound, abs=1e-4)


def test_corollary_2_3_team_size() -> None:
    assert min_uavs_static(0.5, 1.0) == 6
    assert min_uavs_static(50.0, 100.0) == 6
    for k in range(3, 40):  # r/R = sin(pi/k): exactly k UAVs, never k + 1 from rounding
        assert min_uavs_static(math.sin(math.pi / k), 1.0) == k
    rng = np.random.default_rng(6)
    for ratio in rng.uniform(0.01, 0.999, 500):
        n = 1
        while n * math.asin(ratio) < math.pi:
            n += 1
        assert min_uavs_static(ratio * 7.0, 7.0) == n
    assert min_uavs_static(3.0, 3.0) == 1
    assert min_uavs_static(5.0, 3.0) == 1


def test_schedule_timing_layers_and_reference() -> None:
    r, big_r, v = 50.0, 100.0, 20.0
    sched = static_schedule(r, big_r, v, start_time_s=12.0, base_altitude_m=80.0,
                            layer_spacing_m=15.0, diameter_angle_rad=0.4)
    n, period = sched.n_uavs, sched.period_s
    assert n == 6 and sched.covers_continuously
    np.testing.assert_allclose(np.diff(sched.entry_offsets_s), period / n)
    assert sched.altitudes_m == tuple(80.0 + 15.0 * k for k in range(n))
    entries = [12.0 + off for off in sched.entry_offsets_s]
    for k, t_entry in enumerate(entries):
        ref = sched.reference(np.array([t_entry, t_entry + 1e-3, t_entry - 1e-3]), 7.0, -3.0)
        dist = np.hypot(ref.x_m[k] - 7.0, ref.y_m[k] + 3.0)
        assert dist[0] == pytest.approx(r, rel=1e-9)
        assert dist[1] < r < dist[2]
    t = np.linspace(-50.0, 80.0, 13001)
    ref = sched.reference(t, 7.0, -3.0)
    assert ref.x_m.shape == (n, t.size) and ref.altitude_m.shape == (n,)
    np.testing.assert_allclose(np.hypot(ref.vx_m_s, ref.vy_m_s), v)
    np.testing.assert_allclose(np.gradient(ref.x_m, t, axis=1)[:, 1:-1], ref.vx_m_s[:, 1:-1],
                               atol=2e-3)
    np.testing.assert_allclose(np.cos(ref.heading_rad), ref.vx_m_s / v, atol=1e-12)
    # rotated layout: orbit k is turned by 2 pi k / n about the convoy
    angles = [math.atan2(o.center_y_m, o.center_x_m) for o in sched.orbits]
    np.testing.assert_allclose(np.mod(np.diff(angles), 2 * np.pi), 2 * np.pi / n, atol=1e-12)
    shared = static_schedule(r, big_r, v, layout="shared")
    assert len(set(shared.orbits)) == 1


def test_trivial_case_circles_overhead() -> None:
    sched = static_schedule(60.0, 40.0, 10.0, start_time_s=3.0)
    assert sched.n_uavs == 1 and sched.orbits[0] == overhead_orbit(40.0, 10.0)
    ref = sched.reference(np.linspace(0, 100, 1001), 5.0, 5.0)
    np.testing.assert_allclose(np.hypot(ref.x_m - 5.0, ref.y_m - 5.0), 40.0)
    with pytest.raises(ValueError, match="one UAV circling the convoy centroid at radius R"):
        static_protection(60.0, 40.0)


def test_rephase_even_spacing_and_small_moves() -> None:
    sched = static_schedule(50.0, 100.0, 20.0, start_time_s=4.0)
    period = sched.period_s
    same = sched.rephased(sched.n_uavs)
    np.testing.assert_allclose(same.entry_offsets_s, sched.entry_offsets_s, atol=1e-12)
    for n in (4, 5, 7, 9):
        new = sched.rephased(n)
        assert new.n_uavs == n and new.start_time_s == sched.start_time_s
        gaps = np.diff(np.sort(new.entry_offsets_s))
        np.testing.assert_allclose(gaps, period / n, atol=1e-9)
        kept = min(n, sched.n_uavs)
        assert new.orbits[:kept] == sched.orbits[:kept]
        assert new.altitudes_m[:kept] == sched.altitudes_m[:kept]
        assert len(set(new.altitudes_m)) == n
        shifts = [abs(math.remainder(a - b, period))
                  for a, b in zip(new.entry_offsets_s, sched.entry_offsets_s, strict=False)]
        # brute force over comb rotations and order-preserving slot choices for the optimum
        best = math.inf
        rot = np.linspace(0, period / n, 801)[:, None]
        old = np.asarray(sched.entry_offsets_s[:kept])[None, :]
        for chosen in itertools.combinations(range(n), kept):
            for shift in range(n):
                slots = rot + np.array([(c + shift) % n for c in chosen]) * (period / n)
                circular = np.abs(np.mod(slots - old + period / 2, period) - period / 2)
                best = min(best, float(circular.max(axis=1).min()))
        assert max(shifts) <= best + period / n / 400
        assert new.covers_continuously == (n >= 6)
    with pytest.raises(ValueError, match="distinct"):
        sched.rephased(3, keep=[0, 0])
