"""The forked policy tree: its labelled leaves are the policies' own runs, bit for bit, and its
search equals plain exhaustive replay when it is given the time; the node bound is never above
the realised result of the path it is taken on."""

from __future__ import annotations

import asyncio
import logging
import math

from gcs.evaluation.fastrun import fly, outcome_of, prepare, run_fast
from gcs.evaluation.optimum import NodeBound, exhaustive_optimum
from gcs.evaluation.policytree import evaluate_scenario
from gcs.evaluation.scenarios import random_scenario, with_policy
from gcs.planner.baselines import POLICIES
from gcs.scenario import Scenario
from gcs.station.mission import Mission

logging.disable(logging.INFO)


def _small(seed: int, uavs: int, threats: int = 4) -> Scenario:
    return random_scenario(seed, uavs, threats=threats, route_length_m=550.0, legs=2)


def test_labelled_leaves_are_the_policies_own_runs() -> None:
    for seed, uavs in ((0, 2), (2, 3)):
        sc = _small(seed, uavs)
        res = evaluate_scenario(sc, budget_s=0.0)
        assert set(res.policies) == set(POLICIES)
        for p in POLICIES:
            assert res.policies[p] == run_fast(with_policy(sc, p)), (seed, uavs, p)
        best_policy = min(o.key for o in res.policies.values())
        assert res.search.lower_bound_kg <= res.search.best_fuel_kg
        assert res.search.best_key <= best_policy


def test_tree_search_equals_exhaustive_replay() -> None:
    sc = _small(4, 2)
    exhaustive, feasible = exhaustive_optimum(sc)
    assert feasible >= 4
    res = evaluate_scenario(sc, budget_s=math.inf)
    assert res.search.exact and res.search.frontier == 0
    assert res.search.best_key[0] == exhaustive.key[0]
    assert math.isclose(res.search.best_key[1], exhaustive.key[1], rel_tol=1e-12)
    assert res.search.lower_bound_kg == res.search.best_fuel_kg
    assert all(o.key >= res.search.best_key for o in res.policies.values())


def test_node_bound_never_exceeds_the_result_of_its_path() -> None:
    for p in ("chapter", "round-robin"):
        sc = with_policy(_small(1, 3, threats=5), p)
        run = prepare(sc)
        bound = NodeBound(sc, run.config)
        seen: list[tuple[int, float]] = []

        def hook(m: Mission, now_s: float) -> None:
            seen.append(bound(m, run.player.start_s))  # noqa: B023 - one run per loop pass

        run.station.hooks.append(hook)
        asyncio.run(fly(run))
        out = outcome_of(run.station.mission, sc, run.player.start_s)
        assert len(seen) > 1000
        assert all(late <= out.uninspected for late, _ in seen)
        assert all(lb <= out.max_fuel_kg for _, lb in seen)
        # and it is not vacuous: near the start it already bounds most of the fuel
        assert max(lb for _, lb in seen[:200]) > 0.5 * out.max_fuel_kg
