"""Malformed or unexpected MAVLink never ends a vehicle, and it answers what it can.

Bad CRCs, garbage bytes, truncated packets, wrong targets, unknown commands, and every message
type the vehicle handles filled with random (often absurd: NaN, inf, huge) values; afterwards
the vehicle still heartbeats and acknowledges a good command, and the world still runs.
"""

from __future__ import annotations

import asyncio
import math
import random
import socket

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.spec import parse_vehicles
from tests.sitl.sim_support import MavClient, running_world

pytestmark = pytest.mark.timeout(60)
ACCEPTED = mav.MAV_RESULT_ACCEPTED
HANDLED = ("COMMAND_LONG", "COMMAND_INT", "SET_MODE", "SET_POSITION_TARGET_LOCAL_NED",
           "SET_POSITION_TARGET_GLOBAL_INT", "TIMESYNC", "REQUEST_DATA_STREAM",
           "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET", "MISSION_COUNT",
           "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST", "MISSION_REQUEST_INT",
           "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT")
_INT_RANGES = {"uint8_t": (0, 255), "int8_t": (-128, 127), "uint16_t": (0, 65535),
               "int16_t": (-32768, 32767), "uint32_t": (0, 2**32 - 1),
               "int32_t": (-(2**31), 2**31 - 1), "uint64_t": (0, 2**64 - 1),
               "int64_t": (-(2**63), 2**63 - 1)}
_ODD_FLOATS = (math.nan, math.inf, -math.inf, 1e30, -1e30, 0.0, -1.0, 1.0)


def _random_value(rng: random.Random, ftype: str) -> float | int:
    if ftype in ("float", "double"):
        return rng.choice(_ODD_FLOATS) if rng.random() < 0.5 else rng.uniform(-1e4, 1e4)
    low, high = _INT_RANGES[ftype]
    return rng.choice((low, high, 0, 1, rng.randint(low, high)))


def _random_message(rng: random.Random, name: str, target: int) -> mav.MAVLink_message:
    cls = mav.mavlink_map[getattr(mav, f"MAVLINK_MSG_ID_{name}")]
    values = []
    for field, ftype, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths,
                                    strict=True):
        if field == "target_system":
            values.append(target)
            continue
        if field == "target_component":
            values.append(rng.choice((0, 1)))
            continue
        if ftype == "char":
            values.append(bytes(rng.randrange(32, 127) for _ in range(length)))
            continue
        values.append([_random_value(rng, ftype) for _ in range(length)] if length
                      else _random_value(rng, ftype))
    return cls(*values)


async def _still_alive(c: MavClient) -> None:
    c.drain()
    await c.recv("HEARTBEAT", 3)
    assert await c.command(1, mav.MAV_CMD_REQUEST_MESSAGE,
                           mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED


async def test_garbage_bad_crc_and_truncated_packets_are_dropped() -> None:
    async with running_world(parse_vehicles("copter:1"), speedup=2) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.config.tcp_port)
        await c.recv("HEARTBEAT", 2)
        rng = random.Random(11)
        good = c.mav.command_long_encode(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0,
                                         mav.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)
        packet = bytearray(good.pack(c.mav))
        packet[-1] ^= 0xFF  # bad CRC: must be ignored, not acked
        c.send_raw(bytes(packet))
        with pytest.raises(TimeoutError):
            await c.recv("COMMAND_ACK", 0.5)
        for _ in range(300):
            chunk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
            if rng.random() < 0.5:
                chunk = b"\xfd" + chunk  # looks like the start of a MAVLink 2 packet
            c.send_raw(chunk)
        c.send_raw(packet[: len(packet) // 2])  # truncated
        udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(100):
            udp.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 280))),
                       ("127.0.0.1", v.config.udp_port))
        udp.close()
        await asyncio.sleep(0.3)
        # the stream may still be mid-"packet" after the garbage: a valid packet resynchronises
        for _ in range(3):
            c.send(good)
        await c.recv("COMMAND_ACK", 2, lambda m: m.command == mav.MAV_CMD_REQUEST_MESSAGE)
        await _still_alive(c)
        await c.aclose()


