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
import itertools
import json
import math
import pathlib
import subprocess
import sys
import tempfile
import time
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from bench.plane_figures import circle_figures, circle_fit, loiter_manoeuvre, step_figures
from bench.plane_link import (
    AUTO,
    GUIDED,
    LOITER,
    MANUAL,
    PARAM_NAMES,
    TAKEOFF,
    Plane,
    Sample,
    ahead,
    connect,
    record,
    start_backend,
)
from sitl.ardupilot import isolated_argv

GR = mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT


def fly(p: Plane) -> dict[str, Any]:
    """The whole dialogue; every step runs on both backends in the same order."""
    c: dict[str, str] = {}
    f: dict[str, float] = {}
    params = _home_and_params(p)
    for phase in (_on_the_ground, _takeoff, _guided, _set_position_target, _rtl, _landing):
        phase(p, c, f)
    texts = [t for _, t in p.texts]
    return {"commands": c, "params": params, "figures": f, "texts": texts[-60:]}


def _home_and_params(p: Plane) -> dict[str, Any]:
    """Wait for a position and home, then read the parameters a station reads."""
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
    return params


def _on_the_ground(p: Plane, c: dict[str, str], f: dict[str, float]) -> None:
    """Disarmed in MANUAL: what is refused on the ground, then arm."""
    # -- on the ground, disarmed, MANUAL
    c["ground: NAV_TAKEOFF (long)"] = p.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50)
    c["ground: NAV_TAKEOFF (int, relative alt)"] = p.command(
        mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50, frame=GR)
    c["ground: DO_LAND_START (no mission)"] = p.command(mav.MAV_CMD_DO_LAND_START)
    c["ground: DO_CHANGE_SPEED 20 in MANUAL"] = p.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, 20, -1)
    c["ground: GUIDED_CHANGE_SPEED in MANUAL"] = p.command(mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 20)
    c["ground: GUIDED_CHANGE_ALTITUDE in MANUAL"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 100, frame=GR)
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


