"""The pure baselines do what their names say."""

import numpy as np
import pytest

from gcs.planner.baselines import baseline_uav, least_fuel_uav, nearest_uav, round_robin_uav


def test_nearest_ignores_non_candidates() -> None:
    pos = [[0.0, 0.0], [10.0, 0.0], [50.0, 0.0]]
    assert nearest_uav(pos, (9.0, 1.0), [True, True, True]) == 1
    assert nearest_uav(pos, (9.0, 1.0), [True, False, True]) == 0
    assert nearest_uav(pos, (40.0, 0.0), [True, False, True]) == 2


def test_least_fuel_and_ties_to_lowest_index() -> None:
    assert least_fuel_uav([3.0, 1.0, 2.0], [True, True, True]) == 1
    assert least_fuel_uav([3.0, 1.0, 2.0], [True, False, True]) == 2
    assert least_fuel_uav([1.0, 1.0], [True, True]) == 0


def test_round_robin_cycles_and_skips_non_candidates() -> None:
    ranks = [0, 1, 2]
    chosen, last = [], None
    for _ in range(6):
        k = round_robin_uav(ranks, [True, True, True], last)
        chosen.append(k)
        last = ranks[k]
    assert chosen == [0, 1, 2, 0, 1, 2]
    assert round_robin_uav(ranks, [True, False, True], 0) == 2  # 1 cannot go: next is 2
    assert round_robin_uav(ranks, [True, False, False], 0) == 0  # only 0 can go
    # members are a subset of the team (uav-2 lost): ranks keep the team's order
    assert round_robin_uav([0, 2], [True, True], 0) == 1
    assert round_robin_uav([0, 2], [True, True], 2) == 0


def test_bad_input_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="no candidate"):
        nearest_uav([[0.0, 0.0]], (1.0, 1.0), [False])
    with pytest.raises(ValueError, match="one entry per UAV"):
        least_fuel_uav([1.0, 2.0], [True])
    with pytest.raises(ValueError, match="unknown baseline"):
        baseline_uav("cheapest", positions_m=np.zeros((1, 2)), fuel_used_kg=[0.0],
                     threat_m=(0.0, 0.0), candidates=[True], ranks=[0], last_rank=None)
