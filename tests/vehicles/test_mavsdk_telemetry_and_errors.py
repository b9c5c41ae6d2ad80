"""MAVLink -> Telemetry conversion, the newest-only stream, and MAVSDK error translation."""

from __future__ import annotations

import asyncio
import json
import math
import threading
from dataclasses import dataclass

import pytest
from mavsdk.plugins.action import ActionError, ActionResult
from mavsdk.plugins.mission_raw import MissionRawError, MissionRawResult
from mavsdk.plugins.offboard import OffboardError, OffboardResult

from gcs.errors import CommandRejected, InputError, LinkLost, VehicleTimeout
from gcs.geo import GeoPoint, LocalFrame
from gcs.vehicles import mavsdk_errors
from gcs.vehicles.ardupilot import ArduCopter
from gcs.vehicles.base import VehicleKind
from gcs.vehicles.fleet import parse_address_line
from gcs.vehicles.mavsdk_hub import normalize_url
from gcs.vehicles.mavsdk_telemetry import TelemetryCache

ORIGIN = GeoPoint(-35.363261, 149.165230, 584.0)
FRAME = LocalFrame(ORIGIN)


@dataclass
class Msg:  # what MAVSDK's MavlinkDirect hands to the callback
    message_name: str
    fields: dict
    system_id: int = 2
    component_id: int = 1

    @property
    def fields_json(self) -> str:
        return json.dumps({"message_name": self.message_name, **self.fields})


def position_msg(point: GeoPoint, time_boot_ms: int, vel_ned_cm_s=(0, 0, 0), hdg_cdeg=0):
    return Msg("GLOBAL_POSITION_INT", {
        "time_boot_ms": time_boot_ms, "lat": round(point.lat_deg * 1e7),
        "lon": round(point.lon_deg * 1e7), "alt": round(point.alt_m * 1000),
        "relative_alt": round((point.alt_m - ORIGIN.alt_m) * 1000),
        "vx": vel_ned_cm_s[0], "vy": vel_ned_cm_s[1], "vz": vel_ned_cm_s[2], "hdg": hdg_cdeg})


def make_cache(kind: VehicleKind = VehicleKind.COPTER) -> TelemetryCache:
    return TelemetryCache(asyncio.get_running_loop(), "copter-2", kind, FRAME,
                          ArduCopter().mode_name, system_id=2)


def from_thread(fn, *args) -> None:
    """Call like MAVSDK does: from a thread that is not the event loop's."""
    thread = threading.Thread(target=fn, args=args)
    thread.start()
    thread.join()


async def next_snapshot(stream, timeout_s: float = 2.0):
    return await asyncio.wait_for(anext(stream), timeout_s)


async def test_a_position_message_becomes_a_local_frame_snapshot() -> None:
    cache = make_cache()
    stream = cache.snapshots()
    pending = asyncio.ensure_future(next_snapshot(stream))
    await asyncio.sleep(0)
    target = FRAME.to_geo(FRAME.to_enu(GeoPoint(-35.3622, 149.1660, 604.0)))
    from_thread(cache.on_message, Msg("HEARTBEAT", {"custom_mode": 4, "base_mode": 128 | 1}))
    from_thread(cache.on_message, Msg("EXTENDED_SYS_STATE", {"landed_state": 2}))
    from_thread(cache.on_message, Msg("BATTERY_STATUS", {"battery_remaining": 83,
                                                         "energy_consumed": 7200}))
    from_thread(cache.on_message, position_msg(target, 12345, (300, -400, 100), 9000))
    snap = await pending
    expected = FRAME.to_enu(target)
    assert math.dist((snap.position.x_m, snap.position.y_m, snap.position.z_m),
                     (expected.x_m, expected.y_m, expected.z_m)) < 0.01
    assert snap.time_s == pytest.approx(12.345)
    assert snap.velocity_enu_m_s == pytest.approx((-4.0, 3.0, -1.0))  # NED cm/s -> ENU m/s
    assert snap.heading_rad == pytest.approx(0.0, abs=1e-9)  # compass 90 deg is east
    assert snap.mode == "GUIDED" and snap.armed and snap.in_air and snap.link_ok
    assert snap.battery_remaining_frac == pytest.approx(0.83)
    assert snap.energy_used_wh == pytest.approx(7200 * 100 / 3600)  # hJ -> Wh
    await stream.aclose()


async def test_messages_from_other_systems_or_components_are_ignored() -> None:
    cache = make_cache()
    cache.on_message(Msg("HEARTBEAT", {"custom_mode": 6, "base_mode": 0}, system_id=3))
    cache.on_message(Msg("HEARTBEAT", {"custom_mode": 6, "base_mode": 0}, component_id=154))
    cache.on_message(Msg("HEARTBEAT", {"base_mode": 0}))  # malformed: no custom_mode
    assert cache.custom_mode is None


