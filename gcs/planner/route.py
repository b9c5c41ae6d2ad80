"""The convoy's route (assumption A2): a polyline of waypoints followed at a constant speed Vg.

Positions are local east-north metres; arc length ``s`` (m) is measured from the first
waypoint.  The convoy is a point moving along the route, ``s(t) = s0 + Vg t``, and it stops at
the route's end (``s`` is clamped to ``[0, length_m]``).

Also here:

* :func:`threats_ahead` (A1/A2): the at most ``M`` threats closest ahead of the convoy within
  the detection distance ``D``, ordered along the route;
* :func:`intercept_times_s`: the earliest time at which a UAV flying straight at speed ``Va``
  meets the moving convoy (an exact per-segment solution, not a straight-line guess).
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def _points(name: str, value: npt.ArrayLike) -> FloatArray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{name} must be an array of (x_m, y_m) points.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must contain only finite coordinates.")
    return arr


@dataclass(frozen=True, eq=False)
class Route:
    """A polyline route; build it with :meth:`from_waypoints`.

    ``waypoints_m`` is ``(K, 2)``; ``cumulative_m[k]`` is the arc length at waypoint ``k``.
    """

    waypoints_m: FloatArray
    cumulative_m: FloatArray

    @classmethod
    def from_waypoints(cls, waypoints_m: npt.ArrayLike) -> Route:
        """Validate ``(K >= 2, 2)`` finite waypoints without repeated consecutive points."""
        pts = _points("waypoints_m", waypoints_m)
        if pts.shape[0] < 2:
            raise ValueError("A route needs at least two waypoints.")
        seg = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(seg <= 1e-9 * max(1.0, float(np.max(np.abs(pts))))):
            raise ValueError("A route must not repeat a waypoint twice in a row.")
        cum = np.concatenate(([0.0], np.cumsum(seg)))
        pts = pts.copy()
        pts.setflags(write=False)
        cum.setflags(write=False)
        return cls(pts, cum)

    @property
    def length_m(self) -> float:
        """Total arc length of the route."""
        return float(self.cumulative_m[-1])

    def _segment_index(self, s: FloatArray) -> npt.NDArray[np.intp]:
        idx = np.searchsorted(self.cumulative_m, s, side="right") - 1
        return np.clip(idx, 0, self.waypoints_m.shape[0] - 2)

    def point_at(self, arc_m: npt.ArrayLike) -> FloatArray:
        """Point(s) at arc length(s) ``arc_m`` (clamped to the route); shape ``(..., 2)``."""
        s = np.clip(np.asarray(arc_m, dtype=np.float64), 0.0, self.length_m)
        k = self._segment_index(s)
        a = self.waypoints_m[k]
        b = self.waypoints_m[k + 1]
        seg_len = self.cumulative_m[k + 1] - self.cumulative_m[k]
        frac = ((s - self.cumulative_m[k]) / seg_len)[..., None]
        out: FloatArray = a + frac * (b - a)
        return out

    def heading_at(self, arc_m: npt.ArrayLike) -> FloatArray:
        """Heading (rad CCW from east) of the segment at arc length(s) ``arc_m``."""
        if isinstance(arc_m, float | int):  # one arc (the station, every tick): scalar path
            _ax, _ay, dx, dy, _len, _sq, s0 = self._segments
            k = bisect.bisect_right(self._cumulative, min(max(float(arc_m), 0.0),
                                                          self.length_m)) - 1
            k = min(max(k, 0), len(s0) - 1)
            one: FloatArray = np.arctan2(np.float64(dy[k]), np.float64(dx[k]))
            return one
        s = np.clip(np.asarray(arc_m, dtype=np.float64), 0.0, self.length_m)
        d = np.diff(self.waypoints_m, axis=0)[self._segment_index(s)]
        out: FloatArray = np.arctan2(d[..., 1], d[..., 0])
        return out

    @functools.cached_property
    def _cumulative(self) -> list[float]:
        return list(self.cumulative_m.tolist())

    @functools.cached_property
    def _segments(self) -> tuple[list[float], ...]:
        """Per segment, as Python floats computed by NumPy: ax, ay, dx, dy, len, len**2, s0."""
        seg_len = np.diff(self.cumulative_m)
        return (self.waypoints_m[:-1, 0].tolist(), self.waypoints_m[:-1, 1].tolist(),
                np.diff(self.waypoints_m[:, 0]).tolist(), np.diff(self.waypoints_m[:, 1]).tolist(),
                seg_len.tolist(), (seg_len**2).tolist(), self.cumulative_m[:-1].tolist())

    def _project_one(self, x: float, y: float) -> tuple[float, float]:
        """:meth:`project` of one point in scalar arithmetic (the same operations, so the same
        result to the bit; about 10x faster than the array path on a short route)."""
        ax, ay, dx, dy, seg_len, seg_sq, s0 = self._segments
        best = -1
        best_sq = best_t = 0.0
        for k in range(len(ax)):
            rx, ry = x - ax[k], y - ay[k]
            t = min(max((rx * dx[k] + ry * dy[k]) / seg_sq[k], 0.0), 1.0)
            ex, ey = rx - t * dx[k], ry - t * dy[k]
            d_sq = ex * ex + ey * ey
            if best < 0 or d_sq < best_sq:  # the first of equal distances, as np.argmin
                best, best_sq, best_t = k, d_sq, t
        return s0[best] + best_t * seg_len[best], math.sqrt(best_sq)

    def project(self, points_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Closest route point of each point: ``(arc_length_m, distance_m)``, each ``(n,)``.

        Ties (equally close segments) go to the smallest arc length.
        """
        p = _points("points_m", points_m)
        if p.shape[0] == 1:
            arc1, dist1 = self._project_one(float(p[0, 0]), float(p[0, 1]))
            return np.array([arc1]), np.array([dist1])
        ax, ay = self.waypoints_m[:-1, 0], self.waypoints_m[:-1, 1]
        dx, dy = np.diff(self.waypoints_m[:, 0]), np.diff(self.waypoints_m[:, 1])
        seg_len = np.diff(self.cumulative_m)
        rx, ry = p[:, 0:1] - ax, p[:, 1:2] - ay
        t = np.clip((rx * dx + ry * dy) / seg_len**2, 0.0, 1.0)
        ex, ey = rx - t * dx, ry - t * dy
        dist_sq = ex * ex + ey * ey
        best = np.argmin(dist_sq, axis=1)
        rows = np.arange(p.shape[0])
        arc = self.cumulative_m[best] + t[rows, best] * seg_len[best]
        dist = np.sqrt(dist_sq)
        return arc, dist[rows, best]

    def convoy_arc_m(
        self, start_arc_m: float, speed_m_s: float, time_s: npt.ArrayLike
    ) -> FloatArray:
        """Convoy arc length at time(s) ``time_s`` from ``start_arc_m``; it stops at the end."""
        t = np.asarray(time_s, dtype=np.float64)
        out: FloatArray = np.clip(start_arc_m + speed_m_s * t, 0.0, self.length_m)
        return out

    def convoy_position(
        self, start_arc_m: float, speed_m_s: float, time_s: npt.ArrayLike
    ) -> FloatArray:
        """Convoy position(s) at time(s) ``time_s`` (shape ``(..., 2)``)."""
        return self.point_at(self.convoy_arc_m(start_arc_m, speed_m_s, time_s))

    def sub_route(self, from_arc_m: float, to_arc_m: float | None = None) -> Route:
        """The part of the route between two arc lengths (default: to the end)."""
        end = self.length_m if to_arc_m is None else min(to_arc_m, self.length_m)
        start = max(0.0, from_arc_m)
        if not end - start > 1e-9:
            raise ValueError("A sub-route needs a positive length inside the route.")
        inner = (self.cumulative_m > start) & (self.cumulative_m < end)
        pts = np.vstack([self.point_at(start), self.waypoints_m[inner], self.point_at(end)])
        keep = np.concatenate(([True], np.hypot(*np.diff(pts, axis=0).T) > 1e-9))
        return Route.from_waypoints(pts[keep])


