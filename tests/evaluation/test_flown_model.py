"""The model with the fuel as the station flies it (issue 13): escort and hover rates, the late
end; closed forms, brute force for the optimum's bound, and one fast run measured."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from gcs.evaluation.exact import branch_and_bound, brute_force, solve
from gcs.evaluation.model import ModelScenario, play
from gcs.evaluation.modelcheck import fast_run, model_scenario, relabelled_difference
from gcs.evaluation.scenarios import random_scenario
from gcs.planner.fuel import DragPolarFuelModel
from gcs.planner.route import Route
from gcs.station.config import config_from_scenario

from .bounds import assert_bound_below_runs

QE, QH = 1.6e-6, 1.25e-6  # the station's escort and hover rates, about (docs/evaluation.md)


def _one_threat(**flown: float) -> ModelScenario:
    return ModelScenario(
        route=Route.from_waypoints([(0.0, 0.0), (1000.0, 0.0)]), convoy_speed_m_s=4.0,
        dash_speed_m_s=9.0, threats_m=np.array([[200.0, 60.0]]), appear_s=(0.0,),
        uav_ids=("uav-1", "uav-2"), start_fuel_kg=(1e-4, 2e-4), fuel_model=DragPolarFuelModel(),
        weight_kg=1.5, altitude_m=614.0, detection_range_m=300.0, max_threats=8,
        inspection_time_s=5.0, safety_margin_s=5.0, keep_out_radius_m=30.0,
        min_escorts_remaining=1, **flown,  # type: ignore[arg-type]
    )  # fmt: skip


def test_flown_rates_and_late_end_match_the_closed_form() -> None:
    s = _one_threat(escort_rate_kg_s=QE, hover_rate_kg_s=QH, end_lag_s=7.5)
    chapter = _one_threat()
    assert (s.q_escort_kg_s, s.q_hover_kg_s) == (QE, QH)
    assert chapter.q_hover_kg_s == chapter.q_dispatch_kg_s  # the chapter: Q(Va) while away
    assert s.q_dispatch_kg_s == chapter.q_dispatch_kg_s
    out = play(s, "chapter")
    va, vg, tau, x, y = 9.0, 4.0, 5.0, 200.0, 60.0
    out_leg = math.hypot(x, y) / va
    t_insp = out_leg + tau
    a, b, c = va * va - vg * vg, 2 * vg * (x - vg * t_insp), -((x - vg * t_insp) ** 2 + y * y)
    back = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    end = 1000.0 / vg + 7.5
    assert out.end_time_s == pytest.approx(end, rel=1e-12)
    sent, qa = out.assignments[0], s.q_dispatch_kg_s
    f0 = s.start_fuel_kg
    away = qa * (out_leg + back) + QH * tau
    assert out.fuel_used_kg[sent] == pytest.approx(
        f0[sent] + away + QE * (end - t_insp - back), rel=1e-12)
    assert out.fuel_used_kg[1 - sent] == pytest.approx(f0[1 - sent] + QE * end, rel=1e-12)
    # the decisions are the planner's (its own Q(Vg), Q(Va)): the same as the chapter's model
    assert out.assignments == play(chapter, "chapter").assignments


def _small(seed: int, uavs: int, threats: int, **flown: float) -> ModelScenario:
    return ModelScenario.from_scenario(
        random_scenario(seed, uavs, threats=threats, route_length_m=900.0, legs=2), **flown)


@pytest.mark.parametrize(("seed", "uavs", "threats", "flown"), [
    (2000, 2, 7, {"escort_rate_kg_s": QE, "hover_rate_kg_s": QH, "end_lag_s": 6.0}),
    (2003, 3, 6, {"escort_rate_kg_s": QE, "hover_rate_kg_s": QH, "end_lag_s": 10.0}),
    (2002, 2, 6, {"escort_rate_kg_s": 1.2e-6, "hover_rate_kg_s": 2.0e-6}),  # hover above escort
])
def test_the_optimum_with_flown_rates_equals_brute_force(seed: int, uavs: int, threats: int,
                                                         flown: dict[str, float]) -> None:
    s = _small(seed, uavs, threats, **flown)
    bf, sequences = brute_force(s)
    assert sequences >= 4
    for opt in (solve(s), branch_and_bound(s)):
        assert opt.proven and opt.outcome.uninspected == bf.uninspected
        assert opt.outcome.max_fuel_kg == pytest.approx(bf.max_fuel_kg, rel=1e-12)
        assert play(s, list(opt.outcome.assignments)).key == opt.outcome.key


def test_the_bound_with_hover_below_escort_never_exceeds_a_run() -> None:
    """Hovering cheaper than escorting (the station's numbers): the bound stays below the final
    max fuel at every decision of the chapter's run and of the optimum's."""
    s = ModelScenario.from_scenario(random_scenario(12, 3), escort_rate_kg_s=QE,
                                    hover_rate_kg_s=QH, end_lag_s=10.0)
    assert_bound_below_runs(s)


def test_relabelled_difference() -> None:
    fast = [("T1", "uav-3"), ("T2", "uav-1"), ("T3", "uav-3")]
    assert relabelled_difference(fast, [("T1", "uav-1"), ("T2", "uav-2"), ("T3", "uav-1")]) is None
    assert relabelled_difference(fast, [("T1", "uav-1"), ("T2", "uav-2"), ("T3", "uav-2")]) == 2
    assert relabelled_difference(fast, [("T1", "uav-1"), ("T2", "uav-1")]) == 1  # not a bijection
    assert relabelled_difference(fast, [("T1", "uav-2"), ("T3", "uav-2")]) == 1
    assert relabelled_difference(fast, fast[:2]) == 2


def test_bad_flown_input_is_refused_with_a_clear_error() -> None:
    with pytest.raises(ValueError, match="escort_rate_kg_s must be a positive number"):
        _one_threat(escort_rate_kg_s=-1e-6)
    with pytest.raises(ValueError, match="hover_rate_kg_s must be a positive number"):
        _one_threat(hover_rate_kg_s=math.nan)
    with pytest.raises(ValueError, match="end_lag_s must be a finite number"):
        _one_threat(end_lag_s=-1.0)


def test_one_fast_run_measured_and_predicted_by_the_flown_model() -> None:
    """The station's escorts burn more than Q(cruise) (they weave and catch up), it charges a
    hover at its floor Q(v_mp), its convoy arrives late; fed those, the model's max fuel is
    within 5 % of the station's on this scenario (the chapter's fuel is not)."""
    sc = random_scenario(3, 2, threats=5, route_length_m=1000.0, legs=2)
    cfg = config_from_scenario(sc)
    fast, flown, misses = fast_run(sc)
    assert misses == 0 and fast.complete
    cruise, hover = cfg.fuel_rates_kg_s(np.array([cfg.cruise_speed_m_s, 0.0]),
                                        np.array([cfg.escort_altitude_m] * 2)).tolist()
    assert flown.escort_time_s > 0.5 * fast.end_time_s
    assert flown.escort_rate_kg_s > cruise > hover
    model = {v: play(model_scenario(sc, flown, v), "chapter") for v in ("chapter", "flown")}
    fs = model_scenario(sc, flown, "flown")
    assert fs.q_hover_kg_s == pytest.approx(hover, rel=1e-12)
    assert 0.0 < fs.end_lag_s < 20.0
    ratio = {v: m.max_fuel_kg / fast.max_fuel_kg for v, m in model.items()}
    assert abs(ratio["flown"] - 1) <= 0.05
    assert abs(ratio["flown"] - 1) < abs(ratio["chapter"] - 1)
    with pytest.raises(ValueError, match="unknown model variant"):
        model_scenario(sc, flown, "nope")
    assert dataclasses.replace(fs).q_escort_kg_s == fs.q_escort_kg_s


def test_the_cause_ladder_moves_the_way_each_cause_says() -> None:
    """A 16-threat, 3-UAV scenario: the hover at the floor lowers the model's fuel, the escort
    at Q(cruise) and at the flown rate raise it, the late end too; at the first decision the
    model's escorts share one T_i (they sit on the convoy), the station's do not."""
    from gcs.evaluation.modelcheck import cause_ladder

    r = cause_ladder((1, 3))
    ratio = [step["ratio"] for step in r["ladder"]]
    assert len(ratio) == 5
    assert ratio[1] < ratio[0] and ratio[1] < ratio[2] < ratio[3] < ratio[4]
    assert abs(ratio[4] - 1) <= 0.05 < abs(ratio[0] - 1)
    model_t, fast_t = r["model_first_t_s"], r["fast_first_t_s"]
    assert len(model_t) == len(fast_t) == 3
    assert max(model_t) - min(model_t) < 1e-9
    assert max(fast_t) - min(fast_t) > 0.1
