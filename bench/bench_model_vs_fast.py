"""The chapter's decision model against the fast path (the real station code), per scenario.

Run through ``python3 -m bench.bench_exact --compare --seeds N [--first S] [engine flags]``:
each scenario is one task (:func:`gcs.evaluation.modelcheck.compare_row`: two fast runs, the
chapter's and the model optimum's assignment replayed, and the model from the fast run's
formation fuel).
"""

from __future__ import annotations

import argparse
import json
import statistics
from typing import Any

from gcs.evaluation.modelcheck import compare_row


def _pct(x: float) -> str:
    return f"{100 * x:+.2f} %"


def summary(rows: list[dict[str, Any]]) -> str:
    out = ["| UAVs | runs | model max fuel / fast: median | min | max | within 5 % | "
           "per-UAV fuel diff: median abs | same uninspected | same (threat, UAV) sequence | "
           "first difference at decision: median | fast: chapter / model optimum replayed: "
           "median | worst | best | optimum's UAV not a station candidate (decisions) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        ratio = [r["model"]["max_fuel_kg"] / r["fast"]["max_fuel_kg"] for r in sub]
        per = [abs(m / f - 1) for r in sub for m, f in zip(r["model"]["fuel_used_kg"],
                                                            r["fast"]["fuel_used_kg"],
                                                            strict=True)]
        within = sum(abs(x - 1) <= 0.05 for x in ratio)
        same_u = sum(r["model"]["uninspected"] == r["fast"]["uninspected"] for r in sub)
        same_seq = sum(r["first_difference"] is None for r in sub)
        firsts = [r["first_difference"] for r in sub if r["first_difference"] is not None]
        rep = [r["fast"]["max_fuel_kg"] / r["optimum_on_fast"]["max_fuel_kg"] for r in sub
               if r["optimum_on_fast"]["uninspected"] == r["fast"]["uninspected"]]
        miss = sum(r["optimum_on_fast"]["not_candidate"] for r in sub)
        decs = sum(r["optimum_on_fast"]["decisions"] for r in sub)
        out.append(
            f"| {uavs} | {len(sub)} | {statistics.median(ratio):.4f} | {min(ratio):.4f} | "
            f"{max(ratio):.4f} | {within}/{len(sub)} | {_pct(statistics.median(per))[1:]} | "
            f"{same_u}/{len(sub)} | {same_seq}/{len(sub)} | "
            f"{statistics.median(firsts) if firsts else '-'} | "
            f"{statistics.median(rep):.4f} | {max(rep):.4f} | {min(rep):.4f} "
            f"({len(rep)} runs with the same uninspected) | {miss}/{decs} |")
    return "\n".join(out)


def compare(args: argparse.Namespace) -> None:
    from bench.bench_exact import _engine, _load, _sweep, _tasks

    load0 = _load()
    rows, wall = _sweep(compare_row, _tasks(args), args)
    print(f"model vs fast path, {len(rows)} scenarios (seeds {args.first}.."
          f"{args.first + args.seeds - 1} x 2 and 3 UAVs); {_engine(args)}; wall {wall:.0f} s; "
          f"{load0} at the start, {_load()} at the end")
    print(summary(rows))
    if args.json:
        args.json.write_text(json.dumps(rows), encoding="utf-8")