@dataclass(frozen=True)
class ThreatAhead:
    """A known threat ahead of the convoy.

    ``index`` is the threat's position in the caller's list; ``arc_m`` its along-route point;
    ``ahead_m`` the along-route distance from the convoy; ``offset_m`` its distance from the route.
    """

    index: int
    x_m: float
    y_m: float
    arc_m: float
    ahead_m: float
    offset_m: float


@dataclass(frozen=True, eq=False)
class ThreatWindow:
    """The threats ahead as arrays, ordered along the route (closest first).

    ``indices`` are positions in the caller's list; the other arrays are as in
    :class:`ThreatAhead`.  Use :meth:`threat` or :meth:`as_tuple` for records.
    """

    indices: npt.NDArray[np.intp]
    positions_m: FloatArray
    arc_m: FloatArray
    ahead_m: FloatArray
    offset_m: FloatArray

    def __len__(self) -> int:
        return int(self.indices.shape[0])

    def threat(self, k: int) -> ThreatAhead:
        """The ``k``-th threat along the route as a record."""
        return ThreatAhead(
            int(self.indices[k]),
            float(self.positions_m[k, 0]),
            float(self.positions_m[k, 1]),
            float(self.arc_m[k]),
            float(self.ahead_m[k]),
            float(self.offset_m[k]),
        )

    def as_tuple(self) -> tuple[ThreatAhead, ...]:
        """All threats as records, in route order."""
        return tuple(self.threat(k) for k in range(len(self)))


