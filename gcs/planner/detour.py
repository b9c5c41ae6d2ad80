"""Route re-planning (A3): a detour around persistent threats' keep-out circles.

The convoy keeps to its road except near threats.  Every stretch of road that enters a keep-out
circle is *blocked*; around each blocked stretch a *window* of ``window_m`` of road before and
after may be left.  Overlapping windows merge.  Inside each window, the shortest path from the
window's first road point to its last is found on a visibility graph (Dijkstra, scipy) whose
nodes are road points of the window (its ends, the route's waypoints and samples every
``sample_spacing_m``) and the vertices of a regular polygon *circumscribed* about every keep-out
circle near the window (so the polygon's edges stay outside the circle).  Edges follow the road
between neighbouring road points, or leave it to or from a polygon vertex (the detour does not
cut the road's corners); an edge is kept when the straight segment stays out of every circle
and, when it leaves the road, inside the operating area.
For one circle on a straight road the result approaches the closed form (two tangent segments
and an arc) from above as ``polygon_sides`` grows.

When a window has no path inside the operating area, :func:`plan_detour` raises ``ValueError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from gcs.planner.route import Route

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

_CLEARANCE_TOLERANCE = 1e-9


def _orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    out: FloatArray = (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (
        b[..., 1] - a[..., 1]
    ) * (c[..., 0] - a[..., 0])
    return out


@dataclass(frozen=True, eq=False)
class OperatingArea:
    """A geofence: a simple polygon ``vertices_m`` ``(K >= 3, 2)``; off-road legs stay inside."""

    vertices_m: FloatArray

    @classmethod
    def rectangle(
        cls, x_min_m: float, y_min_m: float, x_max_m: float, y_max_m: float
    ) -> OperatingArea:
        """An axis-aligned rectangle."""
        if not all(math.isfinite(v) for v in (x_min_m, y_min_m, x_max_m, y_max_m)):
            raise ValueError("The operating area's bounds must be finite.")
        if not (x_max_m > x_min_m and y_max_m > y_min_m):
            raise ValueError("The operating area needs x_max_m > x_min_m and y_max_m > y_min_m.")
        return cls.polygon(
            [[x_min_m, y_min_m], [x_max_m, y_min_m], [x_max_m, y_max_m], [x_min_m, y_max_m]]
        )

    @classmethod
    def polygon(cls, vertices_m: npt.ArrayLike) -> OperatingArea:
        """A simple polygon given by its vertices (either orientation, not closed)."""
        pts = np.array(vertices_m, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 3:
            raise ValueError("An operating area polygon needs at least three (x_m, y_m) vertices.")
        if not np.all(np.isfinite(pts)):
            raise ValueError("The operating area's vertices must be finite.")
        pts.setflags(write=False)
        return cls(pts)

    def contains(self, points_m: npt.ArrayLike) -> BoolArray:
        """Even-odd rule: which points lie inside the polygon."""
        p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
        a = self.vertices_m
        b = np.roll(a, -1, axis=0)
        px, py = p[:, 0:1], p[:, 1:2]
        straddles = (a[None, :, 1] > py) != (b[None, :, 1] > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = a[None, :, 0] + (py - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
                b[None, :, 1] - a[None, :, 1]
            )
        crossings = np.sum(straddles & (px < x_cross), axis=1)
        out: BoolArray = crossings % 2 == 1
        return out

    def contains_segments(self, starts_m: FloatArray, ends_m: FloatArray) -> BoolArray:
        """Segments with both ends inside and no proper crossing of the boundary."""
        inside = self.contains(starts_m) & self.contains(ends_m)
        a = self.vertices_m[None, :, :]
        b = np.roll(self.vertices_m, -1, axis=0)[None, :, :]
        p = starts_m[:, None, :]
        q = ends_m[:, None, :]
        crosses = (_orient(p, q, a) * _orient(p, q, b) < 0.0) & (
            _orient(a, b, p) * _orient(a, b, q) < 0.0
        )
        out: BoolArray = inside & ~np.any(crosses, axis=1)
        return out


@dataclass(frozen=True, eq=False)
class Detour:
    """The re-planned route and, per detour, where it leaves and rejoins the original route
    (arc lengths of the *original* route).  ``added_length_m`` = new length - old length."""

    route: Route
    leave_arc_m: tuple[float, ...]
    rejoin_arc_m: tuple[float, ...]
    added_length_m: float


def _segment_clear(
    starts: FloatArray, ends: FloatArray, centres: FloatArray, radii: FloatArray
) -> BoolArray:
    """Segments whose distance to every centre is at least its radius (minus a tolerance)."""
    ax, ay = starts[:, 0], starts[:, 1]
    dx, dy = ends[:, 0] - ax, ends[:, 1] - ay
    seg_sq = np.maximum(dx * dx + dy * dy, 1e-300)
    clear = np.ones(starts.shape[0], dtype=bool)
    for (cx, cy), radius in zip(centres.tolist(), radii.tolist(), strict=True):
        idx = np.flatnonzero(clear)
        rx, ry = cx - ax[idx], cy - ay[idx]
        t = np.clip((rx * dx[idx] + ry * dy[idx]) / seg_sq[idx], 0.0, 1.0)
        gx, gy = rx - t * dx[idx], ry - t * dy[idx]
        limit = (radius * (1.0 - _CLEARANCE_TOLERANCE)) ** 2
        clear[idx[gx * gx + gy * gy < limit]] = False
    return clear


def _blocked_intervals(
    route: Route, centres: FloatArray, radii: FloatArray
) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for k in range(route.waypoints_m.shape[0] - 1):
        a, b = route.waypoints_m[k], route.waypoints_m[k + 1]
        length = float(route.cumulative_m[k + 1] - route.cumulative_m[k])
        u = (b - a) / length
        w = a - centres
        uw = w @ u
        disc = uw**2 - (np.einsum("cj,cj->c", w, w) - radii**2)
        for c in np.flatnonzero(disc > 0.0):
            root = math.sqrt(float(disc[c]))
            t1, t2 = max(0.0, -uw[c] - root), min(length, -uw[c] + root)
            if t2 > t1:
                base = float(route.cumulative_m[k])
                out.append((base + t1, base + t2))
    return sorted(out)


def _merge(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    merged: list[tuple[float, float]] = []
    for lo, hi in intervals:
        if merged and lo <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged


def _window_path(
    route: Route,
    window: tuple[float, float],
    centres: FloatArray,
    radii: FloatArray,
    area: OperatingArea,
    polygon_sides: int,
    sample_spacing_m: float,
    off_road_weight: float,
) -> tuple[FloatArray, float, float]:
    """Shortest path inside one window: points, leave arc and rejoin arc."""
    lo, hi = window
    samples = np.arange(lo, hi, sample_spacing_m)
    inner = route.cumulative_m[(route.cumulative_m > lo) & (route.cumulative_m < hi)]
    road_arc = np.unique(np.concatenate((samples, inner, [lo, hi])))
    road_arc = road_arc[np.concatenate((np.diff(road_arc) > 1e-6, [True]))]
    road_arc[-1] = hi
    road_pts = route.point_at(road_arc)
    gap = road_pts[:, None, :] - centres[None, :, :]
    outside = np.all(np.hypot(gap[..., 0], gap[..., 1]) >= radii[None, :], axis=1)
    road_arc, road_pts = road_arc[outside], road_pts[outside]
    # Circles to walk around: those within one window length of the window's road.
    gap = road_pts[:, None, :] - centres[None, :, :]
    reach = np.min(np.hypot(gap[..., 0], gap[..., 1]), axis=0) - radii
    near = reach <= hi - lo
    angles = 2.0 * np.pi * np.arange(polygon_sides) / polygon_sides
    ring = np.stack((np.cos(angles), np.sin(angles)), axis=1)
    scale = (radii[near] / math.cos(math.pi / polygon_sides)) * (1.0 + 1e-7)
    poly = (centres[near, None, :] + scale[:, None, None] * ring[None, :, :]).reshape(-1, 2)
    gap = poly[:, None, :] - centres[None, :, :]
    poly = poly[np.all(np.hypot(gap[..., 0], gap[..., 1]) >= radii[None, :], axis=1)]
    poly = poly[area.contains(poly)]
    nodes = np.vstack((road_pts, poly))
    n_road = road_pts.shape[0]
    # Obstacles an edge could touch: circles overlapping the nodes' bounding box.
    lo_xy, hi_xy = nodes.min(axis=0), nodes.max(axis=0)
    touch = np.all((centres + radii[:, None] >= lo_xy) & (centres - radii[:, None] <= hi_xy), 1)
    i, j = np.triu_indices(nodes.shape[0], k=1)
    clear = _segment_clear(nodes[i], nodes[j], centres[touch], radii[touch])
    along_road = (j == i + 1) & (j < n_road)
    # Off-road legs go to or from a keep-out polygon vertex: no cutting corners of the road.
    off_road = j >= n_road
    keep = clear & along_road
    keep[off_road] = clear[off_road] & area.contains_segments(
        nodes[i[off_road]], nodes[j[off_road]]
    )
    i, j = i[keep], j[keep]
    weight = np.maximum(np.hypot(*(nodes[j] - nodes[i]).T), 1e-12)
    weight[off_road[keep]] *= off_road_weight
    graph = csr_matrix(
        (np.concatenate((weight, weight)), (np.concatenate((i, j)), np.concatenate((j, i)))),
        shape=(nodes.shape[0], nodes.shape[0]),
    )
    dist, pred = dijkstra(graph, directed=True, indices=0, return_predecessors=True)
    target = n_road - 1
    if not math.isfinite(float(dist[target])):
        raise ValueError(
            f"No detour inside the operating area avoids the keep-out circles between arc "
            f"{lo:.0f} m and {hi:.0f} m of the route."
        )
    order = [target]
    while order[-1] != 0:
        order.append(int(pred[order[-1]]))
    order.reverse()
    off_road = [k for k in range(len(order) - 1) if not (order[k + 1] == order[k] + 1 < n_road)]
    leave = float(road_arc[order[off_road[0]]]) if off_road else lo
    rejoin = float(road_arc[order[off_road[-1] + 1]]) if off_road else hi
    return nodes[order], leave, rejoin


def plan_detour(
    route: Route,
    keep_out_centres_m: npt.ArrayLike,
    keep_out_radius_m: npt.ArrayLike,
    area: OperatingArea,
    *,
    window_m: float | None = None,
    polygon_sides: int = 64,
    sample_spacing_m: float | None = None,
    off_road_weight: float = 1.0,
) -> Detour:
    """A route that keeps out of every keep-out circle and rejoins the original beyond them.

    ``keep_out_radius_m`` is one radius or one per centre.  ``window_m`` (default three times the
    largest radius) is how much road before and after a blocked stretch may be left;
    ``sample_spacing_m`` (default half the smallest radius) spaces the road points of a window.
    ``off_road_weight`` (>= 1) multiplies the cost of off-road legs: 1 gives the geometrically
    shortest path, which may cut a corner of the road near a threat (``added_length_m`` can then
    be negative); larger values keep the convoy on the road where that costs little.
    The route's first point (the convoy) and last point must be outside every circle.
    """
    centres = np.asarray(keep_out_centres_m, dtype=np.float64).reshape(-1, 2)
    radii = np.broadcast_to(
        np.asarray(keep_out_radius_m, dtype=np.float64), (centres.shape[0],)
    ).copy()
    if not (np.all(np.isfinite(centres)) and np.all(np.isfinite(radii)) and np.all(radii > 0)):
        raise ValueError("Keep-out centres must be finite and radii finite and positive.")
    if not (math.isfinite(off_road_weight) and off_road_weight >= 1.0):
        raise ValueError("off_road_weight must be a finite number of at least 1.")
    if polygon_sides < 8:
        raise ValueError("polygon_sides must be at least 8.")
    if centres.shape[0] == 0:
        return Detour(route, (), (), 0.0)
    window = 3.0 * float(np.max(radii)) if window_m is None else window_m
    spacing = 0.5 * float(np.min(radii)) if sample_spacing_m is None else sample_spacing_m
    if not (math.isfinite(window) and window > 0.0 and math.isfinite(spacing) and spacing > 0.0):
        raise ValueError("window_m and sample_spacing_m must be finite and positive.")
    for label, point in (
        ("start (the convoy)", route.waypoints_m[0]),
        ("end", route.waypoints_m[-1]),
    ):
        if np.any(np.hypot(*(centres - point).T) < radii):
            raise ValueError(f"The route's {label} lies inside a keep-out circle; no detour.")
    blocked = _blocked_intervals(route, centres, radii)
    windows = _merge(
        [(max(0.0, lo - window), min(route.length_m, hi + window)) for lo, hi in blocked]
    )
    pieces: list[FloatArray] = []
    leaves: list[float] = []
    rejoins: list[float] = []
    previous = 0.0
    for win in windows:
        if win[0] - previous > 1e-6:
            pieces.append(route.sub_route(previous, win[0]).waypoints_m)
        path, leave, rejoin = _window_path(
            route, win, centres, radii, area, polygon_sides, spacing, off_road_weight
        )
        pieces.append(path)
        leaves.append(leave)
        rejoins.append(rejoin)
        previous = win[1]
    if route.length_m - previous > 1e-6:
        pieces.append(route.sub_route(previous).waypoints_m)
    pts = np.vstack(pieces)
    keep = np.concatenate(([True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6))
    new_route = Route.from_waypoints(pts[keep])
    return Detour(new_route, tuple(leaves), tuple(rejoins), new_route.length_m - route.length_m)
