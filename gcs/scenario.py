"""Scenario files: what a headless mission run (``gcs run``) flies.

A scenario is a TOML file validated by :class:`Scenario` (pydantic, unknown keys rejected).
Positions are local metres ``[east, north]`` of ``home`` (the mission origin); the README's
"Scenarios and gcs run" section documents every key.  :func:`load_scenario` raises
:class:`gcs.errors.ScenarioError` with one sentence naming the file, the key and the problem.
"""

from __future__ import annotations

import math
import tomllib
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from gcs.errors import ScenarioError
from gcs.geo import EnuPoint, GeoPoint, LocalFrame
from gcs.station.state import Geofence

Xy = tuple[float, float]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class HomeModel(_Model):
    lat_deg: float = Field(ge=-90, le=90, allow_inf_nan=False)
    lon_deg: float = Field(ge=-180, le=180, allow_inf_nan=False)
    alt_m: float = Field(default=584.0, allow_inf_nan=False)
    heading_deg: float = Field(default=0.0, allow_inf_nan=False)


class GeofenceModel(_Model):
    vertices: list[Xy] = Field(min_length=3)
    min_alt_m: NonNegative = 0.0
    max_alt_m: Positive = 120.0


class FuelModelConfig(_Model):
    """Parameters of the planner's drag-polar fuel model (see :mod:`gcs.planner.fuel`)."""

    model: Literal["drag-polar"] = "drag-polar"
    params: dict[str, float] = Field(default_factory=dict)


class FleetModel(_Model):
    uav_kind: Literal["copter", "plane"] = "copter"
    # planes, on a return home (the fuel reserve): ArduPlane's own landing sequence
    # (DO_LAND_START / NAV_LAND) or RTL's loiter over home
    plane_return: Literal["land", "loiter"] = "land"
    uav_count: int = Field(ge=1, le=60)
    turn_radius_m: Positive  # R: the radius the protection references are flown at
    camera_radius_m: Positive  # r: the camera disk's radius on the ground
    cruise_speed_m_s: Positive  # v: speed on the protection references
    dash_speed_m_s: Positive  # Va: speed to and from threats
    escort_altitude_m: Positive = 30.0  # the lowest escort layer (above home)
    altitude_layer_m: Positive = 5.0  # vertical spacing of the escorts' layers
    uav_mass_kg: Positive = 1.5  # gross weight w* of the fuel model
    fuel_capacity: Positive = 1.0  # kg of fuel (the fuel model's unit)
    fuel_reserve_frac: float = Field(default=0.1, ge=0, lt=1)
    fuel: FuelModelConfig = Field(default_factory=FuelModelConfig)

    @model_validator(mode="after")
    def _dash_faster(self) -> FleetModel:
        if self.dash_speed_m_s <= self.cruise_speed_m_s:
            raise ValueError("dash_speed_m_s (Va) must be greater than cruise_speed_m_s")
        return self


class ConvoyModel(_Model):
    rover_count: int = Field(default=1, ge=1, le=10)
    speed_m_s: Positive  # Vg: the convoy's cruise speed along its route
    route: list[Xy] = Field(min_length=1)  # one point: a stationary convoy at that point
    start: Literal["when-formed", "never"] = "when-formed"


class DispatchModel(_Model):
    detection_range_m: Positive = 300.0  # D: threats are seen this far ahead of the convoy
    inspection_radius_m: Positive = 10.0
    inspection_time_s: NonNegative = 10.0
    keep_out_radius_m: Positive = 40.0  # the re-planned route keeps this far from a threat
    policy: Literal["P", "P1"] = "P"
    # issue 6: the chapter's P/P1, or a baseline (gcs.planner.baselines) for comparison
    dispatch_policy: Literal["chapter", "nearest", "round-robin", "least-fuel"] = "chapter"


class ThreatModel(_Model):
    position: Xy
    # when it exists, on the scenario clock: seconds since the first team formed and the convoy
    # set off (gcs.station.scenario_run); it is seen once it also is within D ahead of the convoy
    appear_s: NonNegative = 0.0
    persistent: bool = False  # its true nature, revealed by an inspection


class FaultKind(StrEnum):
    LINK_LOSS = "link-loss"
    STALL = "stall"
    DENY_COMMANDS = "deny-commands"


