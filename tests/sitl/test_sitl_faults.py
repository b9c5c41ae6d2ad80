"""Fault switches do what they say: link drop and restore (as MAVSDK sees it), packet loss in
each direction (measured), latency (measured), a crashed vehicle, a failed battery."""

from __future__ import annotations

import asyncio
import math
import time

import pytest
from mavsdk.asyncio import Configuration, Mavsdk
from mavsdk.component_type import ComponentType
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.faults import parse_fault
from sitl.spec import parse_vehicles
from tests.sitl.sim_support import MavClient, running_world

pytestmark = pytest.mark.timeout(90)
ACCEPTED = mav.MAV_RESULT_ACCEPTED


@pytest.mark.e2e
async def test_mavsdk_sees_the_link_lost_within_3_s_and_back_after_restore() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=1) as world:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as drone_kit:
            await drone_kit.add_any_connection(
                f"tcpout://127.0.0.1:{world.vehicles[0].config.tcp_port}")
            system = await drone_kit.first_autopilot(timeout_s=10)
            assert system is not None
            states = system.is_connected_state()

            async def next_state(expected: bool) -> float:
                async for connected in states:
                    if connected is expected:
                        return time.monotonic()
                raise AssertionError("stream ended")

            assert await system.is_connected()
            await asyncio.sleep(1.5)
            dropped_at = time.monotonic()
            world.drop_link(1)
            lost_at = await asyncio.wait_for(next_state(False), 6)
            # MAVSDK declares the link lost 3 s after the last heartbeat it got (<= 1 s before)
            assert 1.8 <= lost_at - dropped_at <= 3.6
            world.restore_link(1)
            restored_at = time.monotonic()
            back_at = await asyncio.wait_for(next_state(True), 4)
            assert back_at - restored_at <= 2.0
            await states.aclose()


async def test_outgoing_packet_loss_is_near_the_set_percentage() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=4, seed=7) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await c.recv("HEARTBEAT", 2)
        assert await c.set_interval(1, mav.MAVLINK_MSG_ID_SYSTEM_TIME, 50) == ACCEPTED
        world.set_packet_loss(1, 0.0, 30.0)
        await asyncio.sleep(0.3)
        c.drain()
        start = time.monotonic()
        await asyncio.sleep(3.0)
        got = [m.time_boot_ms for t, m in c.received
               if t >= start and m.get_type() == "SYSTEM_TIME"]
        sent = (got[-1] - got[0]) / 20 + 1  # one every 20 simulated ms
        loss_pct = 100 * (1 - len(got) / sent)
        assert sent > 400
        assert abs(loss_pct - 30.0) < 6.0, loss_pct
        await c.aclose()


async def test_incoming_packet_loss_is_near_the_set_percentage() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=1, seed=3) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await c.recv("HEARTBEAT", 2)
        world.set_packet_loss(1, 40.0, 0.0)
        n = 500
        for i in range(n):
            c.send(c.mav.command_long_encode(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                             mav.MAVLINK_MSG_ID_SYSTEM_TIME, 0, 0, 0, 0, 0, 0))
            if i % 50 == 0:
                await asyncio.sleep(0.01)
        await asyncio.sleep(0.5)
        acks = sum(1 for _, m in c.received if m.get_type() == "COMMAND_ACK")
        loss_pct = 100 * (1 - acks / n)
        assert abs(loss_pct - 40.0) < 7.0, loss_pct
        await c.aclose()