async def test_a_slow_consumer_gets_the_newest_snapshot_not_a_backlog() -> None:
    cache = make_cache()
    stream = cache.snapshots()
    first = asyncio.ensure_future(next_snapshot(stream))
    await asyncio.sleep(0)
    for ms in range(1000, 1010):
        cache.on_message(position_msg(ORIGIN, ms))
        await asyncio.sleep(0)
    assert (await first).time_s == pytest.approx(1.000)
    for ms in range(2000, 2050):  # the consumer is busy: 50 arrive, it wants only the last
        cache.on_message(position_msg(ORIGIN, ms))
        await asyncio.sleep(0)
    assert (await next_snapshot(stream)).time_s == pytest.approx(2.049)
    await stream.aclose()


async def test_a_new_subscriber_waits_for_the_next_message() -> None:
    cache = make_cache()
    cache.on_message(position_msg(ORIGIN, 5000))
    await asyncio.sleep(0.01)
    assert cache.latest is not None and cache.latest.time_s == pytest.approx(5.0)
    stream = cache.snapshots()
    with pytest.raises(TimeoutError):
        await next_snapshot(stream, timeout_s=0.1)


async def test_link_loss_and_return_publish_snapshots_and_close_ends_streams() -> None:
    cache = make_cache()
    cache.on_message(position_msg(ORIGIN, 1000))
    await asyncio.sleep(0.01)
    stream = cache.snapshots()
    pending = asyncio.ensure_future(next_snapshot(stream))
    await asyncio.sleep(0)
    from_thread(cache.on_connected, False)
    assert (await pending).link_ok is False
    from_thread(cache.on_connected, True)
    assert (await next_snapshot(stream)).link_ok is True
    cache.close()
    with pytest.raises(StopAsyncIteration):
        await next_snapshot(stream)


async def test_rovers_are_never_in_the_air_and_unknown_values_stay_none() -> None:
    cache = make_cache(VehicleKind.ROVER)
    cache.on_message(Msg("HEARTBEAT", {"custom_mode": 10, "base_mode": 128}))
    cache.on_message(Msg("BATTERY_STATUS", {"battery_remaining": -1, "energy_consumed": -1}))
    cache.on_message(position_msg(GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg, 700.0), 10,
                                  hdg_cdeg=65535))
    await asyncio.sleep(0.01)
    snap = cache.latest
    assert snap is not None and not snap.in_air
    assert snap.battery_remaining_frac is None and snap.energy_used_wh is None


async def test_status_texts_explain_refusals() -> None:
    cache = make_cache()
    cache.on_message(Msg("STATUSTEXT", {"severity": 3, "text": "PreArm: Need Position Estimate"}))
    assert cache.recent_status_texts() == ["PreArm: Need Position Estimate"]


@pytest.mark.parametrize(("exc", "kind", "words"), [
    (ActionError(ActionResult.COMMAND_DENIED, "arm()"), CommandRejected,
     "refused (command denied)"),
    (ActionError(ActionResult.TIMEOUT, "takeoff()"), VehicleTimeout, "no answer"),
    (ActionError(ActionResult.NO_SYSTEM, "arm()"), LinkLost, "not reachable"),
    (OffboardError(OffboardResult.NO_SETPOINT_SET, "start()"), CommandRejected, "no setpoint set"),
    (MissionRawError(MissionRawResult.TOO_MANY_MISSION_ITEMS, "upload_mission()"),
     CommandRejected, "too many mission items"),
    (RuntimeError("no result attribute"), CommandRejected, "MAVSDK gave no reason"),
])
def test_mavsdk_errors_become_project_errors_with_a_sentence(exc, kind, words) -> None:
    error = mavsdk_errors.translate(exc, "arming", "copter-1", ["PreArm: Throttle too high"])
    assert type(error) is kind
    text = str(error)
    assert text.startswith("copter-1: arming ") and words in text and text.endswith(".")
    assert "PreArm: Throttle too high" in text


def test_command_acks_map_mav_results() -> None:
    assert mavsdk_errors.ack_error(0, "repositioning", "plane-1") is None
    denied = mavsdk_errors.ack_error(2, "repositioning", "plane-1")
    assert isinstance(denied, CommandRejected) and "(denied)" in str(denied)
    assert "(unsupported)" in str(mavsdk_errors.ack_error(3, "x", "plane-1"))
    assert "result 9" in str(mavsdk_errors.ack_error(9, "x", "plane-1"))


