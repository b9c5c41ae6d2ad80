"""Policy quality (issue 6): the chapter's P/P1 and three baselines against the hindsight optimum.

    python3 -m bench.bench_policy [--scenarios N] [--seed S] [--workers 2] [--budget-s B]
    python3 -m bench.bench_policy --exact [--exact-scenarios N]   # 6 threats, exact optimum
    python3 -m bench.bench_policy --validate                      # B&B == plain exhaustive
    python3 -m bench.bench_policy --agreement [--agreement-seeds K]  # fast vs MAVSDK + builtin

Scenario ``i`` is ``random_scenario(S + i, 2 if i is even else 3)`` (figure-14 kind: 16 threats,
random route bends, positions and pop-up times; :mod:`gcs.evaluation.scenarios`).  Every run is
the station's fast path (the same mission rules, vehicles and clock as ``gcs run --backend
fast``).  The optimum is searched by :func:`gcs.evaluation.optimum.branch_and_bound`, seeded with
the best policy's run, under a time budget per scenario: it reports the best sequence found (an
upper bound on the optimum) and a proven lower bound; ratios are given against both.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import multiprocessing as mp
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from gcs.evaluation.fastrun import RunOutcome, decision_events, run_fast
from gcs.evaluation.optimum import branch_and_bound, exhaustive_optimum
from gcs.evaluation.scenarios import random_scenario, to_toml, with_policy
from gcs.planner.baselines import POLICIES
from gcs.scenario import Scenario


def _policies(sc: Scenario) -> dict[str, RunOutcome]:
    return {p: run_fast(with_policy(sc, p)) for p in POLICIES}


def _one(task: tuple[int, int, int, float, bool]) -> dict[str, Any]:
    logging.disable(logging.INFO)
    seed, uavs, threats, budget_s, exact = task
    sc = (random_scenario(seed, uavs) if threats == 16 else
          random_scenario(seed, uavs, threats=threats, route_length_m=800.0, legs=2))
    t0 = time.monotonic()
    runs = _policies(sc)
    best_policy = min(runs.values(), key=lambda o: o.key)
    search = branch_and_bound(sc, budget_s=120.0 if exact else budget_s, seed=best_policy,
                              seed_sequence=best_policy.assignments)
    return {
        "seed": seed, "uavs": uavs, "threats": threats,
        "policies": {p: {"max_fuel_kg": o.max_fuel_kg, "uninspected": o.uninspected,
                         "assignments": list(o.assignments), "end_time_s": o.end_time_s,
                         "complete": o.complete} for p, o in runs.items()},
        "best_uninspected": search.best_key[0], "best_fuel_kg": search.best_fuel_kg,
        "lower_bound_kg": search.lower_bound_kg, "exact": search.exact,
        "best_sequence": list(search.best_sequence), "search_leaves": search.leaves,
        "search_pruned": search.pruned, "search_frontier": search.frontier,
        "search_s": search.wall_s, "wall_s": time.monotonic() - t0,
    }


def _table(rows: list[dict[str, Any]], exact: bool) -> str:
    ref = "optimum" if exact else "best found"
    head = (f"| UAVs | policy | median max fuel / {ref} | worst | runs at the {ref} | "
            f"uninspected (sum, max per run) | runs with more uninspected than the {ref} |")
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        for p in POLICIES:
            # fuel is compared where the policy inspected as many threats as the reference
            same = [r for r in sub if r["policies"][p]["uninspected"] == r["best_uninspected"]]
            ratio = [r["policies"][p]["max_fuel_kg"] / r["best_fuel_kg"] for r in same]
            unins = [r["policies"][p]["uninspected"] for r in sub]
            med = f"{statistics.median(ratio):.4f}" if ratio else "-"
            worst = f"{max(ratio):.4f}" if ratio else "-"
            hits = sum(x <= 1.0 + 1e-9 for x in ratio)
            out.append(f"| {uavs} | {p} | {med} | {worst} | {hits}/{len(sub)} | "
                       f"{sum(unins)}, {max(unins)} | {len(sub) - len(same)}/{len(sub)} |")
    return "\n".join(out)


def _search_summary(rows: list[dict[str, Any]]) -> str:
    exact = sum(r["exact"] for r in rows)
    gap = [r["best_fuel_kg"] / r["lower_bound_kg"] for r in rows]
    improved = sum(r["best_fuel_kg"] < min(
        r["policies"][p]["max_fuel_kg"] for p in POLICIES
        if r["policies"][p]["uninspected"] == r["best_uninspected"]) * (1 - 1e-12)
        for r in rows if any(r["policies"][p]["uninspected"] == r["best_uninspected"]
                             for p in POLICIES))
    incomplete = [(r["seed"], p) for r in rows for p in POLICIES
                  if not r["policies"][p].get("complete", True)]
    note = (f"policy runs that did not complete (stopped at the scenario's duration): "
            f"{len(incomplete)} {incomplete[:8]}\n")
    return note + (f"search: {exact}/{len(rows)} proven optimal; best/lower-bound gap median "
            f"{statistics.median(gap):.3f}, worst {max(gap):.3f}; the search beat every policy "
            f"in {improved}/{len(rows)}; median search time "
            f"{statistics.median(r['search_s'] for r in rows):.1f} s, leaves "
            f"{sum(r['search_leaves'] for r in rows)}, "
            f"pruned {sum(r['search_pruned'] for r in rows)}")


def _run_many(tasks: list[tuple[int, int, int, float, bool]], workers: int) -> list[dict[str, Any]]:
    ctx = mp.get_context("fork")
    rows: list[dict[str, Any]] = []
    with ctx.Pool(workers, maxtasksperchild=4) as pool:
        for i, row in enumerate(pool.imap_unordered(_one, tasks), 1):
            rows.append(row)
            print(f"  [{i}/{len(tasks)}] seed {row['seed']} {row['uavs']} UAVs: chapter "
                  f"{row['policies']['chapter']['max_fuel_kg'] * 1e3:.4f} g... best "
                  f"{row['best_fuel_kg'] * 1e3:.4f}, lb {row['lower_bound_kg'] * 1e3:.4f} "
                  f"({row['wall_s']:.0f} s)", file=sys.stderr, flush=True)
    return sorted(rows, key=lambda r: (r["seed"], r["uavs"]))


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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--budget-s", type=float, default=4.0, help="search time per scenario")
    ap.add_argument("--exact", action="store_true", help="6-threat scenarios, exact optimum")
    ap.add_argument("--exact-scenarios", type=int, default=20)
    ap.add_argument("--validate", action="store_true", help="B&B against plain exhaustive")
    ap.add_argument("--agreement", action="store_true", help="fast vs MAVSDK + builtin sim")
    ap.add_argument("--agreement-seeds", type=int, default=2)
    ap.add_argument("--agreement-repeats", type=int, default=1,
                    help="flown runs per seed (2+: also flown against flown)")
    ap.add_argument("--speedup", type=float, default=10.0)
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
        print(_table(rows, all(r["exact"] for r in rows)))
        print(_search_summary(rows))
        return 0
    if args.validate:
        _validate()
        return 0
    if args.agreement:
        seeds = [(args.seed + i, 2 if i % 2 == 0 else 3) for i in range(args.agreement_seeds)]
        _agreement(seeds, args.speedup, max(1, args.agreement_repeats))
        return 0
    t0 = time.monotonic()
    if args.exact:
        tasks = [(args.seed + 1000 + i, 2 if i % 2 == 0 else 3, 6, 0.0, True)
                 for i in range(args.exact_scenarios)]
    else:
        tasks = [(args.seed + i, 2 if i % 2 == 0 else 3, 16, args.budget_s, False)
                 for i in range(args.scenarios)]
    rows = _run_many(tasks, args.workers)
    seeds = sorted({r["seed"] for r in rows})
    kind = "6 threats, exact optimum" if args.exact else "16 threats"
    print(f"{len(rows)} scenarios ({kind}), seeds {seeds[0]}..{seeds[-1]} (even index: 2 UAVs, "
          f"odd: 3), search budget {'none' if args.exact else f'{args.budget_s:g} s'}, "
          f"{args.workers} workers, wall {time.monotonic() - t0:.0f} s")
    print(_table(rows, args.exact))
    print(_search_summary(rows))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