async def test_unknown_commands_are_unsupported_and_odd_values_are_refused() -> None:
    async with running_world(parse_vehicles("copter:1,plane:1"), speedup=4,
                             position_delay_s=0.5) as world:
        c = await MavClient.connect(world.vehicles[0].config.tcp_port)
        await c.recv("HOME_POSITION", 3, ever=True)
        for unknown in (1, 9999, 31000, 65535, mav.MAV_CMD_DO_ORBIT):
            assert await c.command(1, unknown, 1, 2, 3) == mav.MAV_RESULT_UNSUPPORTED
        assert await c.set_mode(1, 999) == mav.MAV_RESULT_FAILED
        assert await c.set_mode(1, math.nan) == mav.MAV_RESULT_DENIED
        assert await c.command(1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, math.nan, 1e5) == \
            mav.MAV_RESULT_FAILED
        assert await c.set_mode(1, 4) == ACCEPTED
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert await c.command(1, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, math.nan) == \
            mav.MAV_RESULT_FAILED
        assert await c.command(1, mav.MAV_CMD_NAV_TAKEOFF, *[0] * 6, -5.0) == \
            mav.MAV_RESULT_DENIED
        assert await c.command(1, mav.MAV_CMD_DO_REPOSITION, -1, 1, 0, 0, math.nan, 149.0,
                               10.0) == mav.MAV_RESULT_DENIED
        for lat, lon in ((91.0, 0.0), (0.0, 0.0), (-35.0, 181.0)):
            assert await c.command_int(1, mav.MAV_CMD_DO_REPOSITION,
                                       mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, [-1, 1, 0, 0],
                                       lat, lon, 10.0) == mav.MAV_RESULT_DENIED
        assert await c.command(1, mav.MAV_CMD_DO_REPOSITION, -1, 1, 0, 0, -35.36, 149.16,
                               math.inf) == mav.MAV_RESULT_DENIED  # acked, nothing changed
        assert await c.command(1, mav.MAV_CMD_DO_CHANGE_SPEED, 1, math.inf) == \
            mav.MAV_RESULT_FAILED
        c.send(c.mav.mission_count_encode(1, 1, 60000, 0))
        assert (await c.recv("MISSION_ACK", 2)).type == mav.MAV_MISSION_NO_SPACE
        c.send(c.mav.mission_count_encode(1, 1, 2, 0))
        await c.recv("MISSION_REQUEST", 2)
        c.send(c.mav.mission_item_int_encode(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0))
        await c.recv("MISSION_REQUEST", 2)
        c.send(c.mav.mission_item_int_encode(1, 1, 1, 6, 16, 0, 1, math.nan, 0, 0, 0,
                                             2_000_000_000, 0, 10, 0))
        assert (await c.recv("MISSION_ACK", 2)).type != mav.MAV_MISSION_ACCEPTED
        await _still_alive(c)
        assert world.vehicles[0].armed  # nothing half-applied
        await c.aclose()


@pytest.mark.parametrize("seed", [1, 2])
async def test_random_values_in_every_handled_message_never_crash_a_vehicle(seed: int) -> None:
    async with running_world(parse_vehicles("copter:1,plane:1,rover:1"), speedup=5,
                             position_delay_s=0.5) as world:
        rng = random.Random(seed)
        clients = [await MavClient.connect(v.config.tcp_port) for v in world.vehicles]
        for c in clients:
            await c.recv("HEARTBEAT", 3)
        for _ in range(600):
            for sysid, c in enumerate(clients, start=1):
                name = rng.choice(HANDLED)
                target = rng.choice((sysid, sysid, 0, 200))
                try:
                    c.send(_random_message(rng, name, target))
                except Exception:  # a value pymavlink cannot pack: not our concern here
                    continue
            await asyncio.sleep(0.001)
        await asyncio.sleep(0.3)
        for c in clients:
            sysid = world.vehicles[clients.index(c)].sysid
            c.drain()
            await c.recv("HEARTBEAT", 3)
            assert await c.command(sysid, mav.MAV_CMD_REQUEST_MESSAGE, 148) == ACCEPTED
            await c.aclose()
        assert world._task is not None and not world._task.done()
