"""The conformance dialogue: what a ground station sees from one simulated vehicle.

Run as a script (``python tests/sitl/conformance_probe.py BACKEND VEHICLE OUT.json``) it starts
``python -m sitl --backend BACKEND --vehicles VEHICLE:1`` at :data:`SPEEDUP`, speaks a fixed
MAVLink dialogue to it with pymavlink over TCP (SERIAL0 on the base port, a second ground
station on SERIAL1 = base + 2) and writes what came back as JSON: command results, parameter
names and types, streamed message sets and rates per channel (in vehicle time), the mission
protocol, mode numbers, arming checks, home.  Real SITL is run by the caller inside a
loopback-only network namespace; the built-in simulator needs none.
"""

from __future__ import annotations

import json
import os
import pathlib
import socket
import struct
import subprocess
import sys
import tempfile
import time
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

SPEEDUP = 5.0
HOME = (-35.363261, 149.165230, 584.0, 353.0)
GUIDED = {"copter": 4, "rover": 15}
STREAM_HZ = 4
RATE_WINDOW_S = 8.0  # vehicle seconds over which stream rates are counted


class Link:
    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                               source_component=190, autoreconnect=False)
        self.log: list[Any] = []

    def recv(self, types: str | tuple[str, ...], timeout_wall_s: float,
             cond: Any = None) -> Any:
        types = (types,) if isinstance(types, str) else types
        deadline = time.monotonic() + timeout_wall_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            self.log.append(msg)
            if msg.get_type() in types and (cond is None or cond(msg)):
                return msg
        return None

    def drain(self, wall_s: float) -> list[Any]:
        got: list[Any] = []
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is not None:
                got.append(msg)
        self.log.extend(got)
        return got

    def command(self, cmd: int, *params: float, timeout_s: float = 3.0) -> int | None:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.recv("COMMAND_ACK", timeout_s, lambda m: m.command == cmd)
        return None if ack is None else int(ack.result)

    @property
    def mav(self) -> Any:
        return self.conn.mav


def _rates(msgs: list[Any]) -> dict[str, float]:
    """Messages per vehicle second, the span measured by the vehicle's own time_boot_ms."""
    stamps = [m.time_boot_ms for m in msgs if hasattr(m, "time_boot_ms") and m.time_boot_ms]
    if len(stamps) < 2:
        return {}
    span_s = (max(stamps) - min(stamps)) / 1000.0
    if span_s <= 0:
        return {}
    counts: dict[str, int] = {}
    for m in msgs:
        if m.get_type() != "BAD_DATA":
            counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    return {k: round(v / span_s, 2) for k, v in sorted(counts.items())}


def _params(link: Link) -> dict[str, Any]:
    link.mav.param_request_list_send(1, 1)
    seen: dict[str, int] = {}
    count = None
    deadline = time.monotonic() + 60.0
    quiet_since = time.monotonic()
    while time.monotonic() < deadline:
        msg = link.conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
        if msg is None:
            if count is not None and (len(seen) >= count or time.monotonic() - quiet_since > 3):
                break
            continue
        quiet_since = time.monotonic()
        count = msg.param_count
        seen[msg.param_id] = int(msg.param_type)
    return {"count": count, "received": len(seen), "types": dict(sorted(seen.items()))}


def _ftp(link: Link) -> dict[str, Any]:
    """MAVFTP OpenFileRO @PARAM/param.pck: what answers (opcode 128 ACK / 129 NAK)."""
    path = b"@PARAM/param.pck"
    payload = struct.pack("<HBBBBBBI", 1, 0, 4, len(path), 0, 0, 0, 0) + path
    payload += bytes(251 - len(payload))
    t0 = time.monotonic()
    link.mav.file_transfer_protocol_send(0, 1, 1, list(payload))
    msg = link.recv("FILE_TRANSFER_PROTOCOL", 3.0)
    if msg is None:
        return {"answered": False}
    data = bytes(msg.payload)
    return {"answered": True, "opcode": data[3], "req_opcode": data[5],
            "wall_s": round(time.monotonic() - t0, 2)}


def _mission_upload(link: Link, items: list[tuple[float, float, float]],
                    frame: int = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) -> dict[str, Any]:
    link.mav.mission_count_send(1, 1, len(items), 0)
    requests: list[str] = []
    ack = None
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        msg = link.recv(("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"), 2.0)
        if msg is None:
            break
        if msg.get_type() == "MISSION_ACK":
            ack = int(msg.type)
            break
        requests.append(f"{msg.get_type()}:{msg.seq}")
        lat, lon, alt = items[msg.seq]
        link.mav.mission_item_int_send(
            1, 1, msg.seq, frame, mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
            int(lat * 1e7), int(lon * 1e7), alt, 0)
    return {"requests": requests, "ack": ack}


