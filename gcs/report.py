"""The report of a headless run: ``summary.json``, ``events.jsonl``, ``trajectory.csv``, plots.

Plots (matplotlib, Agg backend, PNG): ``trajectories.png`` (convoy and UAV tracks with threats
and keep-out circles, like the chapter's Figure 12), ``fuel.png`` (fuel used per UAV over time
with the dispatch moments marked, like Figure 14) and ``coverage.png`` (whether some UAV sees the
convoy, and the running coverage fraction).

Coverage is measured from the recorded positions (a UAV in the air within ``r`` of the convoy's
centroid), from the time the team first formed in the mode the mission flies (moving protection
once the convoy drives; static protection for a stationary convoy) to the end of the run.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.planner.coverage import evaluate_coverage
from gcs.station.scenario_run import Recorder
from gcs.station.state import Event, EventKind, MissionSnapshot, ThreatState

FAR_M = 1.0e9  # a UAV on the ground counts as far away


@dataclass(frozen=True)
class RunResult:
    snapshot: MissionSnapshot
    recorder: Recorder
    events: Sequence[Event]
    sim_duration_s: float
    wall_duration_s: float
    mission_mode: str  # "moving" or "static": the mode coverage is measured in
    backend: str
    control_loop: dict[str, Any] | None = None  # the clock's LoopLag.summary(): did it keep up
    end_reason: str | None = None  # how the run ended (complete, time, simulator gone, signal)


def _coverage_window(result: RunResult) -> tuple[float, float]:
    t = result.recorder.t_s
    start = t[0] if t else 0.0
    formed = [e for e in result.events if e.kind == EventKind.TEAM_FORMED]
    in_mode = [e for e in formed if e.data.get("mode") == result.mission_mode]
    if in_mode:
        start = in_mode[0].time_s
    elif formed:
        start = formed[0].time_s
    end = t[-1] if t else start
    done = [e for e in result.events
            if e.kind == EventKind.MISSION_PHASE and e.data.get("phase") == "complete"]
    if done:
        end = min(end, done[0].time_s)
    return start, end


def coverage_series(result: RunResult) -> tuple[np.ndarray, np.ndarray]:
    rec = result.recorder
    r = result.snapshot.protection.camera_radius_m
    times = np.array(rec.t_s)
    uav_ids = sorted({row[1] for row in rec.rows})
    index = {t: i for i, t in enumerate(rec.t_s)}
    ux = np.full((len(uav_ids), len(times)), FAR_M)
    uy = np.full_like(ux, FAR_M)
    for t, uid, x, y, _z, _role, _fuel, in_air in rec.rows:
        if in_air:
            k = uav_ids.index(uid)
            ux[k, index[t]], uy[k, index[t]] = x, y
    cx = np.array([c[1] for c in rec.convoy])
    cy = np.array([c[2] for c in rec.convoy])
    if not len(times):
        return times, np.zeros(0, dtype=bool)
    rep = evaluate_coverage(times, ux, uy, cx, cy, camera_radius_m=r)
    return times, rep.covered


def summarize(result: RunResult) -> dict[str, Any]:
    snap = result.snapshot
    times, covered = coverage_series(result)
    start, end = _coverage_window(result)
    window = (times >= start) & (times <= end)
    if np.any(window):
        t_w, c_w = times[window], covered[window]
        fraction = float(np.mean(c_w))
        gap = _longest_gap(t_w, c_w)
    else:
        fraction, gap = 0.0, 0.0
    threats = snap.threats
    fuel = {u.uav_id: u.fuel_used for u in snap.uavs}
    values = list(fuel.values())
    mean = sum(values) / len(values) if values else 0.0
    return {
        "scenario_mode": result.mission_mode,
        "backend": result.backend,
        "coverage_fraction": fraction,
        "coverage_window_s": [start, end],
        "longest_gap_s": gap,
        "threats_total": len(threats),
        "threats_cleared": sum(t.state == ThreatState.CLEARED for t in threats),
        "threats_persistent": sum(bool(t.persistent) for t in threats),
        "threats_not_inspected_in_time": sum(
            t.state == ThreatState.NOT_INSPECTED_IN_TIME for t in threats
        ),
        "threats_open": sum(t.state.is_open for t in threats),
        "replans": snap.replans,
        "dispatches": sum(e.kind == EventKind.DECISION for e in result.events),
        "fuel_used": fuel,
        "fuel_unit": "kg",
        "energy_used_wh": {u.uav_id: u.energy_used_wh for u in snap.uavs},  # as reported
        "max_fuel_used": max(values) if values else 0.0,
        "fuel_imbalance": (max(values) / mean) if mean > 0 else 1.0,
        "min_keep_out_clearance_m": _keep_out_clearance(result),
        "links_lost": sum(e.kind == EventKind.LINK_LOST for e in result.events),
        "phase": snap.phase.value,
        "end_reason": result.end_reason or (
            "mission complete" if snap.phase.value == "complete" else "the run ended"),
        "sim_duration_s": result.sim_duration_s,
        "wall_duration_s": result.wall_duration_s,
        "speedup_achieved": (result.sim_duration_s / result.wall_duration_s
                             if result.wall_duration_s > 0 else None),
        "control_loop": result.control_loop,
    }


def _longest_gap(t: np.ndarray, covered: np.ndarray) -> float:
    best, start = 0.0, None
    for ti, ci in zip(t, covered, strict=True):
        if not ci and start is None:
            start = ti
        elif ci and start is not None:
            best, start = max(best, ti - start), None
    if start is not None:
        best = max(best, float(t[-1]) - start)
    return float(best)


def _keep_out_clearance(result: RunResult) -> float | None:
    """Least (distance of the convoy's track to a keep-out centre - its radius); None if none."""
    keep = [t for t in result.snapshot.threats if t.keep_out_radius_m > 0]
    track = np.array([[c[1], c[2]] for c in result.recorder.convoy]).reshape(-1, 2)
    if not keep or not len(track):
        return None
    return float(min(
        np.min(np.hypot(track[:, 0] - t.position.x_m, track[:, 1] - t.position.y_m))
        - t.keep_out_radius_m for t in keep
    ))


def write_report(result: RunResult, out_dir: Path) -> dict[str, Any]:
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarize(result)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    with (out_dir / "events.jsonl").open("w") as fh:
        for e in result.events:
            fh.write(json.dumps({"seq": e.seq, "time_s": e.time_s, "kind": e.kind.value,
                                 "message": e.message, "data": e.data}) + "\n")
    with (out_dir / "trajectory.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "vehicle_id", "x_m", "y_m", "z_m", "role", "fuel_used_kg", "in_air"])
        convoy = {c[0]: c for c in result.recorder.convoy}
        for t in result.recorder.t_s:
            c = convoy[t]
            w.writerow([f"{t:.2f}", "convoy", f"{c[1]:.2f}", f"{c[2]:.2f}", "0.00", "", "", ""])
        for t, uid, x, y, z, role, fuel, in_air in result.recorder.rows:
            w.writerow([f"{t:.2f}", uid, f"{x:.2f}", f"{y:.2f}", f"{z:.2f}", role,
                        f"{fuel:.9f}", int(in_air)])
    _plots(result, out_dir)
    return summary


def _plots(result: RunResult, out_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    rec, snap = result.recorder, result.snapshot
    uav_ids = sorted({row[1] for row in rec.rows})
    # trajectories (Figure 12)
    fig, ax = plt.subplots(figsize=(8, 6))
    cx = [c[1] for c in rec.convoy]
    cy = [c[2] for c in rec.convoy]
    for uid in uav_ids:
        pts = [(r[2], r[3]) for r in rec.rows if r[1] == uid and r[7]]
        if pts:
            ax.plot(*zip(*pts, strict=True), lw=0.7, label=f"{uid} path")
    ax.plot(cx, cy, "k-", lw=2.0, label="convoy path")
    orig = snap.convoy.original_route
    ax.plot([p.x_m for p in orig], [p.y_m for p in orig], "k:", lw=1.0, label="intended route")
    for t in snap.threats:
        style = {ThreatState.CLEARED: ("g", "o"), ThreatState.AVOIDED_BY_REPLAN: ("r", "X"),
                 ThreatState.PERSISTENT: ("r", "X"),
                 ThreatState.NOT_INSPECTED_IN_TIME: ("m", "s")}.get(t.state, ("orange", "^"))
        ax.plot(t.position.x_m, t.position.y_m, marker=style[1], color=style[0], ms=8, ls="")
        if t.keep_out_radius_m > 0:
            ax.add_patch(Circle((t.position.x_m, t.position.y_m), t.keep_out_radius_m,
                                    fill=False, color="r", ls="--"))
        ax.annotate(t.threat_id, (t.position.x_m, t.position.y_m), fontsize=7)
    if cx:
        ax.plot(cx[0], cy[0], "k>", ms=9, label="start of path")
        ax.plot(cx[-1], cy[-1], "ks", ms=7, label="end of path")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("Convoy and UAV trajectories (threats: o cleared, X persistent, s not in time)")
    ax.legend(fontsize=7, loc="best")
    fig.savefig(out_dir / "trajectories.png", dpi=120)
    plt.close(fig)
    # fuel (Figure 14)
    fig, ax = plt.subplots(figsize=(8, 4))
    dispatches = [e for e in result.events if e.kind == EventKind.DECISION]
    for uid in uav_ids:
        pts = [(r[0], r[6] * 1000.0) for r in rec.rows if r[1] == uid]
        if not pts:
            continue
        (line,) = ax.plot(*zip(*pts, strict=True), label=f"{uid} fuel")
        ts = [e.time_s for e in dispatches if e.data.get("uav_id") == uid]
        fuel_at = np.interp(ts, [p[0] for p in pts], [p[1] for p in pts])
        ax.plot(ts, fuel_at, ls="", marker="*", ms=10, color=line.get_color(),
                label=f"{uid} assignment")
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("fuel used (g)")
    ax.set_title(f"Fuel balancing with {len(uav_ids)} UAVs")
    ax.legend(fontsize=7)
    fig.savefig(out_dir / "fuel.png", dpi=120)
    plt.close(fig)
    # coverage over time
    times, covered = coverage_series(result)
    fig, ax = plt.subplots(figsize=(8, 3))
    if len(times):
        ax.fill_between(times, covered.astype(float), step="post", alpha=0.3, label="covered")
        running = np.cumsum(covered) / np.arange(1, len(covered) + 1)
        ax.plot(times, running, "k-", lw=1, label="running fraction")
        start, end = _coverage_window(result)
        ax.axvline(start, color="g", ls="--", lw=1, label="team formed")
        if math.isfinite(end):
            ax.axvline(end, color="r", ls="--", lw=1)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("mission time (s)")
    ax.set_title("Coverage: some UAV within r of the convoy")
    ax.legend(fontsize=7, loc="lower right")
    fig.savefig(out_dir / "coverage.png", dpi=120)
    plt.close(fig)
