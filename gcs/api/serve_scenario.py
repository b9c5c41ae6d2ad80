"""What ``gcs serve`` flies: the settings' scenario file, or the default mission.

The default mission: the chapter's minimum team for the default R = 20 m and r = 15 m
(a stationary convoy needs N = ceil(pi / asin(r/R)) = 4 copters, Corollary 2.3; a moving one
below the critical speed needs 3, Corollary 2.6) plus one rover, at ArduPilot's SITL home,
driving an L-shaped road once the team has formed.  ``GCS_FLEET`` (``copter:4,rover:1``)
overrides the counts of either.
"""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError

from gcs.errors import ScenarioError
from gcs.scenario import Scenario, load_scenario
from gcs.settings import Settings
from sitl.spec import VehicleType, parse_vehicles

DEFAULT_SCENARIO: dict[str, Any] = {
    "name": "serve-default",
    "description": "Minimum team of 4 copters escorting one rover along an L-shaped road",
    "duration_s": 1.0e9,
    "end_when_route_done": False,
    "home": {"lat_deg": -35.363261, "lon_deg": 149.165230, "alt_m": 584.0},
    "geofence": {
        "vertices": [[-300.0, -300.0], [900.0, -300.0], [900.0, 700.0], [-300.0, 700.0]],
        "max_alt_m": 100.0,
    },
    "fleet": {
        "uav_kind": "copter",
        "uav_count": 4,
        "turn_radius_m": 20.0,
        "camera_radius_m": 15.0,
        "cruise_speed_m_s": 6.0,
        "dash_speed_m_s": 9.0,
        "escort_altitude_m": 30.0,
        "altitude_layer_m": 5.0,
        "fuel_capacity": 0.05,
    },
    "convoy": {
        "rover_count": 1,
        "speed_m_s": 2.5,
        "route": [[20.0, 0.0], [600.0, 0.0], [600.0, 450.0]],
    },
}


def serve_scenario(settings: Settings) -> Scenario:
    """The scenario file of the settings (or the default), with ``fleet`` applied."""
    base = load_scenario(settings.scenario) if settings.scenario else Scenario.model_validate(
        DEFAULT_SCENARIO)
    if not settings.fleet:
        return base
    try:
        specs = parse_vehicles(settings.fleet)
    except ValueError as exc:
        raise ScenarioError(f"setting fleet (GCS_FLEET): {exc}") from None
    kinds = {s.type for s in specs if s.type != VehicleType.ROVER}
    if len(kinds) > 1:
        raise ScenarioError("setting fleet (GCS_FLEET): one UAV type per fleet (copter or plane)")
    n_uav = sum(s.type != VehicleType.ROVER for s in specs)
    n_rover = len(specs) - n_uav
    if n_uav == 0 or n_rover == 0:
        raise ScenarioError(
            "setting fleet (GCS_FLEET): needs at least one UAV and one rover, e.g. copter:4,rover:1"
        )
    raw = base.model_dump(mode="json")
    raw["fleet"]["uav_count"] = n_uav
    raw["fleet"]["uav_kind"] = next(iter(kinds)).value
    raw["convoy"]["rover_count"] = n_rover
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        msg = str(exc.errors()[0]["msg"]).removeprefix("Value error, ")
        raise ScenarioError(f"setting fleet (GCS_FLEET): {msg}") from None
