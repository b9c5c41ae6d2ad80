"""How long one ``sitl.physics.step()`` takes per vehicle type, and how many vehicles that
allows at 50 Hz on one core.  ``python3 -m bench.bench_physics [--steps N] [--runs R]``.

Each vehicle type runs a representative manoeuvre (copter: position+velocity tracking of a
moving point; plane: loiter; rover: GoTo legs).  The baseline, measured in the same run, is a
trivial kinematic integrator that builds the same frozen ``State`` (x += v dt), so the ratio
says what the vehicle models cost on top of the unavoidable object churn.
"""

from __future__ import annotations

import argparse
import functools
import math
import statistics
import sys
import time
from collections.abc import Callable

from sitl.physics import (
    CopterParams,
    GoTo,
    Loiter,
    PlaneParams,
    PosVelTarget,
    RoverParams,
    State,
    step,
)

PHYSICS_RATE_HZ = 50.0
DT_S = 1.0 / PHYSICS_RATE_HZ


def _baseline(steps: int) -> None:
    s = State(0.0, 0.0, 10.0, 3.0, 4.0, 0.0, 0.0, on_ground=False)
    for _ in range(steps):
        s = State(s.x_m + s.ve_m_s * DT_S, s.y_m + s.vn_m_s * DT_S, s.alt_m + s.vu_m_s * DT_S,
                  s.ve_m_s, s.vn_m_s, s.vu_m_s, s.heading_rad, s.roll_rad, s.pitch_rad,
                  s.airspeed_m_s, s.on_ground, s.energy_used_j + 1.0 * DT_S)


def _copter(steps: int) -> None:
    p = CopterParams()
    s = State(-10.0, 15.0, 25.0, 0.0, 0.0, 0.0, 0.0, on_ground=False)
    for target in _circle_setpoints(steps):  # a new setpoint every step, as offboard sends
        s = step(p, s, target, DT_S)


@functools.cache
def _circle_setpoints(steps: int) -> tuple[PosVelTarget, ...]:
    """A point moving at 5 m/s on a 40 m circle, built once (outside the timing)."""
    omega = 5.0 / 40.0
    out = []
    for i in range(steps):
        a = omega * i * DT_S
        out.append(PosVelTarget(40.0 * math.cos(a), 40.0 * math.sin(a), 30.0,
                                -5.0 * math.sin(a), 5.0 * math.cos(a), 0.0))
    return tuple(out)


def _plane(steps: int) -> None:
    p = PlaneParams()
    s = State(0.0, 0.0, 100.0, 16.0, 0.0, 0.0, 0.0, airspeed_m_s=16.0, on_ground=False)
    target = Loiter(300.0, 200.0, 120.0, 80.0, True)
    for _ in range(steps):
        s = step(p, s, target, DT_S)


def _rover(steps: int) -> None:
    p = RoverParams()
    s = State(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    legs = (GoTo(60.0, 0.0, 0.0), GoTo(60.0, 60.0, 0.0), GoTo(0.0, 60.0, 0.0), GoTo(0.0, 0.0, 0.0))
    per_leg = max(1, steps // len(legs))
    for leg in legs:
        for _ in range(per_leg):
            s = step(p, s, leg, DT_S)


def _median_us_per_step(fn: Callable[[int], None], steps: int, runs: int) -> float:
    fn(steps)  # warm up (and build any cached inputs)
    samples = []
    for _ in range(runs):
        start = time.perf_counter()
        fn(steps)
        samples.append((time.perf_counter() - start) / steps * 1e6)
    return statistics.median(samples)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=20000, help="steps per run")
    parser.add_argument("--runs", type=int, default=7, help="runs per case (median reported)")
    args = parser.parse_args(argv)
    cases: list[tuple[str, Callable[[int], None]]] = [
        ("baseline (kinematic x += v dt, same State)", _baseline),
        ("copter (pos+vel target on a moving point)", _copter),
        ("plane (vector-field loiter)", _plane),
        ("rover (GoTo legs of a square)", _rover),
    ]
    print(f"sitl.physics.step(): median of {args.runs} runs x {args.steps} steps, dt {DT_S} s")
    print(f"{'case':46s} {'us/step':>8s} {'x base':>7s} {'vehicles @50Hz/core':>20s}")
    base_us = 0.0
    for name, fn in cases:
        us = _median_us_per_step(fn, args.steps, args.runs)
        if not base_us:
            base_us = us
        vehicles = 1e6 / (us * PHYSICS_RATE_HZ)
        print(f"{name:46s} {us:8.2f} {us / base_us:7.2f} {vehicles:20.0f}")
    print("(physics only: MAVLink encoding, sockets and streams cost more per vehicle)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
