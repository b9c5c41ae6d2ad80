"""Dispatch (Section 3): T_i, S_j, P (eq. 27), P1 (eq. 24) against loops, Lemma 3.1, A3."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.planner.dispatch import (
    Team,
    UavRole,
    decide_dispatch,
    p1_cost_matrix_kg,
    p1_costs_kg,
    p_costs_kg,
    p_is_certified,
    rejoin_times_s,
    round_trip_times_s,
)
from gcs.planner.fuel import ConstantRateFuelModel, DragPolarFuelModel
from gcs.planner.route import Route, intercept_times_s

STRAIGHT = Route.from_waypoints([[0, 0], [20_000, 0]])
BENT = Route.from_waypoints([[0, 0], [1500, 0], [1500, 1200], [3000, 1200]])
VA, VG = 22.0, 8.0


def _eq24_by_loops(
    f: list[float], t: list[float], s: list[float], qa: float, qg: float, cand: list[bool]
) -> tuple[int, list[float]]:
    """Eq. 24/25 literally: for each candidate i, the max over j of j's fuel if i goes."""
    worst = []
    for i in range(len(f)):
        costs = []
        for j in range(len(f)):
            if j == i:
                costs.append(f[j] + qa * t[i])
            else:
                costs.append(f[j] + qa * s[j] + qg * (t[i] - s[j]))
        worst.append(max(costs) if cand[i] else math.inf)
    return min(range(len(f)), key=lambda i: (worst[i], i)), worst


def test_round_trip_on_a_straight_route_matches_the_closed_form() -> None:
    uav = np.array([[300.0, 50.0]])
    threat = (2000.0, 40.0)
    inspect = 30.0
    t = round_trip_times_s(STRAIGHT, uav, threat, 100.0, VG, VA, inspect)[0]
    out = math.hypot(2000.0 - 300.0, 40.0 - 50.0) / VA + inspect
    convoy_x = 100.0 + VG * out
    # back: (2000 - convoy_x - VG tb)^2 + 40^2 = VA^2 tb^2
    dx = 2000.0 - convoy_x
    a, b, c = VA**2 - VG**2, 2 * VG * dx, -(dx**2 + 40.0**2)
    back = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert t == pytest.approx(out + back, rel=1e-12)


def test_rejoin_is_zero_for_escorts_and_the_intercept_otherwise() -> None:
    pos = np.array([[200.0, 0.0], [900.0, 300.0]])
    s = rejoin_times_s(BENT, pos, [True, False], 200.0, VG, VA)
    assert s[0] == 0.0
    assert s[1] == pytest.approx(intercept_times_s(BENT, pos[1], 200.0, VG, VA)[0])
    assert s[1] > 0.0


def test_rejoin_never_exceeds_the_round_trip() -> None:
    rng = np.random.default_rng(11)
    pos = rng.uniform(-500, 2500, (400, 2))
    threat = (1480.0, 500.0)
    t = round_trip_times_s(BENT, pos, threat, 200.0, VG, VA, 0.0)
    s = rejoin_times_s(BENT, pos, np.zeros(400, bool), 200.0, VG, VA)
    assert np.all(s <= t + 1e-9)


def test_p1_matrix_and_linear_form_equal_the_explicit_loops() -> None:
    rng = np.random.default_rng(2)
    for _ in range(200):
        n = int(rng.integers(1, 9))
        f, t, s = rng.uniform(0, 5, n), rng.uniform(10, 200, n), rng.uniform(0, 60, n)
        qa, qg = rng.uniform(0, 0.1, 2)
        cand = rng.random(n) < 0.8
        cand[rng.integers(n)] = True
        best, worst = _eq24_by_loops(list(f), list(t), list(s), qa, qg, list(cand))
        matrix = p1_cost_matrix_kg(f, t, s, qa, qg)
        np.testing.assert_allclose(np.where(cand, matrix.max(axis=1), np.inf), worst)
        np.testing.assert_allclose(np.where(cand, p1_costs_kg(f, t, s, qa, qg), np.inf), worst)
        np.testing.assert_allclose(p_costs_kg(f, t, qa), f + qa * t)
        linear = np.where(cand, p1_costs_kg(f, t, s, qa, qg), np.inf)
        assert linear[best] == pytest.approx(linear.min(), rel=1e-12)


