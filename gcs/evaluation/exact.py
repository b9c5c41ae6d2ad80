"""The exact hindsight optimum of the chapter's decision model (:mod:`gcs.evaluation.model`).

Every threat is known in advance; at each decision of the model (the threat ``decide_dispatch``
picks, when a UAV can be spared) any candidate UAV (free and in time by A3) may be sent.  The
objective is lexicographic: the fewest threats left uninspected, then the least *largest* fuel
used at the end.  :func:`solve` is a depth-first branch-and-bound over the decisions with two
exact prunings, and :func:`brute_force` enumerates every sequence (small cases, for the tests).

**Dominance.**  In the model a state's future (its events, decisions and candidates) does not
depend on fuel: fuel only accumulates.  Two states with the same time, threat states and UAV
legs (UAVs with identical legs, e.g. the escorts, which all sit on the convoy, are interchangeable,
so the key sorts them) differ only in their fuel vectors, and the one whose sorted fuel is no
lower in every slot (and whose uninspected count is no lower) cannot end better: it is pruned.

**Bound** (valid when ``Q(Va) >= Q(Vg)``, true for every model here; otherwise only the
uninspected count prunes).  At a decision at time ``t``: the uninspected count can only grow
(lost threats stay lost, a threat detected too late is never seen), so a node with more than
the incumbent is pruned.  With as many, every threat still open must be inspected, and fuel is
``f_j + Q(Vg) (T_end - t) + (Q(Va) - Q(Vg)) A_j`` with ``A_j`` the time UAV ``j`` is away from
now to the end ``T_end >= T_lb`` (the convoy's arrival, or a running inspection's end).  Lower
bounds on ``A_j``:

* ``c_j``, its present commitment: a dispatched or inspecting UAV is away until its inspection
  ends plus at least ``offset / Va`` (the threat's distance from the route, where the convoy
  is), a returning one until it is back (its straight leg to the interception point is the
  earliest meeting, so nothing brings it back sooner), both capped at ``T_lb - t``;
* ``b_j + W_j``: the threats it will inspect, after its current inspection (``b_j``; 0 when
  free).  Each threat ``k`` costs the hover ``tau`` plus half of each edge at it: the UAV comes
  from the route (at least ``offset_k`` away, the convoy being on the route) or from another
  threat (at least ``dmin_k``, the nearest other threat), and leaves the same way, so each edge
  end is worth ``h_k = min(offset_k, dmin_k / 2) / Va`` and no edge is counted twice.  The leave
  half is counted only up to the arrival (the inspection ends by A3's deadline ``arc_k / Vg -
  margin`` and the mission does not end before the arrival).  A UAV returning now may start its
  next trip anywhere on its leg, so one entry half per returning UAV (the largest) is dropped.

``A_j >= max(c_j, b_j + W_j)``; summed over the team and minimised over how the open threats'
``W = sum_k w_k`` can be shared (fill each UAV's slack ``c_j - b_j`` first): ``sum_j A_j >= sum_j
c_j + max(0, W - sum_j (c_j - b_j))``.  The largest fuel is at least the largest per-UAV bound and
at least the team's mean; a node is pruned when that is no lower than the incumbent's (to a
relative ``1e-12``, the floating-point noise of summing the same fuel in another order).

**A hover rate of its own** (``ModelScenario.hover_rate_kg_s``, ``Q_h``; the chapter's model has
``Q_h = Q(Va)`` and the terms below reduce to the ones above).  Split the time away into travel
and hover: fuel is ``f_j + Q(Vg) (T_end - t) + (Q(Va) - Q(Vg)) Trav_j + (Q_h - Q(Vg)) Hov_j``.
With as many uninspected as the incumbent every open threat is hovered over, so the team's
hover still to come is known exactly, ``H = tau * open + sum_j h_j`` (``h_j = min(tau, b_j)``, the
present inspection's hover left), and ``sum_j Trav_j >= sum_j A_j - H``: the mean bound is exact
for any ``Q_h``.  Per UAV, ``Trav_j >= c_j - h_j`` and ``Hov_j >= h_j``; when ``Q_h < Q(Vg)``
(hovering cheaper than escorting, as the station charges a copter) a UAV may also fly every open
threat's hover, so ``(Q_h - Q(Vg)) tau * open`` is added to its bound.  ``T_end`` is at least
``end_s`` (the arrival plus ``end_lag_s``).
"""

