"""``gcs plan static|entry|moving``: the chapter's protection geometry as JSON on stdout.

* ``static``  - Section 2.2 for a stationary convoy (:func:`gcs.planner.static.static_protection`).
* ``entry``   - Problem 2.1 for one entry state (:func:`gcs.planner.entry.optimal_entry`).
* ``moving``  - Section 2.3 for a moving convoy (:func:`gcs.planner.moving.moving_protection`).

Bad numbers (non-finite, non-positive radii or speeds, r >= R where the formula needs r < R, an
entry point off the convoy circle) end with one line on stderr and exit code 2: the planner's
``ValueError`` and this module's :class:`gcs.errors.InputError` are turned into that by
:func:`gcs.cli.main`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from gcs.errors import InputError
from gcs.planner.entry import optimal_entry
from gcs.planner.moving import moving_protection
from gcs.planner.static import static_protection


def _positive(value: float, flag: str) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise InputError(f"{flag} must be a finite number greater than 0, got {value:g}.")
    return value


def _finite(value: float, flag: str) -> float:
    if not math.isfinite(value):
        raise InputError(f"{flag} must be a finite number, got {value:g}.")
    return value


def _print(payload: dict[str, Any]) -> int:
    sys.stdout.write(json.dumps(payload, indent=2, allow_nan=False) + "\n")
    return 0


def _add_uav_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--camera-radius", type=float, required=True, metavar="r",
                        help="radius r (m) of the ground disk the camera sees")
    parser.add_argument("--turn-radius", type=float, required=True, metavar="R",
                        help="minimum turn radius R (m) of the UAV")
    parser.add_argument("--speed", type=float, default=1.0, metavar="v",
                        help="UAV speed v (m/s, default 1.0)")


def run_static(args: argparse.Namespace) -> int:
    r = _positive(args.camera_radius, "--camera-radius")
    big_r = _positive(args.turn_radius, "--turn-radius")
    v = _positive(args.speed, "--speed")
    p = static_protection(r, big_r, v)
    return _print({
        "camera_radius_m": p.camera_radius_m,
        "turn_radius_m": p.turn_radius_m,
        "speed_m_s": p.speed_m_s,
        "min_uavs": p.min_uavs,
        "orbit_center_distance_m": p.orbit_center_distance_m,
        "time_inside_s": p.time_inside_s,
        "orbit_period_s": p.orbit_period_s,
        "coverage_ratio": p.coverage_ratio,
        "entry_spacing_s": p.orbit_period_s / p.min_uavs,
        "optimal_relative_heading_rad": p.optimal_relative_heading_rad,
    })


def run_entry(args: argparse.Namespace) -> int:
    r = _positive(args.camera_radius, "--camera-radius")
    big_r = _positive(args.turn_radius, "--turn-radius")
    v = _positive(args.speed, "--speed")
    x = _finite(args.x, "--x")
    y = _finite(args.y, "--y")
    heading = _finite(args.heading, "--heading")
    plan = optimal_entry(x, y, heading, camera_radius_m=r, turn_radius_m=big_r, speed_m_s=v)
    return _print({
        "feasible": plan.feasible,
        "sequence": plan.sequence,
        "switch_time_s": plan.switch_time_s,
        "time_inside_s": plan.time_inside_s,
    })


def run_moving(args: argparse.Namespace) -> int:
    r = _positive(args.camera_radius, "--camera-radius")
    big_r = _positive(args.turn_radius, "--turn-radius")
    v = _positive(args.speed, "--speed")
    vg = args.convoy_speed
    if not math.isfinite(vg) or vg <= 0.0:
        raise InputError(
            f"--convoy-speed must be a finite number greater than 0, got {vg:g}; "
            "for a stationary convoy use 'gcs plan static'."
        )
    p = moving_protection(r, big_r, v, convoy_speed_m_s=vg)
    if p.beta_rad == 0.0:
        mode = "on_top"
    else:
        mode = "single_weave" if p.gamma_star_rad is None else "team_weave"
    return _print({
        "camera_radius_m": p.camera_radius_m,
        "turn_radius_m": p.turn_radius_m,
        "speed_m_s": p.speed_m_s,
        "convoy_speed_m_s": p.convoy_speed_m_s,
        "critical_speed_m_s": p.critical_speed_m_s,
        "beta_rad": p.beta_rad,
        "gamma_star_rad": p.gamma_star_rad,
        "min_uavs": p.min_uavs,
        "mode": mode,
        "meeting_period_s": p.meeting_period_s,
        "time_in_view_per_meeting_s": p.time_in_view_per_meeting_s,
        "required_uav_speed_m_s": p.required_uav_speed_m_s,
    })


def register(subparsers: Any) -> None:
    """Add ``static``, ``entry`` and ``moving`` to ``gcs plan``."""
    static: argparse.ArgumentParser = subparsers.add_parser(
        "static",
        help="team size and optimal orbit for a stationary convoy (Section 2.2)",
        description="Optimal convoy protection orbit, coverage ratio and minimum team size for "
        "a stationary convoy (Definition 2.2, Theorem 2.2, Corollary 2.3). Needs r < R.",
    )
    _add_uav_arguments(static)
    static.set_defaults(handler=run_static)

    entry: argparse.ArgumentParser = subparsers.add_parser(
        "entry",
        help="optimal path inside the convoy circle from one entry state (Problem 2.1)",
        description="Optimal L/R/LR/RL path inside the convoy circle from an entry state on it "
        "(Problem 2.1, Theorem 2.1). Position relative to the convoy centroid, metres east/north; "
        "heading in radians counter-clockwise from east.",
    )
    _add_uav_arguments(entry)
    entry.add_argument("--x", type=float, required=True, help="entry east offset (m)")
    entry.add_argument("--y", type=float, required=True, help="entry north offset (m)")
    entry.add_argument("--heading", type=float, required=True, metavar="THETA",
                       help="entry heading (rad, counter-clockwise from east)")
    entry.set_defaults(handler=run_entry)

    moving: argparse.ArgumentParser = subparsers.add_parser(
        "moving",
        help="weaving strategy and team size for a moving convoy (Section 2.3)",
        description="Critical convoy speed, weave angle beta, gamma* and minimum team size for a "
        "convoy moving in a straight line (Lemma 2.4, Theorem 2.5, Corollary 2.6).",
    )
    _add_uav_arguments(moving)
    moving.add_argument("--convoy-speed", type=float, required=True, metavar="VG",
                        help="convoy speed V_G (m/s)")
    moving.set_defaults(handler=run_moving)