def test_lemma_3_1_as_printed_has_a_counterexample() -> None:
    # Qa > Qg, yet P and P1 disagree: the low-fuel UAV is far from the threat.
    f, t, s = np.array([0.0, 181.0]), np.array([100.0, 10.0]), np.zeros(2)
    qa, qg = 2.0, 1.5
    assert int(np.argmin(p_costs_kg(f, t, qa))) == 0  # 200 < 201
    worst = p1_costs_kg(f, t, s, qa, qg)
    np.testing.assert_allclose(worst, [331.0, 201.0])
    assert int(np.argmin(worst)) == 1
    assert not p_is_certified(t, np.ones(2, bool), 0, qa, qg)


def test_p_attains_the_p1_optimum_whenever_it_is_certified() -> None:
    rng = np.random.default_rng(4)
    certified = 0
    for _ in range(3000):
        n = int(rng.integers(1, 8))
        f, s = rng.uniform(0, 3, n), rng.uniform(0, 40, n)
        t = s + rng.uniform(0, 150, n)  # S_j <= T_j holds physically
        if rng.random() < 0.3:
            t[:] = t[0]
            s[:] = 0.0  # the chapter's picture: every UAV flies with the convoy
        qg = float(rng.uniform(0.001, 0.05))
        qa = qg * float(rng.uniform(1.0001, 4.0))
        cand = np.ones(n, bool)
        chosen = int(np.argmin(p_costs_kg(f, t, qa)))
        if p_is_certified(t, cand, chosen, qa, qg):
            certified += 1
            _, worst = _eq24_by_loops(list(f), list(t), list(s), qa, qg, list(cand))
            assert worst[chosen] == pytest.approx(min(worst), rel=1e-12, abs=1e-15)
    assert certified > 1000


@settings(max_examples=200, deadline=None)
@given(
    fuel=st.lists(st.floats(0, 10), min_size=1, max_size=7),
    round_trip_s=st.floats(1, 500),
    ratio=st.floats(1.0001, 5.0),
)
def test_lemma_holds_when_all_uavs_fly_with_the_convoy(
    fuel: list[float], round_trip_s: float, ratio: float
) -> None:
    n = len(fuel)
    f, t, s = np.array(fuel), np.full(n, round_trip_s), np.zeros(n)
    qg = 0.01
    qa = qg * ratio
    by_p = int(np.argmin(p_costs_kg(f, t, qa)))
    worst = p1_costs_kg(f, t, s, qa, qg)
    assert p_is_certified(t, np.ones(n, bool), by_p, qa, qg)
    assert worst[by_p] == pytest.approx(float(np.min(worst)), rel=1e-12)


def _team(n: int, rng: np.random.Generator, convoy_xy: tuple[float, float]) -> Team:
    pos = np.asarray(convoy_xy) + rng.normal(0, 200, (n, 2))
    return Team.from_arrays(pos, rng.uniform(0, 1, n), rng.integers(0, 5, n))