from __future__ import annotations

import bisect
import dataclasses
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from gcs.evaluation.model import (
    DIS,
    ESC,
    INS,
    INSPECTED,
    LOST,
    PENDING,
    RET,
    RULES,
    WAITING,
    ModelOutcome,
    ModelScenario,
    ModelState,
    Uav,
    play,
)
from gcs.planner.dispatch import DispatchDecision

REL_TOL = 1e-12


@dataclass(frozen=True)
class Optimum:
    outcome: ModelOutcome
    proven: bool  # the search ran to the end (no node limit hit)
    nodes: int  # decisions expanded
    pruned_bound: int
    pruned_dominated: int
    seconds: float


class _Bound:
    """Per-threat quantities of the bound, computed once per scenario."""

    def __init__(self, s: ModelScenario) -> None:
        self.s = s
        va, vg = s.dash_speed_m_s, s.convoy_speed_m_s
        xy = s.threats_m
        m = xy.shape[0]
        dmin = np.full(m, np.inf)
        if m > 1:
            d = np.hypot(xy[:, None, 0] - xy[None, :, 0], xy[:, None, 1] - xy[None, :, 1])
            np.fill_diagonal(d, np.inf)
            dmin = d.min(axis=1)
        self.offset_s = [o / va for o in s.threat_offset_m]
        self.work_s, self.entry_s = [], []
        for k in range(m):
            half = min(s.threat_offset_m[k], float(dmin[k]) / 2.0) / va
            tail = max(0.0, s.arrival_s - (s.threat_arc_m[k] / vg - s.safety_margin_s))
            self.entry_s.append(half)
            self.work_s.append(s.inspection_time_s + half + min(half, tail))
        self.never = [math.isinf(t) for t in s.detect_s]

    def lower_bound(self, st: ModelState, inc_uninspected: int,
                    fuel: list[float] | tuple[float, ...] | None = None, *,
                    per_uav_only: int | None = None, mean_only: bool = False) -> Any:
        """(least uninspected count, least max fuel given that count == the incumbent's)."""
        s = self.s
        lost = 0
        work = 0.0
        entries = []
        for k, state in enumerate(st.states):
            if state == LOST or (state == PENDING and self.never[k]):
                lost += 1
            elif state in (PENDING, WAITING):
                work += self.work_s[k]
                entries.append(self.entry_s[k])
        returning = sum(u.role == RET for u in st.uavs)
        if returning and entries:  # a returning UAV may start its next trip next to a threat
            work -= sum(sorted(entries)[-returning:])
        qa, qg, qh = s.q_dispatch_kg_s, s.q_escort_kg_s, s.q_hover_kg_s
        t = st.t
        if lost != inc_uninspected or qa < qg:
            return lost, -math.inf
        t_lb = s.end_s
        for u in st.uavs:
            if u.role in (DIS, INS):
                t_lb = max(t_lb, u.busy_until_s)
        horizon = t_lb - t
        tau = s.inspection_time_s
        # hovers still to come, all of them flown (same uninspected count): the open threats'
        hover_sum = tau * len(entries)
        future_hover = min(0.0, qh - qg) * hover_sum  # a UAV may fly all of them (if qh < qg)
        per_uav, commit_sum, slack_sum = [], 0.0, 0.0
        if fuel is None:
            fuel = [st.fuel_at(u, t) for u in st.uavs]
        for u, f in zip(st.uavs, fuel, strict=True):
            h = 0.0  # its present hover still to fly
            if u.role == ESC:
                c = b = 0.0
            elif u.role == RET:
                c, b = min(u.busy_until_s - t, horizon), 0.0
            else:
                b = u.busy_until_s - t
                c = min(b + self.offset_s[u.threat], horizon)
                h = min(tau, b)
            hover_sum += h
            base = f + qg * horizon + (qh - qg) * h + future_hover
            per_uav.append(base + (qa - qg) * (c - h))
            commit_sum += c
            slack_sum += c - b
        extra = commit_sum + max(0.0, work - slack_sum)  # <= the team's time away, hovers in
        mean = (sum(f for f in fuel) + len(fuel) * qg * horizon + (qa - qg) * (extra - hover_sum)
                + (qh - qg) * hover_sum) / len(per_uav)
        if per_uav_only is not None:
            return per_uav[per_uav_only]
        if mean_only:
            return mean
        return lost, max(max(per_uav), mean)

    def for_config(self, st: ModelState, inc_uninspected: int
                   ) -> Callable[[tuple[float, ...]], tuple[int, float]]:
        """:meth:`lower_bound` as a function of the fuel vector alone (same arithmetic terms,
        the fuel-free ones computed once): for the labels of one state key."""
        n = len(st.uavs)
        zero = self.lower_bound(st, inc_uninspected, [0.0] * n)
        lost = zero[0]
        if zero[1] == -math.inf:
            return lambda fuel: (lost, -math.inf)
        # per-UAV terms and the mean's fuel-free part, from unit fuel vectors
        per_uav = [self.lower_bound(st, inc_uninspected, [0.0] * n, per_uav_only=j)
                   for j in range(n)]
        mean0 = self.lower_bound(st, inc_uninspected, [0.0] * n, mean_only=True)

        def bound(fuel: tuple[float, ...]) -> tuple[int, float]:
            return lost, max(max(f + p for f, p in zip(fuel, per_uav, strict=True)),
                             sum(fuel) / n + mean0)

        return bound