async def test_added_latency_delays_both_directions() -> None:
    async with running_world(parse_vehicles("rover:1"), speedup=1) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await c.recv("HEARTBEAT", 3)
        start = time.monotonic()
        await c.command(1, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
        baseline_s = time.monotonic() - start
        world.set_latency(1, 0.25)
        start = time.monotonic()
        await c.command(1, mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
        round_trip_s = time.monotonic() - start
        assert 0.5 <= round_trip_s <= 0.5 + baseline_s + 0.15
        await c.aclose()


async def test_a_crashed_vehicle_goes_away_and_the_others_keep_flying() -> None:
    async with running_world(parse_vehicles("copter:2"), speedup=2) as world:
        c1 = await MavClient.connect(world.vehicles[0].config.tcp_port)
        c2 = await MavClient.connect(world.vehicles[1].config.tcp_port)
        await c1.recv("HEARTBEAT", 2)
        await c2.recv("HEARTBEAT", 2)
        world.crash(2)
        await asyncio.sleep(0.3)
        c2.drain()
        with pytest.raises(TimeoutError):
            await c2.recv("HEARTBEAT", 1.5)
        with pytest.raises(OSError):
            await MavClient.connect(world.vehicles[1].config.tcp_port)  # its server is gone
        assert await c1.command(1, mav.MAV_CMD_REQUEST_MESSAGE, 0) == ACCEPTED
        await c1.recv("HEARTBEAT", 1.5)
        await c1.aclose()
        await c2.aclose()


async def test_battery_failure_is_reported_and_runs_the_failsafe() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=10,
                             position_delay_s=0.5) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await c.recv("HOME_POSITION", 3, ever=True)
        for msg_id in (mav.MAVLINK_MSG_ID_BATTERY_STATUS, mav.MAVLINK_MSG_ID_SYS_STATUS,
                       mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
            await c.set_interval(1, msg_id, 5)
        c.send(c.mav.param_set_encode(1, 1, b"BATT_FS_CRT_ACT", 1, mav.MAV_PARAM_TYPE_INT8))
        await c.recv("PARAM_VALUE", 1, lambda m: m.param_id == "BATT_FS_CRT_ACT")
        assert await c.set_mode(1, 4) == ACCEPTED
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert await c.command(1, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 20.0) == ACCEPTED
        await c.recv("GLOBAL_POSITION_INT", 20, lambda m: m.relative_alt > 19_000)
        healthy = await c.recv("BATTERY_STATUS", 2)
        assert 0 < healthy.battery_remaining < 100 and healthy.current_consumed > 0
        world.fail_battery(1)
        failed = await c.recv("BATTERY_STATUS", 2, lambda m: m.battery_remaining == 0)
        assert failed.fault_bitmask & mav.MAV_BATTERY_FAULT_DEEP_DISCHARGE
        status = await c.recv("SYS_STATUS", 2)
        assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_BATTERY
        hb = await c.recv("HEARTBEAT", 2, lambda m: m.custom_mode == 9)  # LAND
        assert hb.system_status == mav.MAV_STATE_CRITICAL
        await c.aclose()


async def test_energy_used_in_flight_shows_in_battery_status() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=20,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await c.recv("HOME_POSITION", 3, ever=True)
        await c.set_interval(1, mav.MAVLINK_MSG_ID_BATTERY_STATUS, 2)
        on_ground = await c.recv("BATTERY_STATUS", 2)
        await c.set_mode(1, 4)
        await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        await c.command(1, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 10.0)
        await asyncio.sleep(3.0)  # 60 simulated seconds
        c.drain()
        flying = await c.recv("BATTERY_STATUS", 2)
        assert flying.current_battery > 10 * max(on_ground.current_battery, 1)  # hover >> idle
        # the reported energy (hJ) and charge (mAh) agree with the physics' integral
        assert math.isclose(flying.energy_consumed * 100, v.state.energy_used_j, rel_tol=0.1)
        mah = v.state.energy_used_j / v.phys.battery_nominal_v / 3.6
        assert math.isclose(flying.current_consumed, mah, rel_tol=0.1)
        await c.aclose()


def test_fault_text_parses_and_refuses_nonsense() -> None:
    assert parse_fault("loss:2:20:5@30").args == (20.0, 5.0)
    assert parse_fault("loss:2:20@30").at_s == 30.0
    assert parse_fault("drop:3").sysid == 3
    for bad in ("explode:1", "drop:x", "loss:1", "drop:1:2", "latency:0:1", "crash:300"):
        with pytest.raises(ValueError):
            parse_fault(bad)
