"""The chapter's decision model (issue 13) against closed forms and the planner's own T_i."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gcs.evaluation.model import DIS, ESC, INS, RET, RULES, ModelScenario, ModelState, play
from gcs.evaluation.scenarios import random_scenario
from gcs.planner import baselines
from gcs.planner.fuel import ConstantRateFuelModel, DragPolarFuelModel
from gcs.planner.route import Route


def _straight(threats: list[tuple[float, float]], appear: list[float], *, n: int = 2,
              fuel: tuple[float, ...] | None = None, length_m: float = 1000.0) -> ModelScenario:
    return ModelScenario(
        route=Route.from_waypoints([(0.0, 0.0), (length_m, 0.0)]), convoy_speed_m_s=4.0,
        dash_speed_m_s=9.0, threats_m=np.array(threats, dtype=float).reshape(-1, 2),
        appear_s=tuple(appear), uav_ids=tuple(f"uav-{i + 1}" for i in range(n)),
        start_fuel_kg=fuel or (0.0,) * n, fuel_model=DragPolarFuelModel(), weight_kg=1.5,
        altitude_m=614.0, detection_range_m=300.0, max_threats=8, inspection_time_s=5.0,
        safety_margin_s=5.0, keep_out_radius_m=30.0, min_escorts_remaining=1,
    )  # fmt: skip


def test_one_threat_matches_the_closed_form() -> None:
    x, y = 200.0, 60.0
    s = _straight([(x, y)], [0.0], fuel=(1e-4, 2e-4))
    out = play(s, "chapter")
    va, vg, tau = 9.0, 4.0, 5.0
    t_insp = math.hypot(x, y) / va + tau  # from the convoy's start, at t = 0
    # back: |(x - vg (t_insp + b), y)| = va b, the convoy still behind the threat
    a, bq, c = va * va - vg * vg, 2 * vg * (x - vg * t_insp), -((x - vg * t_insp) ** 2 + y * y)
    back = (-bq + math.sqrt(bq * bq - 4 * a * c)) / (2 * a)
    t_away = t_insp + back
    end = 1000.0 / vg
    qa, qg = s.q_dispatch_kg_s, s.q_escort_kg_s
    assert qa > qg > 0
    sent = out.assignments[0]
    assert out.assignments == (sent,) and out.uninspected == 0
    assert out.end_time_s == pytest.approx(end, rel=1e-12)
    f0 = s.start_fuel_kg
    assert out.fuel_used_kg[sent] == pytest.approx(f0[sent] + qa * t_away + qg * (end - t_away),
                                                   rel=1e-12)
    assert out.fuel_used_kg[1 - sent] == pytest.approx(f0[1 - sent] + qg * end, rel=1e-12)
    # P is certified (both escorts have the same T) and sends the UAV with less fuel so far
    assert sent == 0


def test_detection_waits_for_d_and_a_late_pop_up_is_lost() -> None:
    # T0 pops up at 0 but 500 m ahead: detected when 300 m ahead, at t = 50 s.
    # T1 pops up when the convoy is already within the overrun margin: lost, no decision.
    s = _straight([(500.0, 40.0), (700.0, 40.0)], [0.0, (700.0 - 40.0) / 4.0])
    out = play(s, "chapter")
    assert out.decision_times_s[0] == pytest.approx((500.0 - 300.0) / 4.0, rel=1e-12)
    assert out.assigned_threats == (0,)
    assert out.uninspected == 1


def test_the_model_flies_exactly_the_planners_round_trip() -> None:
    """An escort sent by a decision is back over the convoy exactly T_i later (the planner's
    round_trip_times_s), and no decision leaves fewer than two free UAVs to choose from."""
    checked = 0
    for seed, uavs in ((5, 3), (6, 2), (7, 3)):
        checked += _check_round_trips(ModelScenario.from_scenario(random_scenario(seed, uavs)))
    assert checked >= 6


def _check_round_trips(s: ModelScenario) -> int:
    st = ModelState(s)
    checked = 0
    while (dec := st.advance()) is not None:
        free = sum(u.role in (ESC, RET) for u in st.uavs)
        assert free > s.min_escorts_remaining
        i = RULES["chapter"](st, dec)
        was_escort = st.uavs[i].role == ESC
        t0, t_i = st.t, float(dec.round_trip_times_s[i])
        st.choose(i)
        if was_escort:
            probe = st.copy()  # to the first decision after its inspection, if any
            while (nxt := probe.advance()) is not None and probe.uavs[i].role in (DIS, INS):
                probe.choose(RULES["chapter"](probe, nxt))
            if probe.uavs[i].role == RET and not probe.done:
                assert probe.uavs[i].busy_until_s - t0 == pytest.approx(t_i, rel=1e-9)
                checked += 1
    return checked


@pytest.mark.parametrize("name", baselines.BASELINES)
def test_baseline_rules_pick_what_the_planner_baselines_pick(name: str) -> None:
    s = ModelScenario.from_scenario(random_scenario(2, 3))
    st = ModelState(s)
    rule = RULES[name]
    while (dec := st.advance()) is not None:
        cand = baselines.candidates_of(dec)
        i = rule(st, dec)
        assert cand[i]
        if name == "least-fuel":
            fuel = [st.fuel_at(u, st.t) for u in st.uavs]
            assert fuel[i] == min(f for f, c in zip(fuel, cand, strict=True) if c)
        st.choose(i)
    out = st.outcome()
    assert out.key == play(s, name).key  # deterministic


def test_constant_rate_fuel_is_proportional_to_time() -> None:
    s = dataclasses.replace(_straight([(300.0, 50.0)], [0.0]),
                            fuel_model=ConstantRateFuelModel(2e-6))
    out = play(s, "nearest")
    assert out.fuel_used_kg == pytest.approx((2e-6 * 250.0, 2e-6 * 250.0), rel=1e-12)


def test_bad_input_is_refused_with_a_clear_error() -> None:
    sc = random_scenario(0, 2, threats=3, route_length_m=600.0, legs=2)
    with pytest.raises(ValueError, match="one value per UAV"):
        ModelScenario.from_scenario(sc, start_fuel_kg=[0.0])
    s = ModelScenario.from_scenario(sc)
    st = ModelState(s)
    dec = st.advance()
    assert dec is not None
    busy = [i for i in range(2) if not math.isfinite(dec.p_costs_kg[i])]
    if busy:
        with pytest.raises(ValueError, match="not a candidate"):
            st.choose(busy[0])
    with pytest.raises(ValueError, match="fewer choices"):
        play(s, [])
