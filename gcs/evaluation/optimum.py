"""The hindsight optimum: the best assignment sequence for a scenario known in advance.

The search space is the station's own: at every dispatch decision of the mission rules (the
closest threat that can be inspected in time, when a UAV can be spared) any *candidate* UAV (free
and in time, exactly the UAVs P/P1 chooses among) may be sent.  A sequence is scored by flying it
on the fast path (:mod:`gcs.evaluation.fastrun`: the same ``Mission`` code, vehicles and clock),
lexicographically: fewer uninspected threats first, then the least *max fuel used* at the end.

Two solvers:

* :func:`exhaustive_optimum`: plain enumeration; every sequence of UAV ids of length ``K`` (the
  number of threats) is replayed from the start by a :class:`ScriptedChooser`; sequences that
  name a non-candidate at some decision are discarded.  ``n^K`` full runs: small cases only.
* :func:`branch_and_bound`: depth-first over the decisions, simulating each decision *once*:
  at a decision the process ``fork()``s one child per candidate (the child is an exact snapshot
  of the whole station: mission, vehicles, clock, event loop) and waits for it, so a prefix is
  never re-simulated.  Candidates are tried in P/P1's order first, so the first leaf is the
  chapter's own run.  A node is pruned (also between decisions, at every tick) when its lower
  bound is no better than the incumbent:

    ``LB = max_j f_j(t) + Q_floor * (T_end_lb - t - dt)``, with uninspected-so-far first,

  sound because (i) fuel never decreases and every airborne UAV burns at least ``Q_floor`` (the
  fuel model at the station's speed floor, minimised over the geofence's altitudes), (ii) the
  run cannot end before the convoy reaches its destination (``T_end_lb = t + distance to the
  route's last point / Vg``, capped by the scenario's duration; the rover never exceeds Vg and a
  re-plan keeps the destination), and (iii) a threat marked not-inspected-in-time stays so.
  With a time budget, decisions reached after the deadline are not branched: their other
  options become *frontier* nodes whose LB (taken at that decision) bounds everything below
  them, and the run continues with P/P1's choice.  The result is then ``best`` (an upper bound,
  a real run) and ``lower_bound_kg`` = min(best, frontier LBs): the optimum lies in between.
  Without frontier nodes the search is exhaustive in effect and ``exact`` is True.

Why the bound stays weak on 16 threats (measured: best found / bound about 1.4).  What the
bound leaves out is the dash fuel of the inspections still to come (a dispatched UAV burns about
2.25 x ``Q_floor`` at Va = 9 m/s) and the escorts' weaving above the floor speed (about 1.13 x).
Neither is implied by the physics: ``Q_floor`` holds up to the model's minimum-power speed
(4.6 m/s here, above the convoy's 4 m/s), so the physics alone does not force the dash: a
UAV may reach a threat far enough ahead of the convoy in time at the floor rate.  The extra
fuel comes from the *rules* (the station sends a dispatched UAV at Va and weaves the escorts at
cruise speed), and a bound built on "the vehicle flies what it is told" is not provable from
the simulation: the vehicle model accelerates, brakes and is clamped by the geofence.  A bound
with those costs would be an estimate, not a certificate, so it is not used for pruning.

:func:`gcs.evaluation.policytree.evaluate_scenario` runs the same search (same bound, same
frontier rule) inside one forked tree with the four policies' runs, which is what the bench uses.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import math
import mmap
import os
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from gcs.evaluation.fastrun import RunOutcome, fly, outcome_of, prepare, run_fast
from gcs.planner.dispatch import DispatchDecision
from gcs.scenario import Scenario
from gcs.station.config import MissionConfig
from gcs.station.mission import Mission
from gcs.station.scenario_run import FastRun
from gcs.station.state import ThreatState

_SHARED = struct.Struct("<qdqqqdq")  # best_u, best_fuel, leaves, pruned, frontier, deadline, nodes


def fuel_floor_kg_s(config: MissionConfig) -> float:
    """A rate no airborne UAV goes below: the station's fuel rate minimised over speeds and the
    geofence's altitudes (the rate floors speed at the model's minimum-power speed)."""
    alts = np.linspace(0.0, config.geofence.max_alt_m + 20.0, 61)
    speeds = np.linspace(0.0, 3.0 * config.dash_speed_m_s, 121)
    low = min(config.fuel_rate_kg_s(float(v), float(z)) for v in speeds for z in alts)
    return low * (1.0 - 1e-6)


class NodeBound:
    """The lower bound of the module doc, for the mission's current state."""

    def __init__(self, scenario: Scenario, config: MissionConfig) -> None:
        self.q_floor = fuel_floor_kg_s(config)
        self.speed = config.convoy_speed_m_s
        self.tol = config.arrival_tolerance_m
        self.period = 0.1
        self.duration = scenario.duration_s
        self.total = len(scenario.threats)

    def __call__(self, m: Mission, start_s: float | None) -> tuple[int, float]:
        late = sum(t.state == ThreatState.NOT_INSPECTED_IN_TIME for t in m.threats.values())
        fuel = max(u.fuel_used_kg for u in m.uavs.values())
        if start_s is None:
            return late, fuel
        last = [m.convoy.route[-1], m.convoy.original_route[-1]] if m.convoy.route else []
        dist = min((m.convoy.position.distance_xy_m(p) for p in last), default=0.0)
        t_end = min(m.time_s + max(dist - self.tol, 0.0) / self.speed, start_s + self.duration)
        return late, fuel + self.q_floor * max(t_end - m.time_s - self.period, 0.0)


