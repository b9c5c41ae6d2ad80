"""ArduPilot's own failsafes on one copter, as a ground station sees them: GPS lost, battery low.

Run as a script (``python -m tests.reliability.failsafe_probe BACKEND CASE OUT.json``) it starts
``python -m sitl --backend BACKEND --vehicles copter:1`` at :data:`SPEEDUP`, takes the copter up
to 20 m in GUIDED with pymavlink over TCP (SERIAL0), then sets the fault's parameters as a second
ground station on SERIAL1 (port + 2), as ``tests.reliability.ardupilot_cases`` does in flight:

* ``gps``: ``SIM_GPS1_ENABLE = 0`` (this ArduPilot, 4.7-dev, has no ``SIM_GPS_DISABLE``);
* ``battery``: ``BATT_LOW_VOLT = 10.5``, ``BATT_LOW_TIMER = 2``, ``BATT_FS_LOW_ACT = 2`` (RTL),
  then ``SIM_BATT_VOLTAGE = 9.5``.

It writes what came back, in the vehicle's own time (``time_boot_ms``) from the moment the last
parameter was confirmed: every STATUSTEXT, every mode (HEARTBEAT ``custom_mode``), the GPS fix
type, whether it was still armed / in the air at the end.  Real SITL is run by the caller inside
a loopback-only network namespace; the built-in simulator needs none.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

SPEEDUP = 5.0
HOME = "-35.363261,149.165230,584,353"
GUIDED, LAND, RTL = 4, 9, 6
TAKEOFF_ALT_M = 20.0
AFTER_S = 45.0  # vehicle seconds recorded after the fault
PARAMS: dict[str, dict[str, float]] = {
    "gps": {"SIM_GPS1_ENABLE": 0},
    "battery": {"BATT_LOW_VOLT": 10.5, "BATT_LOW_TIMER": 2, "BATT_FS_LOW_ACT": 2,
                "SIM_BATT_VOLTAGE": 9.5},
}

DEFAULTS_READ = ("FS_EKF_ACTION", "FS_EKF_THRESH", "BATT_CRT_VOLT", "BATT_FS_CRT_ACT")


class Link:
    def __init__(self, port: int, sysid: int) -> None:
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=sysid,
                                               source_component=190, autoreconnect=False)
        self.boot_ms = 0  # the newest time_boot_ms seen
        self.seen: list[Any] = []

    def pump(self, wall_s: float) -> list[Any]:
        got = []
        deadline = time.monotonic() + wall_s
        while (left := deadline - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.05))
            if msg is None or msg.get_type() == "BAD_DATA":
                continue
            if getattr(msg, "time_boot_ms", 0):
                self.boot_ms = max(self.boot_ms, int(msg.time_boot_ms))
            got.append(msg)
        self.seen += got
        return got

    def catch_up(self) -> None:
        """Read what is already waiting, without waiting: ``boot_ms`` is then the vehicle's
        clock now (within a message period)."""
        while (msg := self.conn.recv_match(blocking=False)) is not None:
            if msg.get_type() != "BAD_DATA":
                if getattr(msg, "time_boot_ms", 0):
                    self.boot_ms = max(self.boot_ms, int(msg.time_boot_ms))
                self.seen.append(msg)

    def wait(self, kind: str, wall_s: float, cond: Any = None) -> Any:
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            for msg in self.pump(0.05):
                if msg.get_type() == kind and (cond is None or cond(msg)):
                    return msg
        return None

    def command(self, cmd: int, *params: float, wall_s: float = 3.0) -> int | None:
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.wait("COMMAND_ACK", wall_s, lambda m: m.command == cmd)
        return None if ack is None else int(ack.result)


def _start(backend: str, workdir: Path) -> tuple[subprocess.Popen[str], int]:
    argv = [sys.executable, "-m", "sitl", "--backend", backend, "--vehicles", "copter:1",
            "--speedup", f"{SPEEDUP:g}", f"--home={HOME}", "--workdir", str(workdir)]
    if backend == "builtin":
        from gcs.station.sim_process import free_port_base

        argv += ["--tcp-base-port", str(free_port_base(1))]
    sim = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                           start_new_session=True)
    assert sim.stdout is not None
    line = sim.stdout.readline()  # "copter sysid 1: tcp://127.0.0.1:PORT ..."
    port = int(line.split("tcp://")[1].split()[0].rsplit(":", 1)[1])
    return sim, port


def _take_off(a: Link) -> None:
    a.wait("HEARTBEAT", 30.0)
    a.conn.mav.request_data_stream_send(1, 1, mav.MAV_DATA_STREAM_ALL, 4, 1)
    a.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HEARTBEAT, 250_000)
    deadline = time.monotonic() + 120.0
    while True:  # real ArduCopter refuses to arm until its EKF has a position
        results = (a.command(mav.MAV_CMD_DO_SET_MODE, 1, GUIDED),
                   a.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                   a.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, TAKEOFF_ALT_M))
        if results == (0, 0, 0):
            break
        texts = [m.text for m in a.seen[-300:] if m.get_type() == "STATUSTEXT"]
        assert time.monotonic() < deadline, f"GUIDED, arm, take-off: {results}; {texts[-3:]}"
        a.pump(1.0)
    up = a.wait("GLOBAL_POSITION_INT", 60.0,
                lambda m: m.relative_alt >= 0.9 * TAKEOFF_ALT_M * 1000)
    assert up is not None, "never reached the take-off altitude"
    a.pump(2.0 / SPEEDUP)


def _read_params(b: Link, names: list[str]) -> dict[str, float | None]:
    got: dict[str, float | None] = {}
    for name in names:
        b.conn.mav.param_request_read_send(1, 1, name.encode(), -1)
        msg = b.wait("PARAM_VALUE", 2.0, lambda m, n=name: m.param_id == n)
        got[name] = None if msg is None else round(float(msg.param_value), 3)
    return got


def _set_params(b: Link, params: dict[str, float], a: Link) -> list[str]:
    """PARAM_SET on ``b`` (SERIAL1), each until confirmed; ``a`` (SERIAL0) is kept read."""
    confirmed = []
    for name, value in params.items():
        for _ in range(3):
            b.conn.mav.param_set_send(1, 1, name.encode(), float(value),
                                      mav.MAV_PARAM_TYPE_REAL32)
            got = b.wait("PARAM_VALUE", 2.0, lambda m, n=name: m.param_id == n)
            a.catch_up()
            if got is not None and abs(got.param_value - value) < 1e-3:
                confirmed.append(name)
                break
    return confirmed


def probe(backend: str, case: str) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        sim, port = _start(backend, Path(tmp))
        try:
            a = Link(port, 255)
            _take_off(a)
            b = Link(port + 2, 250)  # a second ground station on SERIAL1
            b.wait("HEARTBEAT", 10.0)
            defaults = _read_params(b, [*PARAMS[case], *DEFAULTS_READ])
            start = len(a.seen)
            confirmed = _set_params(b, PARAMS[case], a)
            t0_ms = a.boot_ms  # when the last parameter was confirmed, on the vehicle's clock
            while a.boot_ms - t0_ms < AFTER_S * 1000 and sim.poll() is None:
                a.pump(0.2)
            return {"backend": backend, "case": case, "defaults": defaults,
                    "params_confirmed": confirmed,
                    **_timeline(a.seen[start:], t0_ms)}
        finally:
            sim.terminate()
            try:
                sim.wait(20)
            except subprocess.TimeoutExpired:
                sim.kill()


def _timeline(msgs: list[Any], t0_ms: int) -> dict[str, Any]:
    """What changed after ``t0_ms``: (vehicle seconds since then, what), in arrival order."""
    now_ms = t0_ms
    statustexts: list[tuple[float, str]] = []
    modes: list[tuple[float, int]] = []
    fixes: list[tuple[float, int]] = []
    volts: list[tuple[float, float]] = []
    armed = in_air = None
    for m in msgs:
        if getattr(m, "time_boot_ms", 0):
            now_ms = max(now_ms, int(m.time_boot_ms))
        t = round((now_ms - t0_ms) / 1000.0, 2)
        kind = m.get_type()
        if kind == "STATUSTEXT":
            statustexts.append((t, str(m.text).strip("\x00 ")))
        elif kind == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
            if not modes or modes[-1][1] != m.custom_mode:
                modes.append((t, int(m.custom_mode)))
            armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "GPS_RAW_INT" and (not fixes or fixes[-1][1] != m.fix_type):
            fixes.append((t, int(m.fix_type)))
        elif kind == "SYS_STATUS" and (not volts or abs(volts[-1][1] - m.voltage_battery / 1000)
                                       >= 0.05):
            volts.append((t, m.voltage_battery / 1000))
        elif kind == "EXTENDED_SYS_STATE":
            in_air = m.landed_state == mav.MAV_LANDED_STATE_IN_AIR
    return {"statustexts": statustexts, "modes": modes, "gps_fix": fixes, "volts": volts[:12],
            "armed_at_end": armed, "in_air_at_end": in_air}


if __name__ == "__main__":
    result = probe(sys.argv[1], sys.argv[2])
    Path(sys.argv[3]).write_text(json.dumps(result, indent=1))
    print(json.dumps(result))
