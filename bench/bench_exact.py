"""The exact hindsight optimum of the chapter's decision model, for every 16-threat scenario.

Issue 13.  On :mod:`gcs.evaluation.model` (the chapter's model, the planner's own T_i / S_j / Q),
each scenario is played with the chapter's rule (P / P1), P1 alone and the baselines, and solved
exactly (:func:`gcs.evaluation.exact.solve`).  Tasks run on Dask distributed
(:mod:`gcs.evaluation.sweep`): a local cluster of ``--workers`` processes by default, any
cluster with ``--address``, or a multi-process cluster this bench starts (``--spawn-cluster``).

    python3 -m bench.bench_exact                      # 200 --gaps scenarios + 1,000 more, table
    python3 -m bench.bench_exact --first 0 --seeds 100 # only the --gaps scenarios
    python3 -m bench.bench_exact --throughput 60      # 60 scenarios on 1 and on 2 workers
    python3 -m bench.bench_exact --spawn-cluster --seeds 30   # the same via a scheduler address
    python3 -m bench.bench_exact --regret --seeds 100 # the chapter's per-decision regret
    python3 -m bench.bench_exact --validate           # exact solvers against brute force
    python3 -m bench.bench_exact --compare --seeds 100 # the model against the fast path
    python3 -m bench.bench_exact --compare --causes --seeds 2  # what each station quantity weighs
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

from gcs.evaluation import tables
from gcs.evaluation.sweep import SpawnedCluster, run_tasks


def _load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def _progress(quiet: bool, jsonl: Path | None = None) -> Any:
    t0 = time.monotonic()

    def show(done: int, total: int, row: Any) -> None:
        if jsonl is not None:  # every row as it comes: a stopped sweep keeps what it did
            with jsonl.open("a", encoding="utf-8") as f:
                f.write(json.dumps(row) + "\n")
        if not quiet and (done % 50 == 0 or done == total):
            print(f"  [{done}/{total}] {time.monotonic() - t0:.0f} s", file=sys.stderr,
                  flush=True)

    return show


def _sweep(fn: Any, tasks: list[Any], args: argparse.Namespace) -> tuple[list[Any], float]:
    t0 = time.monotonic()
    if args.in_process:
        rows = [fn(t) for t in tasks]
    elif args.spawn_cluster:
        with SpawnedCluster(args.workers) as cluster:
            print(f"spawned cluster: scheduler {cluster.address}, {args.workers} worker "
                  "processes", flush=True)
            t0 = time.monotonic()
            rows = run_tasks(fn, tasks, address=cluster.address,
                             progress=_progress(args.quiet, args.jsonl))
    else:
        rows = run_tasks(fn, tasks, workers=args.workers, address=args.address,
                         progress=_progress(args.quiet, args.jsonl))
    return rows, time.monotonic() - t0


def _engine(args: argparse.Namespace) -> str:
    if args.in_process:
        return "in-process (no engine)"
    if args.spawn_cluster:
        return f"Dask, spawned multi-process cluster by address, {args.workers} workers"
    if args.address:
        return f"Dask cluster at {args.address}"
    return f"Dask LocalCluster, {args.workers} worker processes"


def _tasks(args: argparse.Namespace) -> list[tuple[int, int]]:
    return [(seed, uavs) for seed in range(args.first, args.first + args.seeds)
            for uavs in (2, 3)]


def _table(args: argparse.Namespace) -> None:
    tasks = _tasks(args)
    load0 = _load()
    rows, wall = _sweep(tables.exact_row, tasks, args)
    task_s = sum(r["rules_s"] + r["solve_s"] for r in rows)
    cpu = sum(r.get("cpu_s", 0.0) for r in rows)
    print(f"{len(rows)} scenarios (16 threats), seeds {args.first}..{args.first + args.seeds - 1} "
          f"x 2 and 3 UAVs; {_engine(args)}; wall {wall:.0f} s (engine start excluded), "
          f"sum of task times {task_s:.0f} s (CPU {cpu:.0f} s); {load0} at the start, "
          f"{_load()} at the end")
    parts = [("the --gaps scenarios (seeds 0..99)", [r for r in rows if r["seed"] < 100]),
             ("the 1,000 more (seeds 100..599)", [r for r in rows if 100 <= r["seed"] < 600]),
             ("all", rows)]
    for name, sub in parts:
        if sub and (len(sub) < len(rows) or name == "all"):
            print(f"\n{name}: {len(sub)} scenarios")
            print(tables.exact_table(sub))
            print(tables.search_summary(sub))
    if args.json:
        args.json.write_text(json.dumps(rows), encoding="utf-8")


def _throughput(args: argparse.Namespace) -> None:
    tasks = [(seed, uavs) for seed in range(args.first, args.first + args.throughput // 2)
             for uavs in (2, 3)]
    print(f"throughput: {len(tasks)} scenarios (exact table rows), {_load()}")
    print("| engine | workers | wall s (engine start excluded) | scenarios / s | speed-up |")
    print("|---|---|---|---|---|")
    base = None
    for workers in (1, 2):
        args.workers = workers
        _rows, wall = _sweep(tables.exact_row, tasks, args)
        rate = len(tasks) / wall
        base = base or rate
        print(f"| {_engine(args)} | {workers} | {wall:.1f} | {rate:.2f} | {rate / base:.2f}x |",
              flush=True)
    print(f"end: {_load()}")


def _regret(args: argparse.Namespace) -> None:
    rows, wall = _sweep(tables.regret_row, _tasks(args), args)
    print(f"regret of the chapter's one-step cost model, {len(rows)} scenarios; {_engine(args)}; "
          f"wall {wall:.0f} s; {_load()}")
    print(tables.regret_summary(rows))
    if args.json:
        args.json.write_text(json.dumps(rows), encoding="utf-8")


def _validate(args: argparse.Namespace) -> None:
    from gcs.evaluation.exact import branch_and_bound, brute_force, solve
    from gcs.evaluation.model import ModelScenario
    from gcs.evaluation.scenarios import random_scenario

    print("| seed | UAVs | threats | sequences (brute force) | brute force | DP | B&B | equal | "
          "brute s | DP s | B&B s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for i in range(args.seeds):
        seed, uavs, m = 2000 + i, 2 + i % 2, 7 if i % 2 == 0 else 6
        ms = ModelScenario.from_scenario(random_scenario(seed, uavs, threats=m,
                                                         route_length_m=900.0, legs=2))
        t0 = time.perf_counter()
        bf, count = brute_force(ms)
        t1 = time.perf_counter()
        dp = solve(ms)
        t2 = time.perf_counter()
        bb = branch_and_bound(ms)
        t3 = time.perf_counter()
        eq = bf.key[0] == dp.outcome.key[0] == bb.outcome.key[0] and all(
            abs(o.max_fuel_kg - bf.max_fuel_kg) <= 1e-12 * bf.max_fuel_kg
            for o in (dp.outcome, bb.outcome))
        print(f"| {seed} | {uavs} | {m} | {count} | {bf.key[0]}, {bf.max_fuel_kg:.9f} | "
              f"{dp.outcome.key[0]}, {dp.outcome.max_fuel_kg:.9f} | {bb.outcome.key[0]}, "
              f"{bb.outcome.max_fuel_kg:.9f} | {eq} | {t1 - t0:.2f} | {t2 - t1:.2f} | "
              f"{t3 - t2:.2f} |", flush=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--first", type=int, default=0, help="first seed")
    ap.add_argument("--seeds", type=int, default=600, help="seeds, each with 2 and 3 UAVs")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--address", default=None,
                    help="a Dask scheduler (tcp://host:port or a scheduler file .json)")
    ap.add_argument("--spawn-cluster", action="store_true",
                    help="start a scheduler + --workers worker processes and use its address")
    ap.add_argument("--in-process", action="store_true", help="no engine: one process")
    ap.add_argument("--throughput", type=int, default=0, metavar="N",
                    help="N scenarios on 1 and on 2 workers")
    ap.add_argument("--regret", action="store_true")
    ap.add_argument("--validate", action="store_true")
    ap.add_argument("--compare", action="store_true", help="the model against the fast path")
    ap.add_argument("--causes", action="store_true",
                    help="with --compare: the model with the station's quantities added in turn")
    ap.add_argument("--quiet", action="store_true")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--jsonl", type=Path, default=None,
                    help="append every row to this file as it completes")
    ap.add_argument("--table-from", type=Path, default=None,
                    help="print the table of saved rows (--json, or --jsonl lines)")
    args = ap.parse_args(argv)
    if args.workers < 1 or args.seeds < 1:
        ap.error("--workers and --seeds must be at least 1")
    tables.quiet_logs()
    if args.table_from:
        text = args.table_from.read_text(encoding="utf-8")
        rows = (json.loads(text) if text.lstrip().startswith("[") else
                [json.loads(line) for line in text.splitlines() if line.strip()])
        rows.sort(key=lambda r: (r["seed"], r["uavs"]))
        cpu = [r["cpu_s"] for r in rows if "cpu_s" in r]
        print(f"{len(rows)} rows from {args.table_from}; CPU per scenario: median "
              f"{statistics.median(cpu):.3f} s, mean {statistics.fmean(cpu):.3f} s, sum "
              f"{sum(cpu):.0f} s" if cpu else f"{len(rows)} rows from {args.table_from}")
        parts = [("the --gaps scenarios (seeds 0..99)", [r for r in rows if r["seed"] < 100]),
                 ("the more (seeds 100..599)", [r for r in rows if 100 <= r["seed"] < 600])]
        for name, sub in parts:
            if sub:
                print(f"\n{name}: {len(sub)} scenarios")
                print(tables.exact_table(sub))
                print(tables.search_summary(sub))
    elif args.validate:
        _validate(args)
    elif args.throughput:
        _throughput(args)
    elif args.regret:
        _regret(args)
    elif args.compare:
        from bench.bench_model_vs_fast import causes, compare

        if args.causes:
            causes(args)
        else:
            compare(args)
    else:
        _table(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
