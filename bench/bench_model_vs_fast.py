"""The chapter's decision model against the fast path (the real station code), per scenario.

Run through ``python3 -m bench.bench_exact --compare --seeds N [--first S] [engine flags]``:
each scenario is one task (:func:`gcs.evaluation.modelcheck.compare_row`: two fast runs, the
chapter's and the model optimum's assignment replayed, and the model from the fast run's
formation fuel, with the chapter's fuel, the station's in closed form, and as flown: see
:mod:`gcs.evaluation.modelcheck`).  The optimum replayed is the ``flown`` model's.
"""

from __future__ import annotations

import argparse
import json
import statistics
from typing import Any

from gcs.evaluation.modelcheck import VARIANTS, cause_ladder, compare_row


def _pct(x: float) -> str:
    return f"{100 * x:+.2f} %"


def summary(rows: list[dict[str, Any]]) -> str:
    out = ["| UAVs | model fuel | runs | model max fuel / fast: median | min | max | within 5 % | "
           "per-UAV fuel diff: median abs | same uninspected | same (threat, UAV) sequence | "
           "first difference at decision: median | same sequence up to relabelling | "
           "first difference up to relabelling: median |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        for variant in VARIANTS:
            m = [r[variant] for r in sub]
            ratio = [v["max_fuel_kg"] / r["fast"]["max_fuel_kg"] for v, r in zip(m, sub,
                                                                                 strict=True)]
            per = [abs(a / b - 1) for v, r in zip(m, sub, strict=True)
                   for a, b in zip(v["fuel_used_kg"], r["fast"]["fuel_used_kg"], strict=True)]
            within = sum(abs(x - 1) <= 0.05 for x in ratio)
            same_u = sum(v["uninspected"] == r["fast"]["uninspected"] for v, r in zip(m, sub,
                                                                                     strict=True))
            cells = []
            for key in ("first_difference", "first_difference_relabelled"):
                firsts = [v[key] for v in m if v[key] is not None]
                cells += [f"{len(m) - len(firsts)}/{len(m)}",
                          f"{statistics.median(firsts) if firsts else '-'}"]
            out.append(
                f"| {uavs} | {variant} | {len(sub)} | {statistics.median(ratio):.4f} | "
                f"{min(ratio):.4f} | {max(ratio):.4f} | {within}/{len(sub)} | "
                f"{_pct(statistics.median(per))[1:]} | {same_u}/{len(sub)} | "
                + " | ".join(cells) + " |")
    out += ["", "| UAVs | runs | escort fuel rate flown / Q(Vg): median | min | max | convoy "
            "arrival after formation, s: median | min | max | fast: chapter / model optimum "
            "replayed: median | worst | best | optimum's UAV not a station candidate "
            "(decisions) |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for uavs in sorted({r["uavs"] for r in rows}):
        sub = [r for r in rows if r["uavs"] == uavs]
        esc = [r["fast"]["escort_rate_kg_s"] / r["chapter"]["q_escort_kg_s"] for r in sub]
        arr = [r["fast"]["convoy_arrival_after_formed_s"] for r in sub]
        rep = [r["fast"]["max_fuel_kg"] / r["optimum_on_fast"]["max_fuel_kg"] for r in sub
               if r["optimum_on_fast"]["uninspected"] == r["fast"]["uninspected"]]
        miss = sum(r["optimum_on_fast"]["not_candidate"] for r in sub)
        decs = sum(r["optimum_on_fast"]["decisions"] for r in sub)
        out.append(
            f"| {uavs} | {len(sub)} | {statistics.median(esc):.4f} | {min(esc):.4f} | "
            f"{max(esc):.4f} | {statistics.median(arr):.1f} | {min(arr):.1f} | {max(arr):.1f} | "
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


def causes(args: argparse.Namespace) -> None:
    """Per scenario: the model's max fuel / the fast path's as the station's quantities are
    added one at a time, and the first decision's T_i on both sides."""
    from bench.bench_exact import _engine, _load, _sweep, _tasks

    load0 = _load()
    rows, wall = _sweep(cause_ladder, _tasks(args), args)
    rows.sort(key=lambda r: (r["seed"], r["uavs"]))
    print(f"causes, {len(rows)} scenarios; {_engine(args)}; wall {wall:.0f} s; {load0} at the "
          f"start, {_load()} at the end")
    steps = [s["step"] for s in rows[0]["ladder"]]
    print("| seed | UAVs | " + " | ".join(steps) + " | first decision T_i, s: fast (sent) | "
          "model (sent) |")
    print("|---" * (len(steps) + 4) + "|")
    for r in rows:
        ratios = " | ".join(f"{s['ratio']:.4f}" for s in r["ladder"])
        fast_t = ", ".join(f"{t:.2f}" for t in r["fast_first_t_s"])
        model_t = ", ".join(f"{t:.2f}" for t in r["model_first_t_s"])
        print(f"| {r['seed']} | {r['uavs']} | {ratios} | {fast_t} ({r['fast_first_uav']}) | "
              f"{model_t} ({r['model_first_uav']}) |")


def calibrated(rows: list[dict[str, Any]], calibration_seeds: int) -> str:
    """Out of sample: the escort's fuel rate (as a factor on Q(Vg)) and the convoy's late
    arrival, medians per team size over the rows of seeds < ``calibration_seeds``, fed to the
    model of every other row (no quantity of that row's own fast run but its formation fuel)."""
    from gcs.evaluation.model import ModelScenario, play
    from gcs.evaluation.scenarios import random_scenario

    out = ["| UAVs | calibrated on (runs) | escort rate / Q(Vg) | convoy late by, s | evaluated "
           "runs | model max fuel / fast: median | min | max | within 5 % |",
           "|---|---|---|---|---|---|---|---|---|"]
    for uavs in sorted({r["uavs"] for r in rows}):
        cal = [r for r in rows if r["uavs"] == uavs and r["seed"] < calibration_seeds]
        ev = [r for r in rows if r["uavs"] == uavs and r["seed"] >= calibration_seeds]
        if not cal or not ev:
            continue
        factor = statistics.median(r["fast"]["escort_rate_kg_s"] / r["chapter"]["q_escort_kg_s"]
                                   for r in cal)
        lag = statistics.median(r["flown"]["end_lag_s"] for r in cal)
        ratio = []
        for r in ev:
            sc = random_scenario(r["seed"], uavs)
            ms = ModelScenario.from_scenario(
                sc, start_fuel_kg=r["formed_fuel_kg"], end_lag_s=lag,
                escort_rate_kg_s=factor * r["chapter"]["q_escort_kg_s"],
                hover_rate_kg_s=r["flown"]["q_hover_kg_s"])
            ratio.append(play(ms, "chapter").max_fuel_kg / r["fast"]["max_fuel_kg"])
        within = sum(abs(x - 1) <= 0.05 for x in ratio)
        out.append(f"| {uavs} | seeds < {calibration_seeds} ({len(cal)}) | {factor:.4f} | "
                   f"{lag:.2f} | {len(ev)} | {statistics.median(ratio):.4f} | {min(ratio):.4f} | "
                   f"{max(ratio):.4f} | {within}/{len(ev)} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="tables of saved --compare rows")
    ap.add_argument("rows", help="the --json file of a --compare run")
    ap.add_argument("--calibrate-seeds", type=int, default=0, metavar="N",
                    help="also: calibrate on seeds < N, predict the others")
    args = ap.parse_args(argv)
    from pathlib import Path

    rows = json.loads(Path(args.rows).read_text(encoding="utf-8"))
    print(summary(rows))
    if args.calibrate_seeds:
        print()
        print(calibrated(rows, args.calibrate_seeds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
