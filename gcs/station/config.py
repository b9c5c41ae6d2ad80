"""The numbers the mission rules run on, built from a scenario (or from the API's settings)."""

from __future__ import annotations

import functools
import itertools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.errors import ScenarioError
from gcs.geo import EnuPoint
from gcs.planner.fuel import DragPolarFuelModel, FuelModel
from gcs.scenario import Scenario
from gcs.station.state import Geofence
from gcs.vehicles.base import VehicleKind


@dataclass(frozen=True)
class MissionConfig:
    uav_ids: tuple[str, ...]
    rover_ids: tuple[str, ...]
    uav_kind: VehicleKind
    turn_radius_m: float  # R
    camera_radius_m: float  # r
    cruise_speed_m_s: float  # v on the protection references
    dash_speed_m_s: float  # Va to and from threats
    escort_altitude_m: float
    altitude_layer_m: float
    fuel_capacity_kg: float
    fuel_reserve_frac: float
    convoy_speed_m_s: float  # Vg
    route: tuple[EnuPoint, ...]
    geofence: Geofence
    home_alt_amsl_m: float = 0.0
    uav_mass_kg: float = 1.5
    fuel_model: FuelModel = field(default_factory=DragPolarFuelModel)
    detection_range_m: float = 300.0  # D
    max_threats_ahead: int = 8  # M
    inspection_radius_m: float = 10.0
    inspection_time_s: float = 10.0
    keep_out_radius_m: float = 40.0
    detour_margin_m: float = 5.0  # the detour keeps this much further out than keep-out
    dispatch_safety_margin_s: float = 5.0
    policy: str = "P"  # "P": the chapter's P when certified, else P1; "P1": always P1
    # issue 6: "chapter" (P/P1 above) or a baseline of gcs.planner.baselines
    dispatch_policy: str = "chapter"
    start_convoy_when_formed: bool = True
    formation_tolerance_m: float = 5.0
    link_timeout_s: float = 3.0  # MAVSDK's own heartbeat timeout is 3 s
    min_escorts_remaining: int = 1  # never dispatch the last escort
    arrival_tolerance_m: float = 3.0
    guidance_rate_hz: float = 10.0
    plane_return: str = "land"  # planes sent home: "land" (a landing sequence) or "loiter" (RTL)

    def layer_altitude_m(self, index: int) -> float:
        return self.escort_altitude_m + self.altitude_layer_m * index

    def fuel_rate_kg_s(self, speed_m_s: float, altitude_m: float) -> float:
        return float(self.fuel_rates_kg_s(np.array([speed_m_s]), np.array([altitude_m]))[0])

    def fuel_rates_kg_s(self, speeds_m_s: np.ndarray, altitudes_m: np.ndarray) -> np.ndarray:
        """Q(v) at each UAV speed (one vectorised call); speeds below the model's minimum-power
        speed (hover, slow flight) are charged at it, since a drag polar blows up toward zero
        speed.  Altitudes are above home."""
        alt = self.home_alt_amsl_m + np.maximum(altitudes_m, 0.0)
        model: Any = self.fuel_model  # frozen dataclasses: hashable for the cache
        if isinstance(model, DragPolarFuelModel) and np.ndim(speeds_m_s) == 1:
            # the same numbers without NumPy's per-call cost (one call per tick, few UAVs)
            alts = alt.tolist()
            floors = [_min_power_speed(model, self.uav_mass_kg, round(a)) for a in alts]
            speeds = np.maximum(speeds_m_s, floors).tolist()
            return np.array(model.rates_kg_s(speeds, self.uav_mass_kg, alts), dtype=np.float64)
        floor = np.array([_min_power_speed(model, self.uav_mass_kg, round(a)) for a in alt])
        rates = self.fuel_model.rate(np.maximum(speeds_m_s, floor), self.uav_mass_kg, alt)
        return np.asarray(rates, dtype=np.float64).reshape(-1)


@functools.lru_cache(maxsize=4096)
def _min_power_speed(model: Any, mass_kg: float, alt_m: float) -> float:
    """Per metre of altitude (cached): the speed of least power of the model."""
    fn = getattr(model, "minimum_power_speed_m_s", None)
    return float(fn(mass_kg, alt_m)) if fn is not None else 0.5


def config_from_scenario(s: Scenario) -> MissionConfig:
    fleet = s.fleet
    try:
        fuel_model = DragPolarFuelModel(**fleet.fuel.params)
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"fleet.fuel.params: {exc}") from exc
    route = s.route_points()
    if len(route) >= 2 and any(
        math.hypot(a.x_m - b.x_m, a.y_m - b.y_m) < 1e-6 for a, b in itertools.pairwise(route)
    ):
        raise ScenarioError("convoy.route repeats a waypoint twice in a row")
    return MissionConfig(
        uav_ids=tuple(s.uav_ids()),
        rover_ids=tuple(s.rover_ids()),
        uav_kind=VehicleKind(fleet.uav_kind),
        turn_radius_m=fleet.turn_radius_m,
        camera_radius_m=fleet.camera_radius_m,
        cruise_speed_m_s=fleet.cruise_speed_m_s,
        dash_speed_m_s=fleet.dash_speed_m_s,
        escort_altitude_m=fleet.escort_altitude_m,
        altitude_layer_m=fleet.altitude_layer_m,
        fuel_capacity_kg=fleet.fuel_capacity,
        fuel_reserve_frac=fleet.fuel_reserve_frac,
        convoy_speed_m_s=s.convoy.speed_m_s,
        route=route,
        geofence=s.geofence_local(),
        home_alt_amsl_m=s.home.alt_m,
        uav_mass_kg=fleet.uav_mass_kg,
        fuel_model=fuel_model,
        detection_range_m=s.dispatch.detection_range_m,
        inspection_radius_m=s.dispatch.inspection_radius_m,
        inspection_time_s=s.dispatch.inspection_time_s,
        keep_out_radius_m=s.dispatch.keep_out_radius_m,
        policy=s.dispatch.policy,
        dispatch_policy=s.dispatch.dispatch_policy,
        start_convoy_when_formed=s.convoy.start == "when-formed",
        formation_tolerance_m=s.protection.formation_tolerance_m,
        plane_return=fleet.plane_return,
    )
