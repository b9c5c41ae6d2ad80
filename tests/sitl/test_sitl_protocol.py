"""The MAVLink behaviour of the built-in simulator, as a pymavlink ground station sees it.

Each test starts a world on random free ports and talks to it over real TCP sockets.
"""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.spec import VehicleSpec, VehicleType, parse_vehicles
from tests.sitl.sim_support import MavClient, running_world

pytestmark = pytest.mark.timeout(60)

COPTER_GUIDED, COPTER_STABILIZE = 4, 0


async def _count(client: MavClient, mtype: str, seconds: float) -> int:
    client.drain()
    start = time.monotonic()
    await asyncio.sleep(seconds)
    return sum(1 for t, m in client.received if t >= start and m.get_type() == mtype)


async def test_heartbeat_identifies_an_ardupilot_copter_and_nothing_else_streams() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=5) as world:
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        hb = await client.recv("HEARTBEAT", 2)
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
        assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.type == mav.MAV_TYPE_QUADROTOR
        assert hb.custom_mode == COPTER_STABILIZE
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        await asyncio.sleep(1.0)
        kinds = [m.get_type() for _, m in client.received]
        # copter: stream rates are 0; home and origin are announced once when they are set
        once = {"HOME_POSITION", "GPS_GLOBAL_ORIGIN"}
        assert set(kinds) <= {"HEARTBEAT", "STATUSTEXT", *once}, kinds
        assert all(kinds.count(k) <= 1 for k in once)
        await client.aclose()


@pytest.mark.parametrize("kind", [VehicleType.PLANE, VehicleType.ROVER])
async def test_plane_and_rover_stream_at_1hz_without_extended_sys_state(kind: VehicleType) -> None:
    async with running_world([VehicleSpec(kind, 0)], speedup=4) as world:
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await client.recv("HEARTBEAT", 2)
        n = await _count(client, "GLOBAL_POSITION_INT", 2.5)  # 10 simulated seconds
        assert 8 <= n <= 12
        assert not any(m.get_type() == "EXTENDED_SYS_STATE" for _, m in client.received)
        await client.aclose()


async def test_set_message_interval_request_message_and_data_streams() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=1) as world:
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await client.recv("HEARTBEAT", 2)
        assert await client.set_interval(1, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20) == 0
        n = await _count(client, "GLOBAL_POSITION_INT", 1.0)
        assert 16 <= n <= 24
        assert await client.command(1, mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                                    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, -1) == 0
        await asyncio.sleep(0.1)
        assert await _count(client, "GLOBAL_POSITION_INT", 0.5) == 0
        # REQUEST_MESSAGE: one message, once
        result = await client.command(1, mav.MAV_CMD_REQUEST_MESSAGE,
                                      mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert result == mav.MAV_RESULT_ACCEPTED
        version = await client.recv("AUTOPILOT_VERSION", 1)
        assert version.capabilities & mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        # EXTENDED_SYS_STATE only on request
        assert await client.set_interval(1, mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5) == 0
        ess = await client.recv("EXTENDED_SYS_STATE", 1)
        assert ess.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
        # REQUEST_DATA_STREAM (what MAVProxy and Mission Planner send)
        client.send(client.mav.request_data_stream_encode(1, 1, mav.MAV_DATA_STREAM_EXTRA1, 10, 1))
        assert 7 <= await _count(client, "ATTITUDE", 1.0) <= 13
        # an id this simulator cannot send is refused, as ArduPilot does
        assert await client.command(1, mav.MAV_CMD_REQUEST_MESSAGE, 9999) == mav.MAV_RESULT_FAILED
        await client.aclose()


async def test_time_boot_is_simulated_time_from_the_first_client() -> None:
    async with running_world(parse_vehicles("copter:2"), speedup=10) as world:
        await asyncio.sleep(0.5)  # the world runs; no client yet: vehicles wait, as real SITL
        assert not world.vehicles[0].started
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await client.set_interval(1, mav.MAVLINK_MSG_ID_SYSTEM_TIME, 10)
        first = await client.recv("SYSTEM_TIME", 2)
        t0 = time.monotonic()
        assert first.time_boot_ms < 3000  # counted from the connection, not from world start
        await asyncio.sleep(1.0)
        client.drain()
        later = await client.recv("SYSTEM_TIME", 2)
        ratio = (later.time_boot_ms - first.time_boot_ms) / 1000 / (time.monotonic() - t0)
        assert 8.0 <= ratio <= 11.0  # speed-up 10
        assert not world.vehicles[1].started  # vehicle 2 has no client yet
        await client.aclose()


async def test_no_position_at_boot_refuses_guided_and_arming() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=1, position_delay_s=30) as world:
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await client.recv("HEARTBEAT", 2)
        assert await client.set_mode(1, COPTER_GUIDED) == mav.MAV_RESULT_FAILED
        texts = [m.text for _, m in client.received if m.get_type() == "STATUSTEXT"]
        assert any("GUIDED requires position" in t for t in texts), texts
        assert await client.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == \
            mav.MAV_RESULT_FAILED
        await client.set_interval(1, mav.MAVLINK_MSG_ID_SYS_STATUS, 10)
        status = await client.recv("SYS_STATUS", 1)
        assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
        assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_GPS
        await client.aclose()


