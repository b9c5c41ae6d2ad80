"""Before a plane takes off: can it fly what the scenario asks, by its own parameters?

Each plane reports its airspeed and bank limits (:meth:`flight_limits`, ArduPlane's AIRSPEED_MIN,
AIRSPEED_MAX, ROLL_LIMIT_DEG).  The scenario's protection radius ``R`` must be at least
``R_min = v^2 / (g tan(bank limit))`` at its cruise speed ``v`` (the chapter's Dubins vehicle
cannot turn tighter), ``v`` at least the minimum airspeed and ``Va`` at most the maximum.  A
scenario that asks for less fails with one sentence naming the numbers
(:class:`~gcs.errors.ScenarioError`) and nothing takes off.  The fleet's tightest limits are
kept on the mission (``Mission.plane.limits``) for the guidance's airspeed envelope.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

from gcs.errors import ScenarioError
from gcs.vehicles.base import FlightLimits, VehicleKind

if TYPE_CHECKING:
    from gcs.station.config import MissionConfig
    from gcs.station.station import Station


def tightest(limits: Mapping[str, FlightLimits]) -> FlightLimits | None:
    """One envelope every plane of the fleet can fly."""
    if not limits:
        return None
    values = list(limits.values())
    # the widest L1 turn (v T / (4 pi zeta)) is the plane with the largest T / zeta
    l1 = [v for v in values if v.l1_period_s is not None and v.l1_damping is not None]
    widest = max(l1, key=lambda v: v.l1_turn_radius_m(1.0), default=None)
    return FlightLimits(max(v.min_airspeed_m_s for v in values),
                        min(v.max_airspeed_m_s for v in values),
                        min(v.bank_limit_deg for v in values),
                        None if widest is None else widest.l1_period_s,
                        None if widest is None else widest.l1_damping)


def check_flyable(config: MissionConfig, limits: Mapping[str, FlightLimits]) -> None:
    """ScenarioError (one sentence with the numbers) if some plane cannot fly the scenario."""
    big_r, v, va = config.turn_radius_m, config.cruise_speed_m_s, config.dash_speed_m_s
    for uav_id, lim in limits.items():
        r_min = lim.min_turn_radius_m(v)
        if big_r < r_min:
            raise ScenarioError(
                f"turn radius R = {big_r:g} m is below {uav_id}'s minimum turn radius "
                f"R_min = v^2 / (g tan {lim.bank_limit_deg:g} deg) = {r_min:.1f} m at "
                f"v = {v:g} m/s: raise fleet.turn_radius_m or lower fleet.cruise_speed_m_s")
        if v < lim.min_airspeed_m_s:
            raise ScenarioError(
                f"cruise speed v = {v:g} m/s is below {uav_id}'s minimum airspeed "
                f"{lim.min_airspeed_m_s:g} m/s: raise fleet.cruise_speed_m_s")
        if va > lim.max_airspeed_m_s:
            raise ScenarioError(
                f"dash speed Va = {va:g} m/s is above {uav_id}'s maximum airspeed "
                f"{lim.max_airspeed_m_s:g} m/s: lower fleet.dash_speed_m_s")


async def apply_flight_limits(station: Station) -> None:
    """Read every plane's limits, check the scenario against them and keep the tightest on the
    mission; nothing for copters (or vehicles that do not report limits)."""
    m = station.mission
    if m.config.uav_kind != VehicleKind.PLANE or m.plane.limits is not None:
        return  # copters, or read already
    found: dict[str, FlightLimits] = {}
    for uav_id in m.config.uav_ids:
        vehicle = station.vehicles.get(uav_id)
        reader = getattr(vehicle, "flight_limits", None)
        if reader is None:
            continue
        lim = await reader()
        if lim is not None:
            found[uav_id] = lim
    check_flyable(m.config, found)
    m.plane.limits = tightest(found)