def state_key(st: ModelState) -> tuple[tuple[object, ...], tuple[float, ...]]:
    """(everything the future depends on, with interchangeable UAVs sorted; their fuel in the
    same order).  Fuel is the only part left out of the first item."""
    t = st.t
    rows = sorted(((u.role if u.role != INS else DIS, u.leg, u.threat, u.busy_until_s),
                   st.fuel_at(u, t)) for u in st.uavs)
    return ((t, tuple(st.states), tuple(r[0] for r in rows)), tuple(r[1] for r in rows))


def _dominated(front: list[tuple[int, tuple[float, ...]]], lost: int,
               fuel: tuple[float, ...]) -> bool:
    return any(u <= lost and all(a <= b for a, b in zip(f, fuel, strict=True))
               for u, f in front)


def _order(st: ModelState) -> list[int]:
    """Candidates in P1's order (eq. 24's cost), the chapter's choice first."""
    dec = st.decision
    assert dec is not None
    cand = st.candidates()
    return sorted(cand, key=lambda i: (i != RULES["chapter"](st, dec), float(dec.p1_costs_kg[i])))


def branch_and_bound(s: ModelScenario, *, incumbent: ModelOutcome | None = None,
                     dominance: bool = True, bound: bool = True,
                     node_limit: int | None = None) -> Optimum:
    """The exact optimum by depth-first branch-and-bound (``proven`` unless ``node_limit``)."""
    t0 = time.perf_counter()
    best = incumbent
    if best is None:
        best = min((play(s, name) for name in RULES), key=lambda o: o.key)
    lb = _Bound(s)
    memo: dict[tuple[object, ...], list[tuple[int, tuple[float, ...]]]] = {}
    nodes = pruned_b = pruned_d = 0
    root = ModelState(s)
    stack: list[ModelState] = []
    if root.advance() is None:
        return Optimum(root.outcome(), True, 0, 0, 0, time.perf_counter() - t0)
    stack.append(root)
    limited = False
    while stack:
        st = stack.pop()
        lost, fuel_lb = lb.lower_bound(st, best.uninspected)
        if bound and (lost > best.uninspected or fuel_lb >= best.max_fuel_kg * (1 - REL_TOL)):
            pruned_b += 1
            continue
        if dominance:
            key, fuel = state_key(st)
            front = memo.setdefault(key, [])
            if _dominated(front, lost, fuel):
                pruned_d += 1
                continue
            front.append((lost, fuel))
        if node_limit is not None and nodes >= node_limit:
            limited = True
            break
        nodes += 1
        children = []
        for i in _order(st):
            child = st.copy()
            child.choose(i)
            if child.advance() is None:
                out = child.outcome()
                if out.key < best.key:
                    best = out
            else:
                children.append(child)
        stack.extend(reversed(children))  # the chapter's choice is explored first
    return Optimum(best, not limited, nodes, pruned_b, pruned_d, time.perf_counter() - t0)