def _mission_download(link: Link) -> dict[str, Any]:
    link.mav.mission_request_list_send(1, 1, 0)
    count = link.recv("MISSION_COUNT", 3.0)
    if count is None:
        return {"count": None}
    items = []
    for seq in range(count.count):
        link.mav.mission_request_int_send(1, 1, seq, 0)
        item = link.recv("MISSION_ITEM_INT", 3.0, lambda m, s=seq: m.seq == s)
        items.append(None if item is None else {"seq": item.seq, "frame": item.frame,
                                                "command": item.command})
    link.mav.mission_ack_send(1, 1, 0, 0)
    return {"count": count.count, "items": items}


def _mission_current(link: Link) -> dict[str, Any] | None:
    link.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_MISSION_CURRENT)
    msg = link.recv("MISSION_CURRENT", 3.0)
    if msg is None:
        return None
    return {"seq": msg.seq, "total": msg.total, "mission_state": msg.mission_state,
            "mission_mode": msg.mission_mode}


def probe(port: int, vehicle: str) -> dict[str, Any]:
    out: dict[str, Any] = {"vehicle": vehicle}
    a = Link(port)
    hb = a.recv("HEARTBEAT", 20.0, lambda m: m.get_srcSystem() == 1)
    out["heartbeat_disarmed"] = {"type": hb.type, "autopilot": hb.autopilot,
                                 "base_mode": hb.base_mode, "custom_mode": hb.custom_mode,
                                 "mavlink_version": hb.mavlink_version}
    out["arm_at_boot"] = a.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    out["default_streams"] = sorted({m.get_type() for m in a.drain(3.0)} - {"BAD_DATA"})
    a.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    ver = a.recv("AUTOPILOT_VERSION", 3.0)
    out["autopilot_version"] = None if ver is None else {
        "capabilities": ver.capabilities, "flight_sw_version": ver.flight_sw_version}
    a.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, STREAM_HZ, 1)
    # a second ground station on SERIAL1: its own channel, its own stream rates
    b: Link | None = None
    try:
        socket.create_connection(("127.0.0.1", port + 2), timeout=1).close()
        b = Link(port + 2)
    except OSError:
        out["serial1"] = None
    if b is not None:
        got_b = b.drain(RATE_WINDOW_S / SPEEDUP)
        a.drain(0.01)
        out["serial1"] = {"streams_while_serial0_asks": sorted({m.get_type() for m in got_b}
                                                               - {"BAD_DATA"})}
    msgs = a.drain(RATE_WINDOW_S / SPEEDUP)
    out["serial0_rates_hz"] = _rates(msgs)
    # replies go to the asking channel only
    if b is not None:
        b.drain(0.2)
        a.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        leaked = [m.get_type() for m in b.drain(0.5) if m.get_type() in
                  ("COMMAND_ACK", "AUTOPILOT_VERSION")]
        out["serial1"]["replies_to_serial0_seen"] = sorted(set(leaked))
    out["ftp_param_pck"] = _ftp(a)
    out["params"] = _params(a)
    # modes: an unknown one, then GUIDED
    a.drain(0.1)
    a.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99)
    ack = a.recv("COMMAND_ACK", 2.0)
    out["set_mode_unknown"] = None if ack is None else {"command": ack.command,
                                                        "result": ack.result}
    a.mav.set_mode_send(1, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED[vehicle])
    ack = a.recv("COMMAND_ACK", 2.0)
    out["set_mode_guided"] = None if ack is None else {"command": ack.command,
                                                       "result": ack.result}
    hb = a.recv("HEARTBEAT", 3.0, lambda m: m.custom_mode == GUIDED[vehicle])
    out["guided_heartbeat"] = hb is not None
    # wait for a position (EKF), then home and arming
    ekf = a.recv("EKF_STATUS_REPORT", 120.0, lambda m: m.flags & mav.EKF_PRED_POS_HORIZ_ABS
                 and m.flags & mav.EKF_POS_HORIZ_ABS)
    out["ekf_flags_with_position"] = None if ekf is None else ekf.flags
    a.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_HOME_POSITION)
    home = a.recv("HOME_POSITION", 30.0)
    out["home_error_deg"] = None if home is None else round(
        max(abs(home.latitude / 1e7 - HOME[0]), abs(home.longitude / 1e7 - HOME[1])), 6)
    sys_status = a.recv("SYS_STATUS", 3.0)
    geofence = mav.MAV_SYS_STATUS_GEOFENCE
    out["sys_status_geofence"] = None if sys_status is None else {
        "present": bool(sys_status.onboard_control_sensors_present & geofence),
        "enabled": bool(sys_status.onboard_control_sensors_enabled & geofence),
        "health": bool(sys_status.onboard_control_sensors_health & geofence)}
    arm = None
    for _ in range(30):  # arming checks pass some seconds after the EKF has a position
        arm = a.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if arm == mav.MAV_RESULT_ACCEPTED:
            break
        time.sleep(1.0 / SPEEDUP)
    out["arm"] = arm
    hb = a.recv("HEARTBEAT", 3.0, lambda m: m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    out["heartbeat_armed_guided"] = None if hb is None else {"base_mode": hb.base_mode,
                                                             "system_status": hb.system_status}
    # missions: item 0 is home; upload, download, MISSION_CURRENT
    lat, lon = HOME[0], HOME[1]
    wps = [(lat, lon, 0.0), (lat + 0.0002, lon, 10.0), (lat + 0.0002, lon + 0.0002, 10.0)]
    out["mission_upload"] = _mission_upload(a, wps)
    out["mission_download"] = _mission_download(a)
    out["mission_current"] = _mission_current(a)
    # the guided "fly here": MISSION_ITEM_INT with current = 2
    a.mav.mission_item_int_send(1, 1, 0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                mav.MAV_CMD_NAV_WAYPOINT, 2, 0, 0, 0, 0, 0,
                                int((lat + 0.0001) * 1e7), int(lon * 1e7), 5.0, 0)
    ack = a.recv("MISSION_ACK", 2.0)
    out["guided_fly_here_ack"] = None if ack is None else int(ack.type)
    out["disarm"] = a.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    for link in (a, b):
        if link is not None:
            link.conn.close()
    return out


def _wait_port(port: int, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def main() -> int:
    backend, vehicle, out_path = sys.argv[1], sys.argv[2], pathlib.Path(sys.argv[3])
    port = int(sys.argv[4]) if len(sys.argv) > 4 else 5760
    workdir = tempfile.mkdtemp(prefix="conformance-")
    home = ",".join(f"{x:g}" for x in HOME)
    argv = [sys.executable, "-m", "sitl", "--vehicles", f"{vehicle}:1", "--backend", backend,
            "--speedup", f"{SPEEDUP:g}", f"--home={home}", "--tcp-base-port", str(port),
            "--udp-base-port", "0", "--workdir", workdir]
    sim = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                           stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        assert sim.stdout is not None
        sim.stdout.readline()
        if backend == "ardupilot":
            _wait_port(port, 30)
        result = probe(port, vehicle)
    finally:
        sim.terminate()
        try:
            sim.wait(15)
        except subprocess.TimeoutExpired:
            sim.kill()
            sim.wait()
    out_path.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())


# -- comparing two probes ---------------------------------------------------------------------

SAME = ("heartbeat_disarmed", "autopilot_version", "arm_at_boot", "set_mode_unknown",
        "set_mode_guided", "guided_heartbeat", "ekf_flags_with_position", "sys_status_geofence",
        "arm", "heartbeat_armed_guided", "mission_upload", "mission_download",
        "guided_fly_here_ack", "disarm")
# What the built-in simulator deliberately does otherwise (docs/simulator.md has the table):
# it has a position after 5 s (real SITL's EKF takes tens of seconds), so home is announced
# within the first seconds; it does not simulate terrain, ESCs or TIMESYNC requests.
EARLY_POSITION = {"HOME_POSITION", "GPS_GLOBAL_ORIGIN", "STATUSTEXT"}
NOT_SIMULATED = {"TIMESYNC", "ESC_TELEMETRY_1_TO_4", "TERRAIN_REPORT", "TERRAIN_REQUEST",
                 "PARAM_VALUE", "STATUSTEXT", "GPS_GLOBAL_ORIGIN", "HOME_POSITION",
                 "RC_CHANNELS_RAW", "MCU_STATUS", "WIND", "RANGEFINDER", "DISTANCE_SENSOR",
                 "PID_TUNING", "RPM", "SCALED_PRESSURE3", "FENCE_STATUS", "GPS2_RAW",
                 "BATTERY2", "ESC_TELEMETRY_5_TO_8", "WATER_DEPTH", "EFI_STATUS"}
ONLY_WITH_EKF_ORIGIN = {"LOCAL_POSITION_NED", "POSITION_TARGET_GLOBAL_INT"}
RATE_TOLERANCE = 0.25  # relative, on rates measured in vehicle time
STREAMED_HZ = 1.0  # rates from this up are streams (lower: one-off replies and announcements)


ROVER_INITIALISING = 16  # ArduRover's mode in its first boot seconds; the builtin starts MANUAL


def compare(real: dict[str, Any], sim: dict[str, Any]) -> list[str]:
    """Every way ``sim`` differs from ``real`` beyond the deliberate differences above."""
    real = dict(real)
    if real["vehicle"] == "rover" and real["heartbeat_disarmed"]["custom_mode"] == \
            ROVER_INITIALISING:
        real["heartbeat_disarmed"] = {**real["heartbeat_disarmed"],
                                      "custom_mode": sim["heartbeat_disarmed"]["custom_mode"]}
    diffs = [f"{key}: real {real.get(key)!r}, builtin {sim.get(key)!r}"
             for key in SAME if real.get(key) != sim.get(key)]
    extra = set(sim["default_streams"]) - set(real["default_streams"]) - EARLY_POSITION
    missing = set(real["default_streams"]) - set(sim["default_streams"]) - NOT_SIMULATED
    if extra or missing:
        diffs.append(f"default streams: builtin also {sorted(extra)}, lacks {sorted(missing)}")
    r_rates, s_rates = real["serial0_rates_hz"], sim["serial0_rates_hz"]
    for name, hz in r_rates.items():
        if hz < STREAMED_HZ or name in NOT_SIMULATED:
            continue
        got = s_rates.get(name)
        if got is None or abs(got - hz) > RATE_TOLERANCE * hz:
            diffs.append(f"stream {name}: real {hz} Hz, builtin {got} Hz")
    for name, hz in s_rates.items():
        if hz >= STREAMED_HZ and name not in r_rates and name not in ONLY_WITH_EKF_ORIGIN:
            diffs.append(f"stream {name}: builtin {hz} Hz, real does not send it")
    diffs += _compare_serial1(real.get("serial1"), sim.get("serial1"), r_rates)
    if not (real["ftp_param_pck"]["answered"] and sim["ftp_param_pck"]["answered"]):
        diffs.append(f"MAVFTP: real {real['ftp_param_pck']}, builtin {sim['ftp_param_pck']}")
    elif sim["ftp_param_pck"]["wall_s"] > 1.0:
        diffs.append(f"MAVFTP answered only after {sim['ftp_param_pck']['wall_s']} s")
    r_params, s_params = real["params"]["types"], sim["params"]["types"]
    unknown = sorted(set(s_params) - set(r_params))
    if unknown:
        diffs.append(f"parameters real ArduPilot does not have: {unknown}")
    typed = sorted(n for n in s_params if n in r_params and s_params[n] != r_params[n])
    if typed:
        diffs.append("parameter types differ: " + ", ".join(
            f"{n} real {r_params[n]} builtin {s_params[n]}" for n in typed))
    if sim["params"]["count"] != sim["params"]["received"]:
        diffs.append(f"builtin parameter list incomplete: {sim['params']}")
    for key in ("total", "mission_state", "mission_mode"):
        r_mc, s_mc = real["mission_current"], sim["mission_current"]
        if (r_mc or {}).get(key) != (s_mc or {}).get(key):
            diffs.append(f"MISSION_CURRENT.{key}: real {r_mc}, builtin {s_mc}")
    for name, probe_ in (("real", real), ("builtin", sim)):
        if probe_["home_error_deg"] is None or probe_["home_error_deg"] > 1e-3:
            diffs.append(f"{name} home is {probe_['home_error_deg']} deg from --home")
    return diffs


def _compare_serial1(real: dict[str, Any] | None, sim: dict[str, Any] | None,
                     serial0_rates: dict[str, float]) -> list[str]:
    if real is None or sim is None:
        return [] if real == sim else [f"SERIAL1: real {real}, builtin {sim}"]
    diffs = []
    for name, got in (("real", real), ("builtin", sim)):
        if got["replies_to_serial0_seen"]:
            diffs.append(f"{name}: SERIAL0's replies reached SERIAL1: "
                         f"{got['replies_to_serial0_seen']}")
    # SERIAL0's requested streams must not appear on SERIAL1 (per-channel rates)
    leaked = {n for n in sim["streams_while_serial0_asks"]
              if n not in real["streams_while_serial0_asks"] and n in serial0_rates}
    if leaked:
        diffs.append(f"builtin: SERIAL0's streams reached SERIAL1: {sorted(leaked)}")
    if "HEARTBEAT" not in sim["streams_while_serial0_asks"]:
        diffs.append("builtin: no HEARTBEAT on SERIAL1")
    return diffs
