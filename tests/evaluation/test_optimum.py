"""The hindsight optimum: branch-and-bound over forked snapshots equals plain exhaustive
replay on small cases, and its best sequence replays to the same result."""

from __future__ import annotations

import logging

import pytest

from gcs.evaluation.fastrun import run_fast
from gcs.evaluation.optimum import branch_and_bound, exhaustive_optimum, replay
from gcs.evaluation.scenarios import random_scenario

logging.disable(logging.INFO)


def test_branch_and_bound_equals_exhaustive_search() -> None:
    sc = random_scenario(0, 2, threats=4, route_length_m=550.0, legs=2)
    exhaustive, feasible = exhaustive_optimum(sc)
    assert feasible >= 4
    bnb = branch_and_bound(sc)
    assert bnb.exact
    assert bnb.best_key[0] == exhaustive.key[0]
    assert bnb.best_key[1] == pytest.approx(exhaustive.key[1], rel=1e-9)
    assert bnb.lower_bound_kg == pytest.approx(bnb.best_key[1], rel=1e-12)
    chapter = run_fast(sc)
    assert chapter.key >= exhaustive.key  # no policy beats the hindsight optimum
    again = replay(sc, bnb.best_sequence)
    assert again is not None and again.key[1] == pytest.approx(bnb.best_key[1], rel=1e-9)


def test_fewer_uninspected_threats_come_first() -> None:
    sc = random_scenario(3, 2, threats=4, route_length_m=550.0, legs=2)
    chapter = run_fast(sc)
    bnb = branch_and_bound(sc, seed=chapter, seed_sequence=chapter.assignments)
    assert bnb.exact and bnb.best_key <= chapter.key
    again = replay(sc, bnb.best_sequence)
    assert again is not None and again.uninspected == bnb.best_key[0]


def test_a_budget_gives_a_bracket() -> None:
    sc = random_scenario(1, 3, threats=5, route_length_m=700.0, legs=2)
    chapter = run_fast(sc)
    bnb = branch_and_bound(sc, seed=chapter, seed_sequence=chapter.assignments, budget_s=1.0)
    assert bnb.lower_bound_kg <= bnb.best_fuel_kg <= chapter.max_fuel_kg
    if not bnb.exact:
        assert bnb.frontier > 0 and bnb.lower_bound_kg < bnb.best_fuel_kg