def brute_force(s: ModelScenario) -> tuple[ModelOutcome, int]:
    """Every feasible assignment sequence (all candidates at every decision, no pruning), each
    replayed from the start by :func:`play`; (best, number of sequences)."""
    scripts: list[list[int]] = []
    stack = [ModelState(s)]
    if stack[0].advance() is None:
        return stack[0].outcome(), 1
    while stack:
        st = stack.pop()
        for i in st.candidates():
            child = st.copy()
            child.choose(i)
            if child.advance() is None:
                scripts.append(list(child.choices))
            else:
                stack.append(child)
    best = min((play(s, script) for script in scripts), key=lambda o: o.key)
    return best, len(scripts)


def _desc(u: Uav) -> tuple[object, ...]:
    return (u.role if u.role != INS else DIS, u.leg, u.threat, u.busy_until_s)


@dataclass
class _Config:
    """A fuel-free state at a decision: a representative with every UAV's fuel zero at ``t``,
    its UAVs sorted by leg (slot order), and its transitions once computed."""

    rep: ModelState
    lost: int
    moves: list[tuple[int, bool, object, tuple[float, ...], list[tuple[object, ...]],
                      ModelState, int]] | None = None  # slot, terminal, child key, increments,
    # child descriptors per parent slot, the child (parent slot order), its uninspected or lost


def _config_of(st: ModelState) -> tuple[tuple[object, ...], ModelState]:
    """The fuel-free key and a slot-ordered zero-fuel representative of a decision state."""
    order = sorted(range(len(st.uavs)), key=lambda i: _desc(st.uavs[i]))
    rep = st.copy()
    t = st.t
    rep.uavs = [Uav(u.role, 0.0, t, u.leg, u.threat, u.busy_until_s)
                for u in (st.uavs[i] for i in order)]
    rep.choices, rep.assigned, rep.dec_times = [], [], []
    if st.decision is not None:  # the pending decision, its per-UAV arrays in slot order
        rep.decision = _permuted(st.decision, order)
    key = (t, tuple(st.states), tuple(_desc(u) for u in rep.uavs))
    return key, rep


def _moves(cfg: _Config) -> list[tuple[int, bool, object, tuple[float, ...],
                                       list[tuple[object, ...]], ModelState, int]]:
    if cfg.moves is None:
        rep = cfg.rep
        out = []
        for slot in rep.candidates():
            child = rep.copy()
            child.choose(slot)
            terminal = child.advance() is None
            t = child.t
            inc = tuple(child.fuel_at(u, t) for u in child.uavs)
            descs = [_desc(u) for u in child.uavs]
            key: object = None if terminal else (t, tuple(child.states), tuple(sorted(descs)))
            lost = sum(st != INSPECTED if terminal else st == LOST for st in child.states)
            out.append((slot, terminal, key, inc, descs, child, lost))
        cfg.moves = out
    return cfg.moves