class ScriptedChooser:
    """Send ``sequence[i]`` at the i-th decision; a non-candidate there makes it infeasible."""

    def __init__(self, sequence: Sequence[str]) -> None:
        self.sequence = list(sequence)
        self.index = 0
        self.infeasible = False

    def __call__(self, member_ids: Sequence[str], dec: DispatchDecision) -> int:
        i, self.index = self.index, self.index + 1
        cands = np.isfinite(dec.p_costs_kg)
        if i < len(self.sequence) and self.sequence[i] in member_ids:
            k = list(member_ids).index(self.sequence[i])
            if cands[k]:
                return k
        self.infeasible = True
        return int(dec.chosen_uav) if dec.chosen_uav is not None else int(np.argmax(cands))


def replay(scenario: Scenario, sequence: Sequence[str]) -> RunOutcome | None:
    """Fly ``sequence`` (stopping early once it proves infeasible); None if infeasible."""
    chooser = ScriptedChooser(sequence)
    run = prepare(scenario, chooser)
    stop = run.station.stop_when
    run.station.stop_when = lambda m: chooser.infeasible or (stop is not None and stop(m))
    asyncio.run(fly(run))
    out = outcome_of(run.station.mission, scenario, run.player.start_s)
    run.station.store.close()
    return None if chooser.infeasible else out


def exhaustive_optimum(scenario: Scenario) -> tuple[RunOutcome, int]:
    """Plain enumeration of ``uav_count ** len(threats)`` sequences; (best, feasible count)."""
    ids = scenario.uav_ids()
    best: RunOutcome | None = None
    feasible = 0
    for seq in itertools.product(ids, repeat=len(scenario.threats)):
        out = replay(scenario, seq)
        if out is None:
            continue
        feasible += 1
        if best is None or out.key < best.key:
            best = out
    if best is None:
        best = run_fast(scenario)  # no decision at all: the run itself
    return best, feasible


@dataclass(frozen=True)
class SearchResult:
    best_key: tuple[int, float]
    best_sequence: tuple[str, ...]
    lower_bound_kg: float  # proven: no sequence with best_key's uninspected count does better
    exact: bool
    leaves: int
    pruned: int
    frontier: int
    nodes: int
    wall_s: float

    @property
    def best_fuel_kg(self) -> float:
        return self.best_key[1]


class _Shared:
    def __init__(self, seed: tuple[int, float], deadline: float) -> None:
        self.mem = mmap.mmap(-1, _SHARED.size)
        self.mem[:] = _SHARED.pack(seed[0], seed[1], 0, 0, 0, deadline, 0)

    def get(self) -> list[float]:
        return list(_SHARED.unpack(self.mem[:]))

    def put(self, values: list[float]) -> None:
        self.mem[:] = _SHARED.pack(int(values[0]), float(values[1]), *map(int, values[2:5]),
                                   float(values[5]), int(values[6]))

    def incumbent(self) -> tuple[int, float]:
        v = self.get()
        return int(v[0]), float(v[1])

    def bump(self, slot: int, by: int = 1) -> None:
        v = self.get()
        v[slot] += by
        self.put(v)