def test_tcp_urls_are_spelled_the_way_mavsdk_4_wants() -> None:
    assert normalize_url("tcp://127.0.0.1:5760") == "tcpout://127.0.0.1:5760"
    assert normalize_url("udpin://0.0.0.0:14550") == "udpin://0.0.0.0:14550"


def test_launcher_address_lines_give_kind_system_id_and_url() -> None:
    builtin = parse_address_line("plane sysid 3: tcp://127.0.0.1:5780 udp://127.0.0.1:14570")
    assert (builtin.kind, builtin.system_id, builtin.url) == (
        VehicleKind.PLANE, 3, "tcpout://127.0.0.1:5780")
    assert builtin.udp_url == "udpout://127.0.0.1:14570"
    real = parse_address_line("copter sysid 1: tcp://127.0.0.1:5760")  # real SITL: no UDP
    assert (real.kind, real.system_id, real.udp_url) == (VehicleKind.COPTER, 1, None)
    for bad in ("copter sysid x: tcp://a:1", "boat sysid 1: tcp://127.0.0.1:5760", ""):
        with pytest.raises(InputError):
            parse_address_line(bad)


def _times_after(cache: TelemetryCache, times_ms: list[int]) -> list[float]:
    """Feed positions at home with these time_boot_ms; the snapshot time after each."""
    out = []
    for t_ms in times_ms:
        cache.on_message(position_msg(ORIGIN, t_ms))
        snap = cache._snapshot()
        out.append(snap.time_s if snap is not None else math.nan)
    return out


async def test_a_one_off_clock_jump_is_dropped_and_a_reboot_is_taken_from_its_second_message(
    caplog: pytest.LogCaptureFixture,
) -> None:
    cache = make_cache()
    with caplog.at_level("WARNING", logger="gcs.vehicles.mavsdk_telemetry"):
        # 2^32 - 1 and 0 each once between good ones: dropped, the clock goes on
        assert _times_after(cache, [60_000, 60_100, 2**32 - 1, 60_200, 0, 60_300]) == \
            pytest.approx([60.0, 60.1, 60.1, 60.2, 60.2, 60.3])
        # a reboot: the clock restarts and counts on; the first message is held, then taken
        assert _times_after(cache, [1_000, 1_100, 1_200]) == pytest.approx([60.3, 1.1, 1.2])
    drops = [r for r in caplog.records if "dropping" in r.getMessage()]
    assert len(drops) == 1  # warned once; the others at debug
    assert any("restarted" in r.getMessage() for r in caplog.records)


async def test_impossible_positions_keep_the_previous_snapshot() -> None:
    cache = make_cache()
    far = GeoPoint(ORIGIN.lat_deg + 1.0, ORIGIN.lon_deg, ORIGIN.alt_m)  # 111 km north
    deep = GeoPoint(ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m - 100_001.0)
    near = GeoPoint(ORIGIN.lat_deg + 0.5, ORIGIN.lon_deg, ORIGIN.alt_m + 99_000.0)  # 56 km
    cache.on_message(position_msg(ORIGIN, 1_000))
    for i, bad in enumerate((GeoPoint(0.0, 0.0, 0.0), far, deep)):
        cache.on_message(position_msg(bad, 1_100 + 100 * i))
        snap = cache._snapshot()
        assert snap is not None and snap.time_s == pytest.approx(1.0)
        assert abs(snap.position.x_m) < 0.01 and abs(snap.position.y_m) < 0.01
    cache.on_message(position_msg(near, 2_000))  # far but possible: taken
    snap = cache._snapshot()
    assert snap is not None and 50_000 < snap.position.y_m < 60_000


async def test_no_fix_yet_is_said_once_at_info_and_impossible_values_are_warnings(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """Every vehicle reports lat = lon = 0 right after boot (no fix yet): a new user's first
    screen should not be a warning per vehicle.  Dropped all the same."""
    cache = make_cache()
    with caplog.at_level("DEBUG", logger="gcs.vehicles.mavsdk_telemetry"):
        for t_ms in (100, 200, 300):
            cache.on_message(position_msg(GeoPoint(0.0, 0.0, ORIGIN.alt_m), t_ms))
        assert cache._snapshot() is None
        far = GeoPoint(ORIGIN.lat_deg + 5.0, ORIGIN.lon_deg, ORIGIN.alt_m)  # ~550 km
        cache.on_message(position_msg(far, 400))
    drops = [(r.levelname, r.getMessage()) for r in caplog.records
             if "dropping" in r.getMessage()]
    assert [level for level, _ in drops] == ["INFO", "DEBUG", "DEBUG", "WARNING"]
    assert "no position fix" in drops[0][1] and "100 km" in drops[3][1]