class FaultModel(_Model):
    kind: FaultKind
    vehicle: str  # e.g. "uav-2"
    at_s: NonNegative  # on the scenario clock, as a threat's appear_s
    duration_s: Positive = 1.0e9


class ProtectionModel(_Model):
    require_minimum_team: bool = False  # fail before take-off if the team is below N
    formation_tolerance_m: Positive = 5.0


class Scenario(_Model):
    name: str = "scenario"
    description: str = ""
    duration_s: Positive = 600.0  # the run stops this long after start-escort at the latest
    end_when_route_done: bool = True  # stop once the convoy arrived and no threat is open
    home: HomeModel
    geofence: GeofenceModel
    fleet: FleetModel
    convoy: ConvoyModel
    dispatch: DispatchModel = Field(default_factory=DispatchModel)
    protection: ProtectionModel = Field(default_factory=ProtectionModel)
    threats: list[ThreatModel] = Field(default_factory=list)
    faults: list[FaultModel] = Field(default_factory=list)

    @field_validator("threats")
    @classmethod
    def _finite_threats(cls, threats: list[ThreatModel]) -> list[ThreatModel]:
        for i, t in enumerate(threats):
            if not all(math.isfinite(c) for c in t.position):
                raise ValueError(f"threat {i + 1} has a position that is not finite")
        return threats

    @model_validator(mode="after")
    def _inside_geofence(self) -> Scenario:
        fence = self.geofence_local()
        for i, p in enumerate(self.convoy.route):
            if not fence.contains(EnuPoint(*p)):
                raise ValueError(
                    f"convoy route waypoint {i + 1} {list(p)} is outside the geofence"
                )
        for i, t in enumerate(self.threats):
            if not fence.contains(EnuPoint(*t.position)):
                raise ValueError(f"threat {i + 1} {list(t.position)} is outside the geofence")
        top = self.fleet.escort_altitude_m + self.fleet.altitude_layer_m * (
            self.fleet.uav_count - 1
        )
        if top > self.geofence.max_alt_m:
            raise ValueError(
                f"{self.fleet.uav_count} escort layers reach {top:g} m, above the geofence's "
                f"max_alt_m {self.geofence.max_alt_m:g} m"
            )
        ids = set(self.uav_ids()) | set(self.rover_ids())
        for f in self.faults:
            if f.vehicle not in ids:
                raise ValueError(
                    f"fault for unknown vehicle {f.vehicle!r}: use one of {sorted(ids)}"
                )
        return self

    # ---- derived values ------------------------------------------------------------------

    def frame(self) -> LocalFrame:
        return LocalFrame(GeoPoint(self.home.lat_deg, self.home.lon_deg, self.home.alt_m))

    def geofence_local(self) -> Geofence:
        g = self.geofence
        return Geofence(tuple(EnuPoint(x, y) for x, y in g.vertices), g.min_alt_m, g.max_alt_m)

    def uav_ids(self) -> list[str]:
        return [f"uav-{i + 1}" for i in range(self.fleet.uav_count)]

    def rover_ids(self) -> list[str]:
        return [f"rover-{i + 1}" for i in range(self.convoy.rover_count)]

    def route_points(self) -> tuple[EnuPoint, ...]:
        return tuple(EnuPoint(x, y) for x, y in self.convoy.route)


def parse_scenario(text: str, source: str = "scenario") -> Scenario:
    """Parse and validate TOML text; ``ScenarioError`` with one sentence on any problem."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source} is not valid TOML: {exc}") from exc
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(_printable(p) for p in first["loc"]) or "(top level)"
        msg = str(first["msg"]).removeprefix("Value error, ")
        more = "" if exc.error_count() == 1 else f" (and {exc.error_count() - 1} more problems)"
        raise ScenarioError(f"{source}: {where}: {msg}{more}") from exc


def _printable(key: object) -> str:
    """A location part as it reads in one line: a key with control or other non-printable
    characters (a newline, say) is quoted with escapes, so the error stays one sentence."""
    text = str(key)
    return text if text.isprintable() else ascii(text)


def load_scenario(path: str | Path) -> Scenario:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {p}: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"scenario file {p} is not UTF-8 text (byte {exc.start}); save it as UTF-8"
        ) from exc
    return parse_scenario(text, source=str(p))
