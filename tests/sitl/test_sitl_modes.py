"""Mode behaviour over MAVLink: copter GUID_TIMEOUT, LAND and RTL (disarm on landing), rover
mission replaced while it drives, plane AUTO mission ending in RTL, and UDP from MAVSDK."""

from __future__ import annotations

import asyncio
import math

import pytest
from mavsdk.asyncio import Configuration, Mavsdk
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.component_type import ComponentType
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.spec import parse_vehicles
from sitl.vehicle import SimVehicle
from tests.sitl.sim_support import MavClient, running_world

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(90)]
ACCEPTED = mav.MAV_RESULT_ACCEPTED
VELOCITY_ONLY = 0b110111000111


async def _ready(c: MavClient, sysid: int = 1) -> None:
    await c.recv("HOME_POSITION", 5, ever=True)
    await c.set_interval(sysid, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 10)


async def _copter_in_the_air(c: MavClient, alt_m: float = 10.0, first: bool = True) -> None:
    if first:
        await _ready(c)
    assert await c.set_mode(1, 4) == ACCEPTED
    assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert await c.command(1, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, alt_m) == ACCEPTED
    await c.recv("GLOBAL_POSITION_INT", 20, lambda m: m.relative_alt > (alt_m - 0.5) * 1000)


async def _upload(c: MavClient, v: SimVehicle, points: list[tuple[float, float]],
                  alt_m: float, command: int = mav.MAV_CMD_NAV_WAYPOINT,
                  first: int | None = None) -> None:
    """Upload home placeholder + one item per local (east, north) point."""
    geo = [(0.0, 0.0)] + [v.origin.to_geo(e, n) for e, n in points]
    c.send(c.mav.mission_count_encode(v.sysid, 1, len(geo), 0))
    for _ in geo:
        req = await c.recv("MISSION_REQUEST", 2)
        la, lo = geo[req.seq]
        cmd = first if (req.seq == 1 and first is not None) else command
        c.send(c.mav.mission_item_int_encode(
            v.sysid, 1, req.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1, 0, 0, 0, 0,
            round(la * 1e7), round(lo * 1e7), alt_m, 0))
    assert (await c.recv("MISSION_ACK", 2)).type == mav.MAV_MISSION_ACCEPTED


async def test_copter_velocity_target_expires_after_guid_timeout() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=10,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _copter_in_the_air(c)
        c.send(c.mav.set_position_target_local_ned_encode(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, VELOCITY_ONLY, 0, 0, 0, 3.0, 0, 0, 0, 0, 0, 0, 0))
        await c.recv("GLOBAL_POSITION_INT", 5, lambda m: m.vx > 250)  # 3 m/s north
        sent_at_s = v.now_s
        # no more targets: after GUID_TIMEOUT (3 s) it brakes to a hover
        stopped = await c.recv("GLOBAL_POSITION_INT", 10,
                               lambda m: abs(m.vx) < 20 and v.now_s > sent_at_s + 3)
        assert v.now_s - sent_at_s < 3.0 + 3.0  # 3 s timeout, then braking from 3 m/s
        assert stopped.time_boot_ms / 1000 >= sent_at_s + 3.0
        await c.aclose()