class _Branching:
    """The dispatcher's chooser inside the search: fork one child per candidate."""

    def __init__(self, shared: _Shared, out_fd: int, bound: NodeBound,
                 max_deviations: int | None) -> None:
        self.shared = shared
        self.max_deviations = max_deviations
        self.deviations = 0  # choices other than P/P1's on this process's path
        self.out_fd = out_fd
        self.bound = bound
        self.sequence: list[str] = []
        self.mission: Mission | None = None
        self.start_s: float | None = None

    def record(self, kind: str, **data: object) -> None:
        line = json.dumps({"kind": kind, "seq": self.sequence, **data}) + "\n"
        os.write(self.out_fd, line.encode())

    def lb(self) -> tuple[int, float]:
        assert self.mission is not None
        return self.bound(self.mission, self.start_s)

    def beaten(self, lb: tuple[int, float]) -> bool:
        inc = self.shared.incumbent()
        return lb[0] > inc[0] or (lb[0] == inc[0] and lb[1] >= inc[1])

    def prune_if_beaten(self) -> None:
        lb = self.lb()
        if self.beaten(lb):
            self.shared.bump(3)
            self.record("pruned", lb=lb[1])
            os._exit(0)

    def __call__(self, member_ids: Sequence[str], dec: DispatchDecision) -> int:
        cands = [i for i in range(len(member_ids)) if math.isfinite(dec.p_costs_kg[i])]
        first = dec.chosen_uav if dec.chosen_uav in cands else cands[0]
        rest = sorted((i for i in cands if i != first), key=lambda i: float(dec.p1_costs_kg[i]))
        order = [first, *rest]
        self.shared.bump(6)
        if self.max_deviations is not None and self.deviations >= self.max_deviations:
            lb = self.lb()
            for j in order[1:]:
                self.shared.bump(4)
                self.record("frontier", lb=lb[1], late=lb[0], option=member_ids[j])
            self.sequence.append(member_ids[order[0]])
            return order[0]
        for idx, k in enumerate(order[:-1]):
            if time.monotonic() > self.shared.get()[5]:
                # out of time: the options not yet flown become frontier nodes; the live path
                # (idx == 0) goes on with P/P1's choice, a waiting parent (idx > 0) stops
                lb = self.lb()
                for j in order[idx + (idx == 0):]:
                    self.shared.bump(4)
                    self.record("frontier", lb=lb[1], late=lb[0], option=member_ids[j])
                if idx > 0:
                    os._exit(0)
                self.sequence.append(member_ids[k])
                return k
            loop = asyncio.get_running_loop()
            pid = os.fork()
            if pid == 0:
                # asyncio ties the running loop to the pid that started it: re-adopt the copy
                asyncio.events._set_running_loop(loop)
                self.deviations += idx > 0
                self.sequence.append(member_ids[k])
                return k
            os.waitpid(pid, 0)
            self.prune_if_beaten()
        if len(order) > 1 and time.monotonic() > self.shared.get()[5]:
            lb = self.lb()
            self.shared.bump(4)
            self.record("frontier", lb=lb[1], late=lb[0], option=member_ids[order[-1]])
            os._exit(0)
        self.deviations += len(order) > 1
        self.sequence.append(member_ids[order[-1]])
        return order[-1]


def branch_and_bound(
    scenario: Scenario, *, budget_s: float = math.inf, seed: RunOutcome | None = None,
    seed_sequence: Sequence[str] = (), max_deviations: int | None = None,
) -> SearchResult:
    """Search as described in the module doc (POSIX only: uses ``fork``).

    ``max_deviations`` limits how many choices on a path may differ from P/P1's (a limited
    discrepancy search: the options beyond become frontier nodes); ``None`` searches all.
    """
    wall0 = time.monotonic()
    seed_key = seed.key if seed is not None else (len(scenario.threats) + 1, math.inf)
    shared = _Shared(seed_key, wall0 + budget_s)
    chunks = forked_tree(lambda fd: _search_root(scenario, shared, fd, max_deviations),
                         "the search")
    return search_result(chunks, seed_key, tuple(seed_sequence), "seq", shared, wall0)


