"""The simulated ArduPlane over MAVLink: TAKEOFF mode, loiter radius via DO_REPOSITION, speed.

The loiter radius is measured from the GLOBAL_POSITION_INT track (converted with pymap3d, not
with the simulator's own frame code) after the plane has settled on the circle, and compared
with the radius real ArduPlane flies for that command (its L1 loiter settles outside the
commanded circle: :func:`sitl.plane.l1_loiter_radius_m`, measured) and with the minimum turn
radius R = v^2 / (g tan(bank_max)).  tests/sitl/test_plane_conformance.py compares the same
figures with real ArduPlane SITL.
"""

from __future__ import annotations

import math
import statistics

import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.plane import l1_loiter_radius_m
from sitl.spec import parse_vehicles
from sitl.vehicle import SimVehicle
from tests.sitl.sim_support import MavClient, running_world

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]
TAKEOFF, GUIDED, LOITER = 13, 15, 12
ACCEPTED, FAILED = mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_FAILED
SPEEDUP = 40.0
GRAVITY = 9.80665
CRUISE_M_S, BANK_DEG = 22.0, 65.0  # ArduPlane SITL's AIRSPEED_CRUISE, ROLL_LIMIT_DEG
R_MIN = CRUISE_M_S**2 / (GRAVITY * math.tan(math.radians(BANK_DEG)))


async def _airborne_plane(c: MavClient) -> None:
    await c.recv("HEARTBEAT", 3)
    assert await c.set_interval(1, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10) == ACCEPTED
    await c.recv("HOME_POSITION", 5, ever=True)
    assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    # ArduPlane does not take off on NAV_TAKEOFF (a quadplane's command): TAKEOFF mode does
    assert await c.command(1, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 50.0) == FAILED
    assert await c.set_mode(1, TAKEOFF) == ACCEPTED
    await c.recv("GLOBAL_POSITION_INT", 60, lambda m: m.relative_alt > 45_000)


async def _track(c: MavClient, v: SimVehicle, center: tuple[float, float],
                 settle_s: float, sample_s: float) -> tuple[list[float], float]:
    """Distances of the track from the centre over sample_s simulated seconds, and the angle
    turned about the centre meanwhile (rad, > 0 counter-clockwise)."""
    first = await c.recv("GLOBAL_POSITION_INT", 10)
    t0 = first.time_boot_ms
    radii: list[float] = []
    turned, last = 0.0, None
    while True:
        m = await c.recv("GLOBAL_POSITION_INT", 10)
        t_s = (m.time_boot_ms - t0) / 1000
        if t_s < settle_s:
            continue
        if t_s > settle_s + sample_s:
            return radii, turned
        e, n, _ = pymap3d.geodetic2enu(m.lat / 1e7, m.lon / 1e7, 0.0, center[0], center[1], 0.0)
        radii.append(math.hypot(float(e), float(n)))
        angle = math.atan2(float(n), float(e))
        if last is not None:
            turned += (angle - last + math.pi) % (2 * math.pi) - math.pi
        last = angle


async def _reposition(c: MavClient, v: SimVehicle, north_m: float,
                      radius_m: float, ccw: bool = False) -> tuple[float, float]:
    """DO_REPOSITION as ArduPlane reads it: radius in param3 (> 0), param4 != 0 for CCW."""
    lat, lon = v.origin.to_geo(0.0, north_m)
    result = await c.command_int(1, mav.MAV_CMD_DO_REPOSITION,
                                 mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                 [-1, mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, radius_m,
                                  1.0 if ccw else 0.0], lat, lon, 60.0)
    assert result == ACCEPTED
    return lat, lon


@pytest.mark.parametrize(("radius_m", "ccw"), [(R_MIN * 1.5, False), (120.0, False),
                                               (150.0, True)])
async def test_plane_loiters_at_the_radius_arduplane_flies(radius_m: float, ccw: bool) -> None:
    async with running_world(parse_vehicles("plane:1"), speedup=SPEEDUP,
                             position_delay_s=1.0) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _airborne_plane(c)
        center = await _reposition(c, v, 400.0, radius_m, ccw)
        assert v.mode == GUIDED
        flown = l1_loiter_radius_m(radius_m, CRUISE_M_S, v.origin.alt_m + v.state.alt_m)
        assert flown > radius_m  # ArduPlane's L1 loiter settles outside the circle asked for
        period_s = 2 * math.pi * flown / CRUISE_M_S
        radii, turned = await _track(c, v, center, settle_s=90.0, sample_s=1.5 * period_s)
        assert len(radii) > 50
        # 1.5 turns, clockwise unless param4 asked for counter-clockwise (ArduPlane's rule)
        assert math.isclose(abs(turned), 1.5 * 2 * math.pi, rel_tol=0.1)
        assert (turned > 0) == ccw
        mean = statistics.fmean(radii)
        assert abs(mean - flown) <= 0.05 * flown, mean
        assert max(abs(r - flown) for r in radii) <= 0.05 * flown
        await c.aclose()


async def test_plane_never_flies_tighter_than_its_minimum_turn_radius() -> None:
    async with running_world(parse_vehicles("plane:1"), speedup=SPEEDUP,
                             position_delay_s=1.0) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _airborne_plane(c)
        center = await _reposition(c, v, 300.0, R_MIN / 3)
        # ArduPlane's L1 loiter flies a circle well outside the one asked for
        flown = l1_loiter_radius_m(R_MIN / 3, CRUISE_M_S, v.origin.alt_m + v.state.alt_m)
        period_s = 2 * math.pi * flown / CRUISE_M_S
        radii, _ = await _track(c, v, center, settle_s=60.0, sample_s=2 * period_s)
        assert min(radii) >= R_MIN, (min(radii), R_MIN)
        assert abs(statistics.fmean(radii) - flown) <= 0.05 * flown
        await c.aclose()


async def test_plane_change_speed_within_its_airspeed_range_only() -> None:
    async with running_world(parse_vehicles("plane:1"), speedup=SPEEDUP,
                             position_delay_s=1.0) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _airborne_plane(c)
        await _reposition(c, v, 300.0, 100.0)
        assert await c.command(1, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 31.0, -1) == FAILED  # > max
        assert await c.command(1, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 5.0, -1) == FAILED  # < min
        assert await c.command(1, mav.MAV_CMD_DO_CHANGE_SPEED, 0, 20.0, -1) == ACCEPTED
        await c.set_interval(1, mav.MAVLINK_MSG_ID_VFR_HUD, 5)
        hud = await c.recv("VFR_HUD", 20, lambda m: abs(m.airspeed - 20.0) < 0.5)
        assert hud.airspeed <= 22.0
        await c.aclose()
