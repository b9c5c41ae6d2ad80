"""Random scenarios of the ``figure14.toml`` kind, reproducible from a seed.

The fleet, speeds and dispatch settings are figure 14's (copters, R = 30 m, r = 22 m, cruise
6 m/s, dash 9 m/s, convoy 4 m/s, D = 300 m); what is random is the route (a road heading east
with random bends), the threats' positions (beside the road, 25-90 m off it, on either side)
and their pop-up times (each appears 110-260 m before the convoy reaches it).  All threats are
non-persistent, as in figure 14; the fuel capacity is large so no UAV goes home on reserve.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gcs.planner.route import Route
from gcs.scenario import Scenario

FORMING_S = 33.0  # a margin for the take-off and join in the run's duration (start-escort)


def random_scenario(
    seed: int, uav_count: int, *, threats: int = 16, route_length_m: float = 2400.0,
    legs: int = 4, convoy_speed_m_s: float = 4.0,
) -> Scenario:
    """A figure-14-like scenario; the same ``(seed, uav_count, ...)`` gives the same file."""
    if threats < 0 or legs < 1 or not route_length_m > 0:
        raise ValueError("threats must be >= 0, legs >= 1 and route_length_m > 0")
    rng = np.random.default_rng([seed, uav_count, threats])
    points = [(10.0, 0.0)]
    leg = route_length_m / legs
    for _ in range(legs):
        bend = float(rng.uniform(-0.45, 0.45))  # rad off east
        x, y = points[-1]
        points.append((x + leg * math.cos(bend), y + leg * math.sin(bend)))
    route = Route.from_waypoints(points)
    arcs = np.sort(rng.uniform(220.0, route.length_m - 60.0, threats))
    items: list[dict[str, Any]] = []
    for s in arcs.tolist():
        p = route.point_at(s)
        h = float(route.heading_at(s))
        off = float(rng.uniform(25.0, 90.0)) * (1.0 if rng.random() < 0.5 else -1.0)
        x, y = float(p[0]) - off * math.sin(h), float(p[1]) + off * math.cos(h)
        ahead = float(rng.uniform(110.0, 260.0))
        appear = max(0.0, (s - ahead - 10.0) / convoy_speed_m_s)  # on the convoy's clock
        items.append({"position": (round(x, 1), round(y, 1)), "appear_s": round(appear, 1),
                      "persistent": False})
    xs = [p[0] for p in points] + [t["position"][0] for t in items]
    ys = [p[1] for p in points] + [t["position"][1] for t in items]
    lo_x, hi_x, lo_y, hi_y = min(xs) - 300, max(xs) + 300, min(ys) - 300, max(ys) + 300
    duration = FORMING_S + route.length_m / convoy_speed_m_s + 150.0
    raw: dict[str, Any] = {
        "name": f"random-{seed}-{uav_count}uav",
        "description": f"figure-14-like random scenario, seed {seed}, {uav_count} UAVs",
        "duration_s": round(duration, 1),
        "home": {"lat_deg": -35.363261, "lon_deg": 149.165230, "alt_m": 584.0},
        "geofence": {"vertices": [(lo_x, lo_y), (hi_x, lo_y), (hi_x, hi_y), (lo_x, hi_y)],
                     "max_alt_m": 100.0},
        "fleet": {"uav_kind": "copter", "uav_count": uav_count, "turn_radius_m": 30.0,
                  "camera_radius_m": 22.0, "cruise_speed_m_s": 6.0, "dash_speed_m_s": 9.0,
                  "escort_altitude_m": 30.0, "altitude_layer_m": 5.0, "fuel_capacity": 1.0},
        "convoy": {"rover_count": 1, "speed_m_s": convoy_speed_m_s,
                   "route": [(round(x, 1), round(y, 1)) for x, y in points]},
        "dispatch": {"detection_range_m": 300.0, "inspection_radius_m": 8.0,
                     "inspection_time_s": 5.0, "keep_out_radius_m": 30.0},
        "threats": sorted(items, key=lambda t: t["appear_s"]),
    }
    return Scenario.model_validate(raw)


def with_policy(scenario: Scenario, policy: str) -> Scenario:
    """The scenario with ``dispatch.dispatch_policy`` set (validated)."""
    raw = scenario.model_dump()
    raw["dispatch"]["dispatch_policy"] = policy
    return Scenario.model_validate(raw)


def to_toml(scenario: Scenario) -> str:
    """The scenario as a TOML file ``gcs run`` accepts (for the flown agreement runs)."""
    out: list[str] = []
    _toml_table(scenario.model_dump(mode="json"), "", out)
    return "\n".join(out) + "\n"


def _toml_table(table: dict[str, Any], name: str, out: list[str]) -> None:
    if name:
        out.append(f"\n[{name}]")
    subs = {k: v for k, v in table.items() if isinstance(v, dict)}
    arrays = {k: v for k, v in table.items()
              if isinstance(v, list) and v and all(isinstance(x, dict) for x in v)}
    for k, v in table.items():
        if k not in subs and k not in arrays:
            out.append(f"{k} = {_toml_value(v)}")
    for k, v in subs.items():
        _toml_table(v, f"{name}.{k}" if name else k, out)
    for k, items in arrays.items():
        for item in items:
            out.append(f"\n[[{name + '.' if name else ''}{k}]]")
            out += [f"{kk} = {_toml_value(vv)}" for kk, vv in item.items()]


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")