async def test_parameters_list_is_paced_and_complete_and_set_is_answered() -> None:
    async with running_world(parse_vehicles("plane:1"), speedup=1) as world:
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await client.recv("HEARTBEAT", 2)
        client.send(client.mav.param_request_list_encode(1, 1))
        first = await client.recv("PARAM_VALUE", 1)
        values = {first.param_id: first}
        while len(values) < first.param_count:
            msg = await client.recv("PARAM_VALUE", 2)
            values[msg.param_id] = msg
        times = [t for t, m in client.received if m.get_type() == "PARAM_VALUE"]
        assert {m.param_index for m in values.values()} == set(range(first.param_count))
        for name in ("AIRSPEED_CRUISE", "ROLL_LIMIT_DEG", "WP_LOITER_RAD", "TKOFF_ALT",
                     "MAV_SYSID"):
            assert name in values
        assert values["MAV_SYSID"].param_value == 1
        # paced: not all in one burst (at most 5 per 20 ms world tick)
        assert times[-1] - times[0] >= 0.02 * (first.param_count // 5 - 1) * 0.8
        client.send(client.mav.param_set_encode(1, 1, b"WP_LOITER_RAD", 80.0,
                                                mav.MAV_PARAM_TYPE_INT16))
        echo = await client.recv("PARAM_VALUE", 1, lambda m: m.param_id == "WP_LOITER_RAD")
        assert echo.param_value == 80.0
        # a value the plane cannot take is refused: the old value comes back
        client.send(client.mav.param_set_encode(1, 1, b"AIRSPEED_MIN", 50.0,
                                                mav.MAV_PARAM_TYPE_INT16))
        echo = await client.recv("PARAM_VALUE", 1, lambda m: m.param_id == "AIRSPEED_MIN")
        assert echo.param_value == 10.0
        client.send(client.mav.param_request_read_encode(1, 1, b"TKOFF_ALT", -1))
        read = await client.recv("PARAM_VALUE", 1, lambda m: m.param_id == "TKOFF_ALT")
        assert read.param_value == 50.0
        await client.aclose()


async def test_mission_item_zero_is_home_and_download_matches_upload() -> None:
    async with running_world(parse_vehicles("rover:1"), speedup=10,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        client = await MavClient.connect(v.config.tcp_port)
        await client.recv("HOME_POSITION", 3, ever=True)
        lat, lon = v.position_deg
        items = [(0.0, 0.0)] + [(lat + 1e-4 * i, lon) for i in range(1, 4)]
        client.send(client.mav.mission_count_encode(1, 1, len(items), 0))
        for _ in items:
            req = await client.recv("MISSION_REQUEST", 2)
            la, lo = items[req.seq]
            client.send(client.mav.mission_item_int_encode(
                1, 1, req.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT,
                0, 1, 0, 0, 0, 0, round(la * 1e7), round(lo * 1e7), 0.0, 0))
        ack = await client.recv("MISSION_ACK", 2)
        assert ack.type == mav.MAV_MISSION_ACCEPTED
        client.send(client.mav.mission_request_list_encode(1, 1, 0))
        count = await client.recv("MISSION_COUNT", 2)
        assert count.count == len(items)
        got = []
        for seq in range(count.count):
            client.send(client.mav.mission_request_int_encode(1, 1, seq, 0))
            got.append(await client.recv("MISSION_ITEM_INT", 2, lambda m, s=seq: m.seq == s))
        assert (got[0].x, got[0].y) == (round(lat * 1e7), round(lon * 1e7))  # home, not 0,0
        assert math.isclose(got[0].z, v.origin.alt_m)
        assert [(m.x, m.y) for m in got[1:]] == [(round(a * 1e7), round(b * 1e7))
                                                 for a, b in items[1:]]
        await client.aclose()


async def test_messages_for_other_systems_are_ignored() -> None:
    async with running_world(parse_vehicles("copter:2"), speedup=2) as world:
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await client.recv("HEARTBEAT", 2)
        client.send(client.mav.command_long_encode(2, 1, mav.MAV_CMD_DO_SET_MODE, 0,
                                                   1, COPTER_GUIDED, 0, 0, 0, 0, 0))
        with pytest.raises(TimeoutError):
            await client.recv("COMMAND_ACK", 0.7)
        assert world.vehicles[0].mode == COPTER_STABILIZE
        # a broadcast (target 0) is for everyone
        assert await client.command(0, mav.MAV_CMD_REQUEST_MESSAGE,
                                    mav.MAVLINK_MSG_ID_HOME_POSITION) == 0
        await client.aclose()


async def test_commands_are_acked_within_half_a_second() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=1) as world:
        client = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await client.recv("HEARTBEAT", 2)
        for command in (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_COMPONENT_ARM_DISARM,
                        mav.MAV_CMD_NAV_TAKEOFF, 31999):
            start = time.monotonic()
            await client.command(1, command, 1.0, timeout_s=0.5)
            assert time.monotonic() - start < 0.5
        await client.aclose()
