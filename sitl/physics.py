"""Pure vehicle physics for the simulator: ``step(params, state, target, dt_s) -> State``.

No I/O, no clock, no randomness.  The contract is /work/notes/physics-spec.md; this module is
its entry point and re-exports the data types from :mod:`sitl.physics_model`.  The models:

* copter (:mod:`sitl.physics_copter`): velocity-controlled point mass, ArduCopter's speed,
  acceleration, climb and descent limits;
* plane (:mod:`sitl.physics_plane`): coordinated-turn Dubins vehicle, airspeed in [min, max],
  bank and roll-rate limited, vector-field loiter;
* rover (:mod:`sitl.physics_rover`): unicycle on the ground, speed/accel/turn-rate limited.

``step`` accepts any ``dt_s > 0``; steps longer than ``MAX_SUBSTEP_S`` are split into equal
sub-steps so the result is as stable as a 0.1 s step.  Energy: ``state.energy_used_j`` grows by
``energy_rate_w`` (evaluated at the end of each sub-step) times the sub-step.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from sitl.physics_copter import copter_power_w, step_copter
from sitl.physics_model import (
    AIR_DENSITY_KG_M3,
    GRAVITY_M_S2,
    CopterParams,
    GoTo,
    Hold,
    Idle,
    Land,
    Loiter,
    PlaneParams,
    PosVelTarget,
    RoverParams,
    State,
    Takeoff,
    Target,
    VehicleParams,
    VelocityTarget,
    parked_state,
)
from sitl.physics_plane import loiter_radius_flown_m, plane_power_w, step_plane
from sitl.physics_rover import rover_power_w, step_rover
from sitl.spec import VehicleType

__all__ = [
    "AIR_DENSITY_KG_M3",
    "GRAVITY_M_S2",
    "MAX_SUBSTEP_S",
    "CopterParams",
    "GoTo",
    "Hold",
    "Idle",
    "Land",
    "Loiter",
    "PlaneParams",
    "PosVelTarget",
    "RoverParams",
    "State",
    "Takeoff",
    "Target",
    "VehicleParams",
    "VelocityTarget",
    "default_params",
    "energy_rate_w",
    "loiter_radius_flown_m",
    "min_turn_radius_m",
    "parked_state",
    "step",
]

MAX_SUBSTEP_S = 0.1

_STEPPERS: dict[type, Callable[[Any, State, Target, float], State]] = {
    CopterParams: step_copter,
    PlaneParams: step_plane,
    RoverParams: step_rover,
}

_DEFAULTS: dict[VehicleType, Callable[[], VehicleParams]] = {
    VehicleType.COPTER: CopterParams,
    VehicleType.PLANE: PlaneParams,
    VehicleType.ROVER: RoverParams,
}


def step(params: VehicleParams, state: State, target: Target, dt_s: float) -> State:
    """The state ``dt_s`` seconds later under ``target`` (pure; the inputs are not changed)."""
    stepper = _STEPPERS.get(type(params))
    if stepper is None:
        raise ValueError(f"step() needs CopterParams, PlaneParams or RoverParams, not {params!r}")
    if not (dt_s > 0.0 and math.isfinite(dt_s)):
        raise ValueError(f"step() needs a finite time step dt_s > 0, not {dt_s!r}")
    if dt_s <= MAX_SUBSTEP_S:
        return stepper(params, state, target, dt_s)
    count = math.ceil(dt_s / MAX_SUBSTEP_S)
    sub_dt = dt_s / count
    for _ in range(count):
        state = stepper(params, state, target, sub_dt)
    return state


def energy_rate_w(params: VehicleParams, state: State) -> float:
    """Electrical power (W) the vehicle draws in this state; see :mod:`sitl.physics_model`."""
    if isinstance(params, CopterParams):
        return copter_power_w(params, state.airspeed_m_s, state.vu_m_s, state.on_ground)
    if isinstance(params, PlaneParams):
        return plane_power_w(params, state.airspeed_m_s, state.vu_m_s, state.roll_rad,
                             state.on_ground)
    if isinstance(params, RoverParams):
        return rover_power_w(params, state.airspeed_m_s)
    raise ValueError(f"energy_rate_w() needs vehicle parameters, not {params!r}")


def min_turn_radius_m(params: PlaneParams, airspeed_m_s: float) -> float:
    """v^2 / (g tan(bank_max)) for this plane."""
    return params.min_turn_radius_m(airspeed_m_s)


def default_params(vehicle_type: VehicleType) -> VehicleParams:
    """ArduPilot-default parameters for a vehicle type."""
    return _DEFAULTS[vehicle_type]()
