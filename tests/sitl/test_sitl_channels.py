"""Channels, as real SITL has them: per-channel stream rates and replies, one client per serial
port (a second waits), SERIAL1 for a second ground station, no UDP unless asked; and the
smaller ArduPilot behaviours the conformance probe found (MAVFTP NAK, home at arming, a mission
uploaded after a completed one starting at item 1, MISSION_CURRENT's total)."""

from __future__ import annotations

import asyncio
import struct

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import ftp
from sitl.__main__ import _parser
from sitl.spec import parse_vehicles
from tests.sitl.sim_support import MavClient, running_world

pytestmark = pytest.mark.timeout(60)
ACCEPTED = mav.MAV_RESULT_ACCEPTED


async def _types_for(c: MavClient, wall_s: float) -> set[str]:
    c.drain()
    await asyncio.sleep(wall_s)
    seen = set()
    while not c.queue.empty():
        seen.add(c.queue.get_nowait().get_type())
    return seen


async def test_stream_rates_and_replies_belong_to_the_asking_channel() -> None:
    async with running_world(parse_vehicles("copter"), speedup=5, udp=False) as world:
        v = world.vehicles[0]
        a = await MavClient.connect(v.tcp_port)
        b = await MavClient.connect(v.transport.serial_ports[0])  # SERIAL1
        await a.recv("HEARTBEAT", 3)
        await b.recv("HEARTBEAT", 3)
        assert await a.set_interval(1, mav.MAVLINK_MSG_ID_ATTITUDE, 10) == ACCEPTED
        assert "ATTITUDE" in await _types_for(a, 0.5)
        on_b = await _types_for(b, 0.5)
        assert "ATTITUDE" not in on_b and "COMMAND_ACK" not in on_b and "HEARTBEAT" in on_b
        b.send(b.mav.request_data_stream_encode(1, 1, mav.MAV_DATA_STREAM_POSITION, 4, 1))
        assert "GLOBAL_POSITION_INT" in await _types_for(b, 0.5)
        assert "GLOBAL_POSITION_INT" not in await _types_for(a, 0.5)
        # a parameter read is answered on its channel only
        b.drain()
        a.send(a.mav.param_request_read_encode(1, 1, b"MAV_SYSID", -1))
        assert (await a.recv("PARAM_VALUE", 2)).param_value == 1
        assert "PARAM_VALUE" not in await _types_for(b, 0.3)
        await a.aclose()
        await b.aclose()


async def test_serial0_serves_one_client_and_the_next_when_it_leaves() -> None:
    async with running_world(parse_vehicles("copter"), speedup=5, udp=False) as world:
        port = world.vehicles[0].tcp_port
        first = await MavClient.connect(port)
        await first.recv("HEARTBEAT", 3)
        second = await MavClient.connect(port)
        with pytest.raises(TimeoutError):
            await second.recv("HEARTBEAT", 0.6)  # waits: SERIAL0 is taken
        await first.aclose()
        await second.recv("HEARTBEAT", 3)  # served once the first has gone
        assert await second.command(1, mav.MAV_CMD_REQUEST_MESSAGE, 148) == ACCEPTED
        await second.aclose()


def test_no_udp_endpoint_unless_asked() -> None:
    assert _parser().parse_args(["--vehicles", "copter"]).udp_base_port is None
    assert _parser().parse_args(["--vehicles", "copter", "--udp-base-port", "14550"]) \
        .udp_base_port == 14550


def test_mavftp_file_requests_get_a_nak_and_resets_an_ack() -> None:
    path = b"@PARAM/param.pck"
    request = struct.pack("<HBBBBBBI", 7, 0, 4, len(path), 0, 0, 0, 0) + path  # OpenFileRO
    reply = ftp.answer(request)
    assert reply is not None and len(reply) == ftp.PAYLOAD_LEN
    seq, _session, opcode, size, req_opcode = struct.unpack_from("<HBBBB", reply)
    assert (seq, opcode, size, req_opcode) == (8, ftp.NAK, 1, 4)
    assert reply[12] == ftp.ERR_FILE_NOT_FOUND
    reset = ftp.answer(struct.pack("<HBBBBBBI", 1, 0, ftp.RESET_SESSIONS, 0, 0, 0, 0, 0))
    assert reset is not None and reset[3] == ftp.ACK
    assert ftp.answer(reply) is None  # a reply is not answered
    assert ftp.answer(b"\x00") is None


