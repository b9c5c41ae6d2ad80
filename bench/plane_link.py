"""The pymavlink side of the plane dialogues: one link to one plane, and the two simulators.

:class:`Plane` is a ground station's view of one plane over TCP (what it last reported, the
track it flew while recording, command / parameter / mission helpers that wait for their
answer in *simulated* time, the autopilot's ``time_boot_ms``); :func:`start_backend` starts the
built-in simulator (``python -m sitl --vehicles plane:1``) or real ArduPlane SITL, one plane,
and yields its TCP port.  Used by :mod:`bench.plane_dialogues`.
"""

from __future__ import annotations

import contextlib
import math
import os
import pathlib
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pymap3d
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

HOME = (-35.363261, 149.165230, 584.0, 353.0)
MANUAL, AUTO, RTL, LOITER, TAKEOFF, GUIDED = 0, 10, 11, 12, 13, 15
RESULT_NAMES = {mav.MAV_RESULT_ACCEPTED: "ACCEPTED", mav.MAV_RESULT_TEMPORARILY_REJECTED:
                "TEMPORARILY_REJECTED", mav.MAV_RESULT_DENIED: "DENIED",
                mav.MAV_RESULT_UNSUPPORTED: "UNSUPPORTED", mav.MAV_RESULT_FAILED: "FAILED",
                mav.MAV_RESULT_IN_PROGRESS: "IN_PROGRESS"}
PARAM_TYPE_NAMES = {mav.MAV_PARAM_TYPE_UINT8: "UINT8", mav.MAV_PARAM_TYPE_INT8: "INT8",
                    mav.MAV_PARAM_TYPE_UINT16: "UINT16", mav.MAV_PARAM_TYPE_INT16: "INT16",
                    mav.MAV_PARAM_TYPE_UINT32: "UINT32", mav.MAV_PARAM_TYPE_INT32: "INT32",
                    mav.MAV_PARAM_TYPE_REAL32: "REAL32"}
# parameters a ground station flying a plane reads (ArduPlane 4.x names)
PARAM_NAMES = (
    "AIRSPEED_CRUISE", "AIRSPEED_MIN", "AIRSPEED_MAX", "ROLL_LIMIT_DEG", "PTCH_LIM_MAX_DEG",
    "PTCH_LIM_MIN_DEG", "WP_LOITER_RAD", "WP_RADIUS", "RTL_RADIUS", "RTL_ALTITUDE",
    "RTL_AUTOLAND", "TKOFF_ALT", "TKOFF_DIST", "TKOFF_LVL_ALT", "TKOFF_ROTATE_SPD",
    "NAVL1_PERIOD", "NAVL1_DAMPING", "NAVL1_LIM_BANK", "TECS_CLMB_MAX", "TECS_SINK_MAX",
    "TECS_SINK_MIN", "TECS_TIME_CONST", "TECS_SPDWEIGHT", "LAND_FLARE_ALT", "LAND_FLARE_SEC",
    "LAND_PF_ALT", "LAND_DISARMDELAY", "SCALING_SPEED", "TRIM_THROTTLE", "THR_MAX",
    "BATT_CAPACITY", "ARMING_CHECK", "SYSID_THISMAV", "FENCE_ENABLE",
)
MSG_RATES_HZ = {mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0, mav.MAVLINK_MSG_ID_ATTITUDE: 10.0,
                mav.MAVLINK_MSG_ID_VFR_HUD: 10.0, mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0}
TCP_PORT = 5760


@dataclass
class Sample:
    t_s: float
    east_m: float
    north_m: float
    alt_m: float  # above home