def forked_tree(root: Callable[[int], None], what: str) -> list[dict[str, Any]]:
    """Run ``root(write_fd)`` in a forked process, the root of a search tree whose processes
    write one JSON line per leaf, frontier node or error to ``write_fd``; return every line.

    POSIX only.  A process of the tree never returns to the caller: an exception is written as
    an ``error`` line (raised here as RuntimeError naming ``what``) and the process exits."""
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the root of the tree
        os.close(read_fd)
        code = 0
        try:
            root(write_fd)
        except BaseException as exc:  # a process of the tree must never return to the caller
            os.write(write_fd, (json.dumps({"kind": "error", "error": repr(exc)}) + "\n").encode())
            code = 1
        os._exit(code)
    os.close(write_fd)
    chunks = []
    with os.fdopen(read_fd, "rb") as r:
        for line in r:
            chunks.append(json.loads(line))
    os.waitpid(pid, 0)
    errors = [c for c in chunks if c["kind"] == "error"]
    if errors:
        raise RuntimeError(f"{what} failed: {errors[0]['error']}")
    return chunks


def search_result(
    chunks: list[dict[str, Any]], best_key: tuple[int, float], best_seq: tuple[str, ...],
    sequence_field: str, shared: _Shared, wall0: float,
) -> SearchResult:
    """The best leaf (better than ``best_key``, the seed) and the proven lower bound of a tree's
    lines; ``sequence_field`` names the leaf's UAV sequence."""
    leaves = [c for c in chunks if c["kind"] == "leaf"]
    for c in leaves:
        key = (int(c["late"]), float(c["fuel"]))
        if key < best_key:
            best_key, best_seq = key, tuple(c[sequence_field])
    frontier = [c for c in chunks if c["kind"] == "frontier" and int(c["late"]) <= best_key[0]]
    lower = min([best_key[1]] + [float(c["lb"]) for c in frontier])
    v = shared.get()
    return SearchResult(
        best_key=best_key, best_sequence=best_seq, lower_bound_kg=lower, exact=not frontier,
        leaves=len(leaves), pruned=int(v[3]), frontier=int(v[4]), nodes=int(v[6]),
        wall_s=time.monotonic() - wall0,
    )


class TreeChooser(Protocol):
    """What :func:`fly_tree_root` needs of a search tree's chooser."""

    mission: Mission | None
    start_s: float | None

    def prune_if_beaten(self) -> None: ...


def fly_tree_root(
    scenario: Scenario, run: FastRun, chooser: TreeChooser, shared: _Shared
) -> RunOutcome:
    """Fly the root run with ``chooser`` in the dispatcher (it forks at decisions; every process
    comes back here and flies to its own end, pruned between decisions); the outcome of this
    process's leaf, with the shared incumbent improved by it."""
    chooser.mission = run.station.mission
    run.station.mission.dispatcher.chooser = chooser  # type: ignore[assignment]
    player = run.player

    def hook(m: Mission, now_s: float) -> None:
        chooser.start_s = player.start_s
        if m.decisions:
            chooser.prune_if_beaten()

    run.station.hooks.append(hook)
    asyncio.run(fly(run))
    out = outcome_of(run.station.mission, scenario, run.player.start_s)
    inc = shared.incumbent()
    if out.key < inc:
        v = shared.get()
        v[0], v[1] = out.key
        shared.put(v)
    shared.bump(2)
    return out


def _search_root(scenario: Scenario, shared: _Shared, out_fd: int,
                 max_deviations: int | None) -> None:
    import logging

    logging.disable(logging.INFO)
    run = prepare(scenario)
    chooser = _Branching(shared, out_fd, NodeBound(scenario, run.config), max_deviations)
    out = fly_tree_root(scenario, run, chooser, shared)
    chooser.record("leaf", late=out.uninspected, fuel=out.max_fuel_kg,
                   assignments=list(out.assignments))
