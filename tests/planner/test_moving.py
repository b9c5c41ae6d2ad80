"""Section 2.3: Lemma 2.4, Theorem 2.5, d(gamma), gamma*, Corollary 2.6 and the weave schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.planner.dubins import Turn, sample_path
from gcs.planner.moving import (
    beta_from_speed_ratio,
    critical_convoy_speed,
    gamma_star,
    moving_protection,
    moving_schedule,
    weave_distance,
)


def test_lemma_2_4_inversion() -> None:
    for beta in np.linspace(1e-4, math.pi - 1e-4, 200):
        ratio = math.sin(beta) / beta
        found = beta_from_speed_ratio(ratio)
        assert math.sin(found) / found == pytest.approx(ratio, abs=4e-16)
        # near beta = 0 the inversion is ill-conditioned (d ratio / d beta = -beta / 3)
        assert found == pytest.approx(beta, rel=1e-9 + 1e-15 / beta**2)
    assert beta_from_speed_ratio(1.0) == 0.0
    assert beta_from_speed_ratio(1.7) == 0.0
    with pytest.raises(ValueError):
        beta_from_speed_ratio(0.0)


def _simulate_weave(beta: float, big_r: float, v: float, phi: float, n_turns: int = 4):
    """Fly L, R, L, ... arcs of 2 beta with the Dubins propagator; convoy on a line at V_G."""
    vg = v * math.sin(beta) / beta
    turn_time = 2 * big_r * beta / v
    segments = [(Turn.LEFT if k % 2 == 0 else Turn.RIGHT, turn_time) for k in range(n_turns)]
    t = np.linspace(0, n_turns * turn_time, 8001)
    uav = sample_path(0.0, 0.0, phi - beta, segments, t, speed_m_s=v, turn_radius_m=big_r)
    cx, cy = vg * t * math.cos(phi), vg * t * math.sin(phi)
    return t, uav, cx, cy, turn_time


@pytest.mark.parametrize("phi", [0.0, 2.2, -1.0])
def test_weave_meets_the_convoy_and_d_gamma_matches_simulation(phi: float) -> None:
    beta, big_r, v = 1.3, 80.0, 15.0
    t, uav, cx, cy, turn_time = _simulate_weave(beta, big_r, v, phi)
    dist = np.hypot(uav.x_m - cx, uav.y_m - cy)
    for k in range(1, 5):
        i = int(np.argmin(np.abs(t - k * turn_time)))
        assert dist[i] == pytest.approx(0.0, abs=1e-6 * big_r)
    gamma = np.mod(t, turn_time) * v / big_r
    np.testing.assert_allclose(weave_distance(gamma, beta, big_r), dist, atol=1e-7 * big_r)


def test_d_gamma_peaks_mid_turn_and_rises_before() -> None:
    for beta in np.linspace(0.05, math.pi - 0.05, 30):
        g = np.linspace(0, 2 * beta, 4001)
        d = weave_distance(g, beta, 1.0)
        assert g[int(np.argmax(d))] == pytest.approx(beta, abs=2 * beta / 4000)
        assert d.max() == pytest.approx(1 - math.cos(beta), rel=1e-9)
        assert np.all(np.diff(d[:2001]) > 0)
        np.testing.assert_allclose(d, d[::-1], atol=1e-12)


@pytest.mark.parametrize(("r", "big_r", "v"), [(1.0, 1.5, 1.0), (40.0, 100.0, 20.0)])
def test_theorem_2_5_critical_speed(r: float, big_r: float, v: float) -> None:
    vstar = critical_convoy_speed(r, big_r, v)
    assert vstar == pytest.approx(
        v * math.sqrt(2 * r * big_r - r * r) / (big_r * math.acos(1 - r / big_r)))
    for vg, one_suffices in ((vstar * 1.001, True), (vstar * 0.999, False)):
        beta = beta_from_speed_ratio(vg / v)
        _, uav, cx, cy, _ = _simulate_weave(beta, big_r, v, 0.7, n_turns=2)
        assert (np.hypot(uav.x_m - cx, uav.y_m - cy).max() <= r) == one_suffices
        p = moving_protection(r, big_r, v, convoy_speed_m_s=vg)
        assert (p.min_uavs == 1) == one_suffices
        assert (p.gamma_star_rad is None) == one_suffices
    assert critical_convoy_speed(2.0, 1.0, 5.0) == 0.0


def test_gamma_star_and_corollary_2_6() -> None:
    r, big_r, v = 30.0, 100.0, 25.0
    for vg in (1.0, 4.0, 9.0, 13.0):
        p = moving_protection(r, big_r, v, convoy_speed_m_s=vg)
        assert math.sin(p.beta_rad) / p.beta_rad == pytest.approx(vg / v, rel=1e-12)
        assert p.gamma_star_rad is not None
        assert float(weave_distance(p.gamma_star_rad, p.beta_rad, big_r)) == pytest.approx(r)
        g = np.linspace(0, p.beta_rad, 100001)
        first_out = g[int(np.argmax(weave_distance(g, p.beta_rad, big_r) > r))]
        assert p.gamma_star_rad == pytest.approx(first_out, abs=p.beta_rad / 50000)
        n = 1
        while n * p.gamma_star_rad < p.beta_rad:
            n += 1
        assert p.min_uavs == n
        assert p.meeting_period_s == pytest.approx(2 * big_r * p.beta_rad / v)
        assert p.time_in_view_per_meeting_s == pytest.approx(2 * big_r * p.gamma_star_rad / v)
    assert gamma_star(0.1, 30.0, 100.0) is None


def test_fast_convoy_flies_on_top() -> None:
    for vg in (20.0, 26.0):
        p = moving_protection(50.0, 100.0, 20.0, convoy_speed_m_s=vg)
        assert p.beta_rad == 0.0 and p.min_uavs == 1 and p.meeting_period_s is None
        assert p.required_uav_speed_m_s == max(20.0, vg)
        sched = moving_schedule(50.0, 100.0, 20.0, convoy_speed_m_s=vg, convoy_heading_rad=1.0)
        t = np.linspace(0, 10, 11)
        ref = sched.reference(t, 3 + vg * t * math.cos(1.0), vg * t * math.sin(1.0))
        np.testing.assert_allclose(ref.x_m[0], 3 + vg * t * math.cos(1.0))
        np.testing.assert_allclose(ref.heading_rad, 1.0)
        np.testing.assert_allclose(np.hypot(ref.vx_m_s, ref.vy_m_s), vg)


@pytest.mark.parametrize("first_turn", [Turn.LEFT, Turn.RIGHT])
def test_schedule_reference_is_a_dubins_weave_over_the_convoy(first_turn: Turn) -> None:
    r, big_r, v, vg, phi = 40.0, 100.0, 20.0, 6.0, 2.4
    sched = moving_schedule(r, big_r, v, convoy_speed_m_s=vg, convoy_heading_rad=phi,
                            start_time_s=5.0, first_turn=first_turn, base_altitude_m=60.0,
                            layer_spacing_m=20.0)
    p = sched.protection
    assert sched.n_uavs == p.min_uavs and sched.covers_continuously
    assert sched.altitudes_m == tuple(60.0 + 20.0 * k for k in range(sched.n_uavs))
    np.testing.assert_allclose(np.diff(sched.meeting_offsets_s), p.meeting_period_s / p.min_uavs)
    t = np.linspace(0.0, 120.0, 24001)
    cx, cy = -7.0 + vg * t * math.cos(phi), 11.0 + vg * t * math.sin(phi)
    ref = sched.reference(t, cx, cy)
    np.testing.assert_allclose(np.hypot(ref.vx_m_s, ref.vy_m_s), v, rtol=1e-12)
    np.testing.assert_allclose(np.gradient(ref.x_m, t, axis=1)[:, 2:-2], ref.vx_m_s[:, 2:-2],
                               atol=5e-2)
    turn_rate = np.diff(np.unwrap(ref.heading_rad, axis=1), axis=1) / np.diff(t)
    near_switch = np.abs(np.abs(turn_rate) - v / big_r) > 1e-6
    assert near_switch.sum() <= 2 * sched.n_uavs * (120.0 / p.meeting_period_s + 2)
    # UAV 0 starts its first turn on top of the convoy at start_time_s, heading phi -/+ beta
    at_start = sched.reference(5.0, -7.0 + vg * 5 * math.cos(phi), 11.0 + vg * 5 * math.sin(phi))
    assert math.hypot(float(at_start.x_m[0] - (-7.0 + vg * 5 * math.cos(phi))),
                      float(at_start.y_m[0] - (11.0 + vg * 5 * math.sin(phi)))) < 1e-9
    expected = phi - float(first_turn) * p.beta_rad
    assert math.remainder(float(at_start.heading_rad[0]) - expected, 2 * math.pi) == (
        pytest.approx(0.0, abs=1e-9))


def test_reference_follows_the_convoys_current_heading_and_rephases() -> None:
    sched = moving_schedule(40.0, 100.0, 20.0, convoy_speed_m_s=6.0, convoy_heading_rad=0.0)
    east = sched.reference(17.0, 0.0, 0.0)
    north = sched.reference(17.0, 0.0, 0.0, convoy_heading_rad=math.pi / 2)
    np.testing.assert_allclose(north.x_m, -east.y_m, atol=1e-9)
    np.testing.assert_allclose(north.y_m, east.x_m, atol=1e-9)
    bigger = sched.rephased(sched.n_uavs + 2)
    period = sched.protection.meeting_period_s
    assert period is not None
    np.testing.assert_allclose(np.diff(np.sort(bigger.meeting_offsets_s)),
                               period / bigger.n_uavs, atol=1e-9)
    assert bigger.altitudes_m[: sched.n_uavs] == sched.altitudes_m
    assert len(set(bigger.altitudes_m)) == bigger.n_uavs
    smaller = sched.rephased(sched.n_uavs - 1)
    assert not smaller.covers_continuously and smaller.longest_gap_s > 0


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="convoy_speed_m_s"):
        moving_protection(1.0, 2.0, 1.0, convoy_speed_m_s=0.0)
    with pytest.raises(ValueError, match="turn_radius_m"):
        moving_protection(1.0, float("inf"), 1.0, convoy_speed_m_s=0.5)
