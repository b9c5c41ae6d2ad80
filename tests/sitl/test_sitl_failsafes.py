"""The built-in simulator's own failsafes (ArduPilot's parameters, ArduPilot's answers) and its
freeze switch (a real instance's SIGSTOP / SIGCONT), each against a ground station over TCP.

The numbers (mode, STATUSTEXT, timing in the vehicle's clock) are those real ArduCopter 4.7 SITL
gave for the same parameters (``tests/reliability/failsafe_probe.py``, docs/reliability.md).
"""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.failsafes import DEAD_RECKONING_S, EKF_CHECK_S
from sitl.faults import parse_fault
from sitl.spec import parse_vehicles
from tests.sitl.sim_support import MavClient, running_world

pytestmark = pytest.mark.timeout(60)
ACCEPTED = mav.MAV_RESULT_ACCEPTED
GUIDED, RTL, LAND = 4, 6, 9
SPEEDUP = 20


async def _flying(c: MavClient) -> None:
    await c.recv("HOME_POSITION", 3, ever=True)
    for msg_id in (mav.MAVLINK_MSG_ID_HEARTBEAT, mav.MAVLINK_MSG_ID_SYS_STATUS,
                   mav.MAVLINK_MSG_ID_GPS_RAW_INT, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        assert await c.set_interval(1, msg_id, 4) == ACCEPTED
    assert await c.set_mode(1, GUIDED) == ACCEPTED
    assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert await c.command(1, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, 20.0) == ACCEPTED
    await c.recv("GLOBAL_POSITION_INT", 20, lambda m: m.relative_alt > 19_000)


async def _set(c: MavClient, name: str, value: float, ptype: int = mav.MAV_PARAM_TYPE_REAL32
               ) -> Any:
    c.send(c.mav.param_set_encode(1, 1, name.encode(), value, ptype))
    return await c.recv("PARAM_VALUE", 2, lambda m: m.param_id == name)


def _boot_s(c: MavClient) -> float:
    """The vehicle's clock: the newest time_boot_ms it sent."""
    return max(m.time_boot_ms for _, m in c.received if getattr(m, "time_boot_ms", 0)) / 1000


async def test_low_battery_voltage_runs_the_battery_failsafe_after_its_timer() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=SPEEDUP,
                             position_delay_s=0.5) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await _flying(c)
        for name, value in (("BATT_LOW_VOLT", 10.5), ("BATT_LOW_TIMER", 2),
                            ("BATT_FS_LOW_ACT", 2)):
            assert (await _set(c, name, value)).param_value == value
        assert (await _set(c, "SIM_BATT_VOLTAGE", 9.5)).param_value == pytest.approx(9.5)
        set_at = _boot_s(c)
        status = await c.recv("SYS_STATUS", 2)
        assert 9000 < status.voltage_battery < 9500  # the pack reads below the low voltage
        text = await c.recv("STATUSTEXT", 5, lambda m: "Battery 1 is low" in m.text)
        assert text.severity == mav.MAV_SEVERITY_WARNING
        low_at = _boot_s(c)
        # BATT_LOW_TIMER later, in the vehicle's clock, give or take the 4 Hz stream's 0.25 s
        # (real ArduCopter: 1.75 s after the confirmation was seen, twice)
        assert 2.0 - 0.25 <= low_at - set_at <= 2.0 + 0.5
        said = await c.recv("STATUSTEXT", 2)
        assert said.text == "Battery Failsafe"
        await c.recv("HEARTBEAT", 2, lambda m: m.custom_mode == RTL)  # BATT_FS_LOW_ACT = 2
        # a failsafe only rises: nothing more while the voltage stays low
        seen = len(c.received)
        await asyncio.sleep(15.0 / SPEEDUP)
        assert not [m for _, m in c.received[seen:]
                    if m.get_type() == "STATUSTEXT" and "Battery" in m.text]
        await c.aclose()


async def test_gps_off_loses_the_position_and_the_ekf_failsafe_lands() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=SPEEDUP,
                             position_delay_s=0.5) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await _flying(c)
        off = await _set(c, "SIM_GPS1_ENABLE", 0, mav.MAV_PARAM_TYPE_INT8)
        assert off.param_value == 0
        off_at = _boot_s(c)
        await c.recv("GPS_RAW_INT", 2, lambda m: m.fix_type < mav.GPS_FIX_TYPE_2D_FIX)
        assert _boot_s(c) - off_at <= 0.5  # no fix at once (real: within 0.25 s)
        assert (await c.recv("HEARTBEAT", 2)).custom_mode == GUIDED  # dead-reckoning still
        await c.recv("STATUSTEXT", 20, lambda m: m.text == "EKF variance")
        failsafe_at = _boot_s(c)
        # (the time it was switched off is seen by a 4 Hz stream: up to 0.25 s late)
        assert DEAD_RECKONING_S + EKF_CHECK_S - 0.25 <= failsafe_at - off_at \
            <= DEAD_RECKONING_S + EKF_CHECK_S + 0.5  # real ArduCopter: 7.5 and 7.75 s
        said = await c.recv("STATUSTEXT", 2, lambda m: "EKF Failsafe" in m.text)
        assert said.text == "EKF Failsafe: changed to LAND Mode"
        await c.recv("HEARTBEAT", 2, lambda m: m.custom_mode == LAND)
        assert await c.set_mode(1, GUIDED) != ACCEPTED  # no position: GUIDED refused
        # but its estimate is still sent (ArduPilot's last position, never 0, 0)
        estimate = await c.recv("GLOBAL_POSITION_INT", 2)
        assert abs(estimate.lat / 1e7 - (-35.363261)) < 0.01 and estimate.lon != 0
        landed = await c.recv("STATUSTEXT", 20, lambda m: "Land complete" in m.text)
        assert landed is not None
        await c.aclose()


async def test_a_frozen_vehicle_is_silent_its_clock_stands_and_it_goes_on_after_thaw() -> None:
    async with running_world(parse_vehicles("copter:2"), speedup=SPEEDUP,
                             position_delay_s=0.5) as world:
        c1 = await MavClient.connect(world.vehicles[0].config.tcp_port)
        c2 = await MavClient.connect(world.vehicles[1].config.tcp_port, sysid=254)
        for sysid, c in ((1, c1), (2, c2)):
            await c.recv("HEARTBEAT", 2)
            assert await c.set_interval(sysid, mav.MAVLINK_MSG_ID_SYSTEM_TIME, 4) == ACCEPTED
        before = await c1.recv("SYSTEM_TIME", 2)
        parse_fault("freeze:1").apply(world)  # as typed in the simulator's console
        frozen_world_s = world.sim_time_s
        c1.drain()
        c1.send(c1.mav.command_long_encode(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                           mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0))
        await asyncio.sleep(10.0 / SPEEDUP)  # 10 s of simulated time
        assert world.sim_time_s - frozen_world_s >= 9.0
        assert c1.queue.empty()  # nothing at all, not even the answer to its command
        await c2.recv("SYSTEM_TIME", 1)  # the other vehicle goes on
        parse_fault("thaw:1").apply(world)
        ack = await c1.recv("COMMAND_ACK", 2)  # what it was sent meanwhile is read now
        assert ack.command == mav.MAV_CMD_REQUEST_MESSAGE
        after = await c1.recv("SYSTEM_TIME", 2)
        # its clock went on from where it stopped: behind the world by the time it was frozen
        assert 0 < after.time_boot_ms - before.time_boot_ms < 2_000
        assert world.vehicles[0].now_s < world.vehicles[1].now_s - 8.0
        await c1.aclose()
        await c2.aclose()
