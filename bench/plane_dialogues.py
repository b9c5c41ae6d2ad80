"""Scripted ground-station dialogues and manoeuvres flown against one plane over MAVLink/TCP.

``python -m bench.plane_dialogues --backend builtin|ardupilot --speedup K --json OUT`` starts one
plane (the built-in simulator's ``python -m sitl --vehicles plane:1`` or real ArduPlane SITL),
speaks plain pymavlink to it and writes what came back as JSON: the result of every command of
the dialogue (``commands``: name -> MAV_RESULT name), every parameter's value and MAVLink type
(``params``) and the figures of each manoeuvre (``figures``: name -> number, all in simulated
seconds / metres / degrees, times from the autopilot's own ``time_boot_ms``).

Real ArduPlane binds every interface: run this module for ``--backend ardupilot`` inside a
loopback-only network namespace (``unshare -rn``; :func:`run_isolated` does that), as the tests
and ``bench.bench_plane_sim`` do.  The dialogue is the same for both backends, step for step.
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import json
import math
import os
import pathlib
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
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
    home_arg = ",".join(f"{x:g}" for x in HOME)
    if backend == "builtin":
        port = _free_port()
        argv = [sys.executable, "-m", "sitl", "--vehicles", "plane:1", f"--home={home_arg}",
                "--speedup", f"{speedup:g}", "--tcp-base-port", str(port),
                "--udp-base-port", "0"]
    elif backend == "ardupilot":
        sitl_bin = pathlib.Path(os.environ.get("ARDUPILOT_SITL_BIN", ""))
        defaults = pathlib.Path(os.environ.get("ARDUPILOT_SITL_DEFAULTS", str(sitl_bin)))
        port = TCP_PORT
        argv = [str(sitl_bin / "arduplane"), "-I", "0", "--model", "plane", "--home", home_arg,
                "--speedup", f"{speedup:g}", "--sysid", "1", "-w"]
        if (defaults / "plane.parm").is_file():
            argv += ["--defaults", str(defaults / "plane.parm")]
    else:
        raise ValueError(f"unknown backend {backend!r}: give builtin or ardupilot")
    workdir.mkdir(parents=True, exist_ok=True)
    with open(workdir / f"{backend}.log", "wb") as log:
        proc = subprocess.Popen(argv, cwd=workdir, stdin=subprocess.DEVNULL, stdout=log,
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


# -- figures -----------------------------------------------------------------------------------

def circle_figures(track: list[Sample], center: tuple[float, float], t0_s: float,
                   commanded_m: float) -> dict[str, float]:
    """Radius flown (median over the last full turn), its spread, the turn direction (+1
    counter-clockwise) and the convergence time: from t0 until the track stays within 5 % of
    the radius flown."""
    if len(track) < 10:
        return {"radius_m": math.nan, "radius_spread_m": math.nan, "direction": 0.0,
                "converge_s": math.nan, "radius_error_pct": math.nan}
    angles = [math.atan2(s.north_m - center[1], s.east_m - center[0]) for s in track]
    turned, last_turn = 0.0, []
    for i in range(len(track) - 1, 0, -1):
        turned += (angles[i] - angles[i - 1] + math.pi) % (2 * math.pi) - math.pi
        last_turn.append(track[i])
        if abs(turned) >= 2 * math.pi:
            break
    dists = [math.hypot(s.east_m - center[0], s.north_m - center[1]) for s in track]
    last = sorted(math.hypot(s.east_m - center[0], s.north_m - center[1]) for s in last_turn)
    radius = last[len(last) // 2]
    conv = track[-1].t_s
    for s, d in zip(reversed(track), reversed(dists), strict=True):
        if abs(d - radius) > 0.05 * radius:
            break
        conv = s.t_s
    return {"radius_m": radius, "radius_spread_m": last[-1] - last[0],
            "direction": 1.0 if turned > 0 else -1.0, "converge_s": conv - t0_s,
            "radius_error_pct": 100.0 * (radius - commanded_m) / commanded_m}


def circle_fit(track: list[Sample]) -> tuple[float, float, float]:
    """Least-squares circle (Kasa): centre east, north, radius."""
    import numpy as np

    xs = np.array([s.east_m for s in track])
    ys = np.array([s.north_m for s in track])
    a = np.column_stack([xs, ys, np.ones_like(xs)])
    sol, *_ = np.linalg.lstsq(a, xs * xs + ys * ys, rcond=None)
    cx, cy = sol[0] / 2, sol[1] / 2
    return float(cx), float(cy), float(math.sqrt(sol[2] + cx * cx + cy * cy))


def _record(p: Plane) -> None:
    p.track, p.rolls, p.speeds, p.recording = [], [], [], True


def _ahead(p: Plane, dist_m: float, right_m: float = 0.0) -> tuple[float, float]:
    assert p.pos is not None
    h = math.radians(p.heading_deg)  # compass: 0 north, clockwise
    e = p.pos.east_m + dist_m * math.sin(h) + right_m * math.cos(h)
    n = p.pos.north_m + dist_m * math.cos(h) - right_m * math.sin(h)
    return e, n


def loiter_manoeuvre(p: Plane, name: str, radius_param: float, ccw: float, expect_m: float,
                     turns: float, figures: dict[str, float], commands: dict[str, str],
                     alt_m: float = 100.0) -> None:
    """DO_REPOSITION to a centre 2 expect_m ahead (and one radius to the right), record until
    the plane has flown ``turns`` turns after capture, report the circle's figures."""
    center = _ahead(p, 2.0 * expect_m, expect_m)
    _record(p)
    t0 = p.t_s
    commands[f"{name}: DO_REPOSITION"] = p.reposition(*center, alt_m, radius_param, ccw)
    period_s = 2 * math.pi * expect_m / max(p.airspeed_m_s, 10.0)
    p.pump(sim_s=4.0 * expect_m / max(p.airspeed_m_s, 10.0) + turns * period_s + 20.0)
    p.recording = False
    f = circle_figures(p.track, center, t0, expect_m)
    for key, value in f.items():
        figures[f"{name}: {key}"] = value
    figures[f"{name}: max |roll| deg"] = max((abs(r) for _, r in p.rolls), default=math.nan)
    assert p.pos is not None
    figures[f"{name}: altitude m"] = p.pos.alt_m


