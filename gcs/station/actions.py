"""What the mission rules ask of the vehicles: plain command records.

:class:`gcs.station.mission.Mission` returns these from ``drain()``; the shell that owns the
vehicles (the asyncio station, or the fast runner) turns each into a call of the
:class:`gcs.vehicles.base.Vehicle` protocol and reports failures back with
``Mission.on_command_failed``.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs.geo import EnuPoint
from gcs.vehicles.base import Setpoint


@dataclass(frozen=True)
class Launch:
    """Arm and take off to ``altitude_m`` above home."""

    vehicle_id: str
    altitude_m: float


@dataclass(frozen=True)
class Follow:
    """One guidance setpoint (sent at the control rate)."""

    vehicle_id: str
    setpoint: Setpoint


@dataclass(frozen=True)
class UploadMission:
    """Replace a rover's mission (also while it drives) and, if it is not driving one, start it."""

    vehicle_id: str
    waypoints: tuple[EnuPoint, ...]
    speed_m_s: float
    start: bool = True  # False: it is already in AUTO; the upload alone re-routes it


@dataclass(frozen=True)
class Hold:
    vehicle_id: str


@dataclass(frozen=True)
class ResumeMission:
    """Arm and start the mission a rover has (a parked one, or one held mid-route: from the item
    its last upload pointed it at)."""

    vehicle_id: str


@dataclass(frozen=True)
class ReturnToLaunch:
    vehicle_id: str


VehicleCommand = Launch | Follow | UploadMission | Hold | ResumeMission | ReturnToLaunch