def _takeoff(p: Plane, c: dict[str, str], f: dict[str, float]) -> None:
    """TAKEOFF mode with TKOFF_ALT 70, the commands refused on the way, the take-off loiter."""
    assert p.pos is not None
    record(p)
    t0 = p.t_s
    heading0 = p.heading_deg
    c["TAKEOFF: DO_SET_MODE TAKEOFF"] = p.set_mode(TAKEOFF)
    reached = p.wait(lambda: p.pos is not None and p.pos.alt_m >= 68.0, 120.0)
    assert p.pos is not None
    f["takeoff: time to TKOFF_ALT-2 s"] = p.t_s - t0 if reached else math.nan
    f["takeoff: airspeed at TKOFF_ALT-2 m/s"] = p.airspeed_m_s
    lift = next((s for s in p.track if s.alt_m > 1.0), None)
    if lift is not None:
        f["takeoff: liftoff (1 m) after s"] = lift.t_s - t0
        f["takeoff: liftoff (1 m) distance m"] = math.hypot(lift.east_m, lift.north_m)
    low = next((s for s in p.track if s.alt_m > 10.0), None)
    high = next((s for s in p.track if s.alt_m > 50.0), None)
    if low is not None and high is not None and high.t_s > low.t_s:
        f["takeoff: climb rate 10-50 m m/s"] = 40.0 / (high.t_s - low.t_s)
    f["takeoff: distance from home at TKOFF_ALT-2 m"] = math.hypot(p.pos.east_m,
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
    record(p)
    p.pump(sim_s=2.0 * 2 * math.pi * 80 / 20 + 10.0)
    p.recording = False
    cx, cy, r = circle_fit(p.track[len(p.track) // 3:])
    f["takeoff loiter: centre distance from home m"] = math.hypot(cx, cy)
    f["takeoff loiter: centre bearing from home deg"] = (
        math.degrees(math.atan2(cx, cy)) % 360.0)
    f["takeoff loiter: radius m"] = r
    f["takeoff: heading at start deg"] = heading0
    f["takeoff: altitude in loiter m"] = p.pos.alt_m
    f["takeoff: total s"] = p.t_s - t0


def _guided(p: Plane, c: dict[str, str], f: dict[str, float]) -> None:
    """GUIDED: loiters, airspeed and altitude steps, a heading hold, refused commands."""
    loiter_manoeuvre(p, "loiter 150 CW", 150.0, 0.0, 150.0, 1.2, f, c)
    c["GUIDED: DO_CHANGE_SPEED 5 (below AIRSPEED_MIN)"] = p.command(
        mav.MAV_CMD_DO_CHANGE_SPEED, 0, 5, -1)
    c["GUIDED: DO_CHANGE_SPEED 40 (above AIRSPEED_MAX)"] = p.command(
        mav.MAV_CMD_DO_CHANGE_SPEED, 0, 40, -1)
    record(p)
    t0 = p.t_s
    v0 = p.airspeed_m_s
    c["GUIDED: DO_CHANGE_SPEED 28"] = p.command(mav.MAV_CMD_DO_CHANGE_SPEED, 0, 28, -1)
    p.pump(sim_s=30.0)
    p.recording = False
    f.update(step_figures("airspeed step to 28", p.speeds, t0, v0, 28.0))
    c["GUIDED: GUIDED_CHANGE_SPEED 40 (above max)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 40, 0)
    c["GUIDED: GUIDED_CHANGE_SPEED groundspeed type"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 1, 20, 0)
    record(p)
    t0 = p.t_s
    v0 = p.airspeed_m_s
    c["GUIDED: GUIDED_CHANGE_SPEED 18 (int)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 18, 0, frame=GR)
    p.pump(sim_s=30.0)
    p.recording = False
    f.update(step_figures("airspeed step to 18", p.speeds, t0, v0, 18.0))
    c["GUIDED: GUIDED_CHANGE_SPEED 22 (long)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_SPEED, 0, 22, 0)
    c["GUIDED: GUIDED_CHANGE_ALTITUDE 0 (int)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 0, frame=GR)
    record(p)
    t0 = p.t_s
    c["GUIDED: GUIDED_CHANGE_ALTITUDE 130 (int)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE, 0, 0, 0, 0, 0, 0, 130, frame=GR)
    reached = p.wait(lambda: p.pos is not None and p.pos.alt_m >= 127.0, 60.0)
    f["altitude 100->130: time to 127 m s"] = p.t_s - t0 if reached else math.nan
    p.recording = False
    c["GUIDED: GUIDED_CHANGE_HEADING 400 deg"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 400, 5)
    c["GUIDED: GUIDED_CHANGE_HEADING 90 deg"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 1, 90, 5)
    p.pump(sim_s=20.0)
    f["heading hold 90: heading after 20 s deg"] = p.heading_deg
    c["GUIDED: GUIDED_CHANGE_HEADING type 7 (unknown)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 7, 90, 5)
    c["GUIDED: GUIDED_CHANGE_HEADING default (stop)"] = p.command(
        mav.MAV_CMD_GUIDED_CHANGE_HEADING, 2, 0, 0)
    c["GUIDED: NAV_TAKEOFF in flight"] = p.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 50)
    c["GUIDED: DO_REPOSITION (long)"] = p.reposition(0, 300, 100, 100, long=True)
    c["GUIDED: DO_REPOSITION (int) invalid lat"] = p.command(
        mav.MAV_CMD_DO_REPOSITION, -1, 1, 100, 0, 95.0, 149.0, 100, frame=GR)

    loiter_manoeuvre(p, "loiter 200 CCW (param4=1)", 200.0, 1.0, 200.0, 1.2, f, c)
    loiter_manoeuvre(p, "loiter -120 (negative radius)", -120.0, 0.0, 80.0, 1.5, f, c)
    loiter_manoeuvre(p, "loiter 20 (below turn radius)", 20.0, 0.0, 20.0, 3.0, f, c)
    f["bank limit: max |roll| deg"] = f["loiter 20 (below turn radius): max |roll| deg"]


def _set_position_target(p: Plane, c: dict[str, str], f: dict[str, float]) -> None:
    """SET_POSITION_TARGET_GLOBAL_INT in GUIDED: ArduPlane takes only the altitude."""
    assert p.pos is not None
    loiter_manoeuvre(p, "loiter 100 before SET_POSITION_TARGET", 100.0, 0.0, 100.0, 0.6,
                     f, c)
    center_before = p.track[-1]
    e, n = ahead(p, 600.0)
    lat, lon = p.geo(e, n)
    record(p)
    for _ in range(3):
        p.link.mav.set_position_target_global_int_send(
            0, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, round(lat * 1e7),
            round(lon * 1e7), 70.0, 0, 0, 0, 0, 0, 0, 0, 0)
        p.pump(sim_s=1.0)
    p.pump(sim_s=40.0)
    p.recording = False
    far = min(math.hypot(s.east_m - e, s.north_m - n) for s in p.track)
    f["SET_POSITION_TARGET: closest approach to the target point m"] = far
    f["SET_POSITION_TARGET: altitude after 40 s m"] = p.pos.alt_m
    del center_before
    # a mode change forgets the GUIDED_CHANGE_* targets: then the altitude is taken
    c["after a mode change: DO_SET_MODE LOITER"] = p.set_mode(LOITER)
    p.pump(sim_s=5.0)
    loiter_manoeuvre(p, "loiter 100 after LOITER", 100.0, 0.0, 100.0, 0.3, f, c)
    for _ in range(3):
        p.link.mav.set_position_target_global_int_send(
            0, 1, 1, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0b110111111000, round(lat * 1e7),
            round(lon * 1e7), 80.0, 0, 0, 0, 0, 0, 0, 0, 0)
        p.pump(sim_s=1.0)
    p.pump(sim_s=40.0)
    assert p.pos is not None
    f["SET_POSITION_TARGET after a mode change: altitude after 40 s m"] = p.pos.alt_m


def _rtl(p: Plane, c: dict[str, str], f: dict[str, float]) -> None:
    """RTL: home at RTL_ALTITUDE, loitering at WP_LOITER_RAD (RTL_RADIUS 0)."""
    record(p)
    t0 = p.t_s
    c["RTL: NAV_RETURN_TO_LAUNCH"] = p.command(mav.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    p.wait(lambda: p.pos is not None and math.hypot(p.pos.east_m, p.pos.north_m) < 150.0,
           150.0)
    f["RTL: time to 150 m from home s"] = p.t_s - t0
    p.pump(sim_s=1.5 * 2 * math.pi * 96.0 / 22.0 + 20.0)
    p.recording = False
    circle = circle_figures(p.track, (0.0, 0.0), t0, 80.0)
    f["RTL: loiter radius m"] = circle["radius_m"]
    f["RTL: loiter direction"] = circle["direction"]
    f["RTL: altitude m"] = p.pos.alt_m
    f["RTL: mode"] = float(p.mode)


def _landing(p: Plane, c: dict[str, str], f: dict[str, float]) -> None:
    """DO_LAND_START -> approach waypoint -> NAV_LAND at a point 300 m north of home."""
    land_e, land_n = p.geo(0.0, 300.0)
    app_e, app_n = p.geo(0.0, 1100.0)
    ack = p.upload_mission([
        (GR, mav.MAV_CMD_DO_LAND_START, [0, 0, 0, 0, 0, 0, 0]),
        (GR, mav.MAV_CMD_NAV_WAYPOINT, [0, 0, 0, 0, app_e, app_n, 40.0]),
        (GR, mav.MAV_CMD_NAV_LAND, [0, 0, 0, 0, land_e, land_n, 0.0]),
    ])
    c["landing: mission upload ack"] = "ACCEPTED" if ack == "0" else ack
    record(p)
    t0 = p.t_s
    p.reached.clear()
    c["landing: DO_LAND_START"] = p.command(mav.MAV_CMD_DO_LAND_START)
    p.pump(lambda: p.mode == AUTO, 3.0)
    f["landing: mode after DO_LAND_START"] = float(p.mode)
    p.wait(lambda: p.pos is not None and p.pos.alt_m < 0.3 and p.t_s - t0 > 20.0, 400.0)
    assert p.pos is not None
    touch = p.pos
    f["landing: time to touchdown s"] = touch.t_s - t0
    if 2 in p.reached:  # seq 2: the approach waypoint
        f["landing: approach waypoint reached after s"] = p.reached[2] - t0
        f["landing: approach waypoint to touchdown s"] = touch.t_s - p.reached[2]
    p.wait(lambda: not p.armed, 60.0)
    p.recording = False
    f["landing: disarm after touchdown s"] = p.t_s - touch.t_s if not p.armed else math.nan
    # along the approach (from the approach waypoint to the land point): > 0 beyond the point
    ux, uy = 0.0, -1.0

    def along(s: Sample) -> float:
        return (s.east_m - 0.0) * ux + (s.north_m - 300.0) * uy

    f["landing: touchdown along-track m"] = along(touch)
    f["landing: touchdown cross-track m"] = touch.east_m
    stop = next((s for s in p.track if s.t_s >= touch.t_s and s.alt_m < 0.3
                 and p.track[-1].t_s - s.t_s >= 0.0), touch)
    moving = [s for s in p.track if s.t_s >= touch.t_s]
    for a, b in itertools.pairwise(moving):
        if math.hypot(b.east_m - a.east_m, b.north_m - a.north_m) < 0.05 * max(b.t_s - a.t_s,
                                                                              1e-3):
            stop = a
            break
    f["landing: stop along-track m"] = along(stop)
    for h in (20.0, 10.0, 3.0, 1.0):
        first = next((s for s in p.track if s.alt_m <= h), None)
        f[f"landing: along-track at {h:g} m"] = along(first) if first else math.nan
    hud = [v for t, v in p.speeds if touch.t_s - 20.0 <= t <= touch.t_s - 5.0]
    f["landing: approach airspeed m/s"] = sum(hud) / len(hud) if hud else math.nan
    f["landing: mode after landing"] = float(p.mode)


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
        argv = isolated_argv(argv)
    root = pathlib.Path(__file__).resolve().parents[1]
    return subprocess.run(argv, cwd=root, capture_output=True, text=True, timeout=timeout_s)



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
