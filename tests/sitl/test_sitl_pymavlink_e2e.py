"""End to end with pymavlink: the same fleet flight as the MAVSDK test, message by message.

3 copters and a rover, each on its own TCP connection, concurrently: position, GUIDED, arm,
take-off (copters), DO_REPOSITION goto, SET_POSITION_TARGET_LOCAL_NED setpoints, a mission
upload (home placeholder at item 0), MISSION_START and MISSION_ITEM_REACHED to the end.
"""

from __future__ import annotations

import asyncio
import contextlib
import math

import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.spec import VehicleType, parse_vehicles
from sitl.vehicle import SimVehicle
from tests.sitl.sim_support import HOME, MavClient, running_world

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]
GUIDED = {VehicleType.COPTER: 4, VehicleType.ROVER: 15}
ACCEPTED = mav.MAV_RESULT_ACCEPTED


def _enu(v: SimVehicle, msg: mav.MAVLink_global_position_int_message) -> tuple[float, float]:
    e, n, _ = pymap3d.geodetic2enu(msg.lat / 1e7, msg.lon / 1e7, 0.0, v.origin.lat_deg,
                                   v.origin.lon_deg, 0.0)
    return float(e), float(n)


async def _wait_near(c: MavClient, v: SimVehicle, east_m: float, north_m: float,
                     tol_m: float, timeout_s: float) -> mav.MAVLink_global_position_int_message:
    def near(m: mav.MAVLink_global_position_int_message) -> bool:
        e, n = _enu(v, m)
        return math.hypot(e - east_m, n - north_m) <= tol_m
    return await c.recv("GLOBAL_POSITION_INT", timeout_s, near)


async def _fly(v: SimVehicle) -> None:
    c = await MavClient.connect(v.config.tcp_port)
    sid = v.sysid
    copter = v.spec.type is VehicleType.COPTER
    try:
        await c.recv("HEARTBEAT", 3)
        assert await c.set_interval(sid, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10) == ACCEPTED
        assert await c.set_interval(sid, mav.MAVLINK_MSG_ID_SYS_STATUS, 2) == ACCEPTED
        await c.recv("SYS_STATUS", 15,
                     lambda m: m.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK)
        pos = await c.recv("GLOBAL_POSITION_INT", 2)
        home = v.spec.home(HOME)
        assert abs(pos.lat / 1e7 - home.lat_deg) < 1e-6
        assert abs(pos.lon / 1e7 - home.lon_deg) < 1e-6

        assert await c.set_mode(sid, GUIDED[v.spec.type]) == ACCEPTED
        assert await c.command(sid, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        hb = await c.recv("HEARTBEAT", 3)
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        if copter:
            assert await c.command(sid, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 10.0) == ACCEPTED
            await c.recv("GLOBAL_POSITION_INT", 20, lambda m: m.relative_alt > 9000)

        lat, lon = v.origin.to_geo(0.0, 20.0)
        result = await c.command_int(sid, mav.MAV_CMD_DO_REPOSITION,
                                     mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, [-1, 1, 0, math.nan],
                                     lat, lon, 10.0 if copter else 0.0)
        assert result == ACCEPTED
        await _wait_near(c, v, 0.0, 20.0, 2.5, 30)

        async def setpoints() -> None:
            while True:
                c.send(c.mav.set_position_target_local_ned_encode(
                    0, sid, 1, mav.MAV_FRAME_LOCAL_NED, 0b110111111000, 20.0, 15.0, -12.0,
                    0, 0, 0, 0, 0, 0, 0, 0))
                await asyncio.sleep(0.05)
        stream = asyncio.create_task(setpoints())
        try:
            await _wait_near(c, v, 15.0, 20.0, 2.5, 30)
        finally:
            stream.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await stream

        points = [(0.0, 0.0)] + [v.origin.to_geo(15.0, n) for n in (30.0, 40.0, 50.0)]
        c.send(c.mav.mission_count_encode(sid, 1, len(points), 0))
        for _ in points:
            req = await c.recv("MISSION_REQUEST", 2)
            la, lo = points[req.seq]
            c.send(c.mav.mission_item_int_encode(
                sid, 1, req.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT,
                0, 1, 0, 0, 0, 0, round(la * 1e7), round(lo * 1e7), 10.0 if copter else 0.0, 0))
        assert (await c.recv("MISSION_ACK", 2)).type == mav.MAV_MISSION_ACCEPTED
        assert await c.command(sid, mav.MAV_CMD_MISSION_START) == ACCEPTED
        reached = []
        while len(reached) < 3:
            reached.append((await c.recv("MISSION_ITEM_REACHED", 30)).seq)
        assert reached == [1, 2, 3]
        await _wait_near(c, v, 15.0, 50.0, 3.0, 10)
    finally:
        await c.aclose()


async def test_pymavlink_flies_three_copters_and_a_rover() -> None:
    async with running_world(parse_vehicles("copter:3,rover:1"), speedup=5,
                             position_delay_s=2.0) as world, asyncio.TaskGroup() as tg:
        for v in world.vehicles:
            tg.create_task(_fly(v))
