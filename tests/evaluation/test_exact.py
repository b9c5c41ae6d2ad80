"""The exact hindsight optimum of the model (issue 13) against brute force, and its bound."""

from __future__ import annotations

import math

import pytest

from gcs.evaluation.exact import (
    branch_and_bound,
    brute_force,
    continue_with,
    optimum_to_go,
    solve,
)
from gcs.evaluation.model import RULES, ModelScenario, ModelState, play
from gcs.evaluation.scenarios import random_scenario

from .bounds import assert_bound_below_runs


def _small(seed: int, uavs: int, threats: int) -> ModelScenario:
    return ModelScenario.from_scenario(
        random_scenario(seed, uavs, threats=threats, route_length_m=900.0, legs=2))


@pytest.mark.parametrize(("seed", "uavs", "threats"),
                         [(2000, 2, 7), (2001, 3, 5), (2002, 2, 6), (2003, 3, 6), (2004, 2, 8)])
def test_dp_and_branch_and_bound_equal_brute_force(seed: int, uavs: int, threats: int) -> None:
    s = _small(seed, uavs, threats)
    bf, sequences = brute_force(s)
    assert sequences >= 4  # a real choice
    for opt in (solve(s), branch_and_bound(s)):
        assert opt.proven
        assert opt.outcome.uninspected == bf.uninspected
        assert opt.outcome.max_fuel_kg == pytest.approx(bf.max_fuel_kg, rel=1e-12)
        # the optimum's sequence is a real run of the model
        again = play(s, list(opt.outcome.assignments))
        assert again.key == opt.outcome.key
    for name in RULES:
        assert play(s, name).key >= bf.key


def test_a_start_with_unequal_fuel_is_solved_from_that_start() -> None:
    sc = random_scenario(2005, 3, threats=6, route_length_m=900.0, legs=2)
    s = ModelScenario.from_scenario(sc, start_fuel_kg=[3e-5, 0.0, 1.5e-5])
    bf, _ = brute_force(s)
    opt = solve(s)
    assert opt.outcome.key[0] == bf.key[0]
    assert opt.outcome.max_fuel_kg == pytest.approx(bf.max_fuel_kg, rel=1e-12)


def test_the_bound_never_exceeds_what_a_run_reaches() -> None:
    """Along the chapter's run and the optimum's, at every decision the bound (given the final
    uninspected count) is at most the final max fuel: it is a lower bound."""
    for seed, uavs in ((11, 2), (12, 3)):
        assert_bound_below_runs(ModelScenario.from_scenario(random_scenario(seed, uavs)))


def test_optimum_to_go_is_consistent_with_the_optimum() -> None:
    s = _small(2006, 2, 6)
    opt = solve(s)
    st = ModelState(s)
    dec = st.advance()
    assert dec is not None
    togo = [optimum_to_go(st, i) for i in st.candidates()]
    best = min(togo)
    assert best[0] == opt.outcome.uninspected
    assert best[1] == pytest.approx(opt.outcome.max_fuel_kg, rel=1e-12)
    assert continue_with(st).key == play(s, "chapter").key


def test_sixteen_threats_are_solved_and_no_rule_beats_the_optimum() -> None:
    s = ModelScenario.from_scenario(random_scenario(0, 3))
    opt = solve(s)
    assert opt.proven and opt.nodes > 0
    rules = [play(s, name) for name in RULES]
    assert all(r.key >= opt.outcome.key for r in rules)
    assert math.isfinite(opt.outcome.max_fuel_kg)
