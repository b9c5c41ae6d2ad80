"""Coverage against the theory (issue 6): the chapter's minimum team flown on the fast path.

    python3 -m bench.bench_coverage [--duration-s 300] [--ratios 0.3,0.5,0.667,0.8]

For each r/R (R = 30 m, copters at v = 6 m/s on the chapter's references) and convoy speeds
from 0 to above the critical speed V*_G (Theorem 2.5), one run of the station's fast path (the
same mission rules, guidance and vehicle dynamics as ``gcs run --backend fast``) with the
minimum team of Corollary 2.3 (stopped) or 2.6 (moving), no threats.  Coverage is measured as
``gcs run`` reports it (``coverage_fraction`` and ``longest_gap_s`` from the team's first
formation in the mission's mode to the end).  Next to it: the theoretical team, the per-UAV
share of time in view (Theorem 2.2's ``asin(r/R)/pi`` stopped; ``gamma*/beta`` per meeting
moving) and the team a *drifting orbit* would need (:mod:`gcs.evaluation.maneuvers`).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import math
import time
from typing import Any

from gcs.commands.run import all_events, check_flyable
from gcs.evaluation.maneuvers import drifting_orbit
from gcs.planner.moving import moving_protection
from gcs.planner.static import min_uavs_static, static_protection
from gcs.report import RunResult, summarize
from gcs.scenario import Scenario
from gcs.station.scenario_run import build_fast_station, start_escort

R_M = 30.0
V_M_S = 6.0


def coverage_scenario(ratio: float, convoy_speed_m_s: float, uavs: int,
                      duration_s: float) -> Scenario:
    length = max(convoy_speed_m_s * (duration_s + 60.0), 0.0) + 100.0
    route = [(15.0, 0.0)] if convoy_speed_m_s == 0.0 else [(15.0, 0.0), (15.0 + length, 0.0)]
    raw: dict[str, Any] = {
        "name": f"coverage-{ratio:g}-{convoy_speed_m_s:.2f}",
        "duration_s": duration_s + 60.0, "end_when_route_done": False,
        "home": {"lat_deg": -35.363261, "lon_deg": 149.165230, "alt_m": 584.0},
        "geofence": {"vertices": [(-300.0, -300.0), (length + 400.0, -300.0),
                                  (length + 400.0, 300.0), (-300.0, 300.0)],
                     "max_alt_m": 120.0},
        "fleet": {"uav_kind": "copter", "uav_count": uavs, "turn_radius_m": R_M,
                  "camera_radius_m": ratio * R_M, "cruise_speed_m_s": V_M_S,
                  "dash_speed_m_s": 9.0, "escort_altitude_m": 30.0, "altitude_layer_m": 5.0,
                  "fuel_capacity": 1.0},
        "convoy": {"rover_count": 1, "speed_m_s": max(convoy_speed_m_s, 0.1), "route": route},
        "protection": {"require_minimum_team": True},
    }
    return Scenario.model_validate(raw)


async def _fly(scenario: Scenario) -> dict[str, Any]:
    mode = check_flyable(scenario)
    run = build_fast_station(scenario, ":memory:")
    wall0 = time.monotonic()
    await start_escort(run.station)
    await run.station.run()
    result = RunResult(snapshot=run.station.snapshot(), recorder=run.recorder,
                       events=all_events(run.station), sim_duration_s=run.world.time_s,
                       wall_duration_s=time.monotonic() - wall0, mission_mode=mode,
                       backend="fast")
    run.station.store.close()
    return summarize(result)


def _theory(ratio: float, speed_ratio: float) -> tuple[int, float, str]:
    if speed_ratio == 0.0:
        return min_uavs_static(ratio, 1.0), static_protection(ratio, 1.0).coverage_ratio, "2.3"
    mp = moving_protection(ratio, 1.0, 1.0, convoy_speed_m_s=speed_ratio)
    share = 1.0 if mp.gamma_star_rad is None else mp.gamma_star_rad / mp.beta_rad
    return mp.min_uavs, share, "2.6"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration-s", type=float, default=300.0)
    ap.add_argument("--ratios", default="0.3,0.5,0.667,0.8")
    args = ap.parse_args(argv)
    logging.disable(logging.WARNING)
    ratios = [float(x) for x in args.ratios.split(",")]
    print(f"R = {R_M:g} m, v = {V_M_S:g} m/s (copters on the chapter's references), "
          f"{args.duration_s:g} s after formation, fast path; drifting-orbit team in the "
          "chapter's fixed-wing model")
    print("| r/R | V_G (m/s) | V_G / V*_G | team (Cor.) | per-UAV share in view (theory) | "
          "team x share | measured coverage | longest gap (s) | drifting-orbit team | wall s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    t0 = time.monotonic()
    for ratio in ratios:
        v_star = moving_protection(ratio, 1.0, 1.0, convoy_speed_m_s=0.5).critical_speed_m_s
        fracs = [0.0, 0.1, 0.25, 0.5, 0.75 * v_star, v_star * 1.0001, min(1.1 * v_star, 0.99)]
        for frac in fracs:
            n, share, cor = _theory(ratio, frac)
            sc = coverage_scenario(ratio, frac * V_M_S, n, args.duration_s)
            w0 = time.monotonic()
            summary = asyncio.run(_fly(sc))
            drift = drifting_orbit(ratio, frac, radii=6) if frac < 1.0 else None
            print(f"| {ratio:g} | {frac * V_M_S:.2f} | {frac / v_star:.2f} | {n} ({cor}) | "
                  f"{share:.4f} | {min(n * share, math.inf):.3f} | "
                  f"{summary['coverage_fraction']:.4f} | {summary['longest_gap_s']:.1f} | "
                  f"{drift.min_uavs if drift else '-'} | {time.monotonic() - w0:.1f} |",
                  flush=True)
    print(f"wall {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
