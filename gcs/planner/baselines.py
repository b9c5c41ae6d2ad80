"""Baseline dispatch policies (issue 6): what a user would pick instead of the chapter's P / P1.

Every policy chooses among the same *candidates* as the chapter's policy: the free UAVs
(escorting or returning) that can inspect the decision's threat before the convoy reaches it
(assumption A3, :func:`gcs.planner.dispatch.decide_dispatch`), so the comparison is about the
choice only, not about which threat or when.

* ``nearest``: the candidate closest to the threat (straight line).
* ``round-robin``: the next candidate after the last UAV sent, in the team's fixed order
  (``ranks``; the first decision takes the lowest rank).
* ``least-fuel``: the candidate that has used the least fuel so far.

Ties go to the lowest index.  Pure: arrays in, an index out; ``ValueError`` on bad input.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import numpy.typing as npt

from gcs.planner.dispatch import DispatchDecision

CHAPTER: Final = "chapter"
BASELINES: Final = ("nearest", "round-robin", "least-fuel")
POLICIES: Final = (CHAPTER, *BASELINES)


def candidates_of(decision: DispatchDecision) -> npt.NDArray[np.bool_]:
    """The UAVs the decision could send: free and in time (finite P cost)."""
    out: npt.NDArray[np.bool_] = np.isfinite(decision.p_costs_kg)
    return out


def _check(candidates: npt.NDArray[np.bool_], n: int) -> None:
    if candidates.shape != (n,):
        raise ValueError("candidates must have one entry per UAV.")
    if not np.any(candidates):
        raise ValueError("there is no candidate UAV to choose from.")


def nearest_uav(
    positions_m: npt.ArrayLike, threat_m: npt.ArrayLike, candidates: npt.ArrayLike
) -> int:
    """The candidate nearest to the threat."""
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    cand = np.asarray(candidates, dtype=bool).reshape(-1)
    _check(cand, pos.shape[0])
    threat = np.asarray(threat_m, dtype=np.float64).reshape(2)
    dist = np.hypot(pos[:, 0] - threat[0], pos[:, 1] - threat[1])
    return int(np.argmin(np.where(cand, dist, np.inf)))


def least_fuel_uav(fuel_used_kg: npt.ArrayLike, candidates: npt.ArrayLike) -> int:
    """The candidate with the least fuel used so far."""
    fuel = np.asarray(fuel_used_kg, dtype=np.float64).reshape(-1)
    cand = np.asarray(candidates, dtype=bool).reshape(-1)
    _check(cand, fuel.shape[0])
    return int(np.argmin(np.where(cand, fuel, np.inf)))


def round_robin_uav(
    ranks: npt.ArrayLike, candidates: npt.ArrayLike, last_rank: int | None
) -> int:
    """The candidate whose rank comes next after ``last_rank`` (cyclically)."""
    rank = np.asarray(ranks, dtype=np.int64).reshape(-1)
    cand = np.asarray(candidates, dtype=bool).reshape(-1)
    _check(cand, rank.shape[0])
    if len(set(rank.tolist())) != rank.shape[0]:
        raise ValueError("ranks must be distinct.")
    span = int(rank.max()) + 1
    start = -1 if last_rank is None else int(last_rank)
    steps = np.where(cand, (rank - start - 1) % span, span)
    return int(np.argmin(steps))


def baseline_uav(
    policy: str,
    *,
    positions_m: npt.ArrayLike,
    fuel_used_kg: npt.ArrayLike,
    threat_m: npt.ArrayLike,
    candidates: npt.ArrayLike,
    ranks: npt.ArrayLike,
    last_rank: int | None,
) -> int:
    """Dispatch by the named baseline (one of :data:`BASELINES`)."""
    if policy == "nearest":
        return nearest_uav(positions_m, threat_m, candidates)
    if policy == "least-fuel":
        return least_fuel_uav(fuel_used_kg, candidates)
    if policy == "round-robin":
        return round_robin_uav(ranks, candidates, last_rank)
    raise ValueError(f"unknown baseline policy {policy!r}: use one of {', '.join(BASELINES)}.")
