"""Figures of the plane dialogues' manoeuvres: circles flown, airspeed steps."""

from __future__ import annotations

import math

from bench.plane_link import Plane, Sample, ahead, record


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


def loiter_manoeuvre(p: Plane, name: str, radius_param: float, ccw: float, expect_m: float,
                     turns: float, figures: dict[str, float], commands: dict[str, str],
                     alt_m: float = 100.0) -> None:
    """DO_REPOSITION to a centre 2 expect_m ahead (and one radius to the right), record until
    the plane has flown ``turns`` turns after capture, report the circle's figures."""
    center = ahead(p, 2.0 * expect_m, expect_m)
    record(p)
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


def step_figures(name: str, speeds: list[tuple[float, float]], t0_s: float, v0: float,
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
