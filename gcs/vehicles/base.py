"""The one small vehicle protocol the station talks to, and the telemetry it gets back.

Everything the station knows about a vehicle arrives as :class:`Telemetry`; everything it asks of
one goes through :class:`Vehicle`.  The MAVSDK driver (built-in simulator, real ArduPilot SITL,
hardware) and any in-process simulated vehicle implement the same protocol.  Positions are in the
mission's local frame (:class:`gcs.geo.EnuPoint`); drivers convert to and from WGS84 at their edge.
Failures are raised as :class:`gcs.errors.VehicleError` subclasses.
"""

from __future__ import annotations

import math
from collections.abc import AsyncIterator, Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol, runtime_checkable

from gcs.geo import EnuPoint


class VehicleKind(StrEnum):
    COPTER = "copter"
    PLANE = "plane"
    ROVER = "rover"


@dataclass(frozen=True)
class Telemetry:
    """One snapshot of a vehicle, in the mission's local frame."""

    vehicle_id: str
    kind: VehicleKind
    time_s: float  # the vehicle's own clock (seconds since its boot): the station's time source
    position: EnuPoint
    velocity_enu_m_s: tuple[float, float, float]
    heading_rad: float  # counter-clockwise from east
    armed: bool
    in_air: bool
    mode: str  # the firmware's flight mode name, e.g. "GUIDED", "AUTO", "RTL"
    link_ok: bool
    battery_remaining_frac: float | None = None  # 0..1, as the vehicle reports it
    energy_used_wh: float | None = None  # consumed energy the vehicle reports (None if unknown)
    mission_item: int | None = None  # current mission item (rovers)


@dataclass(frozen=True)
class PositionVelocitySetpoint:
    """Fly through ``position`` with feed-forward velocity and acceleration (copters: offboard
    pos+vel, +accel when it is not zero: the centripetal acceleration of an escort's arc)."""

    position: EnuPoint
    velocity_enu_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    heading_rad: float | None = None
    accel_enu_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LoiterSetpoint:
    """Circle ``center`` at ``radius_m`` (planes: GUIDED loiter via DO_REPOSITION)."""

    center: EnuPoint
    radius_m: float
    clockwise: bool
    speed_m_s: float | None = None


Setpoint = PositionVelocitySetpoint | LoiterSetpoint

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class FlightLimits:
    """What a fixed-wing can fly, read from its own parameters (ArduPlane: AIRSPEED_MIN,
    AIRSPEED_MAX, ROLL_LIMIT_DEG; NAVL1_PERIOD and NAVL1_DAMPING where its navigation is
    ArduPilot's L1 controller, None otherwise)."""

    min_airspeed_m_s: float
    max_airspeed_m_s: float
    bank_limit_deg: float
    l1_period_s: float | None = None
    l1_damping: float | None = None

    def __post_init__(self) -> None:
        if (self.l1_period_s is None) != (self.l1_damping is None):
            raise ValueError("l1_period_s and l1_damping are given together or not at all.")
        if self.l1_period_s is not None and self.l1_damping is not None and not (
                math.isfinite(self.l1_period_s) and self.l1_period_s > 0.0
                and math.isfinite(self.l1_damping) and self.l1_damping > 0.0):
            raise ValueError(f"NAVL1_PERIOD ({self.l1_period_s}) and NAVL1_DAMPING "
                             f"({self.l1_damping}) must be positive and finite.")

    def min_turn_radius_m(self, speed_m_s: float) -> float:
        """R_min = v^2 / (g tan(bank limit)): the tightest level turn at ``speed_m_s``."""
        return speed_m_s * speed_m_s / (GRAVITY_M_S2 * math.tan(math.radians(self.bank_limit_deg)))

    def l1_turn_radius_m(self, speed_m_s: float) -> float:
        """The tightest turn ArduPilot's L1 controller commands towards a point (0 without L1).

        Its lateral acceleration is ``K_L1 v^2 / L1 sin(Nu)`` with ``K_L1 = 4 zeta^2``,
        ``L1 = zeta T v / pi`` and ``|Nu| <= pi / 2`` (AP_L1_Control: update_waypoint, and
        update_loiter's capture), so at most ``4 pi zeta v / T``: a radius of
        ``v T / (4 pi zeta)`` (35 m at 22 m/s with T = 15 s, zeta = 0.75)."""
        if self.l1_period_s is None or self.l1_damping is None:
            return 0.0
        return speed_m_s * self.l1_period_s / (4.0 * math.pi * self.l1_damping)


@runtime_checkable
class Vehicle(Protocol):
    """A vehicle the station can command.  All methods raise ``VehicleError`` on failure."""

    @property
    def vehicle_id(self) -> str: ...

    @property
    def kind(self) -> VehicleKind: ...

    async def connect(self, timeout_s: float) -> None:
        """Wait until the vehicle is discovered and healthy enough to arm."""

    async def arm(self) -> None: ...

    async def takeoff(self, altitude_m: float) -> None:
        """Take off to ``altitude_m`` above home and return once airborne (no-op for rovers)."""

    async def follow(self, setpoint: Setpoint) -> None:
        """Send one guidance setpoint; the caller sends them at a steady rate."""

    async def upload_mission(self, waypoints: Sequence[EnuPoint], speed_m_s: float) -> None:
        """Replace the vehicle's mission with ``waypoints`` (may be called while it drives)."""

    async def start_mission(self) -> None: ...

    async def hold(self) -> None:
        """Stop where it is (rover HOLD, copter BRAKE/LOITER, plane loiter)."""

    async def return_to_launch(self) -> None: ...

    def telemetry(self) -> AsyncIterator[Telemetry]:
        """Snapshots as they arrive, until :meth:`aclose`."""
        ...

    async def aclose(self) -> None: ...
