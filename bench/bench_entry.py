"""Optimal entry (Problem 2.1) for many random entry states: vectorised vs a per-state loop.

``python3 -m bench.bench_entry [--states N] [--loop-states M] [--runs K]``

Draws N random entry states on the convoy circle (uniform position angle and heading, r = 50 m,
R = 100 m, v = 20 m/s; about half are infeasible, which costs the same), plans them all with
:func:`gcs.planner.entry.optimal_entry_batch`, and as the baseline plans M of them one at a time
with :func:`gcs.planner.entry.optimal_entry` in a Python loop.  Prints the median over K runs of
states per second for each, and their ratio; checks that both give the same answers.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from gcs.planner.entry import optimal_entry, optimal_entry_batch

CAMERA_RADIUS_M = 50.0
TURN_RADIUS_M = 100.0
SPEED_M_S = 20.0


def _states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    psi = rng.uniform(-np.pi, np.pi, n)
    heading = rng.uniform(-np.pi, np.pi, n)
    return CAMERA_RADIUS_M * np.cos(psi), CAMERA_RADIUS_M * np.sin(psi), heading


def _vectorised(x: np.ndarray, y: np.ndarray, h: np.ndarray) -> float:
    start = time.perf_counter()
    optimal_entry_batch(x, y, h, camera_radius_m=CAMERA_RADIUS_M, turn_radius_m=TURN_RADIUS_M,
                        speed_m_s=SPEED_M_S)
    return x.size / (time.perf_counter() - start)


def _loop(x: np.ndarray, y: np.ndarray, h: np.ndarray) -> float:
    xs, ys, hs = x.tolist(), y.tolist(), h.tolist()
    start = time.perf_counter()
    for xi, yi, hi in zip(xs, ys, hs, strict=True):
        optimal_entry(xi, yi, hi, camera_radius_m=CAMERA_RADIUS_M, turn_radius_m=TURN_RADIUS_M,
                      speed_m_s=SPEED_M_S)
    return len(xs) / (time.perf_counter() - start)


def _check_same(x: np.ndarray, y: np.ndarray, h: np.ndarray) -> None:
    batch = optimal_entry_batch(x, y, h, camera_radius_m=CAMERA_RADIUS_M,
                                turn_radius_m=TURN_RADIUS_M, speed_m_s=SPEED_M_S)
    for i in range(x.size):
        single = optimal_entry(float(x[i]), float(y[i]), float(h[i]),
                               camera_radius_m=CAMERA_RADIUS_M, turn_radius_m=TURN_RADIUS_M,
                               speed_m_s=SPEED_M_S)
        if single != batch.plan(i):
            raise SystemExit(f"vectorised and per-state plans differ at state {i}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python3 -m bench.bench_entry", description=__doc__)
    parser.add_argument("--states", type=int, default=100_000)
    parser.add_argument("--loop-states", type=int, default=2_000)
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args(argv)
    x, y, h = _states(args.states, seed=0)
    m = min(args.loop_states, args.states)
    _check_same(x[:200], y[:200], h[:200])
    _vectorised(x[:1000], y[:1000], h[:1000])  # warm-up
    vector_rates = [_vectorised(x, y, h) for _ in range(args.runs)]
    loop_rates = [_loop(x[:m], y[:m], h[:m]) for _ in range(args.runs)]
    vector = statistics.median(vector_rates)
    loop = statistics.median(loop_rates)
    print(f"optimal entry, r={CAMERA_RADIUS_M:g} m, R={TURN_RADIUS_M:g} m, v={SPEED_M_S:g} m/s; "
          f"median of {args.runs} runs")
    print(f"  vectorised optimal_entry_batch, {args.states} states: {vector:,.0f} states/s "
          f"({args.states / vector * 1e3:.1f} ms per batch)")
    print(f"  per-state optimal_entry loop, {m} states (rate scales linearly): "
          f"{loop:,.0f} states/s ({1e6 / loop:.1f} us per state)")
    print(f"  ratio vectorised / loop: {vector / loop:,.0f}x; target >= 1,000,000 states/s: "
          f"{'met' if vector >= 1e6 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