def test_decision_agrees_with_brute_force_on_random_situations() -> None:
    rng = np.random.default_rng(9)
    model = DragPolarFuelModel()
    seen_late = seen_target = 0
    for _ in range(150):
        n = int(rng.integers(1, 10))
        arc = float(rng.uniform(0, 1000))
        margin = float(rng.choice([0.0, 15.0]))
        team = _team(n, rng, tuple(BENT.point_at(arc)))
        threats = BENT.point_at(rng.uniform(0, 3000, 6)) + rng.normal(0, 30, (6, 2))
        d = decide_dispatch(
            BENT,
            arc,
            VG,
            VA,
            team,
            threats,
            model,
            weight_kg=10.0,
            altitude_m=100.0,
            detection_range_m=2500.0,
            max_threats=4,
            inspection_time_s=20.0,
            safety_margin_s=margin,
        )
        free = [i for i in range(n) if team.roles[i] <= UavRole.RETURNING]
        # A3 by loops: late iff no free UAV finishes inspecting by arrival - margin.
        expected_late = []
        for k, idx in enumerate(d.threats_considered.indices.tolist()):
            finish = [math.dist(team.positions_m[i], threats[idx]) / VA + 20.0 for i in free]
            deadline = d.threats_considered.ahead_m[k] / VG - margin
            if not finish or min(finish) > deadline:
                expected_late.append((idx, min(finish, default=math.inf)))
        assert [u.threat.index for u in d.uninspectable] == [i for i, _ in expected_late]
        for u, (_, earliest) in zip(d.uninspectable, expected_late, strict=True):
            assert u.earliest_inspected_s == pytest.approx(earliest, rel=1e-12)
        first_ok = [i for i in d.threats_considered.indices.tolist()
                    if i not in dict(expected_late)]  # fmt: skip
        assert (d.threat.index if d.threat else None) == (first_ok[0] if first_ok else None)
        seen_late += len(expected_late)
        seen_target += d.threat is not None
        busy = [i for i in range(n) if i not in free]
        assert all(math.isnan(d.round_trip_times_s[i]) for i in busy)
        if d.threat is None:
            assert d.chosen_uav is None
            continue
        assert d.chosen_uav in free
        cand = [bool(np.isfinite(d.p_costs_kg[i])) for i in free]
        target_deadline = d.threat.ahead_m / VG - margin
        threat_xy = (d.threat.x_m, d.threat.y_m)
        assert cand == [
            math.dist(team.positions_m[i], threat_xy) / VA + 20.0 <= target_deadline for i in free
        ]
        f = [float(team.fuel_used_kg[i]) for i in free]
        t = [float(d.round_trip_times_s[i]) for i in free]
        s = [float(d.rejoin_times_s[i]) for i in free]
        best, worst = _eq24_by_loops(f, t, s, d.q_dispatch_kg_s, d.q_escort_kg_s, cand)
        assert d.uav_by_p1 == free[best]
        p_cost = [f[k] + d.q_dispatch_kg_s * t[k] if cand[k] else math.inf for k in range(len(f))]
        assert d.uav_by_p == free[int(np.argmin(p_cost))]
        chosen_worst = worst[free.index(d.chosen_uav)]
        assert chosen_worst == pytest.approx(min(worst), rel=1e-12)  # whichever policy decided
    assert seen_late > 20 and seen_target > 50  # both branches were exercised


def test_chooser_uses_p1_when_the_fuel_condition_fails() -> None:
    team = Team.from_arrays([[0, 0], [5, 0], [-5, 0]], [0.1, 0.2, 0.3], [0, 0, 0])
    threats = [[800.0, 10.0]]
    kwargs = dict(weight_kg=10.0, altitude_m=100.0, detection_range_m=2000.0, max_threats=3)
    const = decide_dispatch(
        STRAIGHT, 0.0, VG, VA, team, threats, ConstantRateFuelModel(1e-4), **kwargs
    )  # type: ignore[arg-type]
    assert not const.fuel_condition_holds
    assert const.authoritative_policy == "P1"
    assert const.chosen_uav == const.uav_by_p1
    polar = decide_dispatch(
        STRAIGHT, 0.0, 15.0, 30.0, team, threats, DragPolarFuelModel(), **kwargs
    )  # type: ignore[arg-type]
    assert polar.fuel_condition_holds
    assert polar.q_dispatch_kg_s > polar.q_escort_kg_s


def test_chooser_uses_p1_on_the_counterexample_geometry() -> None:
    # A nearly-empty UAV right at the threat vs. a full-tank escort far behind it.
    team = Team.from_arrays([[0, 0], [4950, 0]], [0.0, 0.118], [0, 1])
    d = decide_dispatch(
        STRAIGHT,
        0.0,
        15.0,
        30.0,
        team,
        [[5000.0, 0.0]],
        DragPolarFuelModel(),
        weight_kg=10.0,
        altitude_m=100.0,
        detection_range_m=6000.0,
        max_threats=1,
    )
    assert d.uav_by_p == 0 and d.uav_by_p1 == 1
    assert d.authoritative_policy == "P1" and d.chosen_uav == 1