@dataclass
class Plane:
    """The link and what it last told us; ``track`` records position samples while on."""

    link: Any
    home: tuple[float, float, float]
    t_s: float = 0.0
    pos: Sample | None = None
    roll_deg: float = 0.0
    airspeed_m_s: float = 0.0
    heading_deg: float = 0.0
    mode: int = -1
    armed: bool = False
    track: list[Sample] = field(default_factory=list)
    rolls: list[tuple[float, float]] = field(default_factory=list)
    speeds: list[tuple[float, float]] = field(default_factory=list)
    recording: bool = False
    texts: list[tuple[float, str]] = field(default_factory=list)
    landed_state: int = 0
    reached: dict[int, float] = field(default_factory=dict)

    def handle(self, m: Any) -> None:
        kind = m.get_type()
        if hasattr(m, "time_boot_ms"):
            self.t_s = max(self.t_s, m.time_boot_ms / 1000)
        if kind == "GLOBAL_POSITION_INT":
            e, n, _ = pymap3d.geodetic2enu(m.lat / 1e7, m.lon / 1e7, 0.0, self.home[0],
                                           self.home[1], 0.0)
            self.pos = Sample(self.t_s, float(e), float(n), m.relative_alt / 1000)
            if self.recording:
                self.track.append(self.pos)
        elif kind == "ATTITUDE":
            self.roll_deg = math.degrees(m.roll)
            if self.recording:
                self.rolls.append((self.t_s, self.roll_deg))
        elif kind == "VFR_HUD":
            self.airspeed_m_s = m.airspeed
            self.heading_deg = m.heading
            if self.recording:
                self.speeds.append((self.t_s, m.airspeed))
        elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.mode = m.custom_mode
            self.armed = bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "STATUSTEXT":
            self.texts.append((self.t_s, m.text))
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.setdefault(m.seq, self.t_s)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = m.landed_state

    def pump(self, until: Callable[[], bool] | None = None, sim_s: float = 1.0,
             match: Callable[[Any], bool] | None = None) -> Any:
        """Read messages for up to sim_s simulated seconds (and at most 30 s + sim_s / 0.2 of
        wall time), until ``until()`` or a message for which ``match`` is true (returned)."""
        t_end = self.t_s + sim_s
        wall_end = time.monotonic() + 30.0 + sim_s / 0.2
        while time.monotonic() < wall_end:
            m = self.link.recv_match(blocking=True, timeout=0.2)
            if m is not None:
                self.handle(m)
                if match is not None and match(m):
                    return m
            if until is not None and until():
                return None
            if self.t_s >= t_end:
                return None
        return None

    def wait(self, until: Callable[[], bool], sim_s: float) -> bool:
        self.pump(until, sim_s)
        return until()

    # -- commands --------------------------------------------------------------------------

    def command(self, cmd: int, *params: float, frame: int | None = None) -> str:
        """COMMAND_LONG (frame None) or COMMAND_INT (params[4:6] are lat/lon in degrees)."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        if frame is None:
            self.link.mav.command_long_send(1, 1, cmd, 0, *p)
        else:
            self.link.mav.command_int_send(1, 1, frame, cmd, 0, 0, p[0], p[1], p[2], p[3],
                                           round(p[4] * 1e7), round(p[5] * 1e7), p[6])
        ack = self.pump(sim_s=5.0, match=lambda m: m.get_type() == "COMMAND_ACK"
                        and m.command == cmd)
        return "NO_ACK" if ack is None else RESULT_NAMES.get(ack.result, str(ack.result))

    def set_mode(self, mode: int) -> str:
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)

    def param(self, name: str) -> tuple[float, str] | None:
        self.link.mav.param_request_read_send(1, 1, name.encode(), -1)
        m = self.pump(sim_s=3.0, match=lambda m: m.get_type() == "PARAM_VALUE"
                      and m.param_id == name)
        return None if m is None else (m.param_value, PARAM_TYPE_NAMES.get(m.param_type, "?"))

    def param_set(self, name: str, value: float, ptype: int) -> tuple[float, str] | None:
        self.link.mav.param_set_send(1, 1, name.encode(), value, ptype)
        m = self.pump(sim_s=3.0, match=lambda m: m.get_type() == "PARAM_VALUE"
                      and m.param_id == name)
        return None if m is None else (m.param_value, PARAM_TYPE_NAMES.get(m.param_type, "?"))

    def geo(self, east_m: float, north_m: float) -> tuple[float, float]:
        lat, lon, _ = pymap3d.enu2geodetic(east_m, north_m, 0.0, self.home[0], self.home[1], 0.0)
        return float(lat), float(lon)

    def reposition(self, east_m: float, north_m: float, alt_m: float, radius_m: float,
                   ccw: float = 0.0, flags: int = mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE,
                   long: bool = False) -> str:
        lat, lon = self.geo(east_m, north_m)
        frame = None if long else mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        return self.command(mav.MAV_CMD_DO_REPOSITION, -1, flags, radius_m, ccw, lat, lon, alt_m,
                            frame=frame)

    def upload_mission(self, items: list[tuple[int, int, list[float]]]) -> str:
        """items: (frame, command, [p1..p4, lat, lon, alt]); item 0 (home) is prepended."""
        full = [(mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT,
                 [0, 0, 0, 0, self.home[0], self.home[1], 0.0]), *items]
        self.link.mav.mission_count_send(1, 1, len(full), mav.MAV_MISSION_TYPE_MISSION)
        for _ in range(3 * len(full) + 5):
            m = self.pump(sim_s=5.0, match=lambda m: m.get_type() in (
                "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"))
            if m is None:
                return "NO_REPLY"
            if m.get_type() == "MISSION_ACK":
                return str(m.type)
            frame, cmd, p = full[m.seq]
            self.link.mav.mission_item_int_send(
                1, 1, m.seq, frame, cmd, 0, 1, p[0], p[1], p[2], p[3], round(p[4] * 1e7),
                round(p[5] * 1e7), p[6], mav.MAV_MISSION_TYPE_MISSION)
        return "TOO_MANY_REQUESTS"


# -- the simulators ----------------------------------------------------------------------------

def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextlib.contextmanager
def start_backend(backend: str, speedup: float, workdir: pathlib.Path) -> Iterator[int]:
    """Start one plane; yields its TCP port; stops it (its whole process group) on exit."""
    with start_one("plane", backend, speedup, workdir, HOME) as port:
        yield port


@contextlib.contextmanager
def start_one(kind: str, backend: str, speedup: float, workdir: pathlib.Path,
              home: tuple[float, float, float, float], log: bool = True) -> Iterator[int]:
    """Start one vehicle of ``kind`` ("plane" or "rover") on the built-in simulator or
    real ArduPilot SITL (``ARDUPILOT_SITL_BIN``, inside a namespace); yields its TCP port;
    stops its whole process group on exit.  ``log``: its output in ``workdir/BACKEND.log``."""
    home_arg = ",".join(f"{x:g}" for x in home)
    if backend == "builtin":
        port = _free_port()
        argv = [sys.executable, "-m", "sitl", "--vehicles", f"{kind}:1", f"--home={home_arg}",
                "--speedup", f"{speedup:g}", "--tcp-base-port", str(port),
                "--udp-base-port", "0"]
    elif backend == "ardupilot":
        sitl_bin = pathlib.Path(os.environ.get("ARDUPILOT_SITL_BIN", ""))
        defaults = pathlib.Path(os.environ.get("ARDUPILOT_SITL_DEFAULTS", str(sitl_bin)))
        binary = {"plane": "arduplane", "rover": "ardurover"}[kind]
        port = TCP_PORT
        argv = [str(sitl_bin / binary), "-I", "0", "--model", kind, "--home", home_arg,
                "--speedup", f"{speedup:g}", "--sysid", "1", "-w"]
        if (defaults / f"{kind}.parm").is_file():
            argv += ["--defaults", str(defaults / f"{kind}.parm")]
    else:
        raise ValueError(f"unknown backend {backend!r}: give builtin or ardupilot")
    workdir.mkdir(parents=True, exist_ok=True)
    with open(workdir / f"{backend}.log", "wb") if log else open(os.devnull, "wb") as out:
        proc = subprocess.Popen(argv, cwd=workdir, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        yield port
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def connect(port: int) -> Plane:
    deadline = time.monotonic() + 30.0
    while True:
        try:
            link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                              source_component=190, retries=0)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)
    link.wait_heartbeat(timeout=30)
    plane = Plane(link, HOME[:3])
    for msg_id, hz in MSG_RATES_HZ.items():
        plane.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
    return plane


def record(p: Plane) -> None:
    """Start a fresh recording of the track, rolls and airspeeds."""
    p.track, p.rolls, p.speeds, p.recording = [], [], [], True


def ahead(p: Plane, dist_m: float, right_m: float = 0.0) -> tuple[float, float]:
    assert p.pos is not None
    h = math.radians(p.heading_deg)  # compass: 0 north, clockwise
    e = p.pos.east_m + dist_m * math.sin(h) + right_m * math.cos(h)
    n = p.pos.north_m + dist_m * math.cos(h) - right_m * math.sin(h)
    return e, n
