"""Fuel consumption rate Q(v, w, h) of eq. 23 behind a small protocol.

``dfi/dt = Q(v, w, h)``: the rate depends on the UAV's air speed ``v`` (m/s), gross weight ``w``
(given as the gross *mass* in kg, ``weight_kg``; the force is ``weight_kg * g``) and altitude
``h`` (m above mean sea level).  Every model here returns the rate in **kg of fuel per second**
and accepts scalars or numpy arrays (broadcast together).

Two models:

* :class:`DragPolarFuelModel` (the default): a fixed-wing aircraft in steady level flight with a
  parabolic drag polar ``C_D = C_D0 + K C_L^2`` (``K = 1 / (pi e AR)``), ISA air density at
  altitude, required shaft power ``P = D v / eta_p`` and a brake specific fuel consumption, so
  ``Q = bsfc * P``.  The power curve has its minimum at the *minimum-power speed*
  ``v_mp = sqrt(2 W / (rho S)) * (K / (3 C_D0))**0.25`` (:meth:`minimum_power_speed_m_s`) and is
  strictly increasing above it.  Hence the condition of Lemma 3.1, ``Q(Va) > Q(Vg)``, holds for
  every ``Va > Vg >= v_mp``; it can fail when ``Vg < v_mp`` (the induced drag of slow flight can
  make loitering alongside a slow convoy costlier than the dash), and it always fails for equal
  speeds.  With the defaults (a 10 kg, 0.8 m^2 wing) ``v_mp`` is about 11.5 m/s at sea level
  and grows as ``1/sqrt(rho)`` with altitude (about 12.1 m/s at 1,000 m).  The model does not
  know about stall: flying below the stall speed is the caller's problem.
* :class:`ConstantRateFuelModel`: the same rate at every speed (for tests; note that with it
  ``Q(Va) == Q(Vg)``, so Lemma 3.1's strict condition never holds).

:func:`fuel_used_kg` integrates any model over a sampled speed profile (trapezoid rule).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
ArrayOrFloat = float | FloatArray

STANDARD_GRAVITY_M_S2 = 9.80665
_SEA_LEVEL_DENSITY_KG_M3 = 1.225
_SEA_LEVEL_TEMPERATURE_K = 288.15
_LAPSE_RATE_K_PER_M = 0.0065
_GAS_CONSTANT_J_KG_K = 287.05287
_TROPOPAUSE_M = 11_000.0
_LOWEST_ALTITUDE_M = -500.0


class FuelModel(Protocol):
    """Anything that gives the fuel rate Q(v, w, h) of eq. 23 in kg/s."""

    def rate(
        self, speed_m_s: ArrayOrFloat, weight_kg: ArrayOrFloat, altitude_m: ArrayOrFloat
    ) -> ArrayOrFloat:
        """Fuel consumption rate in kg/s (broadcast over array arguments)."""
        ...


def _as_array(name: str, value: ArrayOrFloat) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite.")
    return arr


def _scalar_or_array(arr: FloatArray) -> ArrayOrFloat:
    return float(arr) if arr.ndim == 0 else arr


def isa_air_density_kg_m3(altitude_m: ArrayOrFloat) -> ArrayOrFloat:
    """Air density of the ISA troposphere (-500 m to 11,000 m) at ``altitude_m``."""
    h = _as_array("altitude_m", altitude_m)
    if np.any(h < _LOWEST_ALTITUDE_M) or np.any(h > _TROPOPAUSE_M):
        raise ValueError("altitude_m must lie in the ISA troposphere, -500 m to 11,000 m.")
    temperature_ratio = 1.0 - _LAPSE_RATE_K_PER_M * h / _SEA_LEVEL_TEMPERATURE_K
    exponent = STANDARD_GRAVITY_M_S2 / (_GAS_CONSTANT_J_KG_K * _LAPSE_RATE_K_PER_M) - 1.0
    return _scalar_or_array(_SEA_LEVEL_DENSITY_KG_M3 * temperature_ratio**exponent)


@dataclass(frozen=True)
class DragPolarFuelModel:
    """Fixed-wing drag polar x ISA density x propulsive efficiency x brake SFC (see module doc).

    Defaults describe a small piston-engined UAV (10 kg class, 0.8 m^2 wing, AR 10).
    """

    wing_area_m2: float = 0.8
    aspect_ratio: float = 10.0
    zero_lift_drag_coefficient: float = 0.03
    oswald_efficiency: float = 0.8
    propulsive_efficiency: float = 0.6
    brake_specific_fuel_consumption_kg_per_kwh: float = 0.5

    def __post_init__(self) -> None:
        for name in (
            "wing_area_m2",
            "aspect_ratio",
            "zero_lift_drag_coefficient",
            "oswald_efficiency",
            "propulsive_efficiency",
            "brake_specific_fuel_consumption_kg_per_kwh",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a finite positive number, got {value!r}.")
        if self.oswald_efficiency > 1.0 or self.propulsive_efficiency > 1.0:
            raise ValueError("oswald_efficiency and propulsive_efficiency must not exceed 1.")

    @property
    def induced_drag_factor(self) -> float:
        """K = 1 / (pi e AR) of the drag polar C_D = C_D0 + K C_L^2."""
        return 1.0 / (math.pi * self.oswald_efficiency * self.aspect_ratio)

    def drag_n(
        self, speed_m_s: ArrayOrFloat, weight_kg: ArrayOrFloat, altitude_m: ArrayOrFloat
    ) -> ArrayOrFloat:
        """Drag in steady level flight (lift = weight), in newtons."""
        v = _as_array("speed_m_s", speed_m_s)
        m = _as_array("weight_kg", weight_kg)
        if np.any(v <= 0.0):
            raise ValueError("speed_m_s must be positive for a fixed-wing drag polar.")
        if np.any(m <= 0.0):
            raise ValueError("weight_kg must be positive.")
        rho = np.asarray(isa_air_density_kg_m3(altitude_m))
        dynamic_pressure_area = 0.5 * rho * v**2 * self.wing_area_m2
        weight_n = m * STANDARD_GRAVITY_M_S2
        parasite = dynamic_pressure_area * self.zero_lift_drag_coefficient
        induced = self.induced_drag_factor * weight_n**2 / dynamic_pressure_area
        return _scalar_or_array(np.asarray(parasite + induced, dtype=np.float64))

    def shaft_power_w(
        self, speed_m_s: ArrayOrFloat, weight_kg: ArrayOrFloat, altitude_m: ArrayOrFloat
    ) -> ArrayOrFloat:
        """Engine shaft power D v / eta_p in watts."""
        drag = np.asarray(self.drag_n(speed_m_s, weight_kg, altitude_m))
        power = drag * np.asarray(speed_m_s, dtype=np.float64) / self.propulsive_efficiency
        return _scalar_or_array(np.asarray(power, dtype=np.float64))

    def rate(
        self, speed_m_s: ArrayOrFloat, weight_kg: ArrayOrFloat, altitude_m: ArrayOrFloat
    ) -> ArrayOrFloat:
        """Fuel rate Q(v, w, h) = bsfc * shaft power, in kg/s."""
        power_w = np.asarray(self.shaft_power_w(speed_m_s, weight_kg, altitude_m))
        kg_per_joule = self.brake_specific_fuel_consumption_kg_per_kwh / 3.6e6
        return _scalar_or_array(np.asarray(kg_per_joule * power_w, dtype=np.float64))

    def rates_kg_s(self, speeds_m_s: Sequence[float], weight_kg: float,
                   altitudes_m: Sequence[float]) -> list[float]:
        """:meth:`rate` of each (speed, altitude) pair at one weight, as Python floats: the same
        operations in the same order (the density's power stays one NumPy call), so the same
        numbers to the bit, without NumPy's per-call cost on a handful of UAVs."""
        if len(speeds_m_s) != len(altitudes_m):
            raise ValueError("speeds_m_s and altitudes_m must have the same length.")
        for v in speeds_m_s:
            if not math.isfinite(v):
                raise ValueError("speed_m_s must be finite.")
            if v <= 0.0:
                raise ValueError("speed_m_s must be positive for a fixed-wing drag polar.")
        if not math.isfinite(weight_kg):
            raise ValueError("weight_kg must be finite.")
        if weight_kg <= 0.0:
            raise ValueError("weight_kg must be positive.")
        for h in altitudes_m:
            if not math.isfinite(h):
                raise ValueError("altitude_m must be finite.")
            if h < _LOWEST_ALTITUDE_M or h > _TROPOPAUSE_M:
                raise ValueError("altitude_m must lie in the ISA troposphere, -500 m to 11,000 m.")
        ratios = np.array([1.0 - _LAPSE_RATE_K_PER_M * h / _SEA_LEVEL_TEMPERATURE_K
                           for h in altitudes_m], dtype=np.float64)
        exponent = STANDARD_GRAVITY_M_S2 / (_GAS_CONSTANT_J_KG_K * _LAPSE_RATE_K_PER_M) - 1.0
        powers: list[float] = (ratios**exponent).tolist()
        weight_n = weight_kg * STANDARD_GRAVITY_M_S2
        induced_num = self.induced_drag_factor * (weight_n * weight_n)
        kg_per_joule = self.brake_specific_fuel_consumption_kg_per_kwh / 3.6e6
        out: list[float] = []
        for v, pw in zip(speeds_m_s, powers, strict=True):
            rho = _SEA_LEVEL_DENSITY_KG_M3 * pw
            dynamic_pressure_area = 0.5 * rho * (v * v) * self.wing_area_m2
            drag = (dynamic_pressure_area * self.zero_lift_drag_coefficient
                    + induced_num / dynamic_pressure_area)
            out.append(kg_per_joule * (drag * v / self.propulsive_efficiency))
        return out

    def minimum_power_speed_m_s(self, weight_kg: float, altitude_m: float) -> float:
        """Speed of least power (and least fuel rate); Q is strictly increasing above it."""
        if not (math.isfinite(weight_kg) and weight_kg > 0.0):
            raise ValueError("weight_kg must be a finite positive number.")
        rho = float(isa_air_density_kg_m3(altitude_m))
        weight_n = weight_kg * STANDARD_GRAVITY_M_S2
        scale = math.sqrt(2.0 * weight_n / (rho * self.wing_area_m2))
        ratio = self.induced_drag_factor / (3.0 * self.zero_lift_drag_coefficient)
        return scale * math.sqrt(math.sqrt(ratio))


@dataclass(frozen=True)
class ConstantRateFuelModel:
    """The same fuel rate (kg/s) at every speed, weight and altitude (for tests)."""

    rate_kg_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_kg_s) and self.rate_kg_s >= 0.0):
            raise ValueError(f"rate_kg_s must be finite and non-negative, got {self.rate_kg_s!r}.")

    def rate(
        self, speed_m_s: ArrayOrFloat, weight_kg: ArrayOrFloat, altitude_m: ArrayOrFloat
    ) -> ArrayOrFloat:
        """The constant rate, broadcast to the shape of the arguments."""
        shape = np.broadcast_shapes(np.shape(speed_m_s), np.shape(weight_kg), np.shape(altitude_m))
        return _scalar_or_array(np.full(shape, self.rate_kg_s, dtype=np.float64))


