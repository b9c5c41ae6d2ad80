"""Dispatch times of a fixed-wing (Dubins) UAV: the chapter's ``T_i`` and ``S_j`` with turns.

The chapter's ``T_i`` / ``S_j`` (:mod:`gcs.planner.dispatch`) are straight lines at ``Va``.  A
plane flies at ``Va`` with turn radius ``R_a`` (its tightest turn at ``Va``) and starts from
where it is *heading*.  What the station flies on a dispatch (:mod:`gcs.station.plane_guidance`)
and what is timed here, all at ``Va``:

1. **outbound** (:func:`outbound`): the station commands the inspection loiter circle (centre
   the threat, ``loiter_radius_m``, its direction) from afar, and a plane's loiter controller
   (ArduPlane's L1 capture then circle; the built-in plane's vector field) converges onto it
   in its direction: the path is the turn at ``R_a`` and the tangent onto that circle
   (:func:`join_circle`), up to where it is within ``inspection_radius_m`` of the threat (the
   station's inspection starts there); where no such path exists, the shortest path to that
   disc (:func:`to_disc`);
2. **inspection** (:func:`inspection_exit`): ``inspection_time_s`` further along the same path
   (then round the circle); the state at its end is where the return starts;
3. **return** (:func:`intercept_times_s`): the earliest ``t`` at which the shortest path from
   that state reaches the disc of radius ``capture_radius_m`` (the camera radius ``r``) around
   the convoy *at time t* (driving along its route at ``Vg``, waiting at the end): the 1-D
   root of ``L(t) / Va - t`` (its first sign change on a grid, refined on finer grids).  There
   the plane is over the convoy: the entry state of Problem 2.1 (Theorem 2.1's L / R / LR /
   RL take it into the protection).

Closed forms (:func:`to_disc`): turn then straight (CS) towards the disc's centre, cut short
where it enters the disc (the tangent of a turn circle through a point; the last leg of a
shortest path to a disc points at its centre); the disc entered during the first turn (a point
of a circle within a distance of another point); and, for a centre inside a turn circle where
no CS path reaches it, a CC path (two arcs, the second circle through the centre) cut at the
disc.  The CS and C paths are the shortest (Dubins with a free final heading: CS or CC); the CC
candidate is the shortest path to the centre's point, cut at the disc, so near the vehicle it is
an upper bound (``tests/planner/test_plane_times.py`` checks both against sampled paths).

With ``turn_radius_m = 0`` and zero radii every time is the chapter's straight line exactly:
:func:`round_trip_times_s` is :func:`gcs.planner.dispatch.round_trip_times_s`,
:func:`rejoin_times_s` is :func:`gcs.planner.dispatch.rejoin_times_s`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from gcs.planner import route as rt
from gcs.planner.geometry_inputs import non_negative

FloatArray = npt.NDArray[np.float64]
TWO_PI = 2.0 * math.pi
GRID_POINTS = 96  # the return's root: first sign change on this grid, then finer grids
REFINE_POINTS = 48
REFINE_LEVELS = 3
ANGLE_EPS_RAD = 1e-9


@dataclass(frozen=True)
class PlaneTiming:
    """What a fixed-wing flies on a dispatch, as the station's plane guidance flies it."""

    turn_radius_m: float  # R_a: the tightest turn at Va
    inspection_radius_m: float = 0.0  # the inspection starts within this of the threat
    loiter_radius_m: float = 0.0  # the inspection loiter circle about the threat
    loiter_clockwise: bool = False
    capture_radius_m: float = 0.0  # back over the convoy within this of it (r)
    speed_up_lost_m: float = 0.0  # outbound: lost to the airspeed ramp to Va (plane_speed)

    def __post_init__(self) -> None:
        for name in ("turn_radius_m", "inspection_radius_m", "loiter_radius_m",
                     "capture_radius_m", "speed_up_lost_m"):
            non_negative(name, getattr(self, name))


@dataclass(frozen=True)
class PathEnd:
    """Shortest paths (arrays of one shape): length and the state where each ends."""

    length_m: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray


def _turn_angle(angle_rad: FloatArray) -> FloatArray:
    """An angle as a turn in [0, 2 pi), with rounding just below 2 pi counted as no turn."""
    out: FloatArray = np.mod(angle_rad, TWO_PI)
    out = np.where(out > TWO_PI - ANGLE_EPS_RAD, 0.0, out)
    return out