def fly(p: Plane) -> dict[str, Any]:
    """The whole dialogue; every step runs on both backends in the same order."""
    commands: dict[str, str] = {}
    figures: dict[str, float] = {}
    params: dict[str, Any] = {}
    # position and home first (real SITL: GPS lock + EKF, tens of simulated seconds)
    for _ in range(60):
        home = p.pump(sim_s=2.0, match=lambda m: m.get_type() == "HOME_POSITION")
        if home is not None:
            break
        p.link.mav.command_long_send(1, 1, mav.MAV_CMD_GET_HOME_POSITION, 0, 0, 0, 0, 0, 0, 0, 0)
    else:
        raise RuntimeError("no HOME_POSITION after 120 simulated seconds")
    p.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 5e5)
    for name in PARAM_NAMES:
        params[name] = p.param(name)
    # parameter types on PARAM_SET: a float-typed set of an integer parameter
    params["PARAM_SET TKOFF_ALT 60 as INT16"] = p.param_set(
        "TKOFF_ALT", 60, mav.MAV_PARAM_TYPE_INT16)
    params["PARAM_SET TKOFF_ALT 55.7 as REAL32"] = p.param_set(
        "TKOFF_ALT", 55.7, mav.MAV_PARAM_TYPE_REAL32)
    params["PARAM_SET TKOFF_ALT 70 as INT16"] = p.param_set(
        "TKOFF_ALT", 70, mav.MAV_PARAM_TYPE_INT16)

    c = commands
    gr = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    # -- on the ground, disarmed, MANUAL
    c["ground: NAV_TAKEOFF (long)"] = p.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50)
    c["ground: NAV_TAKEOFF (int, relative alt)"] = p.command(
        mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50, frame=gr)
    c["ground: DO_LAND_START (no mission)"] = p.command(mav.MAV_CMD_DO_LAND_START)
    c["ground: DO_CHANGE_SPEED 20 in MANUAL"] = p.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, 20, -1)
    c["ground: GUIDED_CHANGE_SPEED in MANUAL"] = p.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 20)
    c["ground: GUIDED_CHANGE_ALTITUDE in MANUAL"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 100, frame=gr)
    c["ground: GUIDED_CHANGE_HEADING in MANUAL"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90, 5)
    c["ground: DO_REPOSITION (long)"] = p.reposition(0, 300, 100, 100, long=True)
    c["ground: DO_REPOSITION (int) no mode flag"] = p.reposition(0, 300, 100, 100, flags=0)
    c["ground: MISSION_START (no mission)"] = p.command(mav.MAV_CMD_MISSION_START)
    c["ground: DISARM while disarmed"] = p.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    c["ground: DO_SET_MODE 99 (unknown)"] = p.set_mode(99)
    c["ground: DO_SET_MODE GUIDED"] = p.set_mode(GUIDED)
    c["ground: DO_SET_MODE MANUAL"] = p.set_mode(MANUAL)
    arm = "NO_ACK"
    for _ in range(15):  # real SITL refuses the first arms until its sensors settle
        arm = p.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if arm == "ACCEPTED":
            break
        p.pump(sim_s=2.0)
    c["ground: ARM (MANUAL)"] = arm
    c["ground: DISARM"] = p.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    for _ in range(5):
        arm = p.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if arm == "ACCEPTED":
            break
        p.pump(sim_s=2.0)
    c["ground: ARM again"] = arm

    # -- TAKEOFF mode with TKOFF_ALT 70
    assert p.pos is not None
    _record(p)
    t0 = p.t_s
    heading0 = p.heading_deg
    c["TAKEOFF: DO_SET_MODE TAKEOFF"] = p.set_mode(TAKEOFF)
    reached = p.wait(lambda: p.pos is not None and p.pos.alt_m >= 68.0, 120.0)
    assert p.pos is not None
    figures["takeoff: time to TKOFF_ALT-2 s"] = p.t_s - t0 if reached else math.nan
    figures["takeoff: airspeed at TKOFF_ALT-2 m/s"] = p.airspeed_m_s
    lift = next((s for s in p.track if s.alt_m > 1.0), None)
    if lift is not None:
        figures["takeoff: liftoff (1 m) after s"] = lift.t_s - t0
        figures["takeoff: liftoff (1 m) distance m"] = math.hypot(lift.east_m, lift.north_m)
    low = next((s for s in p.track if s.alt_m > 10.0), None)
    high = next((s for s in p.track if s.alt_m > 50.0), None)
    if low is not None and high is not None and high.t_s > low.t_s:
        figures["takeoff: climb rate 10-50 m m/s"] = 40.0 / (high.t_s - low.t_s)
    figures["takeoff: distance from home at TKOFF_ALT-2 m"] = math.hypot(p.pos.east_m,
                                                                         p.pos.north_m)
    c["TAKEOFF: DO_CHANGE_SPEED 20 in TAKEOFF"] = p.command(
        mav.MAV_CMD_DO_CHANGE_SPEED, 0, 20, -1)
    c["TAKEOFF: NAV_TAKEOFF in flight"] = p.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0,
                                                    50)
    c["TAKEOFF: DO_LAND_START (no mission) in flight"] = p.command(mav.MAV_CMD_DO_LAND_START)
    c["TAKEOFF: DISARM in flight"] = p.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    c["TAKEOFF: DO_REPOSITION (int) no mode flag"] = p.reposition(0, 300, 100, 100, flags=0)
    c["TAKEOFF: DO_REPOSITION (long) mode flag"] = p.reposition(0, 300, 100, 100, long=True)
    # the take-off loiter: WP_LOITER_RAD about TKOFF_DIST ahead of where the run began
    _record(p)
    p.pump(sim_s=2.0 * 2 * math.pi * 80 / 20 + 10.0)
    p.recording = False
    cx, cy, r = circle_fit(p.track[len(p.track) // 3:])
    figures["takeoff loiter: centre distance from home m"] = math.hypot(cx, cy)
    figures["takeoff loiter: centre bearing from home deg"] = (
        math.degrees(math.atan2(cx, cy)) % 360.0)
    figures["takeoff loiter: radius m"] = r
    figures["takeoff: heading at start deg"] = heading0
    figures["takeoff: altitude in loiter m"] = p.pos.alt_m
    figures["takeoff: total s"] = p.t_s - t0

    # -- GUIDED: loiters, speed, altitude, heading
    loiter_manoeuvre(p, "loiter 150 CW", 150.0, 0.0, 150.0, 1.2, figures, c)
    c["GUIDED: DO_CHANGE_SPEED 5 (below AIRSPEED_MIN)"] = p.command(
        mav.MAV_CMD_DO_CHANGE_SPEED, 0, 5, -1)
    c["GUIDED: DO_CHANGE_SPEED 40 (above AIRSPEED_MAX)"] = p.command(
        mav.MAV_CMD_DO_CHANGE_SPEED, 0, 40, -1)
    _record(p)
    t0 = p.t_s
    v0 = p.airspeed_m_s
    c["GUIDED: DO_CHANGE_SPEED 28"] = p.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, 28, -1)
    p.pump(sim_s=30.0)
    p.recording = False
    figures.update(_step_figures("airspeed step to 28", p.speeds, t0, v0, 28.0))
    c["GUIDED: GUIDED_CHANGE_SPEED 40 (above max)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 40, 0)
    c["GUIDED: GUIDED_CHANGE_SPEED groundspeed type"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 1, 20, 0)
    _record(p)
    t0 = p.t_s
    v0 = p.airspeed_m_s
    c["GUIDED: GUIDED_CHANGE_SPEED 18 (int)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 18, 0, frame=gr)
    p.pump(sim_s=30.0)
    p.recording = False
    figures.update(_step_figures("airspeed step to 18", p.speeds, t0, v0, 18.0))
    c["GUIDED: GUIDED_CHANGE_SPEED 22 (long)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 22, 0)
    c["GUIDED: GUIDED_CHANGE_ALTITUDE 0 (int)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 0, frame=gr)
    _record(p)
    t0 = p.t_s
    c["GUIDED: GUIDED_CHANGE_ALTITUDE 130 (int)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 130, frame=gr)
    reached = p.wait(lambda: p.pos is not None and p.pos.alt_m >= 127.0, 60.0)
    figures["altitude 100->130: time to 127 m s"] = p.t_s - t0 if reached else math.nan
    p.recording = False
    c["GUIDED: GUIDED_CHANGE_HEADING 400 deg"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 400, 5)
    c["GUIDED: GUIDED_CHANGE_HEADING 90 deg"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90, 5)
    p.pump(sim_s=20.0)
    figures["heading hold 90: heading after 20 s deg"] = p.heading_deg
    c["GUIDED: GUIDED_CHANGE_HEADING type 7 (unknown)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 7, 90, 5)
    c["GUIDED: GUIDED_CHANGE_HEADING default (stop)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 2, 0, 0)
    c["GUIDED: NAV_TAKEOFF in flight"] = p.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50)
    c["GUIDED: DO_REPOSITION (long)"] = p.reposition(0, 300, 100, 100, long=True)
    c["GUIDED: DO_REPOSITION (int) invalid lat"] = p.command(
        mav.MAV_CMD_DO_REPOSITION, -1, 1, 100, 0, 95.0, 149.0, 100, frame=gr)

    loiter_manoeuvre(p, "loiter 200 CCW (param4=1)", 200.0, 1.0, 200.0, 1.2, figures, c)
    loiter_manoeuvre(p, "loiter -120 (negative radius)", -120.0, 0.0, 80.0, 1.5, figures, c)
    loiter_manoeuvre(p, "loiter 20 (below turn radius)", 20.0, 0.0, 20.0, 3.0, figures, c)
    figures["bank limit: max |roll| deg"] = figures["loiter 20 (below turn radius): max |roll| deg"]

    # SET_POSITION_TARGET_GLOBAL_INT in GUIDED: ArduPlane takes only the altitude
    assert p.pos is not None
    loiter_manoeuvre(p, "loiter 100 before SET_POSITION_TARGET", 100.0, 0.0, 100.0, 0.6,
                     figures, c)
    center_before = p.track[-1]
    e, n = _ahead(p, 600.0)
    lat, lon = p.geo(e, n)
    _record(p)
    for _ in range(3):
        p.link.mav.set_position_target_global_int_send(
            0, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, round(lat * 1e7),
            round(lon * 1e7), 70.0, 0, 0, 0, 0, 0, 0, 0, 0)
        p.pump(sim_s=1.0)
    p.pump(sim_s=40.0)
    p.recording = False
    far = min(math.hypot(s.east_m - e, s.north_m - n) for s in p.track)
    figures["SET_POSITION_TARGET: closest approach to the target point m"] = far
    figures["SET_POSITION_TARGET: altitude after 40 s m"] = p.pos.alt_m
    del center_before
    # a mode change forgets the GUIDED_CHANGE_* targets: then the altitude is taken
    c["after a mode change: DO_SET_MODE LOITER"] = p.set_mode(LOITER)
    p.pump(sim_s=5.0)
    loiter_manoeuvre(p, "loiter 100 after LOITER", 100.0, 0.0, 100.0, 0.3, figures, c)
    for _ in range(3):
        p.link.mav.set_position_target_global_int_send(
            0, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, round(lat * 1e7),
            round(lon * 1e7), 80.0, 0, 0, 0, 0, 0, 0, 0, 0)
        p.pump(sim_s=1.0)
    p.pump(sim_s=40.0)
    assert p.pos is not None
    figures["SET_POSITION_TARGET after a mode change: altitude after 40 s m"] = p.pos.alt_m

    # -- RTL: home at RTL_ALTITUDE, loitering at WP_LOITER_RAD (RTL_RADIUS 0)
    _record(p)
    t0 = p.t_s
    c["RTL: NAV_RETURN_TO_LAUNCH"] = p.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    p.wait(lambda: p.pos is not None and math.hypot(p.pos.east_m, p.pos.north_m) < 150.0,
           150.0)
    figures["RTL: time to 150 m from home s"] = p.t_s - t0
    p.pump(sim_s=1.5 * 2 * math.pi * 96.0 / 22.0 + 20.0)
    p.recording = False
    f = circle_figures(p.track, (0.0, 0.0), t0, 80.0)
    figures["RTL: loiter radius m"] = f["radius_m"]
    figures["RTL: loiter direction"] = f["direction"]
    figures["RTL: altitude m"] = p.pos.alt_m
    figures["RTL: mode"] = float(p.mode)

    # -- landing: DO_LAND_START -> approach waypoint -> NAV_LAND at a point 300 m from home
    land_e, land_n = p.geo(0.0, 300.0)
    app_e, app_n = p.geo(0.0, 1100.0)
    ack = p.upload_mission([
        (gr, mav.MAV_CMD_DO_LAND_START, [0, 0, 0, 0, 0, 0, 0]),
        (gr, mav.MAV_CMD_NAV_WAYPOINT, [0, 0, 0, 0, app_e, app_n, 40.0]),
        (gr, mav.MAV_CMD_NAV_LAND, [0, 0, 0, 0, land_e, land_n, 0.0]),
    ])
    c["landing: mission upload ack"] = "ACCEPTED" if ack == "0" else ack
    _record(p)
    t0 = p.t_s
    p.reached.clear()
    c["landing: DO_LAND_START"] = p.command(mav.MAV_CMD_DO_LAND_START)
    p.pump(lambda: p.mode == AUTO, 3.0)
    figures["landing: mode after DO_LAND_START"] = float(p.mode)
    p.wait(lambda: p.pos is not None and p.pos.alt_m < 0.3 and p.t_s - t0 > 20.0, 400.0)
    assert p.pos is not None
    touch = p.pos
    figures["landing: time to touchdown s"] = touch.t_s - t0
    if 2 in p.reached:  # seq 2: the approach waypoint
        figures["landing: approach waypoint reached after s"] = p.reached[2] - t0
        figures["landing: approach waypoint to touchdown s"] = touch.t_s - p.reached[2]
    p.wait(lambda: not p.armed, 60.0)
    p.recording = False
    figures["landing: disarm after touchdown s"] = p.t_s - touch.t_s if not p.armed else math.nan
    # along the approach (from the approach waypoint to the land point): > 0 beyond the point
    ux, uy = 0.0, -1.0

    def along(s: Sample) -> float:
        return (s.east_m - 0.0) * ux + (s.north_m - 300.0) * uy

    figures["landing: touchdown along-track m"] = along(touch)
    figures["landing: touchdown cross-track m"] = touch.east_m
    stop = next((s for s in p.track if s.t_s >= touch.t_s and s.alt_m < 0.3
                 and p.track[-1].t_s - s.t_s >= 0.0), touch)
    moving = [s for s in p.track if s.t_s >= touch.t_s]
    for a, b in itertools.pairwise(moving):
        if math.hypot(b.east_m - a.east_m, b.north_m - a.north_m) < 0.05 * max(b.t_s - a.t_s,
                                                                              1e-3):
            stop = a
            break
    figures["landing: stop along-track m"] = along(stop)
    for h in (20.0, 10.0, 3.0, 1.0):
        first = next((s for s in p.track if s.alt_m <= h), None)
        figures[f"landing: along-track at {h:g} m"] = along(first) if first else math.nan
    hud = [v for t, v in p.speeds if touch.t_s - 20.0 <= t <= touch.t_s - 5.0]
    figures["landing: approach airspeed m/s"] = sum(hud) / len(hud) if hud else math.nan
    figures["landing: mode after landing"] = float(p.mode)
    texts = [t for _, t in p.texts]
    return {"commands": commands, "params": params, "figures": figures, "texts": texts[-60:]}


def _step_figures(name: str, speeds: list[tuple[float, float]], t0_s: float, v0: float,
                  goal: float) -> dict[str, float]:
    """Time to 90 % of an airspeed step, overshoot and the speed at the end."""
    out = {f"{name}: time to 90% s": math.nan, f"{name}: final m/s": math.nan,
           f"{name}: overshoot m/s": math.nan}
    if not speeds:
        return out
    step = goal - v0
    for t, v in speeds:
        if (v - v0) * math.copysign(1.0, step) >= 0.9 * abs(step):
            out[f"{name}: time to 90% s"] = t - t0_s
            break
    tail = [v for _, v in speeds[-20:]]
    out[f"{name}: final m/s"] = sum(tail) / len(tail)
    beyond = [(v - goal) * math.copysign(1.0, step) for _, v in speeds]
    out[f"{name}: overshoot m/s"] = max(0.0, *beyond)
    return out


def run_backend(backend: str, speedup: float, workdir: pathlib.Path) -> dict[str, Any]:
    t_wall = time.monotonic()
    with start_backend(backend, speedup, workdir) as port:
        plane = connect(port)
        result = fly(plane)
        plane.link.close()
    result["wall_s"] = time.monotonic() - t_wall
    result["sim_s"] = plane.t_s
    result["backend"] = backend
    return result


def run_isolated(backend: str, speedup: float, out: pathlib.Path,
                 timeout_s: float = 900.0) -> subprocess.CompletedProcess[str]:
    """Run this module in a child process; for ``ardupilot`` inside ``unshare -rn`` with its
    loopback up (real SITL binds every interface)."""
    argv = [sys.executable, "-m", "bench.plane_dialogues", "--backend", backend, "--speedup",
            f"{speedup:g}", "--json", str(out)]
    if backend == "ardupilot":
        argv = ["unshare", "-rn", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', *argv]
    root = pathlib.Path(__file__).resolve().parents[1]
    return subprocess.run(argv, cwd=root, capture_output=True, text=True, timeout=timeout_s)


def can_isolate() -> bool:
    if shutil.which("unshare") is None:
        return False
    try:
        done = subprocess.run(["unshare", "-rn", "true"], capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", choices=("builtin", "ardupilot"), required=True)
    ap.add_argument("--speedup", type=float, default=10.0)
    ap.add_argument("--json", type=pathlib.Path, required=True)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="plane-dialogue-") as tmp:
        result = run_backend(args.backend, args.speedup, pathlib.Path(tmp))
    args.json.write_text(json.dumps(result, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
