"""Rows and tables of the exact evaluation (issue 13): one task per scenario, run anywhere.

Each ``*_row`` function takes a picklable task and returns a JSON-able dict, so a sweep can run
it on Dask workers (:mod:`gcs.evaluation.sweep`) or in-process alike.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import statistics
import time
from typing import Any

from gcs.evaluation.exact import optimum_to_go, solve
from gcs.evaluation.model import RULES, ModelScenario, ModelState, play
from gcs.evaluation.scenarios import random_scenario

POLICY_RULES = ("chapter", "P1", "nearest", "round-robin", "least-fuel")
REL_EQ = 1e-9  # "at the optimum": the same uninspected count and max fuel within 1e-9


def exact_row(task: tuple[int, int]) -> dict[str, Any]:
    """Every rule and the exact optimum of one ``random_scenario(seed, uavs)`` on the model."""
    seed, uavs = task
    t0, cpu0 = time.perf_counter(), time.process_time()
    ms = ModelScenario.from_scenario(random_scenario(seed, uavs))
    runs = {name: play(ms, name) for name in POLICY_RULES}
    t1 = time.perf_counter()
    opt = solve(ms, incumbent=min(runs.values(), key=lambda o: o.key))
    return {
        "seed": seed, "uavs": uavs, "decisions": len(runs["chapter"].assignments),
        "policies": {n: {"max_fuel_kg": o.max_fuel_kg, "uninspected": o.uninspected,
                         "assignments": list(o.assignments)} for n, o in runs.items()},
        "optimum": {"max_fuel_kg": opt.outcome.max_fuel_kg,
                    "uninspected": opt.outcome.uninspected,
                    "assignments": list(opt.outcome.assignments),
                    "fuel_used_kg": list(opt.outcome.fuel_used_kg)},
        "proven": opt.proven, "nodes": opt.nodes, "pruned_bound": opt.pruned_bound,
        "pruned_dominated": opt.pruned_dominated, "rules_s": t1 - t0, "solve_s": opt.seconds,
        "cpu_s": time.process_time() - cpu0,
    }


def regret_row(task: tuple[int, int]) -> dict[str, Any]:
    """The chapter's run, decision by decision: the best final outcome reachable after its
    choice against after the best choice (both exact), and the same with the threats that have
    not popped up yet removed (what the one-step cost model can know)."""
    seed, uavs = task
    ms = ModelScenario.from_scenario(random_scenario(seed, uavs))
    st = ModelState(ms)
    rows = []
    while (dec := st.advance()) is not None:
        chosen = RULES["chapter"](st, dec)
        cands = st.candidates()
        if len(cands) > 1:
            togo = {i: optimum_to_go(st, i) for i in cands}
            best = min(togo.values())
            known = _without_future(st)
            togo_known = {i: optimum_to_go(known, i) for i in cands}
            rows.append({
                "t_s": st.t, "candidates": len(cands), "chosen": chosen,
                "chosen_togo": togo[chosen], "best_togo": best,
                "regret": togo[chosen] > best and not _close(togo[chosen], best),
                "optimal_without_future": not (
                    togo_known[chosen] > min(togo_known.values())
                    and not _close(togo_known[chosen], min(togo_known.values()))),
            })
        st.choose(chosen)
    return {"seed": seed, "uavs": uavs, "decisions": rows, "final": list(st.outcome().key)}


def _close(a: tuple[int, float], b: tuple[int, float]) -> bool:
    return a[0] == b[0] and math.isclose(a[1], b[1], rel_tol=REL_EQ)


def _without_future(st: ModelState) -> ModelState:
    """The state in a scenario whose threats not yet popped up never appear."""
    s = st.s
    appear = tuple(a if a <= st.t else math.inf for a in s.appear_s)
    known = dataclasses.replace(s, appear_s=appear)
    c = st.copy()
    c.s = known
    return c


# ---- tables -----------------------------------------------------------------------------------


def _q(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, max(0, math.ceil(q * len(xs)) - 1))] if xs else math.nan


def exact_table(rows: list[dict[str, Any]]) -> str:
    out = ["| UAVs | policy | max fuel / optimum: median | worst | runs at the optimum | "
           "uninspected (sum, max per run) | runs with more uninspected than the optimum |",
           "|---|---|---|---|---|---|---|"]
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        out.append(f"| {uavs} | optimum | 1 | 1 | {len(sub)}/{len(sub)} | "
                   f"{sum(r['optimum']['uninspected'] for r in sub)}, "
                   f"{max(r['optimum']['uninspected'] for r in sub)} | 0/{len(sub)} |")
        for name in POLICY_RULES:
            ratios, at, more = [], 0, 0
            for r in sub:
                p, o = r["policies"][name], r["optimum"]
                if p["uninspected"] > o["uninspected"]:
                    more += 1
                    continue
                ratio = p["max_fuel_kg"] / o["max_fuel_kg"]
                ratios.append(ratio)
                at += ratio <= 1 + REL_EQ
            un = [r["policies"][name]["uninspected"] for r in sub]
            out.append(f"| {uavs} | {name} | {statistics.median(ratios):.4f} | {max(ratios):.4f} "
                       f"| {at}/{len(sub)} | {sum(un)}, {max(un)} | {more}/{len(sub)} |")
    return "\n".join(out)


def search_summary(rows: list[dict[str, Any]]) -> str:
    lines = []
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        proven = sum(r["proven"] for r in sub)
        s = [r["solve_s"] for r in sub]
        n = [r["nodes"] for r in sub]
        beat = sum(r["optimum"]["uninspected"] < min(p["uninspected"] for p in
                                                    r["policies"].values())
                   or r["optimum"]["max_fuel_kg"] < min(
                       p["max_fuel_kg"] for p in r["policies"].values()
                       if p["uninspected"] == r["optimum"]["uninspected"]) * (1 - REL_EQ)
                   for r in sub)
        lines.append(
            f"{uavs} UAVs: optimum proven in {proven}/{len(sub)}; better than every rule in "
            f"{beat}/{len(sub)}; solve s median {statistics.median(s):.2f} (p95 {_q(s, .95):.2f}, "
            f"max {max(s):.2f}); labels expanded median {statistics.median(n):.0f} "
            f"(max {max(n)}); decisions per run median "
            f"{statistics.median([r['decisions'] for r in sub]):.0f}")
    return "\n".join(lines)


def regret_summary(rows: list[dict[str, Any]]) -> str:
    lines = ["| UAVs | scenarios | decisions with 2+ candidates | chapter's choice regretted "
             "(a better optimum-to-go existed) | scenarios with a regretted decision | "
             "regretted: max fuel to-go / best, median, worst (same uninspected) | regretted by "
             "uninspected | regretted only because of threats not yet popped up |",
             "|---|---|---|---|---|---|---|---|"]
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        decs = [d for r in sub for d in r["decisions"]]
        reg = [d for d in decs if d["regret"]]
        fuel = [d["chosen_togo"][1] / d["best_togo"][1] for d in reg
                if d["chosen_togo"][0] == d["best_togo"][0]]
        by_u = sum(d["chosen_togo"][0] > d["best_togo"][0] for d in reg)
        future = sum(d["optimal_without_future"] for d in reg)
        scen = sum(any(d["regret"] for d in r["decisions"]) for r in sub)
        med = f"{statistics.median(fuel):.4f}, {max(fuel):.4f}" if fuel else "-"
        lines.append(f"| {uavs} | {len(sub)} | {len(decs)} | {len(reg)} | {scen}/{len(sub)} | "
                     f"{med} | {by_u} | {future}/{len(reg)} |")
    return "\n".join(lines)


def quiet_logs() -> None:
    logging.disable(logging.INFO)