async def _upload(c: MavClient, points: list[tuple[float, float]]) -> int:
    c.send(c.mav.mission_count_encode(1, 1, len(points), 0))
    for _ in points:
        req = await c.recv("MISSION_REQUEST", 2)
        lat, lon = points[req.seq]
        c.send(c.mav.mission_item_int_encode(
            1, 1, req.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, 0,
            1, 0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 10.0, 0))
    return int((await c.recv("MISSION_ACK", 2)).type)


async def test_a_mission_after_a_completed_one_starts_at_item_1_and_current_counts_no_home(
) -> None:
    async with running_world(parse_vehicles("copter"), speedup=5, udp=False,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.tcp_port)
        await c.recv("HEARTBEAT", 3)
        lat, lon = v.position_deg
        pts = [(lat, lon), (lat + 1e-4, lon), (lat + 2e-4, lon), (lat + 3e-4, lon)]
        assert await _upload(c, pts) == mav.MAV_MISSION_ACCEPTED
        assert await c.command(1, mav.MAV_CMD_REQUEST_MESSAGE, 42) == ACCEPTED
        current = await c.recv("MISSION_CURRENT", 2)
        assert current.total == 3 and current.mission_mode == 0
        v.mission.current_seq, v.mission.complete = 3, True  # as if flown to the end
        assert await _upload(c, pts[:3]) == mav.MAV_MISSION_ACCEPTED
        assert v.mission.current_seq == 1
        v.mission.current_seq = 2  # not completed: a new upload keeps the current item
        assert await _upload(c, pts) == mav.MAV_MISSION_ACCEPTED
        assert v.mission.current_seq == 2
        await c.aclose()


async def test_home_is_reset_at_each_arming_unless_the_operator_set_it() -> None:
    async with running_world(parse_vehicles("rover"), speedup=5, udp=False,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.tcp_port)
        await c.recv("HEARTBEAT", 3)
        await c.recv("HOME_POSITION", 5, ever=True)
        arm = mav.MAV_CMD_COMPONENT_ARM_DISARM
        assert await c.command(1, arm, 1) == ACCEPTED
        assert await c.command(1, arm, 0) == ACCEPTED
        v.state = v.state.__class__(**{**_fields(v.state), "x_m": 40.0})  # it was driven away
        assert await c.command(1, arm, 1) == ACCEPTED
        assert v.home_x_m == pytest.approx(40.0)
        assert await c.command(1, arm, 0) == ACCEPTED
        lat, lon = v.origin.to_geo(-30.0, 0.0)
        assert await c.command(1, mav.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, lat, lon,
                               v.origin.alt_m) == ACCEPTED
        assert await c.command(1, arm, 1) == ACCEPTED
        assert v.home_x_m == pytest.approx(-30.0, abs=0.5)  # float32 lat/lon; it stays
        await c.aclose()


def _fields(state: object) -> dict[str, object]:
    from dataclasses import fields

    return {f.name: getattr(state, f.name) for f in fields(state)}  # type: ignore[arg-type]


async def test_guided_fly_here_is_acknowledged_and_driven_only_in_guided() -> None:
    async with running_world(parse_vehicles("rover"), speedup=5, udp=False,
                             position_delay_s=0.5) as world:
        v = world.vehicles[0]
        c = await MavClient.connect(v.tcp_port)
        await c.recv("HEARTBEAT", 3)
        await c.recv("HOME_POSITION", 5, ever=True)
        lat, lon = v.origin.to_geo(0.0, 20.0)

        async def fly_here() -> int:
            c.drain()
            c.send(c.mav.mission_item_int_encode(
                1, 1, 0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_CMD_NAV_WAYPOINT, 2, 0,
                0, 0, 0, 0, round(lat * 1e7), round(lon * 1e7), 0.0, 0))
            return int((await c.recv("MISSION_ACK", 2)).type)

        stored = v.mission.count
        assert await c.command(1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert await fly_here() == mav.MAV_MISSION_ERROR  # not in GUIDED: refused
        assert await c.set_mode(1, 15) == ACCEPTED
        assert await fly_here() == mav.MAV_MISSION_ACCEPTED
        assert v.mission.count == stored  # the stored mission is not touched
        async with asyncio.timeout(20):
            while abs(v.state.y_m - 20.0) > 2.0:
                await asyncio.sleep(0.05)
        assert abs(v.state.x_m) < 2.0
        await c.aclose()