def select_threats_ahead(
    route: Route,
    threats_m: npt.ArrayLike,
    convoy_arc_m: float,
    detection_range_m: float,
    max_threats: int,
    corridor_half_width_m: float = math.inf,
) -> ThreatWindow:
    """A1 + A2: threats with ``0 <= arc - convoy_arc <= D`` (and within the corridor), the
    ``max_threats`` closest along the route, ordered along it (closest first)."""
    if not (math.isfinite(detection_range_m) and detection_range_m > 0.0):
        raise ValueError("detection_range_m must be a finite positive distance.")
    if max_threats < 1:
        raise ValueError("max_threats must be at least 1.")
    if not corridor_half_width_m > 0.0:
        raise ValueError("corridor_half_width_m must be positive.")
    pts = np.asarray(threats_m, dtype=np.float64)
    if pts.size == 0:
        empty = np.zeros(0)
        return ThreatWindow(np.zeros(0, dtype=np.intp), np.zeros((0, 2)), empty, empty, empty)
    pts = _points("threats_m", pts)
    arc, offset = route.project(pts)
    ahead = arc - convoy_arc_m
    ok = (ahead >= 0.0) & (ahead <= detection_range_m) & (offset <= corridor_half_width_m)
    idx = np.flatnonzero(ok)
    idx = idx[np.argsort(ahead[idx], kind="stable")][:max_threats]
    return ThreatWindow(idx, pts[idx], arc[idx], ahead[idx], offset[idx])


def threats_ahead(
    route: Route,
    threats_m: npt.ArrayLike,
    convoy_arc_m: float,
    detection_range_m: float,
    max_threats: int,
    corridor_half_width_m: float = math.inf,
) -> tuple[ThreatAhead, ...]:
    """:func:`select_threats_ahead` as a tuple of records."""
    return select_threats_ahead(
        route, threats_m, convoy_arc_m, detection_range_m, max_threats, corridor_half_width_m
    ).as_tuple()


def _stable_positive_root(a: FloatArray, b: FloatArray, c_neg: FloatArray) -> FloatArray:
    """Non-negative root of ``a t^2 + b t - c_neg = 0`` with ``a > 0``, ``c_neg >= 0``."""
    disc = np.sqrt(b * b + 4.0 * a * c_neg)
    with np.errstate(divide="ignore", invalid="ignore"):
        big = np.where(b > 0.0, 2.0 * c_neg / (b + disc), (disc - b) / (2.0 * a))
    out: FloatArray = np.where(c_neg <= 0.0, 0.0, big)
    return out


def _first_waypoint_met(
    cum: FloatArray,
    wx: FloatArray,
    wy: FloatArray,
    px: FloatArray,
    py: FloatArray,
    s0: FloatArray,
    vg: float,
    va: float,
) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.bool_]]:
    """For each UAV, the first waypoint ahead at which the gap ``|p - c(t)| - Va t`` is <= 0.

    The gap is strictly decreasing in ``t``, so that waypoint ends the segment on which the
    UAV meets the convoy.  Returns the waypoint index and whether there is one.
    """
    n = s0.shape[0]
    k_lo = int(np.searchsorted(cum, np.min(s0), side="right"))
    k_hi = cum.shape[0]
    if k_hi - k_lo > 64:
        # Long routes: only waypoints up to the latest possible meeting point matter, since
        # the UAV meets the convoy by |p - w| / (Va - Vg) for any route point w reached first.
        c0x = np.interp(s0, cum, wx)
        c0y = np.interp(s0, cum, wy)
        reach = np.sqrt((px[:, 0] - c0x) ** 2 + (py[:, 0] - c0y) ** 2) / (va - vg)
        latest_s = float(np.max(s0 + vg * reach))
        k_hi = min(int(np.searchsorted(cum, latest_s, side="left")) + 2, k_hi)
    cols = slice(k_lo, max(k_hi, k_lo))
    t_k = (cum[None, cols] - s0[:, None]) * (1.0 / vg)
    gap_k = np.sqrt((px - wx[cols]) ** 2 + (py - wy[cols]) ** 2) - va * t_k
    met_mask = (gap_k <= 0.0) & (t_k > 0.0)
    if met_mask.shape[1] == 0:
        return np.zeros(n, dtype=np.intp), np.zeros(n, dtype=bool)
    local = np.argmax(met_mask, axis=1)
    met: npt.NDArray[np.bool_] = met_mask[np.arange(n), local]
    return local + k_lo, met


