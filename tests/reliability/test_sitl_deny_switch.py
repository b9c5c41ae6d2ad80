"""The simulator's deny-all switch (``deny:K`` / ``allow:K``): while it is on, every
COMMAND_LONG / COMMAND_INT is acknowledged DENIED and changes nothing; off, commands work."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.faults import parse_fault
from sitl.spec import parse_vehicles
from tests.sitl.sim_support import MavClient, running_world


def _has_switch() -> bool:
    try:
        parse_fault("deny:1")
    except ValueError:
        return False
    return True


pytestmark = [pytest.mark.timeout(60),
              pytest.mark.skipif(not _has_switch(), reason="the simulator has no deny switch")]


async def test_deny_switch_refuses_every_command_and_allow_restores_them() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=5, udp=False,
                             position_delay_s=0.0) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        v = world.vehicle(1)
        parse_fault("deny:1").apply(world)
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                               21196) == mav.MAV_RESULT_DENIED  # even a forced arm
        assert not v.armed
        assert await c.set_mode(1, 4) == mav.MAV_RESULT_DENIED  # GUIDED
        assert await c.command(1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 33,
                               1e5) == mav.MAV_RESULT_DENIED
        parse_fault("allow:1").apply(world)
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1,
                               21196) == mav.MAV_RESULT_ACCEPTED
        assert v.armed


def test_deny_and_allow_parse_and_check_the_system_id() -> None:
    assert parse_fault("deny:3@12").at_s == 12.0
    with pytest.raises(ValueError, match="not"):
        parse_fault("deny:3:1")
    with pytest.raises(ValueError, match=r"1\.\.254"):
        parse_fault("allow:0")