def continue_with(st: ModelState, rule: str = "chapter") -> ModelOutcome:
    """The mission from a state at a decision, every decision left to ``rule``."""
    probe = st.copy()
    while probe.decision is not None:
        probe.choose(RULES[rule](probe, probe.decision))
        probe.advance()
    return probe.outcome()


def optimum_to_go(st: ModelState, choice: int) -> tuple[int, float]:
    """The best final (uninspected, max fuel) once UAV ``choice`` is sent at this decision."""
    child = st.copy()
    child.choose(choice)
    if child.advance() is None:
        return child.outcome().key
    return solve(child.s, start=child).outcome.key


def solve(s: ModelScenario, *, incumbent: ModelOutcome | None = None,
          start: ModelState | None = None) -> Optimum:
    """The exact optimum by dynamic programming over the model's fuel-free states.

    States at decisions are grouped by their fuel-free key (time, threat states, UAV legs; the
    UAVs sorted, so interchangeable ones merge) and processed in time order (a decision's
    children are strictly later).  Each key's transitions are simulated *once*, on a zero-fuel
    representative (the future does not depend on fuel; fuel only adds up), and the fuel vectors
    reaching the key (labels) are pushed through them.  Labels dominated by another label of the
    same key are dropped (exact, see the module doc), and so are labels whose bound is no better
    than the incumbent.  Every label left is expanded, so the result is the optimum.  The
    optimum's sequence is replayed on the model (:func:`play`) and that run is returned.
    """
    import heapq

    t0 = time.perf_counter()
    if start is None:
        root = ModelState(s)
        if root.advance() is None:
            return Optimum(root.outcome(), True, 0, 0, 0, time.perf_counter() - t0)
        if incumbent is None:
            incumbent = min((play(s, name) for name in RULES), key=lambda o: o.key)
    else:
        root = start.copy()
        if root.decision is None:
            return Optimum(root.outcome(), True, 0, 0, 0, time.perf_counter() - t0)
        if incumbent is None:
            incumbent = min((continue_with(root, name) for name in RULES), key=lambda o: o.key)
    best = incumbent
    begin = root.copy()
    best_key = best.key
    best_path: tuple[int, ...] | None = None
    lb = _Bound(s)
    configs: dict[object, _Config] = {}
    labels: dict[object, list[tuple[int, tuple[float, ...], tuple[int, ...]]]] = {}
    heap: list[tuple[float, int, object]] = []
    counter = itertools.count()

    def push(key: object, src: ModelState, order: list[int], lost: int,
             fuel: tuple[float, ...], path: tuple[int, ...]) -> None:
        if key not in configs:
            k2, rep = _config_of(_reordered(src, order))
            assert k2 == key
            configs[key] = _Config(rep, lost)
            labels[key] = []
            heapq.heappush(heap, (rep.t, next(counter), key))
        labels[key].append((lost, fuel, path))

    order0 = sorted(range(len(root.uavs)),
                    key=lambda i: (_desc(root.uavs[i]), root.fuel_at(root.uavs[i], root.t)))
    k0, _rep0 = _config_of(_reordered(root, order0))
    lost0 = sum(st == LOST for st in root.states)
    push(k0, root, order0, lost0,
         tuple(root.fuel_at(root.uavs[i], root.t) for i in order0), ())
    nodes = pruned_b = pruned_d = 0
    while heap:
        _t, _c, key = heapq.heappop(heap)
        cfg = configs.pop(key)
        raw = labels.pop(key)
        front = _pareto(raw)
        pruned_d += len(raw) - len(front)
        moves = None
        bound_of = lb.for_config(cfg.rep, best_key[0])
        for _lost, fuel, path in front:
            b_lost, b_fuel = bound_of(fuel)
            if b_lost > best_key[0] or b_fuel >= best_key[1] * (1 - REL_TOL):
                pruned_b += 1
                continue
            nodes += 1
            if moves is None:
                moves = _moves(cfg)
            for slot, terminal, ckey, inc, descs, child, c_lost in moves:
                new = [f + d for f, d in zip(fuel, inc, strict=True)]
                if terminal:
                    cand = (c_lost, max(new))
                    if cand < best_key:
                        best_key, best_path = cand, (*path, slot)
                    continue
                order = sorted(range(len(new)), key=lambda i: (descs[i], new[i]))
                push(ckey, child, order, c_lost, tuple(new[i] for i in order), (*path, slot))
    if best_path is not None:
        best = _replay(begin, best_path)
        assert best.uninspected == best_key[0]
        assert math.isclose(best.max_fuel_kg, best_key[1], rel_tol=1e-9)
    return Optimum(best, True, nodes, pruned_b, pruned_d, time.perf_counter() - t0)


