"""The built-in simulator's plane against real ArduPlane SITL, side by side.

``python3 -m bench.bench_plane_sim [--runs 3] [--speedup 10] [--markdown]``

Flies the scripted dialogue of :mod:`bench.plane_dialogues` (every command a ground station
sends a plane, the parameters it reads, and the manoeuvres: TAKEOFF mode, loiters of several
radii and both directions, airspeed and altitude steps, a heading hold, SET_POSITION_TARGET in
GUIDED, a DO_LAND_START / NAV_LAND landing) ``--runs`` times against real ArduPlane SITL
(``$ARDUPILOT_SITL_BIN``/arduplane with ``$ARDUPILOT_SITL_DEFAULTS``/plane.parm, inside
``unshare -rn``) and against the built-in simulator (``python -m sitl``), the two at once, and
prints one table: command or manoeuvre, real ArduPlane (the baseline, median of the runs),
built-in (median), difference (built-in minus real, and the ratio built-in / real).  Rows whose
results differ are marked ``<<``.  All times are simulated seconds from the autopilots' own
``time_boot_ms``, so the speed-up does not change them.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import math
import os
import pathlib
import statistics
import sys
import tempfile
from typing import Any

from bench.plane_dialogues import run_isolated
from sitl.ardupilot import can_isolate

BACKENDS = ("ardupilot", "builtin")


def _one(backend: str, speedup: float, out: pathlib.Path) -> dict[str, Any]:
    done = run_isolated(backend, speedup, out)
    if done.returncode != 0:
        raise RuntimeError(f"{backend} dialogue failed:\n{done.stderr[-3000:]}")
    result: dict[str, Any] = json.loads(out.read_text())
    return result


def _median(values: list[float]) -> float:
    finite = [v for v in values if isinstance(v, int | float) and math.isfinite(v)]
    return statistics.median(finite) if finite else math.nan


def _mode(values: list[Any]) -> Any:
    texts = [json.dumps(v) for v in values]
    return json.loads(max(set(texts), key=texts.count)) if texts else None


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        return "nan" if math.isnan(x) else f"{x:.4g}"
    if isinstance(x, list) and len(x) == 2:
        return f"{_fmt(x[0])} {x[1]}"
    return str(x)


def table(runs: dict[str, list[dict[str, Any]]]) -> list[tuple[str, str, str, str, bool]]:
    """Rows (name, real, built-in, difference, differs) from every run of both backends."""
    real, built = runs["ardupilot"], runs["builtin"]
    rows: list[tuple[str, str, str, str, bool]] = []
    for section in ("commands", "params"):
        for name in real[0][section]:
            a = _mode([r[section].get(name) for r in real])
            b = _mode([r[section].get(name) for r in built])
            same = a == b
            rows.append((f"{section[:-1]}: {name}", _fmt(a), _fmt(b),
                         "same" if same else "DIFFERS", not same))
    for name in real[0]["figures"]:
        a = _median([r["figures"].get(name, math.nan) for r in real])
        b = _median([r["figures"].get(name, math.nan) for r in built])
        diff = b - a
        ratio = b / a if a not in (0.0,) and math.isfinite(a) else math.nan
        scale = max(abs(a), 1.0)
        differs = not (abs(diff) <= 0.1 * scale or abs(diff) <= 3.0)
        text = f"{diff:+.3g}" + ("" if math.isnan(ratio) else f" (x{ratio:.3g})")
        rows.append((f"figure: {name}", _fmt(a), _fmt(b), text, differs))
    for key in ("sim_s", "wall_s"):
        a = _median([r[key] for r in real])
        b = _median([r[key] for r in built])
        rows.append((f"run: {key}", _fmt(a), _fmt(b), f"x{b / a:.3g}", False))
    return rows


def render(rows: list[tuple[str, str, str, str, bool]], markdown: bool) -> str:
    head = ("command or manoeuvre", "real ArduPlane", "built-in", "difference")
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|---|---|---|---|"]
        lines += [f"| {n} | {a} | {b} | {d}{' **<<**' if x else ''} |" for n, a, b, d, x in rows]
        return "\n".join(lines)
    w = max(len(r[0]) for r in rows)
    lines = [f"{head[0]:<{w}}  {head[1]:>16}  {head[2]:>16}  {head[3]}"]
    lines += [f"{n:<{w}}  {a:>16}  {b:>16}  {d}{'  <<' if x else ''}" for n, a, b, d, x in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--markdown", action="store_true", help="print a Markdown table")
    ap.add_argument("--save", type=pathlib.Path, help="also write every run's JSON here")
    args = ap.parse_args(argv)
    if not os.environ.get("ARDUPILOT_SITL_BIN"):
        print("set ARDUPILOT_SITL_BIN (and ARDUPILOT_SITL_DEFAULTS) to the real SITL folders",
              file=sys.stderr)
        return 2
    if not can_isolate():
        print("unshare -rn is not available: real SITL binds every interface, so it is only "
              "run in a loopback-only network namespace", file=sys.stderr)
        return 2
    runs: dict[str, list[dict[str, Any]]] = {b: [] for b in BACKENDS}
    with tempfile.TemporaryDirectory(prefix="bench-plane-sim-") as tmp:
        for i in range(args.runs):
            with concurrent.futures.ThreadPoolExecutor(len(BACKENDS)) as pool:
                futures = {b: pool.submit(_one, b, args.speedup,
                                          pathlib.Path(tmp) / f"{b}-{i}.json")
                           for b in BACKENDS}
                for b, fut in futures.items():
                    runs[b].append(fut.result())
            print(f"run {i + 1}/{args.runs} done", file=sys.stderr, flush=True)
    if args.save:
        args.save.write_text(json.dumps(runs, indent=1, default=str))
    rows = table(runs)
    print(render(rows, args.markdown))
    differing = sum(1 for r in rows if r[4])
    print(f"\n{differing} of {len(rows)} rows differ (commands / parameters: any difference; "
          "figures: more than 10 % and 3 units); real ArduPlane is the baseline.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
