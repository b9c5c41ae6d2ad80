"""How a copter tracks the station's setpoints: real ArduCopter SITL against the built-in one.

``python3 -m bench.bench_copter_tracking [--runs 3] [--speedup 5] [--backend builtin ...]``

One copter per run (``python -m sitl --vehicles copter:1``; real SITL inside ``unshare -rn``),
driven by plain pymavlink with the setpoints the station sends a copter
(``SET_POSITION_TARGET_LOCAL_NED``, position + velocity feed-forward, 10 Hz of vehicle time,
timed by the vehicle's own ``time_boot_ms``), open loop so that both backends get exactly the
same sequence:

* ``circle``: a point going round a 30 m circle at 6 m/s (an escort's arc): the radial error
  and how far the copter lags behind the point along the circle, in steady state;
* ``dash``: from a hover, a carrot leaving at 9 m/s along a straight line (a dispatch at Va),
  then a position hold at its end: the lag behind the carrot at speed, and the time from the
  carrot's start until the copter is within 2 m of the end point and slower than 0.5 m/s;
* ``turn``: the same carrot turning back by 90 degrees at speed (a dispatch that ends, the
  return beginning): the largest distance from the carrot after the corner.

Each figure is the median of ``--runs`` runs per backend; the built-in one is printed against
real ArduCopter (the baseline measured in the same run) as a difference.  Each real run's
setpoints are also replayed through the built-in copter's physics alone
(:func:`replay_rms_m`): the RMS distance between the two tracks per manoeuvre is the model's
error without the simulator's link and timing.  Real SITL is skipped with a note where
``ARDUPILOT_SITL_BIN`` is unset.  Both run inside ``unshare -rn`` (port 5760).  Run by hand.
"""

from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from sitl import ardupilot

ROOT = Path(__file__).resolve().parents[1]
RATE_HZ = 10.0
ALT_M = 30.0
CIRCLE_R_M, CIRCLE_V_M_S, CIRCLE_S = 30.0, 6.0, 60.0
DASH_V_M_S, DASH_M = 9.0, 180.0
TURN_LEG_M = 120.0
TYPE_MASK_POS_VEL = 0b1001_1100_0000  # position, velocity, yaw (no accel, no yaw rate): MAVSDK's
TYPE_MASK_POS_VEL_ACCEL = 0b1000_0000_0000  # the same with the acceleration feed-forward
GUIDED = 4