def _pareto(labels: list[tuple[int, tuple[float, ...], tuple[int, ...]]]
            ) -> list[tuple[int, tuple[float, ...], tuple[int, ...]]]:
    """The labels no other label of the key dominates (fuel no lower in every slot; all labels of
    a key share its threat states, hence its uninspected count).  In lexicographic order a
    dominating vector comes first, so one pass against the front so far is enough: for two
    UAVs a running minimum, for three a staircase of the last two coordinates."""
    labels.sort(key=lambda lab: lab[1])
    d = len(labels[0][1])
    out = []
    if d == 1:
        return labels[:1]
    if d == 2:
        low = math.inf
        for lab in labels:
            if lab[1][1] < low:
                low = lab[1][1]
                out.append(lab)
        return out
    if d == 3:
        ys: list[float] = []  # staircase: y ascending, z strictly descending
        zs: list[float] = []
        for lab in labels:
            _x, y, z = lab[1]
            i = bisect.bisect_right(ys, y)
            if i and zs[i - 1] <= z:
                continue  # a point with y' <= y and z' <= z (and x' <= x) dominates it
            j = i
            while j < len(ys) and zs[j] >= z:
                j += 1
            ys[i:j], zs[i:j] = [y], [z]
            out.append(lab)
        return out
    kept = np.empty((len(labels), d))
    for lab in labels:
        m = len(out)
        if m and bool(np.any(np.all(kept[:m] <= np.asarray(lab[1]), axis=1))):
            continue
        kept[m] = lab[1]
        out.append(lab)
    return out


def _permuted(dec: DispatchDecision, order: list[int]) -> DispatchDecision:
    inv = {old: new for new, old in enumerate(order)}

    def idx(i: int | None) -> int | None:
        return None if i is None else inv[i]

    return dataclasses.replace(
        dec, uav_by_p=idx(dec.uav_by_p), uav_by_p1=idx(dec.uav_by_p1),
        chosen_uav=idx(dec.chosen_uav), round_trip_times_s=dec.round_trip_times_s[order],
        rejoin_times_s=dec.rejoin_times_s[order], p_costs_kg=dec.p_costs_kg[order],
        p1_costs_kg=dec.p1_costs_kg[order])


def _reordered(st: ModelState, order: list[int]) -> ModelState:
    c = st.copy()
    c.uavs = [st.uavs[i] for i in order]
    if st.decision is not None:
        c.decision = _permuted(st.decision, order)
    return c


def _replay(start: ModelState, slots: tuple[int, ...]) -> ModelOutcome:
    """Slot choices (UAVs sorted by leg, then fuel) replayed from ``start`` with the UAVs' own
    indices: the optimum's run, as :func:`play` would give it."""
    st = start.copy()
    for k, slot in enumerate(slots):
        if k:
            assert st.advance() is not None
        t = st.t
        order = sorted(range(len(st.uavs)),
                       key=lambda i: (_desc(st.uavs[i]), st.fuel_at(st.uavs[i], t)))
        st.choose(order[slot])
    assert st.advance() is None
    return st.outcome()
