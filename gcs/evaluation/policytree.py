"""Every policy and the hindsight search in one forked tree: no prefix is ever flown twice.

:func:`evaluate_scenario` flies a scenario once on the fast path
(:func:`gcs.evaluation.fastrun.prepare`: the station's own mission rules, vehicles and clock) and
``fork()``s at each dispatch decision (the same snapshot mechanism as
:func:`gcs.evaluation.optimum.branch_and_bound`):

* every process carries the *labels* of the policies whose runs it is (at the root: all of
  :data:`gcs.planner.baselines.POLICIES`).  At a decision each label's choice is computed exactly
  as the dispatcher computes it (the chapter's ``dec.chosen_uav``, or P1's when the scenario
  asks for P1; a baseline by :func:`gcs.planner.baselines.baseline_uav` with the dispatcher's
  own round-robin state), and labels that choose the same UAV stay in one process.  A process
  therefore runs exactly the decisions the labelled policy's own run makes, on an exact copy of
  the state that run would have: its leaf *is* that policy's run (checked bit for bit against
  :func:`gcs.evaluation.fastrun.run_fast` in ``tests/evaluation/test_policy_tree.py``).  A
  labelled process is never pruned and never stopped by the budget;
* the candidates no label chooses are the search: unlabelled children, explored depth-first
  (labelled branches first, then the rest in P1's cost order) under the wall-clock budget and
  pruned at every tick by :class:`gcs.evaluation.optimum.NodeBound` against the shared incumbent
  (the best leaf so far, labelled or not), exactly as in ``branch_and_bound``.  Past the
  deadline an unexplored option becomes a *frontier* node carrying the bound of its decision,
  and a search process still flying stops there, a frontier node with the bound of its state
  (sound: the bound holds for every leaf below the state it is taken at).

The result brackets the optimum: ``best`` (a real run, at most every policy's) and
``lower_bound_kg = min(best, frontier bounds of frontier nodes that could still tie best's
uninspected count)``; with no frontier node the search covered every sequence (explicitly or by
a sound prune) and ``exact`` is True.  The labelled work is what the four separate policy runs
would cost minus the shared prefixes; the search only adds ``budget_s``.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

from gcs.evaluation.fastrun import RunOutcome, prepare
from gcs.evaluation.optimum import (
    NodeBound,
    SearchResult,
    _Shared,
    fly_tree_root,
    forked_tree,
    search_result,
)
from gcs.planner import baselines
from gcs.planner.dispatch import DispatchDecision
from gcs.scenario import Scenario
from gcs.station.mission import Mission

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ScenarioResult:
    policies: dict[str, RunOutcome]
    search: SearchResult


class _Tree:
    """The dispatcher's chooser: group the labels by their choice, fork one child per branch."""

    def __init__(self, shared: _Shared, out_fd: int, bound: NodeBound,
                 labels: Sequence[str]) -> None:
        self.shared = shared
        self.out_fd = out_fd
        self.bound = bound
        self.labels = list(labels)
        self.sequence: list[str] = []
        self.mission: Mission | None = None
        self.start_s: float | None = None

    def record(self, kind: str, **data: object) -> None:
        line = json.dumps({"kind": kind, "seq": self.sequence, "labels": self.labels, **data})
        os.write(self.out_fd, (line + "\n").encode())

    def lb(self) -> tuple[int, float]:
        assert self.mission is not None
        return self.bound(self.mission, self.start_s)

    def prune_if_beaten(self) -> None:
        """At every tick of a search process: stop if its bound cannot beat the incumbent, or
        (past the deadline) stop and leave the bound of this state as a frontier node."""
        if self.labels:
            return  # a policy's own run always finishes
        lb = self.lb()
        v = self.shared.get()
        if lb[0] > v[0] or (lb[0] == v[0] and lb[1] >= v[1]):
            self.shared.bump(3)
            os._exit(0)
        if time.monotonic() > v[5]:
            self.shared.bump(4)
            self.record("frontier", lb=lb[1], late=lb[0], option=None)
            os._exit(0)

    def _label_choice(self, label: str, member_ids: Sequence[str], dec: DispatchDecision) -> int:
        m = self.mission
        assert m is not None
        if label == baselines.CHAPTER:
            chosen = dec.uav_by_p1 if m.config.policy == "P1" else dec.chosen_uav
            assert chosen is not None
            return int(chosen)
        assert dec.threat is not None
        members = [m.uavs[u] for u in member_ids]
        return baselines.baseline_uav(
            label,
            positions_m=[[u.tel.position.x_m, u.tel.position.y_m] for u in members if u.tel],
            fuel_used_kg=[u.fuel_used_kg for u in members],
            threat_m=(dec.threat.x_m, dec.threat.y_m),
            candidates=baselines.candidates_of(dec),
            ranks=[m.config.uav_ids.index(u.uav_id) for u in members],
            last_rank=m.dispatcher._last_rank,
        )

    def __call__(self, member_ids: Sequence[str], dec: DispatchDecision) -> int:
        cands = [i for i in range(len(member_ids)) if math.isfinite(dec.p_costs_kg[i])]
        groups: dict[int, list[str]] = {}
        for label in self.labels:
            groups.setdefault(self._label_choice(label, member_ids, dec), []).append(label)
        first = dec.chosen_uav if dec.chosen_uav in cands else cands[0]
        rest = sorted((i for i in cands if i not in groups),
                      key=lambda i: (i != first, float(dec.p1_costs_kg[i])))
        branches: list[tuple[int, list[str]]] = [*groups.items(), *((i, []) for i in rest)]
        self.shared.bump(6)
        if len(branches) == 1:
            self.sequence.append(member_ids[branches[0][0]])
            return branches[0][0]
        for k, labels in branches:
            if not labels and time.monotonic() > self.shared.get()[5]:
                lb = self.lb()
                self.shared.bump(4)
                self.record("frontier", lb=lb[1], late=lb[0], option=member_ids[k])
                continue
            loop = asyncio.get_running_loop()
            pid = os.fork()
            if pid == 0:
                # asyncio ties the running loop to the pid that started it: re-adopt the copy
                asyncio.events._set_running_loop(loop)
                self.labels = labels
                self.sequence.append(member_ids[k])
                return k
            os.waitpid(pid, 0)
            self.prune_if_beaten()
        os._exit(0)  # every branch ran in a child