async def test_copter_land_and_rtl_end_disarmed_at_the_right_place() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=20,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _copter_in_the_air(c, 8.0)
        lat, lon = v.origin.to_geo(40.0, 0.0)
        assert await c.command_int(1, mav.MAV_CMD_DO_REPOSITION,
                                   mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, [-1, 1, 0, 0],
                                   lat, lon, 8.0) == ACCEPTED
        await c.recv("GLOBAL_POSITION_INT", 20, lambda m: abs(m.lat - round(lat * 1e7)) < 20
                     and abs(m.lon - round(lon * 1e7)) < 20)
        assert await c.command(1, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED
        # RTL climbs to RTL_ALT (15 m) first, flies home, lands, disarms
        await c.recv("GLOBAL_POSITION_INT", 20, lambda m: m.relative_alt > 14_500)
        hb = await c.recv("HEARTBEAT", 60,
                          lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.custom_mode == 6
        assert math.hypot(v.state.x_m, v.state.y_m) < 1.5 and v.state.alt_m < 0.1
        # LAND: from a fresh take-off
        await _copter_in_the_air(c, 5.0, first=False)
        assert await c.command(1, mav.MAV_CMD_NAV_LAND) == ACCEPTED
        await c.recv("HEARTBEAT", 40, lambda m: not m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        assert v.state.on_ground
        await c.aclose()


async def test_rover_mission_replaced_while_driving_takes_effect() -> None:
    async with running_world(parse_vehicles("rover:1"), speedup=20,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _ready(c)
        await _upload(c, v, [(0.0, 100.0), (0.0, 200.0)], 0.0)
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert await c.set_mode(1, 10) == ACCEPTED  # AUTO starts the mission
        await c.recv("GLOBAL_POSITION_INT", 20, lambda m: v.state.y_m > 20.0)
        await _upload(c, v, [(-60.0, 30.0)], 0.0)  # a new mission, east-west, while driving
        reached = await c.recv("MISSION_ITEM_REACHED", 60)
        assert reached.seq == 1
        assert math.hypot(v.state.x_m + 60.0, v.state.y_m - 30.0) < 3.0
        hb = await c.recv("HEARTBEAT", 5, lambda m: m.custom_mode == 4)  # HOLD at the end
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        await c.aclose()


async def test_rover_drives_the_speed_asked_up_to_real_ardurovers_top_speed() -> None:
    """As measured on real ArduRover SITL (docs/fixed-wing.md): WP_SPEED 5 m/s without a
    speed, a DO_CHANGE_SPEED of 12 m/s driven at 12, one of 30 m/s ACCEPTED and driven at 20 m/s
    (its top speed at full throttle); the old built-in refused anything above 5 m/s."""
    async with running_world(parse_vehicles("rover:1"), speedup=40,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _ready(c)
        await c.set_interval(1, mav.MAVLINK_MSG_ID_VFR_HUD, 5)
        assert v.params["WP_SPEED"] == 5.0
        await _upload(c, v, [(0.0, 3000.0)], 0.0)
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert await c.set_mode(1, 10) == ACCEPTED
        for asked, driven in ((None, 5.0), (12.0, 12.0), (30.0, 20.0)):
            if asked is not None:
                assert await c.command(1, mav.MAV_CMD_DO_CHANGE_SPEED, 1, asked, -1) == ACCEPTED
            await c.recv("VFR_HUD", 30, lambda m, d=driven: abs(m.groundspeed - d) < 0.1)
            c.drain()
            speeds = [(await c.recv("VFR_HUD", 2)).groundspeed for _ in range(5)]
            assert all(abs(s - driven) < 0.1 for s in speeds), (asked, speeds)
        await c.aclose()


async def test_plane_auto_mission_takes_off_flies_and_ends_in_rtl() -> None:
    async with running_world(parse_vehicles("plane:1"), speedup=40,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _ready(c)
        await _upload(c, v, [(0.0, 0.0), (0.0, 600.0), (600.0, 600.0)], 60.0,
                      first=mav.MAV_CMD_NAV_TAKEOFF)
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert await c.command(1, mav.MAV_CMD_MISSION_START) == ACCEPTED
        reached = [(await c.recv("MISSION_ITEM_REACHED", 60)).seq for _ in range(3)]
        assert reached == [1, 2, 3]
        await c.recv("HEARTBEAT", 5, lambda m: m.custom_mode == 11)  # RTL
        assert v.state.airspeed_m_s >= 10.0 - 1e-6  # it never stops flying
        await c.aclose()


async def test_mavsdk_over_udp_gets_answers_from_the_vehicles_udp_port() -> None:
    async with running_world(parse_vehicles("rover:2"), speedup=5,
                             position_delay_s=0.5) as world:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as drone_kit:
            port = world.vehicles[1].udp_port
            await drone_kit.add_any_connection(f"udpout://127.0.0.1:{port}")
            system = await drone_kit.first_autopilot(timeout_s=10)
            assert system is not None and await system.get_system_id() == 2
            tel = TelemetryAsync(system)
            async def first_position():  # type: ignore[no-untyped-def]
                async for p in tel.subscribe_position():
                    if p.latitude_deg != 0.0:  # before its GPS fix a vehicle reports 0, 0
                        return p
            pos = await asyncio.wait_for(first_position(), 10)
            lat, _ = world.vehicles[1].position_deg
            assert abs(pos.latitude_deg - lat) < 1e-6
        assert not world.vehicles[0].started  # only vehicle 2 was talked to


async def test_copter_change_speed_applies_to_the_leg_being_flown() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=10,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await _copter_in_the_air(c)
        await c.set_interval(1, mav.MAVLINK_MSG_ID_VFR_HUD, 5)
        lat, lon = v.origin.to_geo(0.0, 300.0)
        assert await c.command_int(1, mav.MAV_CMD_DO_REPOSITION,
                                   mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, [-1, 1, 0, 0],
                                   lat, lon, 10.0) == ACCEPTED
        await c.recv("VFR_HUD", 10, lambda m: m.groundspeed > 9.5)  # WPNAV_SPEED 10 m/s
        assert await c.command(1, mav.MAV_CMD_DO_CHANGE_SPEED, 1, 4.0, -1) == ACCEPTED
        await c.recv("VFR_HUD", 10, lambda m: abs(m.groundspeed - 4.0) < 0.2)
        c.drain()
        speeds = [(await c.recv("VFR_HUD", 2)).groundspeed for _ in range(5)]
        assert all(abs(s - 4.0) < 0.2 for s in speeds), speeds
        assert await c.command(1, mav.MAV_CMD_DO_CHANGE_SPEED, 1, -3.0, -1) == \
            mav.MAV_RESULT_FAILED
        await c.aclose()