def intercept_times_s(
    route: Route,
    starts_m: npt.ArrayLike,
    convoy_arc_m: npt.ArrayLike,
    convoy_speed_m_s: float,
    uav_speed_m_s: float,
) -> FloatArray:
    """Earliest ``t >= 0`` with ``|p - route(s0 + Vg t)| <= Va t`` for each start point ``p``.

    ``convoy_arc_m`` is the convoy's arc length when the UAV starts (one value or one per start).
    Requires ``0 <= Vg < Va``.  Because the convoy moves at most ``Vg`` per second the gap
    ``|p - c(t)| - Va t`` is strictly decreasing, so the root is unique: find the route segment
    on which it changes sign and solve that segment's quadratic exactly; after the route's end
    the convoy waits at the last waypoint.
    """
    if not (math.isfinite(uav_speed_m_s) and uav_speed_m_s > 0.0):
        raise ValueError("uav_speed_m_s must be a finite positive speed.")
    if not (math.isfinite(convoy_speed_m_s) and 0.0 <= convoy_speed_m_s < uav_speed_m_s):
        raise ValueError("convoy_speed_m_s must be finite, non-negative and below the UAV speed.")
    p = _points("starts_m", starts_m)
    arcs = np.clip(np.atleast_1d(np.asarray(convoy_arc_m, dtype=np.float64)), 0.0, route.length_m)
    n = max(p.shape[0], arcs.shape[0])
    if arcs.ndim != 1 or p.shape[0] not in (1, n) or arcs.shape[0] not in (1, n):
        raise ValueError("starts_m and convoy_arc_m must have one entry or one per UAV each.")
    s0 = np.broadcast_to(arcs, (n,))
    px, py = p[:, 0:1], p[:, 1:2]
    va, vg = uav_speed_m_s, convoy_speed_m_s
    wx, wy = route.waypoints_m[:, 0], route.waypoints_m[:, 1]
    if vg == 0.0:
        c = route.point_at(s0)
        out: FloatArray = np.sqrt((px[:, 0] - c[:, 0]) ** 2 + (py[:, 0] - c[:, 1]) ** 2) / va
        return np.broadcast_to(out, (n,)).copy()
    cum = route.cumulative_m
    if p.shape[0] == 1:
        # One start (a threat) and many convoy arcs: the gap at waypoint k is linear in the
        # start arc s0, and is <= 0 exactly when s0 <= sigma_k = cum_k - Vg |p - w_k| / Va, so
        # the first waypoint met is the first k whose running max of sigma reaches s0.
        sigma = cum - (vg / va) * np.sqrt((px[0, 0] - wx) ** 2 + (py[0, 0] - wy) ** 2)
        met_at = np.searchsorted(np.maximum.accumulate(sigma), s0, side="left")
        met = met_at < cum.shape[0]
    else:
        met_at, met = _first_waypoint_met(cum, wx, wy, px, py, s0, vg, va)
    seg = np.clip(met_at - 1, 0, wx.shape[0] - 2)
    seg_len = cum[seg + 1] - cum[seg]
    ux, uy = (wx[seg + 1] - wx[seg]) / seg_len, (wy[seg + 1] - wy[seg]) / seg_len
    along = s0 - cum[seg]
    qx = px[:, 0] - (wx[seg] + ux * along)
    qy = py[:, 0] - (wy[seg] + uy * along)
    t_seg = _stable_positive_root(
        np.full(n, va * va - vg * vg), 2.0 * vg * (ux * qx + uy * qy), qx * qx + qy * qy
    )
    # Not met before the end: the convoy waits at the last waypoint.
    t_end = np.sqrt((px[:, 0] - wx[-1]) ** 2 + (py[:, 0] - wy[-1]) ** 2) / va
    out = np.where(met, t_seg, t_end)
    return out