def evaluate_scenario(
    scenario: Scenario, *, budget_s: float = 0.0,
    policies: Sequence[str] = baselines.POLICIES,
) -> ScenarioResult:
    """Run every policy of ``policies`` and search the optimum for ``budget_s`` (module doc).

    POSIX only (``fork``).  ``budget_s=math.inf`` searches until the tree is exhausted.
    """
    wall0 = time.monotonic()
    no_result = (len(scenario.threats) + 1, math.inf)
    shared = _Shared(no_result, wall0 + budget_s)
    chunks = forked_tree(lambda fd: _root(scenario, shared, fd, list(policies)),
                         "the policy tree")
    runs: dict[str, RunOutcome] = {}
    for c in chunks:
        if c["kind"] != "leaf":
            continue
        for label in c["labels"]:
            runs[label] = RunOutcome(
                fuel_used_kg=c["fuel_used_kg"], max_fuel_kg=c["fuel"], uninspected=c["late"],
                assignments=tuple(c["assignments"]), assigned_threats=tuple(c["threats"]),
                end_time_s=c["end_time_s"], replans=c["replans"], complete=c["complete"])
    missing = [p for p in policies if p not in runs]
    if missing:
        raise RuntimeError(f"the policy tree lost the runs of {', '.join(missing)}")
    search = search_result(chunks, no_result, (), "assignments", shared, wall0)
    return ScenarioResult(runs, search)


def _root(scenario: Scenario, shared: _Shared, out_fd: int, policies: list[str]) -> None:
    logging.disable(logging.INFO)
    run = prepare(scenario)
    run.station.hooks.remove(run.recorder)  # samples for a report: not needed here
    chooser = _Tree(shared, out_fd, NodeBound(scenario, run.config), policies)
    out = fly_tree_root(scenario, run, chooser, shared)
    chooser.record("leaf", late=out.uninspected, fuel=out.max_fuel_kg,
                   fuel_used_kg=out.fuel_used_kg, assignments=list(out.assignments),
                   threats=list(out.assigned_threats), end_time_s=out.end_time_s,
                   replans=out.replans, complete=out.complete)