def _arc_entry(cx: FloatArray, cy: FloatArray, beta0: FloatArray, s: float, radius: float,
               qx: FloatArray, qy: FloatArray, rho: FloatArray) -> FloatArray:
    """Least turn ``phi >= 0`` (rad) after which the point at angle ``beta0 + s phi`` of the
    circle ``(c, radius)`` is within ``rho`` of ``q``; ``inf`` if no point of it is."""
    dx, dy = qx - cx, qy - cy
    d = np.hypot(dx, dy)
    start_in = (np.hypot(cx + radius * np.cos(beta0) - qx, cy + radius * np.sin(beta0) - qy)
                <= rho)
    with np.errstate(divide="ignore", invalid="ignore"):
        kappa = (d * d + radius * radius - rho * rho) / (2.0 * radius * d)
    kappa = np.where(d > 0.0, kappa, np.where(radius <= rho, -1.0, 2.0))
    half = np.arccos(np.clip(kappa, -1.0, 1.0))
    delta = _turn_angle(s * (np.arctan2(dy, dx) - beta0))
    phi = np.where(kappa <= 1.0, np.maximum(delta - half, 0.0), np.inf)
    out: FloatArray = np.where(start_in, 0.0, phi)
    return out


def to_disc(x_m: npt.ArrayLike, y_m: npt.ArrayLike, heading_rad: npt.ArrayLike,
            target_x_m: npt.ArrayLike, target_y_m: npt.ArrayLike, disc_radius_m: npt.ArrayLike,
            turn_radius_m: float) -> PathEnd:
    """Shortest path of a Dubins vehicle from each state until within ``disc_radius_m`` of the
    target point (all arrays broadcast; lengths 0 for a start inside the disc)."""
    radius = non_negative("turn_radius_m", turn_radius_m)
    x, y, h, qx, qy, rho = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (
        x_m, y_m, heading_rad, target_x_m, target_y_m, disc_radius_m)))
    if not all(np.all(np.isfinite(a)) for a in (x, y, h, qx, qy, rho)):
        raise ValueError("to_disc needs finite positions, headings and radii.")
    if np.any(rho < 0.0):
        raise ValueError("disc_radius_m must not be negative.")
    gap = np.hypot(qx - x, qy - y)
    if radius == 0.0:  # the chapter's straight line
        aim = np.where(gap > 0.0, np.arctan2(qy - y, qx - x), h)
        length = np.maximum(gap - rho, 0.0)
        return PathEnd(length, x + length * np.cos(aim), y + length * np.sin(aim), aim)
    best = PathEnd(np.full(x.shape, np.inf), x.copy(), y.copy(), h.copy())

    def keep(length: FloatArray, ex: FloatArray, ey: FloatArray, eh: FloatArray) -> None:
        better = length < best.length_m
        for old, new in ((best.length_m, length), (best.x_m, ex), (best.y_m, ey),
                         (best.heading_rad, eh)):
            old[better] = new[better]

    for s in (1.0, -1.0):
        cx, cy = x - s * radius * np.sin(h), y + s * radius * np.cos(h)
        beta0 = h - s * 0.5 * math.pi
        # C: the disc is entered during the first turn
        phi = _arc_entry(cx, cy, beta0, s, radius, qx, qy, rho)
        ok = np.isfinite(phi)
        b = beta0 + s * np.where(ok, phi, 0.0)
        keep(np.where(ok, radius * phi, np.inf), cx + radius * np.cos(b),
             cy + radius * np.sin(b), h + s * np.where(ok, phi, 0.0))
        # CS: turn onto the tangent through the centre, straight until the disc
        dx, dy = qx - cx, qy - cy
        d = np.hypot(dx, dy)
        tangent = np.sqrt(np.maximum(d * d - radius * radius, 0.0))
        out_h = np.arctan2(dy, dx) + s * np.arcsin(np.clip(radius / np.maximum(d, 1e-300),
                                                           0.0, 1.0))
        turn = _turn_angle(s * (out_h - h))
        ok = (d >= radius) & (tangent >= rho)
        keep(np.where(ok, radius * turn + tangent - rho, np.inf),
             qx - rho * np.cos(out_h), qy - rho * np.sin(out_h), out_h)
        # CC: the second circle (the other way) passes through the centre, cut at the disc
        along = (d * d + 3.0 * radius * radius) / (2.0 * np.maximum(d, 1e-300))
        across = np.sqrt(np.maximum(4.0 * radius * radius - along * along, 0.0))
        exists = (d >= radius) & (d <= 3.0 * radius) & (d > 0.0)
        ux, uy = dx / np.maximum(d, 1e-300), dy / np.maximum(d, 1e-300)
        for side in (1.0, -1.0):
            c2x = cx + along * ux - side * across * uy
            c2y = cy + along * uy + side * across * ux
            sw = np.arctan2(c2y - cy, c2x - cx)
            phi1 = _turn_angle(s * (sw - beta0))
            phi2 = _arc_entry(c2x, c2y, sw + math.pi, -s, radius, qx, qy, rho)
            ok = exists & np.isfinite(phi2)
            phi2 = np.where(ok, phi2, 0.0)
            b2 = sw + math.pi - s * phi2
            keep(np.where(ok, radius * (phi1 + phi2), np.inf), c2x + radius * np.cos(b2),
                 c2y + radius * np.sin(b2), sw + s * 0.5 * math.pi - s * phi2)
    inside = gap <= rho
    for arr, start in ((best.length_m, np.zeros(x.shape)), (best.x_m, x), (best.y_m, y),
                       (best.heading_rad, h)):
        arr[inside] = start[inside]
    return best


