"""Every shipped scenario on every backend (``python3 -m bench.bench_backends``).

Flies each ``scenarios/*.toml`` with ``gcs run`` (a child process each) on ``fast`` (in-process
vehicles, simulated clock), ``builtin`` (the built-in MAVLink simulator through MAVSDK) and
``ardupilot`` (real ArduPilot SITL, inside ``unshare -rn``; skipped with a note where
``ARDUPILOT_SITL_BIN`` is unset or no namespace can be made), and prints one Markdown table:
coverage, longest gap, threats handled (cleared + persistent of total), fuel (largest use and
imbalance), keep-out clearance, wall time, speed-up achieved, and whether the control loop kept
up.  Each cell is the median of ``--runs`` runs; the wall time is also given as a ratio against
the baseline measured in the same run, the ``fast`` backend of the same scenario.

    python3 -m bench.bench_backends [--runs 3] [--speedup 10] [--scenario NAME ...]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from sitl import ardupilot

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"
BACKENDS = ("fast", "builtin", "ardupilot")


def fly(scenario: Path, backend: str, speedup: float, out: Path) -> dict[str, Any]:
    argv = [sys.executable, "-m", "gcs", "run", str(scenario), "--backend", backend,
            "--speedup", f"{speedup:g}", "--out", str(out), "--quiet"]
    if backend == "ardupilot":
        argv = ardupilot.isolated_argv(argv)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        raise RuntimeError(f"{backend} {scenario.stem}: {done.stderr.strip()[-500:]}")
    summary: dict[str, Any] = json.loads((out / "summary.json").read_text())
    return summary


def _median(runs: list[dict[str, Any]], key: str) -> float | None:
    values = [r[key] for r in runs if r.get(key) is not None]
    return statistics.median(values) if values else None


def _fmt(value: float | None, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def row(name: str, backend: str, runs: list[dict[str, Any]], base_wall_s: float | None) -> str:
    first = runs[0]
    handled = statistics.median(r["threats_cleared"] + r["threats_persistent"] for r in runs)
    wall = _median(runs, "wall_duration_s")
    ratio = "" if wall is None or not base_wall_s else f" ({wall / base_wall_s:.1f}x)"
    late = [r.get("control_loop", {}).get("late_fraction") for r in runs]
    late_txt = _fmt(statistics.median(x for x in late if x is not None)
                    if any(x is not None for x in late) else None, ".3f")
    return (f"| {name} | {backend} | {_fmt(_median(runs, 'coverage_fraction'), '.4f')} | "
            f"{_fmt(_median(runs, 'longest_gap_s'), '.1f')} | "
            f"{handled:g}/{first['threats_total']} | "
            f"{_fmt(_median(runs, 'max_fuel_used'), '.2e')} / "
            f"{_fmt(_median(runs, 'fuel_imbalance'), '.3f')} | "
            f"{_fmt(_median(runs, 'min_keep_out_clearance_m'), '.2f')} | "
            f"{_fmt(wall, '.1f')}{ratio} | {_fmt(_median(runs, 'speedup_achieved'), '.2f')} | "
            f"{late_txt} |")


HEADER = ("| scenario | backend | coverage | longest gap s | threats handled | fuel kg max / "
          "imbalance | keep-out clearance m | wall s (vs fast) | speed-up achieved | "
          "late ticks |\n|---|---|---|---|---|---|---|---|---|---|")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--speedup", type=float, default=10.0)
    parser.add_argument("--scenario", action="append", default=None,
                        help="scenario name (default: every scenarios/*.toml)")
    parser.add_argument("--backend", action="append", choices=BACKENDS, default=None)
    args = parser.parse_args(argv)
    names = args.scenario or sorted(p.stem for p in SCENARIOS.glob("*.toml"))
    backends = args.backend or list(BACKENDS)
    notes = []
    if "ardupilot" in backends and not (os.environ.get(ardupilot.BIN_ENV)
                                         and ardupilot.can_isolate()):
        backends.remove("ardupilot")
        notes.append(f"ardupilot skipped: {ardupilot.BIN_ENV} unset or no network namespace")
    print(f"{args.runs} run(s) each, median; --speedup {args.speedup:g}; load average "
          f"{os.getloadavg()[0]:.1f} at start")
    print(HEADER, flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-backends-") as tmp:
        for name in names:
            base_wall: float | None = None
            for backend in backends:
                runs = []
                for i in range(args.runs):
                    out = Path(tmp) / f"{name}-{backend}-{i}"
                    try:
                        runs.append(fly(SCENARIOS / f"{name}.toml", backend, args.speedup, out))
                    except (RuntimeError, subprocess.TimeoutExpired) as exc:
                        notes.append(str(exc))
                if not runs:
                    continue
                if backend == "fast":
                    base_wall = _median(runs, "wall_duration_s")
                print(row(name, backend, runs, base_wall), flush=True)
    print(f"load average {os.getloadavg()[0]:.1f} at end")
    for note in notes:
        print(f"note: {note}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
