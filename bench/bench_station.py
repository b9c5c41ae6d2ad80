"""Station benchmarks (issue 4): ``python3 -m bench.bench_station [--runs 3] [--skip-flown]``.

1. ``figure14.toml`` on the fast path (in-process vehicles, simulated clock): median over runs
   of the simulated seconds per wall second; the baseline is real time (1 s per s), so the
   ratio printed is the speed-up.
2. ``figure14.toml`` flown through MAVSDK against the built-in simulator at ``--speedup``
   (default 15): wall time and the speed-up reached end to end (target >= 10x).
3. One station holding 50 simulated copters in protection (built-in simulator, real time):
   setpoints per second per UAV, p99 jitter of the 10 Hz control loop (|tick interval - 0.1 s|),
   and the CPU of the station process (MAVSDK threads included) over the measurement window
   (targets: jitter under 20 ms with under one core).  The baseline for the jitter is the same
   loop with no vehicles, measured in the same run.
"""

from __future__ import annotations

import argparse
import asyncio
import itertools
import resource
import statistics
import tempfile
import time
from pathlib import Path

from gcs.commands.run import check_flyable, run_fast
from gcs.scenario import load_scenario, parse_scenario
from gcs.station.clock import VehicleClock
from gcs.station.mission import Mission

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

FIFTY = """
name = "fifty"
duration_s = 1000.0
end_when_route_done = false
[home]
lat_deg = -35.363261
lon_deg = 149.165230
alt_m = 584.0
[geofence]
vertices = [[-300.0, -300.0], [600.0, -300.0], [600.0, 300.0], [-300.0, 300.0]]
max_alt_m = 120.0
[fleet]
uav_count = 50
turn_radius_m = 30.0
camera_radius_m = 22.0
cruise_speed_m_s = 6.0
dash_speed_m_s = 9.0
escort_altitude_m = 10.0
altitude_layer_m = 1.0
[convoy]
speed_m_s = 3.0
route = [[250.0, 0.0]]
"""


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _p99(values: list[float]) -> float:
    return statistics.quantiles(values, n=100)[98] if len(values) >= 100 else max(values)


async def fast_figure14(runs: int) -> None:
    s = load_scenario(SCENARIOS / "figure14.toml")
    ratios = []
    for _ in range(runs):
        with tempfile.TemporaryDirectory() as tmp:
            summary = await run_fast(s, Path(tmp), Path(tmp) / "m.sqlite", check_flyable(s))
        ratios.append(summary["sim_duration_s"] / summary["wall_duration_s"])
    print(f"fast figure14: median {statistics.median(ratios):.0f} simulated s per wall s "
          f"over {runs} runs (baseline real time 1.0: ratio {statistics.median(ratios):.0f}x)")


async def flown_figure14(speedup: float) -> None:
    from gcs.station.flown import run_flown

    s = load_scenario(SCENARIOS / "figure14.toml")
    with tempfile.TemporaryDirectory() as tmp:
        summary = await run_flown(s, Path(tmp), Path(tmp) / "m.sqlite", check_flyable(s),
                                  speedup=speedup)
    print(f"flown figure14 at --speedup {speedup:g}: {summary['sim_duration_s']:.0f} s "
          f"simulated in {summary['wall_duration_s']:.1f} s wall -> "
          f"{summary['speedup_achieved']:.1f}x end to end; cleared "
          f"{summary['threats_cleared']}/16, fuel imbalance {summary['fuel_imbalance']:.3f}")


async def idle_loop_jitter(seconds: float) -> float:
    clock = VehicleClock(0.1, 1.0)
    stamps = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        await clock.next_tick()
        stamps.append(time.monotonic())
    return _p99([abs(b - a - 0.1) for a, b in itertools.pairwise(stamps)])


async def fifty_copters(measure_s: float) -> None:
    from gcs.station.flown import flown_station, simulator, wait_for_fleet
    from gcs.station.scenario_run import start_escort

    s = parse_scenario(FIFTY, "fifty")
    baseline = await idle_loop_jitter(5.0)
    stamps: list[float] = []
    window: dict[str, float] = {}

    def probe(m: Mission, now: float) -> None:
        if "start" in window:
            stamps.append(time.monotonic())

    with tempfile.TemporaryDirectory() as tmp:
        async with simulator(s, "builtin", 1.0) as sim, \
                flown_station(s, sim, Path(tmp) / "m.sqlite", 1.0) as run:
            station = run.station
            station.hooks.append(probe)
            await wait_for_fleet(station, timeout_s=120.0)
            await start_escort(station)

            def stop(m: Mission) -> bool:
                escorting = sum(u.role.value == "escorting" for u in m.uavs.values())
                if "start" not in window and escorting == 50:
                    window["start"] = time.monotonic()
                    window["cpu"] = _cpu_s()
                    window["sent"] = sum(station.setpoints_sent.values())
                return "start" in window and time.monotonic() - window["start"] >= measure_s

            station.stop_when = stop
            async with asyncio.timeout(240.0):
                await station.run()
            wall = time.monotonic() - window["start"]
            cpu = _cpu_s() - window["cpu"]
            sent = sum(station.setpoints_sent.values()) - window["sent"]
    jitter = [abs(b - a - 0.1) for a, b in itertools.pairwise(stamps)]
    print(f"50 copters in protection for {wall:.0f} s: {sent / wall / 50:.1f} setpoints/s per "
          f"UAV, control loop p99 jitter {1000 * _p99(jitter):.1f} ms (idle-loop baseline "
          f"{1000 * baseline:.1f} ms, ratio {_p99(jitter) / max(baseline, 1e-6):.1f}), station "
          f"CPU {cpu / wall:.2f} cores")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--speedup", type=float, default=15.0)
    parser.add_argument("--measure-s", type=float, default=30.0)
    parser.add_argument("--skip-flown", action="store_true")
    args = parser.parse_args()
    asyncio.run(fast_figure14(args.runs))
    if not args.skip_flown:
        asyncio.run(flown_figure14(args.speedup))
        asyncio.run(fifty_copters(args.measure_s))


if __name__ == "__main__":
    main()
