"""Dispatch benchmark: one decision (P, eq. 27) for 1,000 UAVs and 100 known threats, and P1
(eq. 24) for 100 UAVs, each against a naive pure-Python loop measured in the same run.

Run: ``python3 -m bench.bench_dispatch [--runs 7]``.  Prints the median over runs of the
microseconds per call (targets: a P decision under 1 ms, P1 for 100 UAVs under 10 ms).

"One P decision" is the whole :func:`gcs.planner.dispatch.decide_dispatch` call: ordering the
threats along the route (A1/A2), the A3 reachability check for all 100 threats, ``T_i`` and
``S_j`` (exact intercepts of the moving convoy) for every free UAV, eq. 27, and the O(n) exact
evaluation of eq. 24 used to cross-check it.  The baseline does the same work with Python loops.
"""

from __future__ import annotations

import argparse
import itertools
import math
import statistics
import timeit
from collections.abc import Callable

import numpy as np

from gcs.planner.dispatch import (
    Team,
    UavRole,
    decide_dispatch,
    p1_cost_matrix_kg,
    p1_costs_kg,
)
from gcs.planner.fuel import DragPolarFuelModel
from gcs.planner.route import Route

VA, VG = 22.0, 8.0
INSPECT_S = 20.0
MODEL = DragPolarFuelModel()
WEIGHT_KG, ALTITUDE_M = 10.0, 100.0


def scenario(n_uavs: int, n_threats: int, seed: int = 0) -> tuple[Route, float, Team, np.ndarray]:
    rng = np.random.default_rng(seed)
    steps = rng.uniform(200, 600, (20, 2)) * np.array([1.0, 0.3])
    route = Route.from_waypoints(np.vstack([[0.0, 0.0], np.cumsum(steps, axis=0)]))
    arc = 500.0
    positions = route.point_at(arc) + rng.normal(0, 300, (n_uavs, 2))
    roles = rng.choice(5, n_uavs, p=[0.6, 0.2, 0.1, 0.05, 0.05])
    team = Team.from_arrays(positions, rng.uniform(0, 1, n_uavs), roles)
    threats = route.point_at(rng.uniform(arc + 100, arc + 5000, n_threats))
    return route, arc, team, threats + rng.normal(0, 20, (n_threats, 2))


# ----------------------------------------------------------------- naive pure-Python baseline
def _naive_project(wps: list[tuple[float, float]], p: tuple[float, float]) -> float:
    best, best_arc, base = math.inf, 0.0, 0.0
    for (ax, ay), (bx, by) in itertools.pairwise(wps):
        dx, dy = bx - ax, by - ay
        length = math.hypot(dx, dy)
        t = min(1.0, max(0.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / (length * length)))
        d = math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy)
        if d < best:
            best, best_arc = d, base + t * length
        base += length
    return best_arc


def _naive_intercept(wps: list[tuple[float, float]], p: tuple[float, float], s0: float) -> float:
    base = 0.0
    for (ax, ay), (bx, by) in itertools.pairwise(wps):
        length = math.hypot(bx - ax, by - ay)
        if base + length > s0:
            t_end = (base + length - s0) / VG
            if math.hypot(p[0] - bx, p[1] - by) - VA * t_end <= 0.0:
                ux, uy = (bx - ax) / length, (by - ay) / length
                qx, qy = p[0] - ax - ux * (s0 - base), p[1] - ay - uy * (s0 - base)
                a, b, c = VA * VA - VG * VG, 2 * VG * (ux * qx + uy * qy), qx * qx + qy * qy
                return (-b + math.sqrt(b * b + 4 * a * c)) / (2 * a)
        base += length
    end = wps[-1]
    return math.hypot(p[0] - end[0], p[1] - end[1]) / VA


def naive_p_decision(route: Route, arc: float, team: Team, threats: np.ndarray) -> int:
    wps = [tuple(w) for w in route.waypoints_m.tolist()]
    q_a = float(MODEL.rate(VA, WEIGHT_KG, ALTITUDE_M))
    uavs = [
        (tuple(p), f, r)
        for p, f, r in zip(team.positions_m.tolist(), team.fuel_used_kg.tolist(),
                           team.roles.tolist(), strict=True)
        if r <= UavRole.RETURNING
    ]  # fmt: skip
    ahead = sorted(
        (s - arc, tuple(t))
        for t in threats.tolist()
        if 0 <= (s := _naive_project(wps, t)) - arc <= 6000.0
    )
    target = None
    for dist, t in ahead:
        ok = [
            math.hypot(p[0] - t[0], p[1] - t[1]) / VA + INSPECT_S <= dist / VG for p, _, _ in uavs
        ]
        if any(ok) and target is None:
            target, in_time = t, ok
    assert target is not None
    best, best_cost = -1, math.inf
    for k, (p, f, _) in enumerate(uavs):
        out = math.hypot(p[0] - target[0], p[1] - target[1]) / VA + INSPECT_S
        cost = f + q_a * (out + _naive_intercept(wps, target, arc + VG * out))
        if in_time[k] and cost < best_cost:
            best, best_cost = k, cost
    return best


