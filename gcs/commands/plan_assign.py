"""``gcs plan assign --input FILE.json``: one dispatch decision (Section 3) as JSON on stdout.

The file's schema is :class:`gcs.commands.assign_schema.AssignInput` (see README.md).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from gcs.commands.assign_schema import AssignInput, ConstantFuelInput
from gcs.errors import InputError
from gcs.planner.dispatch import DispatchDecision, Team, UavRole, decide_dispatch
from gcs.planner.fuel import ConstantRateFuelModel, DragPolarFuelModel, FuelModel
from gcs.planner.route import Route


def register(subparsers: Any) -> None:
    """Add ``assign`` to ``gcs plan``."""
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "assign",
        help="choose the UAV that inspects the closest threat (policies P and P1)",
        description="Choose which UAV inspects the closest threat ahead of the convoy (the "
        "chapter's policies P, eq. 27, and P1, eq. 24); prints JSON on stdout.",
    )
    parser.add_argument("--input", required=True, type=Path, help="situation file (JSON)")
    parser.set_defaults(handler=run)


def load_situation(path: Path) -> AssignInput:
    """Read and validate a situation file; every problem becomes one-line :class:`InputError`."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}.") from exc
    try:
        return AssignInput.model_validate_json(text)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(part) for part in first["loc"]) or "file"
        more = f" (and {exc.error_count() - 1} more)" if exc.error_count() > 1 else ""
        raise InputError(f"{path}: {where}: {first['msg']}{more}.") from exc


def _fuel_model(situation: AssignInput) -> FuelModel:
    spec = situation.fuel_model
    if isinstance(spec, ConstantFuelInput):
        return ConstantRateFuelModel(spec.rate_kg_s)
    return DragPolarFuelModel(**spec.model_dump(exclude={"kind"}))


def _number(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def decide(situation: AssignInput) -> dict[str, Any]:
    """Run the planner on a validated situation and shape the JSON answer."""
    route = Route.from_waypoints(situation.route_m)
    convoy = situation.convoy
    if convoy.position_m is not None:
        arc = float(route.project([convoy.position_m])[0][0])
    else:
        assert convoy.arc_m is not None
        if convoy.arc_m > route.length_m:
            raise InputError(
                f"convoy.arc_m {convoy.arc_m} m lies beyond the route's end at "
                f"{route.length_m:.1f} m."
            )
        arc = convoy.arc_m
    roles = [UavRole[u.state.upper()] for u in situation.uavs]
    team = Team.from_arrays(
        [u.position_m for u in situation.uavs], [u.fuel_used_kg for u in situation.uavs], roles
    )
    threats = np.array([t.position_m for t in situation.threats], dtype=float).reshape(-1, 2)
    decision = decide_dispatch(
        route,
        arc,
        convoy.speed_m_s,
        situation.dispatch_speed_m_s,
        team,
        threats,
        _fuel_model(situation),
        weight_kg=situation.design_weight_kg,
        altitude_m=situation.design_altitude_m,
        detection_range_m=situation.detection_range_m,
        max_threats=situation.max_threats,
        inspection_time_s=situation.inspection_time_s,
        safety_margin_s=situation.safety_margin_s,
        corridor_half_width_m=situation.corridor_half_width_m or math.inf,
    )
    return _shape(situation, arc, decision)


def _shape(situation: AssignInput, arc: float, d: DispatchDecision) -> dict[str, Any]:
    uav_ids = [u.id for u in situation.uavs]
    threat_ids = [t.id for t in situation.threats]

    def uav(i: int | None) -> str | None:
        return None if i is None else uav_ids[i]

    uavs = []
    for i, u in enumerate(situation.uavs):
        free = u.state in ("escorting", "returning")
        uavs.append(
            {
                "id": u.id,
                "state": u.state,
                "assignable": free,
                "in_time": bool(free and d.threat is not None and math.isfinite(d.p_costs_kg[i])),
                "round_trip_time_s": _number(d.round_trip_times_s[i]),
                "rejoin_time_s": _number(d.rejoin_times_s[i]),
                "p_cost_kg": _number(d.p_costs_kg[i]),
                "p1_cost_kg": _number(d.p1_costs_kg[i]),
            }
        )
    threat = None
    if d.threat is not None:
        threat = {
            "id": threat_ids[d.threat.index],
            "position_m": [d.threat.x_m, d.threat.y_m],
            "arc_m": d.threat.arc_m,
            "ahead_m": d.threat.ahead_m,
        }
    return {
        "convoy_arc_m": arc,
        "threat": threat,
        "uav_by_p": uav(d.uav_by_p),
        "uav_by_p1": uav(d.uav_by_p1),
        "authoritative_policy": d.authoritative_policy,
        "chosen_uav": uav(d.chosen_uav),
        "fuel_condition_holds": d.fuel_condition_holds,
        "q_dispatch_kg_s": d.q_dispatch_kg_s,
        "q_escort_kg_s": d.q_escort_kg_s,
        "threats_considered": [threat_ids[i] for i in d.threats_considered.indices.tolist()],
        "cannot_be_inspected_in_time": [
            {
                "id": threat_ids[u.threat.index],
                "convoy_arrival_s": u.convoy_arrival_s,
                "earliest_inspected_s": _number(u.earliest_inspected_s),
            }
            for u in d.uninspectable
        ],
        "uavs": uavs,
    }


def run(args: argparse.Namespace) -> int:
    situation = load_situation(args.input)
    try:
        answer = decide(situation)
    except ValueError as exc:
        raise InputError(f"{args.input}: {exc}") from exc
    json.dump(answer, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0