def join_circle(x_m: npt.ArrayLike, y_m: npt.ArrayLike, heading_rad: npt.ArrayLike,
                center_x_m: npt.ArrayLike, center_y_m: npt.ArrayLike, circle_radius_m: float,
                clockwise: bool, turn_radius_m: float
                ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Turn (either way, at ``turn_radius_m``), then straight along a tangent onto the circle
    in its direction (arrays broadcast): ``(turn sign +1 left / -1 right, turn rad, straight
    m, point angle on the circle where it joins)``; a turn of ``nan`` where no such path
    exists (inside the circle)."""
    x_m, y_m, heading_rad, center_x_m, center_y_m = np.broadcast_arrays(*(
        np.asarray(a, dtype=np.float64) for a in (x_m, y_m, heading_rad, center_x_m,
                                                 center_y_m)))
    lam = -1.0 if clockwise else 1.0
    best_len = np.full(x_m.shape, np.inf)
    sign = np.full(x_m.shape, np.nan)
    turn = np.full(x_m.shape, np.nan)
    straight = np.full(x_m.shape, np.nan)
    at = np.full(x_m.shape, np.nan)
    for s in (1.0, -1.0):
        c1x = x_m - s * turn_radius_m * np.sin(heading_rad)
        c1y = y_m + s * turn_radius_m * np.cos(heading_rad)
        dx, dy = center_x_m - c1x, center_y_m - c1y
        dist = np.hypot(dx, dy)
        k = lam * circle_radius_m - s * turn_radius_m
        ok = dist >= abs(k)
        seg = np.sqrt(np.maximum(dist * dist - k * k, 0.0))
        u = np.arctan2(dy, dx) - np.arctan2(k, seg)
        phi = _turn_angle(s * (u - heading_rad))
        length = np.where(ok, turn_radius_m * phi + seg, np.inf)
        better = length < best_len
        best_len = np.where(better, length, best_len)
        sign = np.where(better, s, sign)
        turn = np.where(better, phi, turn)
        straight = np.where(better, seg, straight)
        # the join point is lam * radius to the right of the tangent's direction from the centre
        at = np.where(better, u - lam * 0.5 * math.pi, at)
    return sign, turn, straight, at


def inspection_exit(x_m: FloatArray, y_m: FloatArray, heading_rad: FloatArray,
                    threat_xy_m: tuple[float, float], timing: PlaneTiming, speed_m_s: float,
                    duration_s: float | FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Where each plane is (x, y, heading) ``duration_s`` (one or one per plane) after the
    given state, flying onto the loiter circle (:func:`join_circle`), then round it."""
    tx, ty = threat_xy_m
    rho, ra = timing.loiter_radius_m, timing.turn_radius_m
    lam = -1.0 if timing.loiter_clockwise else 1.0
    dist = speed_m_s * duration_s
    if rho == 0.0:  # circling the threat's point itself
        return np.full(x_m.shape, tx), np.full(x_m.shape, ty), heading_rad.copy()
    sign, turn, straight, at = join_circle(x_m, y_m, heading_rad, tx, ty, rho,
                                           timing.loiter_clockwise, ra)
    joined = np.isfinite(turn)
    # no tangent path (it is inside the circle): counted as on the circle where it is
    at = np.where(joined, at, np.arctan2(y_m - ty, x_m - tx))
    sign = np.where(joined, sign, 0.0)
    turn = np.where(joined, turn, 0.0)
    straight = np.where(joined, straight, 0.0)
    arc_m = ra * turn
    # on the first turn (at R_a = 0 the turn is instantaneous)
    t_phi = np.minimum(dist, arc_m) / ra if ra > 0.0 else turn
    c1x = x_m - sign * ra * np.sin(heading_rad)
    c1y = y_m + sign * ra * np.cos(heading_rad)
    b = heading_rad - sign * 0.5 * math.pi + sign * t_phi
    ex, ey, eh = c1x + ra * np.cos(b), c1y + ra * np.sin(b), heading_rad + sign * t_phi
    # on the straight
    run = np.clip(dist - arc_m, 0.0, straight)
    ex, ey = ex + run * np.cos(eh), ey + run * np.sin(eh)
    # round the circle
    beta = at + lam * np.maximum(dist - arc_m - straight, 0.0) / rho
    on = dist >= arc_m + straight
    ex = np.where(on, tx + rho * np.cos(beta), ex)
    ey = np.where(on, ty + rho * np.sin(beta), ey)
    eh = np.where(on, beta + lam * 0.5 * math.pi, eh)
    return ex, ey, eh


def intercept_times_s(route: rt.Route, x_m: npt.ArrayLike, y_m: npt.ArrayLike,
                      heading_rad: npt.ArrayLike, convoy_arc_m: npt.ArrayLike,
                      convoy_speed_m_s: float, speed_m_s: float, turn_radius_m: float,
                      capture_radius_m: float = 0.0) -> FloatArray:
    """Earliest ``t >= 0`` at which the shortest path from each state, flown at ``speed_m_s``,
    is within ``capture_radius_m`` of the convoy's position at ``t`` (convoy at
    ``convoy_arc_m`` now, driving at ``convoy_speed_m_s``)."""
    va, vg = float(speed_m_s), float(convoy_speed_m_s)
    if not (math.isfinite(va) and va > 0.0 and math.isfinite(vg) and 0.0 <= vg < va):
        raise ValueError("intercept needs 0 <= convoy_speed_m_s < speed_m_s, both finite.")
    capture = non_negative("capture_radius_m", capture_radius_m)
    radius = non_negative("turn_radius_m", turn_radius_m)
    x, y, h, arcs = (a.reshape(-1) for a in np.broadcast_arrays(*(
        np.asarray(v, dtype=np.float64) for v in (x_m, y_m, heading_rad, convoy_arc_m))))
    if radius == 0.0 and capture == 0.0:
        return rt.intercept_times_s(route, np.stack([x, y], axis=1), arcs, vg, va)
    arcs = np.clip(arcs, 0.0, route.length_m)

    def late(t: FloatArray) -> FloatArray:  # (n, k): path time to the disc minus t
        c = route.point_at(np.clip(arcs[:, None] + vg * t, 0.0, route.length_m))
        end = to_disc(x[:, None], y[:, None], h[:, None], c[..., 0], c[..., 1], capture, radius)
        out: FloatArray = end.length_m / va - t
        return out

    straight = rt.intercept_times_s(route, np.stack([x, y], axis=1), arcs, vg, va)
    # the paths above are at most the straight distance + (4 pi + 2) R long, so the root lies
    # before the straight intercept + that over (Va - Vg)
    t_hi = straight + (4.0 * math.pi + 2.0) * radius / (va - vg) + 1e-6
    grid = t_hi[:, None] * np.linspace(0.0, 1.0, GRID_POINTS)[None, :]
    met_grid = late(grid) <= 0.0
    # late(t_hi) <= 0 by the bound above; should rounding say otherwise, t_hi it is
    first = np.where(np.any(met_grid, axis=1), np.argmax(met_grid, axis=1), GRID_POINTS - 1)
    rows = np.arange(x.shape[0])
    hi = grid[rows, first]
    lo = grid[rows, np.maximum(first - 1, 0)]
    # refine the bracket on finer grids (one vectorised call each), then interpolate linearly
    fine = np.linspace(0.0, 1.0, REFINE_POINTS)[None, :]
    for _ in range(REFINE_LEVELS):
        ts = lo[:, None] + (hi - lo)[:, None] * fine
        vals = late(ts)
        met = vals <= 0.0
        k = np.where(np.any(met, axis=1), np.argmax(met, axis=1), REFINE_POINTS - 1)
        k = np.maximum(k, 1)
        lo, hi = ts[rows, k - 1], ts[rows, k]
        v_lo, v_hi = vals[rows, k - 1], vals[rows, k]
    frac = np.clip(v_lo / np.where(v_lo - v_hi > 0.0, v_lo - v_hi, np.inf), 0.0, 1.0)
    out: FloatArray = np.where(first == 0, 0.0, lo + frac * (hi - lo))
    return out


def _joined_inspection_start(x: FloatArray, y: FloatArray, h: FloatArray, tx: FloatArray,
                             ty: FloatArray, timing: PlaneTiming) -> FloatArray:
    """Path length (m) along :func:`join_circle`'s path onto the inspection loiter circle
    until it is within the inspection radius of the threat; ``nan`` where there is no such
    path or it never gets that close before the circle (then :func:`to_disc` is used)."""
    ra, rho_i = timing.turn_radius_m, timing.inspection_radius_m
    sign, turn, straight, _at = join_circle(x, y, h, tx, ty, timing.loiter_radius_m,
                                            timing.loiter_clockwise, ra)
    ok = np.isfinite(turn)
    sign, turn, straight = (np.where(ok, a, 0.0) for a in (sign, turn, straight))
    inside0 = np.hypot(tx - x, ty - y) <= rho_i
    c1x, c1y = x - sign * ra * np.sin(h), y + sign * ra * np.cos(h)
    beta0 = h - sign * 0.5 * math.pi
    if ra > 0.0:
        phi_in = np.full(x.shape, np.inf)
        for sg in (1.0, -1.0):
            entry = _arc_entry(c1x, c1y, beta0, sg, ra, tx, ty, np.full(x.shape, rho_i))
            phi_in = np.where(sign == sg, entry, phi_in)
    else:
        phi_in = np.where(inside0, 0.0, np.inf)
    on_turn = phi_in <= turn
    # on the tangent: |p1 + tau e - T| = rho_i, the first root
    b1 = beta0 + sign * turn
    p1x, p1y = c1x + ra * np.cos(b1), c1y + ra * np.sin(b1)
    e = h + sign * turn
    qx, qy = p1x - tx, p1y - ty
    bq = np.cos(e) * qx + np.sin(e) * qy
    cq = qx * qx + qy * qy - rho_i * rho_i
    disc = bq * bq - cq
    tau = -bq - np.sqrt(np.maximum(disc, 0.0))
    on_line = (disc >= 0.0) & (tau >= 0.0) & (tau <= straight + 1e-9)
    length = np.where(on_turn, ra * np.where(on_turn, phi_in, 0.0),
                      np.where(on_line, ra * turn + tau, np.nan))
    out: FloatArray = np.where(ok | inside0, np.where(inside0, 0.0, length), np.nan)
    return out


def outbound(positions_m: npt.ArrayLike, headings_rad: npt.ArrayLike,
             threat_m: npt.ArrayLike, timing: PlaneTiming) -> PathEnd:
    """Each plane's path until its inspection of the threat(s) starts; threats ``(m, 2)``
    against planes ``(n, 2)`` broadcast to ``(n, m)``.

    As flown: the station commands the inspection loiter circle from afar, and ArduPlane's
    loiter (L1 capture, then the circle) and the built-in plane's both converge onto it in its
    direction, so the path is the turn and tangent onto that circle (:func:`join_circle`) up
    to the inspection radius; where that path does not exist (or never gets within the
    inspection radius before the circle), the shortest path to the disc (:func:`to_disc`).
    Only the length is the joined path's; the end state is :func:`to_disc`'s."""
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    head = np.asarray(headings_rad, dtype=np.float64).reshape(-1)
    if head.shape[0] != pos.shape[0]:
        raise ValueError("headings_rad must have one heading per position.")
    t = np.asarray(threat_m, dtype=np.float64)
    tx, ty = (t[0], t[1]) if t.shape == (2,) else (t[None, :, 0], t[None, :, 1])
    px, py, ph = (pos[:, 0], pos[:, 1], head) if t.shape == (2,) else (
        pos[:, 0:1], pos[:, 1:2], head[:, None])
    short = to_disc(px, py, ph, tx, ty, timing.inspection_radius_m, timing.turn_radius_m)
    if timing.loiter_radius_m == 0.0 and timing.inspection_radius_m == 0.0:
        return short  # to the threat's point: the straight line is the tangent
    x, y, h, qx, qy = np.broadcast_arrays(px, py, ph, tx, ty)
    joined = _joined_inspection_start(x, y, h, qx, qy, timing)
    length = np.where(np.isfinite(joined), joined, short.length_m)
    return PathEnd(length, short.x_m, short.y_m, short.heading_rad)


def inspected_by_s(positions_m: npt.ArrayLike, headings_rad: npt.ArrayLike,
                   threats_m: npt.ArrayLike, timing: PlaneTiming, speed_m_s: float,
                   inspection_time_s: float) -> FloatArray:
    """``(n, m)``: when each plane would be done inspecting each threat (A3's reach)."""
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    threats = np.asarray(threats_m, dtype=np.float64).reshape(-1, 2)
    if pos.shape[0] == 0 or threats.shape[0] == 0:
        return np.full((pos.shape[0], threats.shape[0]), np.inf)
    go = outbound(pos, headings_rad, threats, timing)
    out: FloatArray = (go.length_m + timing.speed_up_lost_m) / speed_m_s + inspection_time_s
    return out


def round_trip_times_s(route: rt.Route, positions_m: npt.ArrayLike,
                       headings_rad: npt.ArrayLike, threat_m: npt.ArrayLike,
                       convoy_arc_m: float, convoy_speed_m_s: float, dispatch_speed_m_s: float,
                       timing: PlaneTiming, inspection_time_s: float = 0.0) -> FloatArray:
    """``T_i`` of a plane: outbound to the inspection, the inspection, back over the convoy."""
    insp = non_negative("inspection_time_s", inspection_time_s)
    threat = np.asarray(threat_m, dtype=np.float64).reshape(2)
    va = float(dispatch_speed_m_s)
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    head = np.asarray(headings_rad, dtype=np.float64).reshape(-1)
    go = outbound(pos, head, threat, timing)
    flown = go.length_m / va + insp  # along the path at Va; the ramp to Va only adds time
    there = flown + timing.speed_up_lost_m / va
    txy = (float(threat[0]), float(threat[1]))
    joined = np.isfinite(_joined_inspection_start(pos[:, 0], pos[:, 1], head, threat[0],
                                                  threat[1], timing))
    # joined: where the inspection ends along the same path from here; else from the disc
    jx, jy, jh = inspection_exit(pos[:, 0], pos[:, 1], head, txy, timing, va, flown)
    dx, dy, dh = inspection_exit(go.x_m, go.y_m, go.heading_rad, txy, timing, va, insp)
    ex, ey, eh = (np.where(joined, a, b) for a, b in ((jx, dx), (jy, dy), (jh, dh)))
    back = intercept_times_s(route, ex, ey, eh, convoy_arc_m + convoy_speed_m_s * there,
                             convoy_speed_m_s, va, timing.turn_radius_m,
                             timing.capture_radius_m)
    out: FloatArray = there + back
    return out


def rejoin_times_s(route: rt.Route, positions_m: npt.ArrayLike, headings_rad: npt.ArrayLike,
                   escorting: npt.ArrayLike, convoy_arc_m: float, convoy_speed_m_s: float,
                   dispatch_speed_m_s: float, timing: PlaneTiming) -> FloatArray:
    """``S_j`` of a plane: 0 for an escort, else the time until it is back over the convoy."""
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    head = np.asarray(headings_rad, dtype=np.float64).reshape(-1)
    away = ~np.asarray(escorting, dtype=bool).reshape(-1)
    out: FloatArray = np.zeros(pos.shape[0])
    if np.any(away):
        out[away] = intercept_times_s(route, pos[away, 0], pos[away, 1], head[away],
                                      convoy_arc_m, convoy_speed_m_s, dispatch_speed_m_s,
                                      timing.turn_radius_m, timing.capture_radius_m)
    return out