def naive_p1(f: list[float], t: list[float], s: list[float], qa: float, qg: float) -> int:
    worst = []
    for i in range(len(f)):
        m = -math.inf
        for j in range(len(f)):
            c = f[j] + qa * t[i] if i == j else f[j] + qa * s[j] + qg * (t[i] - s[j])
            m = max(m, c)
        worst.append(m)
    return min(range(len(f)), key=worst.__getitem__)


# ------------------------------------------------------------------------------------ timing
def median_us(fn: Callable[[], object], runs: int, min_time_s: float = 0.2) -> float:
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    number = max(1, int(number * min_time_s / 0.2))
    return statistics.median(t / number * 1e6 for t in timer.repeat(repeat=runs, number=number))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=7, help="repeats; the median is printed")
    runs = parser.parse_args().runs

    route, arc, team, threats = scenario(1000, 100)

    def decide() -> object:
        return decide_dispatch(
            route, arc, VG, VA, team, threats, MODEL, weight_kg=WEIGHT_KG, altitude_m=ALTITUDE_M,
            detection_range_m=6000.0, max_threats=100, inspection_time_s=INSPECT_S,
        )  # fmt: skip

    decision = decide_dispatch(
        route, arc, VG, VA, team, threats, MODEL, weight_kg=WEIGHT_KG, altitude_m=ALTITUDE_M,
        detection_range_m=6000.0, max_threats=100, inspection_time_s=INSPECT_S,
    )  # fmt: skip
    free_idx = np.flatnonzero(team.free)
    naive_choice = int(free_idx[naive_p_decision(route, arc, team, threats)])
    assert naive_choice == decision.uav_by_p, "baseline and library disagree"
    p_us = median_us(decide, runs)
    naive_us = median_us(lambda: naive_p_decision(route, arc, team, threats), runs, 0.5)
    print(f"P decision, 1000 UAVs ({free_idx.size} free), 100 threats: "
          f"median {p_us:9.1f} us  (target < 1000 us)")  # fmt: skip
    print(f"  naive pure-Python loop:                     median {naive_us:9.1f} us  "
          f"-> {naive_us / p_us:6.1f}x faster")  # fmt: skip

    rng = np.random.default_rng(1)
    n = 100
    f, s = rng.uniform(0, 1, n), rng.uniform(0, 50, n)
    t = s + rng.uniform(50, 300, n)
    qa, qg = 6e-5, 2.5e-5

    def p1_matrix() -> int:
        return int(np.argmin(p1_cost_matrix_kg(f, t, s, qa, qg).max(axis=1)))

    def p1_linear() -> int:
        return int(np.argmin(p1_costs_kg(f, t, s, qa, qg)))

    fl, tl, sl = f.tolist(), t.tolist(), s.tolist()
    assert p1_matrix() == p1_linear() == naive_p1(fl, tl, sl, qa, qg)
    route100, arc100, team100, threats100 = scenario(100, 100, seed=2)

    def decide100() -> object:
        return decide_dispatch(
            route100, arc100, VG, VA, team100, threats100, MODEL, weight_kg=WEIGHT_KG,
            altitude_m=ALTITUDE_M, detection_range_m=6000.0, max_threats=100,
            inspection_time_s=INSPECT_S,
        )  # fmt: skip

    m_us = median_us(p1_matrix, runs)
    l_us = median_us(p1_linear, runs)
    d_us = median_us(decide100, runs)
    naive1_us = median_us(lambda: naive_p1(fl, tl, sl, qa, qg), runs, 0.5)
    print(f"P1 (eq. 24) for 100 UAVs, O(n^2) numpy matrix: median {m_us:9.1f} us  "
          f"(target < 10000 us)  -> {naive1_us / m_us:6.1f}x faster")  # fmt: skip
    print(f"  O(n) leave-one-out max (same numbers):        median {l_us:9.1f} us  "
          f"-> {naive1_us / l_us:6.1f}x faster")  # fmt: skip
    print(f"  whole decision (T_i, S_j, A3, P and P1), 100 UAVs: median {d_us:9.1f} us")
    print(f"  naive pure-Python double loop:                median {naive1_us:9.1f} us")


if __name__ == "__main__":
    main()
