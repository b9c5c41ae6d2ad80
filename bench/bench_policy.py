"""Policy quality (issue 6): the chapter's P/P1 and three baselines against the hindsight optimum.

    python3 -m bench.bench_policy [--seeds N] [--seed S] [--workers 2] [--budget-s B] [--quick]
    python3 -m bench.bench_policy --exact [--exact-scenarios N]   # 6 threats, exact optimum
    python3 -m bench.bench_policy --validate                      # B&B == plain exhaustive
    python3 -m bench.bench_policy --agreement [--agreement-seeds K]  # fast vs MAVSDK + builtin
    python3 -m bench.bench_policy --tree-size [--seeds N] [--budget-s B]  # how large 16 threats is
    python3 -m bench.bench_policy --search SEED UAVS --budget-s 3600  # one 16-threat optimum

The default run: seeds ``S .. S+N-1``, each with 2 and with 3 UAVs
(``random_scenario(seed, uavs)``: figure-14 kind, 16 threats, random route bends, positions and
pop-up times; :mod:`gcs.evaluation.scenarios`); ``--quick`` is 4 seeds.  Each scenario is one
forked tree on the station's fast path (:func:`gcs.evaluation.policytree.evaluate_scenario`: the
same mission rules, vehicles and clock as ``gcs run --backend fast``): the four policies' runs
share their common prefixes, and the options no policy took are searched for ``--budget-s``
(branch-and-bound, :class:`gcs.evaluation.optimum.NodeBound`).  The search reports the best run
found (an upper bound on the optimum) and a proven lower bound; a policy's true ratio to the
optimum lies between its ratio to the best found and its ratio to the lower bound.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import multiprocessing as mp
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from gcs.evaluation.fastrun import decision_events
from gcs.evaluation.optimum import branch_and_bound, exhaustive_optimum
from gcs.evaluation.policytree import evaluate_scenario
from gcs.evaluation.scenarios import random_scenario, to_toml
from gcs.planner.baselines import POLICIES

Task = tuple[int, int, int, float]  # seed, UAVs, threats, search budget (s; inf: exhaustive)


def _one(task: Task) -> dict[str, Any]:
    logging.disable(logging.INFO)
    seed, uavs, threats, budget_s = task
    sc = (random_scenario(seed, uavs) if threats == 16 else
          random_scenario(seed, uavs, threats=threats, route_length_m=800.0, legs=2))
    t0 = time.monotonic()
    res = evaluate_scenario(sc, budget_s=budget_s)
    search = res.search
    return {
        "seed": seed, "uavs": uavs, "threats": threats,
        "policies": {p: {"max_fuel_kg": o.max_fuel_kg, "uninspected": o.uninspected,
                         "assignments": list(o.assignments), "end_time_s": o.end_time_s,
                         "complete": o.complete} for p, o in res.policies.items()},
        "best_uninspected": search.best_key[0], "best_fuel_kg": search.best_fuel_kg,
        "lower_bound_kg": search.lower_bound_kg, "exact": search.exact,
        "best_sequence": list(search.best_sequence), "search_leaves": search.leaves,
        "search_pruned": search.pruned, "search_frontier": search.frontier,
        "search_s": search.wall_s, "wall_s": time.monotonic() - t0,
    }


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, max(0, math.ceil(q * len(xs)) - 1))]


def _table(rows: list[dict[str, Any]]) -> str:
    exact = all(r["exact"] for r in rows)
    ref = "optimum" if exact else "best found"
    head = (f"| UAVs | policy | max fuel / {ref}: median | worst | "
            + ("" if exact else "max fuel / lower bound: median | worst | ")
            + f"runs at the {ref} | uninspected (sum, max per run) | "
            f"runs with more uninspected than the {ref} |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        for p in POLICIES:
            # fuel is compared where the policy inspected as many threats as the reference
            same = [r for r in sub if r["policies"][p]["uninspected"] == r["best_uninspected"]]
            ratio = [r["policies"][p]["max_fuel_kg"] / r["best_fuel_kg"] for r in same]
            to_lb = [r["policies"][p]["max_fuel_kg"] / r["lower_bound_kg"] for r in same]
            unins = [r["policies"][p]["uninspected"] for r in sub]
            cells = [f"{statistics.median(ratio):.4f}" if ratio else "-",
                     f"{max(ratio):.4f}" if ratio else "-"]
            if not exact:
                cells += [f"{statistics.median(to_lb):.3f}" if to_lb else "-",
                          f"{max(to_lb):.3f}" if to_lb else "-"]
            hits = sum(x <= 1.0 + 1e-9 for x in ratio)
            out.append(f"| {uavs} | {p} | {' | '.join(cells)} | {hits}/{len(sub)} | "
                       f"{sum(unins)}, {max(unins)} | {len(sub) - len(same)}/{len(sub)} |")
    return "\n".join(out)


def _search_summary(rows: list[dict[str, Any]]) -> str:
    lines = []
    incomplete = [(r["seed"], r["uavs"], p) for r in rows for p in POLICIES
                  if not r["policies"][p].get("complete", True)]
    lines.append(f"policy runs that did not complete (stopped at the scenario's duration): "
                 f"{len(incomplete)} {incomplete[:8]}")
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        exact = sum(r["exact"] for r in sub)
        gap = [r["best_fuel_kg"] / r["lower_bound_kg"] for r in sub]
        improved = sum((r["best_uninspected"], r["best_fuel_kg"] * (1 + 1e-12)) < min(
            (o["uninspected"], o["max_fuel_kg"]) for o in r["policies"].values()) for r in sub)
        lines.append(
            f"{uavs} UAVs: optimum proven exact in {exact}/{len(sub)}; certified gap best found "
            f"/ lower bound: median {statistics.median(gap):.3f}, quartiles "
            f"{_pct(gap, 0.25):.3f}-{_pct(gap, 0.75):.3f}, min {min(gap):.3f}, max "
            f"{max(gap):.3f}; the search beat every policy in {improved}/{len(sub)}")
    lines.append(
        f"search: median {statistics.median(r['search_s'] for r in rows):.1f} s per scenario "
        f"(tree incl. the policy runs), leaves {sum(r['search_leaves'] for r in rows)}, pruned "
        f"{sum(r['search_pruned'] for r in rows)}, frontier "
        f"{sum(r['search_frontier'] for r in rows)}")
    return "\n".join(lines)


def _gaps(rows: list[dict[str, Any]]) -> str:
    """The certified gap of every scenario (best found / proven lower bound)."""
    cells = [f"{r['seed']}/{r['uavs']}:" + ("exact" if r["exact"] else
                                            f"{r['best_fuel_kg'] / r['lower_bound_kg']:.3f}")
             for r in rows]
    return "per scenario (seed/UAVs: gap): " + " ".join(cells)


def _run_many(tasks: list[Task], workers: int, quiet: bool,
              engine: str | None = None) -> list[dict[str, Any]]:
    if engine is not None:  # issue 13: the tree searches as tasks on Dask distributed
        from gcs.evaluation.sweep import run_tasks

        address = None if engine == "local" else engine
        return sorted(run_tasks(_one, tasks, workers=workers, address=address),
                      key=lambda r: (r["seed"], r["uavs"]))
    ctx = mp.get_context("fork")
    rows: list[dict[str, Any]] = []
    with ctx.Pool(workers, maxtasksperchild=8) as pool:
        for i, row in enumerate(pool.imap_unordered(_one, tasks), 1):
            rows.append(row)
            if not quiet:
                print(f"  [{i}/{len(tasks)}] seed {row['seed']} {row['uavs']} UAVs: chapter "
                      f"{row['policies']['chapter']['max_fuel_kg'] * 1e3:.4f} g, best "
                      f"{row['best_fuel_kg'] * 1e3:.4f}, lb {row['lower_bound_kg'] * 1e3:.4f} "
                      f"({row['wall_s']:.1f} s)", file=sys.stderr, flush=True)
    return sorted(rows, key=lambda r: (r["seed"], r["uavs"]))


def _uptime() -> str:
    try:
        return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "load average unknown"


def _validate() -> None:
    logging.disable(logging.INFO)
    cases = [(11, 2, 6), (12, 2, 6), (13, 3, 4)]
    print("| seed | UAVs | threats | exhaustive: replays (feasible) | optimum (g) | B&B optimum "
          "(g) | equal | exhaustive s | B&B s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for seed, uavs, threats in cases:
        sc = random_scenario(seed, uavs, threats=threats, route_length_m=800.0, legs=2)
        t0 = time.monotonic()
        ex, feasible = exhaustive_optimum(sc)
        t1 = time.monotonic()
        bnb = branch_and_bound(sc)
        t2 = time.monotonic()
        equal = bnb.best_key[0] == ex.key[0] and math.isclose(bnb.best_key[1], ex.key[1],
                                                               rel_tol=1e-9)
        print(f"| {seed} | {uavs} | {threats} | {uavs ** threats} ({feasible}) | "
              f"{ex.key[1] * 1e3:.6f} ({ex.key[0]} uninsp.) | {bnb.best_key[1] * 1e3:.6f} "
              f"({bnb.best_key[0]} uninsp.) | {equal and bnb.exact} | {t1 - t0:.1f} | "
              f"{t2 - t1:.1f} |", flush=True)


def _load() -> str:
    with open("/proc/loadavg", encoding="ascii") as f:
        return "load average " + ", ".join(f.read().split()[:3])


def _gcs_run(path: Path, out: Path, backend: str, speedup: float) -> dict[str, Any]:
    """One ``gcs run`` of the TOML; what the agreement compares (scenario clock: team formed)."""
    t0 = time.monotonic()
    cmd = [sys.executable, "-m", "gcs", "run", str(path), "--out", str(out),
           "--backend", backend, "--quiet", "--speedup", str(speedup)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{backend} run failed: {done.stderr.strip()[-300:]}")
    summary = json.loads((out / "summary.json").read_text())
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    start = next(e["time_s"] for e in events if e["kind"] == "operator-input")
    formed = next(e["time_s"] for e in events if e["kind"] == "team-formed")
    decisions = [e for e in events if e["kind"] == "decision"]
    return {"summary": summary, "assignments": decision_events(events), "decisions": decisions,
            "formed_s": formed - start, "t0": formed, "wall_s": time.monotonic() - t0}


def _margin(decision: dict[str, Any]) -> float:
    """How far the chosen UAV's cost is below the next one's (the policy's own cost: P's
    ``f_i + Q(Va) T_i``, or P1's projected maximum), as a fraction of it."""
    key = ("projected_fuel_if_chosen" if decision["data"]["policy"] == "P"
           else "projected_max_fuel_if_chosen")
    costs = sorted(c[key] for c in decision["data"]["costs"] if c["can_reach_in_time"])
    return (costs[1] - costs[0]) / costs[0] if len(costs) > 1 and costs[0] > 0 else math.inf


def _first_difference(a: dict[str, Any], b: dict[str, Any]) -> str:
    for i, (x, y) in enumerate(zip(a["assignments"], b["assignments"], strict=False)):
        if x != y:
            da, db = a["decisions"][i], b["decisions"][i]
            return (f"decision {i + 1} at {da['time_s'] - a['t0']:.1f} / "
                    f"{db['time_s'] - b['t0']:.1f} s after the team formed: {x} / {y}; "
                    f"cost margin {_margin(da):.2%} / {_margin(db):.2%} "
                    f"({da['data']['policy']} / {db['data']['policy']})")
    return f"decision counts {len(a['assignments'])} / {len(b['assignments'])}"


def _agreement(seeds: list[tuple[int, int]], speedup: float, repeats: int) -> None:
    """Each seed's TOML flown by ``gcs run`` once on the fast path and ``repeats`` times with
    MAVSDK + the built-in simulator; each flown run against the fast one, and the flown runs
    against each other (how far the flown path agrees with itself)."""
    logging.disable(logging.INFO)
    print(f"{_load()} at the start; speed-up {speedup:g}; scenario clock: since the team formed")
    print("| seed | UAVs | backend | team formed (s after start) | max fuel (g) | per UAV (g) | "
          "decisions | same assignments as fast | fuel diff max | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    root = Path(tempfile.mkdtemp(prefix="bench-agree-"))
    same_n = fuel_n = flown_n = self_same = self_n = 0
    for seed, uavs in seeds:
        sc = random_scenario(seed, uavs)
        path = root / f"random-{seed}-{uavs}.toml"
        path.write_text(to_toml(sc), encoding="utf-8")
        try:
            runs = [("fast", _gcs_run(path, root / f"{seed}-{uavs}-fast", "fast", speedup))]
            runs += [(f"builtin#{r + 1}", _gcs_run(path, root / f"{seed}-{uavs}-builtin-{r + 1}",
                                                   "builtin", speedup)) for r in range(repeats)]
        except (RuntimeError, subprocess.TimeoutExpired) as exc:
            print(f"| {seed} | {uavs} | failed: {exc} |")
            continue
        fast = runs[0][1]
        fast_fuel = fast["summary"]["fuel_used"]
        notes = []
        for name, run in runs:
            fuel = run["summary"]["fuel_used"]
            diff = max(abs(fuel[k] - fast_fuel[k]) / fast_fuel[k] for k in fuel)
            same = run["assignments"] == fast["assignments"]
            per = ", ".join(f"{fuel[k] * 1e3:.4f}" for k in sorted(fuel))
            print(f"| {seed} | {uavs} | {name} | {run['formed_s']:.1f} | "
                  f"{run['summary']['max_fuel_used'] * 1e3:.4f} | {per} | "
                  f"{len(run['assignments'])} | {same} | {diff:.2%} | {run['wall_s']:.0f} |",
                  flush=True)
            if name != "fast":
                flown_n += 1
                same_n += same
                fuel_n += diff <= 0.05
                if not same:
                    notes.append(f"  fast vs {name}: first difference at "
                                 f"{_first_difference(fast, run)}")
        flown = [run for _name, run in runs[1:]]
        for i in range(len(flown)):
            for j in range(i + 1, len(flown)):
                self_n += 1
                self_same += flown[i]["assignments"] == flown[j]["assignments"]
                if flown[i]["assignments"] != flown[j]["assignments"]:
                    notes.append(f"  builtin#{i + 1} vs builtin#{j + 1}: first difference at "
                                 f"{_first_difference(flown[i], flown[j])}")
        for line in notes:
            print(line, flush=True)
    print(f"flown runs with the fast run's assignments: {same_n}/{flown_n}; fuel within 5%: "
          f"{fuel_n}/{flown_n}" + (f"; flown pairs of one seed with the same assignments: "
                                   f"{self_same}/{self_n}" if self_n else ""))
    print(f"{_load()} at the end (reports under {root})")


def _tree_size(seeds: int, probe_s: float) -> None:
    """How large the 16-threat hindsight search is: along the chapter's own run of each
    scenario, the decisions with two or more candidates and the product of the candidate counts
    (the sequences that differ only in those choices), and the search's measured rate (tree
    nodes flown per second, one core) in a ``probe_s`` search of the first scenario of each
    team size."""
    import numpy as np

    from gcs.evaluation.fastrun import run_fast
    from gcs.planner.dispatch import DispatchDecision

    logging.disable(logging.INFO)
    print(f"{_uptime()} at the start; seeds 0..{seeds - 1} x 2 and 3 UAVs, 16 threats")
    print("| UAVs | decisions (median) | with 2+ candidates (median) | sequences along the "
          "chapter's run: median | max | probe: nodes / s | leaves in the probe | "
          "estimated exhaustive search, one core |")
    print("|---|---|---|---|---|---|---|---|")
    for uavs in (2, 3):
        rows = []
        for seed in range(seeds):
            counts: list[int] = []

            def chooser(ids: Any, dec: DispatchDecision, counts: list[int] = counts) -> int:
                cands = np.isfinite(dec.p_costs_kg)
                counts.append(int(cands.sum()))
                return (int(dec.chosen_uav) if dec.chosen_uav is not None
                        else int(np.argmax(cands)))

            run_fast(random_scenario(seed, uavs), chooser)
            rows.append((len(counts), sum(c >= 2 for c in counts),
                         math.prod(max(c, 1) for c in counts)))
        res = branch_and_bound(random_scenario(0, uavs), budget_s=probe_s)
        rate = res.nodes / res.wall_s
        seq = statistics.median(r[2] for r in rows)
        hours = 2 * seq / rate / 3600  # a binary-ish tree has about 2 nodes per leaf
        print(f"| {uavs} | {statistics.median(r[0] for r in rows):g} | "
              f"{statistics.median(r[1] for r in rows):g} | {seq:,.0f} | "
              f"{max(r[2] for r in rows):,} | {rate:.1f} | {res.leaves} | "
              f"~{hours:,.1f} h per scenario (pruning aside) |", flush=True)
    print(f"{_uptime()} at the end")


def _search_one(seed: int, uavs: int, budget_s: float) -> None:
    """One 16-threat scenario: the chapter's run, then the hindsight search seeded with it
    until exhausted (exact) or ``budget_s`` (a bracket); one JSON line."""
    from gcs.evaluation.fastrun import run_fast

    logging.disable(logging.INFO)
    sc = random_scenario(seed, uavs)
    chapter = run_fast(sc)
    r = branch_and_bound(sc, budget_s=budget_s, seed=chapter, seed_sequence=chapter.assignments)
    print(json.dumps({
        "seed": seed, "uavs": uavs, "threats": len(sc.threats),
        "chapter_uninspected": chapter.uninspected, "chapter_fuel_kg": chapter.max_fuel_kg,
        "best_uninspected": r.best_key[0], "best_fuel_kg": r.best_fuel_kg,
        "lower_bound_kg": r.lower_bound_kg, "exact": r.exact,
        "chapter_over_best": chapter.max_fuel_kg / r.best_fuel_kg,
        "leaves": r.leaves, "pruned": r.pruned, "frontier": r.frontier, "nodes": r.nodes,
        "wall_s": round(r.wall_s, 1), "best_sequence": list(r.best_sequence),
        "chapter_sequence": list(chapter.assignments)}))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=100, help="seeds, each with 2 and 3 UAVs")
    ap.add_argument("--quick", action="store_true", help="4 seeds (8 scenarios)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--budget-s", type=float, default=1.0,
                    help="search time per scenario beyond the policy runs")
    ap.add_argument("--exact", action="store_true", help="6-threat scenarios, exact optimum")
    ap.add_argument("--exact-scenarios", type=int, default=20)
    ap.add_argument("--validate", action="store_true", help="B&B against plain exhaustive")
    ap.add_argument("--agreement", action="store_true", help="fast vs MAVSDK + builtin sim")
    ap.add_argument("--agreement-seeds", type=int, default=2)
    ap.add_argument("--agreement-repeats", type=int, default=1,
                    help="flown runs per seed (2+: also flown against flown)")
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--gaps", action="store_true", help="print every scenario's certified gap")
    ap.add_argument("--search", type=int, nargs=2, metavar=("SEED", "UAVS"), default=None,
                    help="one 16-threat scenario: the chapter's run and the hindsight search "
                         "until exhausted or --budget-s (set it large for the exact optimum)")
    ap.add_argument("--tree-size", action="store_true",
                    help="how large the 16-threat search is (--seeds scenarios per team size, "
                         "a --budget-s probe search for the rate)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    ap.add_argument("--dask", default=None, metavar="ADDRESS",
                    help="run the scenarios as Dask tasks: 'local' (a LocalCluster of --workers "
                         "processes) or a scheduler address / scheduler file")
    ap.add_argument("--json", type=Path, default=None, help="write every row here")
    ap.add_argument("--table-from", type=Path, nargs="+", default=None,
                    help="print the table of saved --json rows (later files replace rows "
                         "of the same seed and team size)")
    args = ap.parse_args(argv)
    if args.table_from:
        merged: dict[tuple[int, int], dict[str, Any]] = {}
        for f in args.table_from:
            for row in json.loads(f.read_text(encoding="utf-8")):
                merged[(row["seed"], row["uavs"])] = row
        rows = sorted(merged.values(), key=lambda r: (r["seed"], r["uavs"]))
        print(f"{len(rows)} scenarios from {', '.join(map(str, args.table_from))}")
        print(_table(rows))
        print(_search_summary(rows))
        if args.gaps:
            print(_gaps(rows))
        return 0
    if args.validate:
        _validate()
        return 0
    if args.search is not None:
        _search_one(args.search[0], args.search[1], args.budget_s)
        return 0
    if args.tree_size:
        _tree_size(args.seeds, args.budget_s)
        return 0
    if args.agreement:
        seeds = [(args.seed + i, 2 if i % 2 == 0 else 3) for i in range(args.agreement_seeds)]
        _agreement(seeds, args.speedup, max(1, args.agreement_repeats))
        return 0
    if args.workers < 1 or args.seeds < 1 or not args.budget_s >= 0:
        ap.error("--workers and --seeds must be at least 1 and --budget-s at least 0")
    load0 = _uptime()
    t0, cpu0 = time.monotonic(), os.times()
    if args.exact:
        tasks: list[Task] = [(args.seed + 1000 + i, 2 if i % 2 == 0 else 3, 6, math.inf)
                             for i in range(args.exact_scenarios)]
    else:
        n = 4 if args.quick else args.seeds
        tasks = [(args.seed + i, uavs, 16, args.budget_s) for i in range(n) for uavs in (2, 3)]
    rows = _run_many(tasks, args.workers, args.quiet, args.dask)
    wall = time.monotonic() - t0
    cpu1 = os.times()
    cpu = (cpu1.children_user + cpu1.children_system) - (cpu0.children_user + cpu0.children_system)
    seeds = sorted({r["seed"] for r in rows})
    if args.exact:
        what = (f"{len(rows)} scenarios (6 threats, exact optimum), seeds {seeds[0]}..{seeds[-1]} "
                f"(even index: 2 UAVs, odd: 3), search until exhausted")
    else:
        what = (f"{len(rows)} scenarios (16 threats), seeds {seeds[0]}..{seeds[-1]} x 2 and 3 "
                f"UAVs, search budget {args.budget_s:g} s per scenario beyond the policy runs")
    print(f"{what}; {args.workers} workers; wall {wall:.0f} s, CPU {cpu:.0f} s (the workers and "
          f"their forks); {load0} at the start, {_uptime()} at the end")
    print(_table(rows))
    print(_search_summary(rows))
    if args.gaps:
        print(_gaps(rows))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
