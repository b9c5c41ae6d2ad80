"""The input file of ``gcs plan assign`` (a pydantic model; documented in README.md).

Every object rejects unknown keys and non-finite numbers.  Positions are local east-north metres
(the project's frame), speeds m/s, times s, fuel kg.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

FiniteFloat = Annotated[float, Field(allow_inf_nan=False)]
PositiveFloat = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegativeFloat = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
PointM = tuple[FiniteFloat, FiniteFloat]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)


class DragPolarFuelInput(_Strict):
    """The default fuel model: fixed-wing drag polar x ISA density x brake SFC."""

    kind: Literal["drag_polar"] = "drag_polar"
    wing_area_m2: PositiveFloat = 0.8
    aspect_ratio: PositiveFloat = 10.0
    zero_lift_drag_coefficient: PositiveFloat = 0.03
    oswald_efficiency: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.8
    propulsive_efficiency: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)] = 0.6
    brake_specific_fuel_consumption_kg_per_kwh: PositiveFloat = 0.5


class ConstantFuelInput(_Strict):
    """The same fuel rate at every speed (then Q(Va) == Q(Vg) and P1 is used)."""

    kind: Literal["constant"]
    rate_kg_s: NonNegativeFloat


class ConvoyInput(_Strict):
    """Where the convoy is (``arc_m`` along the route, or a position projected onto it)."""

    speed_m_s: PositiveFloat
    arc_m: NonNegativeFloat | None = None
    position_m: PointM | None = None

    @model_validator(mode="after")
    def _one_location(self) -> ConvoyInput:
        if (self.arc_m is None) == (self.position_m is None):
            raise ValueError("give exactly one of arc_m and position_m")
        return self


class UavInput(_Strict):
    id: Annotated[str, Field(min_length=1)]
    position_m: PointM
    fuel_used_kg: NonNegativeFloat = 0.0
    state: Literal["escorting", "returning", "dispatched", "inspecting", "lost"] = "escorting"


class ThreatInput(_Strict):
    id: Annotated[str, Field(min_length=1)]
    position_m: PointM


class AssignInput(_Strict):
    """A situation at one event of the task allocation algorithm."""

    route_m: Annotated[list[PointM], Field(min_length=2)]
    convoy: ConvoyInput
    dispatch_speed_m_s: PositiveFloat
    design_weight_kg: PositiveFloat = 10.0
    design_altitude_m: Annotated[float, Field(ge=-500.0, le=11_000.0, allow_inf_nan=False)] = 100.0
    fuel_model: Annotated[DragPolarFuelInput | ConstantFuelInput, Field(discriminator="kind")] = (
        DragPolarFuelInput()
    )
    detection_range_m: PositiveFloat
    max_threats: Annotated[int, Field(ge=1)]
    inspection_time_s: NonNegativeFloat = 0.0
    safety_margin_s: NonNegativeFloat = 0.0
    corridor_half_width_m: PositiveFloat | None = None
    uavs: Annotated[list[UavInput], Field(min_length=1)]
    threats: list[ThreatInput] = []

    @model_validator(mode="after")
    def _unique_ids(self) -> AssignInput:
        for label, ids in (
            ("UAV", [u.id for u in self.uavs]),
            ("threat", [t.id for t in self.threats]),
        ):
            if len(set(ids)) != len(ids):
                raise ValueError(f"{label} ids must be unique")
        if not self.dispatch_speed_m_s > self.convoy.speed_m_s:
            raise ValueError("dispatch_speed_m_s (Va) must exceed convoy.speed_m_s (Vg)")
        return self