def test_a3_marks_a_threat_no_uav_can_reach_in_time_and_targets_the_next() -> None:
    # Convoy at x=0 reaches the first threat (x=40) in 5 s; UAVs are 1,000 m away.
    team = Team.from_arrays([[-1000, 0], [-1000, 10]], [0.0, 0.0], [0, 1])
    threats = [[1500.0, 0.0], [40.0, 5.0]]
    d = decide_dispatch(
        STRAIGHT,
        0.0,
        VG,
        VA,
        team,
        threats,
        DragPolarFuelModel(),
        weight_kg=10.0,
        altitude_m=100.0,
        detection_range_m=2000.0,
        max_threats=2,
    )
    assert [u.threat.index for u in d.uninspectable] == [1]
    assert d.uninspectable[0].convoy_arrival_s == pytest.approx(40.0 / VG)
    assert d.threat is not None and d.threat.index == 0


def test_a3_safety_margin_and_inspection_time_decide_in_time() -> None:
    team = Team.from_arrays([[0, 0]], [0.0], [0])
    threat = [[880.0, 0.0]]  # reached at 40 s; convoy arrives at 110 s
    args = (STRAIGHT, 0.0, VG, VA, team, threat, DragPolarFuelModel())
    kw = dict(weight_kg=10.0, altitude_m=100.0, detection_range_m=2000.0, max_threats=1)
    ok = decide_dispatch(*args, inspection_time_s=60.0, safety_margin_s=9.9, **kw)  # type: ignore[arg-type]
    late = decide_dispatch(*args, inspection_time_s=60.0, safety_margin_s=10.1, **kw)  # type: ignore[arg-type]
    assert ok.chosen_uav == 0 and not ok.uninspectable
    assert late.chosen_uav is None and late.threat is None
    assert late.uninspectable[0].earliest_inspected_s == pytest.approx(100.0)


def test_busy_and_lost_uavs_are_never_assigned() -> None:
    team = Team.from_arrays([[0, 0], [900, 0], [950, 0]], [0.5, 0.0, 0.0], [0, 3, 4])
    d = decide_dispatch(
        STRAIGHT,
        0.0,
        VG,
        VA,
        team,
        [[1000.0, 0.0]],
        DragPolarFuelModel(),
        weight_kg=10.0,
        altitude_m=100.0,
        detection_range_m=2000.0,
        max_threats=1,
    )
    assert d.chosen_uav == 0 and d.uav_by_p == 0 and d.uav_by_p1 == 0
    assert np.isnan(d.p1_costs_kg[1:]).all()


def test_no_free_uav_means_every_threat_is_uninspectable() -> None:
    team = Team.from_arrays([[0, 0]], [0.0], [UavRole.DISPATCHED])
    d = decide_dispatch(
        STRAIGHT,
        0.0,
        VG,
        VA,
        team,
        [[1000.0, 0.0]],
        DragPolarFuelModel(),
        weight_kg=10.0,
        altitude_m=100.0,
        detection_range_m=2000.0,
        max_threats=1,
    )
    assert d.chosen_uav is None and len(d.uninspectable) == 1


@pytest.mark.parametrize(("va", "vg"), [(8.0, 8.0), (math.nan, 1.0), (10.0, 0.0)])
def test_decision_rejects_impossible_speeds(va: float, vg: float) -> None:
    team = Team.from_arrays([[0, 0]], [0.0], [0])
    with pytest.raises(ValueError, match="speed"):
        decide_dispatch(
            STRAIGHT,
            0.0,
            vg,
            va,
            team,
            [[10.0, 0.0]],
            DragPolarFuelModel(),
            weight_kg=10.0,
            altitude_m=100.0,
            detection_range_m=20.0,
            max_threats=1,
        )


def test_team_rejects_mismatched_or_negative_input() -> None:
    with pytest.raises(ValueError, match="same UAVs"):
        Team.from_arrays([[0, 0], [1, 1]], [0.0], [0, 0])
    with pytest.raises(ValueError, match="negative"):
        Team.from_arrays([[0, 0]], [-1.0], [0])