def _probe(speedup: float, trace_path: Path | None) -> dict[str, float]:
    """Fly the three manoeuvres on the simulator listening on 127.0.0.1:5760 (this process)."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection("tcp:127.0.0.1:5760", source_system=255,
                                      source_component=190, autoreconnect=False)
    conn.wait_heartbeat(timeout=60)
    sysid = conn.target_system
    mav = conn.mav

    def cmd(command: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        mav.command_long_send(sysid, 1, command, 0, *p)

    for msg_id, hz in ((32, 20.0), (0, 4.0), (33, 2.0)):  # LOCAL_POSITION_NED, HEARTBEAT, GPOS
        cmd(511, msg_id, 1e6 / hz)
    state: dict[str, Any] = {"t": 0.0, "pos": None, "vel": None, "mode": None, "armed": False}

    def pump(timeout_s: float = 0.05) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            m = conn.recv_match(blocking=True, timeout=max(0.0, deadline - time.monotonic()))
            if m is None:
                return
            if m.get_srcSystem() != sysid:
                continue
            kind = m.get_type()
            if kind == "LOCAL_POSITION_NED":
                state["t"] = m.time_boot_ms / 1000.0
                state["pos"] = (m.y, m.x, -m.z)  # ENU
                state["vel"] = (m.vy, m.vx, -m.vz)
                return
            if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                state["mode"], state["armed"] = m.custom_mode, bool(m.base_mode & 128)

    def wait(what: str, done: Any, wall_s: float) -> None:
        deadline = time.monotonic() + wall_s
        last_hb = 0.0
        while not done():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what}: not within {wall_s:.0f} s of wall time")
            if time.monotonic() - last_hb > 0.5:
                mav.heartbeat_send(6, 8, 0, 0, 0)
                last_hb = time.monotonic()
            pump()

    wait("a position", lambda: state["pos"] is not None, 60)
    budget = 120.0 / speedup + 60.0
    # arm and take off (as the station: GUIDED first, then arm, then NAV_TAKEOFF)
    deadline = time.monotonic() + budget
    while not (state["armed"] and state["pos"][2] > ALT_M - 1.0):
        if time.monotonic() > deadline:
            raise TimeoutError("take-off: not within the budget")
        mav.set_mode_send(sysid, 1, GUIDED)
        cmd(400, 1.0)  # arm
        pump(0.3)
        if state["armed"]:
            cmd(22, 0, 0, 0, 0, 0, 0, ALT_M)
            wait("climb", lambda: state["pos"][2] > ALT_M - 1.0, budget)
    x0, y0 = state["pos"][0], state["pos"][1]

    sent: list[tuple[float, ...]] = []
    starts: list[float] = []

    def send(px: float, py: float, vx: float, vy: float, ax: float = 0.0, ay: float = 0.0
             ) -> None:
        yaw = math.atan2(vx, vy) if math.hypot(vx, vy) > 0.5 else 0.0  # NED yaw from ENU vel
        sent.append((state["t"], px, py, vx, vy, yaw, ax, ay))
        mask = TYPE_MASK_POS_VEL_ACCEL if (ax or ay) else TYPE_MASK_POS_VEL
        mav.set_position_target_local_ned_send(
            0, sysid, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mask,
            py, px, -ALT_M, vy, vx, 0.0, ay, ax, 0.0, yaw, 0.0)

    def fly(setpoint: Any, duration_s: float) -> list[tuple[float, tuple[float, float],
                                                             tuple[float, float]]]:
        """Setpoints from ``setpoint(t)`` at 10 Hz of vehicle time; samples (t, pos, target)."""
        t0 = state["t"]
        starts.append(t0)
        samples = []
        next_send = t0
        last_hb = 0.0
        wall_deadline = time.monotonic() + duration_s / speedup * 3 + 30
        while state["t"] - t0 < duration_s:
            if time.monotonic() > wall_deadline:
                raise TimeoutError("a manoeuvre took too long in wall time")
            pump()
            t = state["t"] - t0
            (px, py), (vx, vy), *accel = setpoint(t)
            samples.append((t, (state["pos"][0], state["pos"][1]), (px, py)))
            if state["t"] >= next_send:
                send(px, py, vx, vy, *(accel[0] if accel else ()))
                next_send += 1.0 / RATE_HZ
            if time.monotonic() - last_hb > 0.5:
                mav.heartbeat_send(6, 8, 0, 0, 0)
                last_hb = time.monotonic()
        return samples

    out: dict[str, float] = {}
    trace: dict[str, Any] = {}
    # hover at the start, then the circle (starting on it, at the point's speed from rest)
    cx, cy = x0, y0 + CIRCLE_R_M
    w = CIRCLE_V_M_S / CIRCLE_R_M

    def circle(t: float) -> tuple[tuple[float, float], tuple[float, float]]:
        a = -math.pi / 2 + w * t
        return ((cx + CIRCLE_R_M * math.cos(a), cy + CIRCLE_R_M * math.sin(a)),
                (-CIRCLE_V_M_S * math.sin(a), CIRCLE_V_M_S * math.cos(a)))

    trace["hover0"] = fly(lambda t: ((x0, y0), (0.0, 0.0)), 5.0)
    s = fly(circle, CIRCLE_S)
    trace["circle"] = s
    s = [x for x in s if x[0] > 20.0]  # steady state
    radial = [math.hypot(p[0] - cx, p[1] - cy) - CIRCLE_R_M for _, p, _ in s]
    lag = []
    for _, p, q in s:
        ap, aq = math.atan2(p[1] - cy, p[0] - cx), math.atan2(q[1] - cy, q[0] - cx)
        lag.append(math.remainder(aq - ap, 2 * math.pi) * CIRCLE_R_M)
    out["circle_radial_mean_m"] = statistics.fmean(radial)
    out["circle_radial_max_m"] = max(abs(r) for r in radial)
    out["circle_lag_m"] = statistics.fmean(lag)
    # back to a hover at the start of the dash, then the dash
    hx, hy = state["pos"][0], state["pos"][1]
    trace["hover1"] = fly(lambda t: ((hx, hy), (0.0, 0.0)), 8.0)
    sx, sy = state["pos"][0], state["pos"][1]
    dash_s = DASH_M / DASH_V_M_S

    def dash(t: float) -> tuple[tuple[float, float], tuple[float, float]]:
        d = min(DASH_V_M_S * t, DASH_M)
        return ((sx + d, sy), (DASH_V_M_S if d < DASH_M else 0.0, 0.0))

    s = fly(dash, dash_s + 15.0)
    trace["dash"] = s
    at_speed = [q[0] - p[0] for t, p, q in s if 8.0 < t < dash_s - 1.0]
    out["dash_lag_m"] = statistics.fmean(at_speed)
    end = (sx + DASH_M, sy)
    arrived = [t for t, p, _ in s if math.hypot(p[0] - end[0], p[1] - end[1]) < 2.0]
    out["dash_arrive_s"] = arrived[0] if arrived else math.inf
    out["dash_arrive_over_ideal"] = out["dash_arrive_s"] / dash_s
    # a turn back at speed: east, then north
    tx, ty = state["pos"][0], state["pos"][1]
    leg_s = TURN_LEG_M / DASH_V_M_S

    def turn(t: float) -> tuple[tuple[float, float], tuple[float, float]]:
        if t < leg_s:
            return (tx - TURN_LEG_M + DASH_V_M_S * t, ty), (DASH_V_M_S, 0.0)
        d = min(DASH_V_M_S * (t - leg_s), TURN_LEG_M)
        return (tx, ty + d), (0.0, DASH_V_M_S if d < TURN_LEG_M else 0.0)

    trace["hover2"] = fly(lambda t: ((tx - TURN_LEG_M, ty), (0.0, 0.0)), 25.0)
    s = fly(turn, 2 * leg_s)
    trace["turn"] = s
    after = [math.hypot(p[0] - q[0], p[1] - q[1]) for t, p, q in s if leg_s < t < leg_s + 8.0]
    out["turn_max_m"] = max(after)
    # the circle again, its centripetal acceleration fed forward (as the station now sends it)
    ex, ey = state["pos"][0], state["pos"][1]
    trace["hover3"] = fly(lambda t: ((ex, ey), (0.0, 0.0)), 12.0)
    cx, cy = ex, ey + CIRCLE_R_M
    a_m_s2 = CIRCLE_V_M_S * w

    def circle_ff(t: float) -> tuple[tuple[float, float], ...]:
        (px, py), v = circle(t)
        return (px, py), v, (-(px - cx) / CIRCLE_R_M * a_m_s2, -(py - cy) / CIRCLE_R_M * a_m_s2)

    s = fly(circle_ff, CIRCLE_S)
    trace["circle_ff"] = s
    radial = [math.hypot(p[0] - cx, p[1] - cy) - CIRCLE_R_M for t, p, _ in s if t > 20.0]
    out["circle_ff_radial_mean_m"] = statistics.fmean(radial)
    out["circle_ff_radial_max_m"] = max(abs(r) for r in radial)
    conn.close()
    trace["sent"], trace["starts"] = sent, starts
    if trace_path is not None:
        trace_path.write_text(json.dumps(trace))
    return out


PHASES = ("hover0", "circle", "hover1", "dash", "hover2", "turn", "hover3", "circle_ff")


def replay_rms_m(trace: dict[str, Any]) -> dict[str, float]:
    """A flown trace's setpoints replayed through the built-in copter's physics
    (:func:`sitl.physics.step`, 50 Hz) from the same start: the RMS distance between the two
    tracks in each manoeuvre (m), so the model's error is measured apart from the simulator's
    link and timing."""
    from sitl.physics import CopterParams, PosVelTarget, State, step

    params, dt_s = CopterParams(), 0.02
    sent, starts = trace["sent"], trace["starts"]
    x0, y0 = trace["hover0"][0][1]
    s = State(x0, y0, ALT_M, 0.0, 0.0, 0.0, math.pi / 2, on_ground=False)
    t, k, target = starts[0], 0, None
    end = starts[-1] + trace[PHASES[len(starts) - 1]][-1][0]
    track: list[tuple[float, float, float]] = []
    while t < end:
        while k < len(sent) and sent[k][0] <= t + 1e-9:
            _, px, py, vx, vy, yaw, *accel = sent[k]
            target = PosVelTarget(px, py, ALT_M, vx, vy, 0.0, math.pi / 2 - yaw, *accel)
            k += 1
        if target is not None:
            s = step(params, s, target, dt_s)
        t += dt_s
        track.append((t, s.x_m, s.y_m))
    times = [x[0] for x in track]
    out = {}
    for phase, t0 in zip(PHASES, starts, strict=False):
        sq = []
        for ts, p, _ in trace[phase]:
            i = min(bisect.bisect_left(times, t0 + ts), len(track) - 1)
            sq.append((track[i][1] - p[0]) ** 2 + (track[i][2] - p[1]) ** 2)
        out[phase] = math.sqrt(statistics.fmean(sq))
    return out


def _run(backend: str, speedup: float, trace_path: Path) -> dict[str, float]:
    """One run: the simulator and the probe in a child process (inside ``unshare -rn``)."""
    argv = [sys.executable, "-m", "bench.bench_copter_tracking", "--child", backend,
            "--speedup", f"{speedup:g}", "--trace-file", str(trace_path)]
    done = subprocess.run(ardupilot.isolated_argv(argv), capture_output=True, text=True,
                          cwd=ROOT, timeout=900)
    line = next((x for x in done.stdout.splitlines() if x.startswith("RESULT ")), None)
    if done.returncode != 0 or line is None:
        raise RuntimeError(f"{backend}: {done.stderr[-2000:]}")
    result: dict[str, float] = json.loads(line[len("RESULT "):])
    return result


def _child(backend: str, speedup: float, trace_path: Path | None) -> None:
    sim = subprocess.Popen([sys.executable, "-m", "sitl", "--vehicles", "copter:1",
                            "--backend", backend, "--speedup", f"{speedup:g}",
                            "--position-delay", "1"],
                           stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, cwd=ROOT)
    try:
        for _ in range(200):
            try:
                socket.create_connection(("127.0.0.1", 5760), timeout=0.2).close()
                break
            except OSError:
                time.sleep(0.1)
        time.sleep(0.5)
        print("RESULT " + json.dumps(_probe(speedup, trace_path)), flush=True)
    finally:
        sim.terminate()
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()


def _table(title: str, med: dict[str, dict[str, float]], backends: list[str]) -> None:
    print(f"\n{title}")
    pair = backends == ["ardupilot", "builtin"]
    print("| figure | " + " | ".join(backends) + (" | built-in - real |" if pair else " |"))
    print("|---" * (len(backends) + 1 + pair) + "|")
    for k in next(iter(med.values())):
        cells = [f"{med[b][k]:.2f}" for b in backends]
        if pair:
            cells.append(f"{med['builtin'][k] - med['ardupilot'][k]:+.2f}")
        print(f"| {k} | " + " | ".join(cells) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=5.0)
    ap.add_argument("--backend", action="append", choices=("builtin", "ardupilot"))
    ap.add_argument("--keep", type=Path, help="keep each run's trace (JSON) in this folder")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--trace-file", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child(args.child, args.speedup, args.trace_file)
        return
    if not ardupilot.can_isolate():
        raise SystemExit("cannot create a loopback-only network namespace (unshare -rn)")
    backends = args.backend or ["ardupilot", "builtin"]
    if "ardupilot" in backends and not os.environ.get(ardupilot.BIN_ENV):
        print(f"real SITL skipped: {ardupilot.BIN_ENV} is not set")
        backends = [b for b in backends if b != "ardupilot"]
    results: dict[str, list[dict[str, float]]] = {b: [] for b in backends}
    replays: list[dict[str, float]] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        for i in range(args.runs):
            for b in backends:
                trace_path = folder / f"{b}-{i + 1}.json"
                r = _run(b, args.speedup, trace_path)
                results[b].append(r)
                print(f"run {i + 1} {b}: " + ", ".join(f"{k} {v:.2f}" for k, v in r.items()),
                      flush=True)
                if b == "ardupilot":
                    replays.append(replay_rms_m(json.loads(trace_path.read_text())))
    keys = list(next(iter(results.values()))[0])
    med = {b: {k: statistics.median(r[k] for r in rs) for k in keys} for b, rs in results.items()}
    _table(f"median of {args.runs} runs at {args.speedup:g}x (m, s)", med, backends)
    if replays:
        rms = {"ardupilot": {p: statistics.median(r[p] for r in replays) for p in PHASES}}
        _table("real ArduCopter's setpoints replayed through the built-in copter's physics: "
               "RMS distance between the tracks (m), median", rms, ["ardupilot"])


if __name__ == "__main__":
    main()