def fuel_used_kg(
    model: FuelModel,
    times_s: ArrayOrFloat,
    speeds_m_s: ArrayOrFloat,
    weight_kg: ArrayOrFloat,
    altitude_m: ArrayOrFloat,
) -> float:
    """Fuel burnt over a sampled flight: trapezoid integral of Q over strictly increasing times.

    ``speeds_m_s`` (and optionally ``weight_kg`` / ``altitude_m``) are sampled at ``times_s``.
    """
    t = _as_array("times_s", times_s)
    if t.ndim != 1 or t.size < 2:
        raise ValueError("times_s must be a 1-D array of at least two sample times.")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("times_s must be strictly increasing.")
    v = _as_array("speeds_m_s", speeds_m_s)
    if v.shape != t.shape:
        raise ValueError("speeds_m_s must have one sample per time in times_s.")
    q = np.broadcast_to(np.asarray(model.rate(v, weight_kg, altitude_m), dtype=np.float64), t.shape)
    return float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(t)))


def lemma_3_1_condition_holds(
    model: FuelModel,
    dispatch_speed_m_s: float,
    convoy_speed_m_s: float,
    weight_kg: float,
    altitude_m: float,
) -> bool:
    """Eq. 26: is ``Q(Va, w*, h*) > Q(Vg, w*, h*)``?"""
    q_a = float(model.rate(dispatch_speed_m_s, weight_kg, altitude_m))
    q_g = float(model.rate(convoy_speed_m_s, weight_kg, altitude_m))
    return q_a > q_g
