"""The convoy as the station sees it: the centroid of its rovers, its route and its progress."""

from __future__ import annotations

import math

import numpy as np

from gcs.errors import InputError
from gcs.geo import EnuPoint
from gcs.planner.route import Route, threats_ahead
from gcs.station.config import MissionConfig
from gcs.station.state import ConvoyState, Threat
from gcs.vehicles.base import Telemetry

REROUTE_SAMPLE_M = 1.0  # spacing of the points of the old route checked against the new one


def planner_route(points: tuple[EnuPoint, ...]) -> Route | None:
    """The planner's polyline for a route, or None for a single point (a stationary convoy)."""
    if len(points) < 2:
        return None
    return Route.from_waypoints([[p.x_m, p.y_m] for p in points])


class ConvoyTracker:
    def __init__(self, config: MissionConfig) -> None:
        self.config = config
        self.rover_ids = tuple(config.rover_ids)
        self.original_route: tuple[EnuPoint, ...] = tuple(config.route)
        self.route: tuple[EnuPoint, ...] = tuple(config.route)
        self._route = planner_route(self.route)
        # the route the rovers are known to have (their last confirmed upload); it differs
        # from ``route`` while a re-route is not yet on them
        self.driven_route: tuple[EnuPoint, ...] = tuple(config.route)
        self._safe: tuple[object, float | None] | None = None
        self._driven: tuple[tuple[EnuPoint, ...], Route | None] | None = None
        self.started = False
        self.holding = False
        self.arrived = False
        self.taken_over: dict[str, str] = {}  # rover id -> the mode it was taken over in
        self.position = config.route[0]
        self.velocity = (0.0, 0.0)
        self.heading_rad = 0.0
        self.progress_m = 0.0
        self._tels: dict[str, Telemetry] = {}

    @property
    def driving(self) -> bool:
        return self.started and not self.holding and not self.arrived

    @property
    def has_telemetry(self) -> bool:
        return bool(self._tels)

    @property
    def planner(self) -> Route | None:
        return self._route

    def latest(self, rover_id: str) -> Telemetry | None:
        return self._tels.get(rover_id)

    def on_telemetry(self, tel: Telemetry) -> None:
        self._tels[tel.vehicle_id] = tel

    def update(self, now_s: float) -> None:
        live = [t for t in self._tels.values() if t.link_ok and now_s - t.time_s < 5.0]
        if not live:
            return
        n = len(live)
        self.position = EnuPoint(sum(t.position.x_m for t in live) / n,
                                 sum(t.position.y_m for t in live) / n, 0.0)
        self.velocity = (sum(t.velocity_enu_m_s[0] for t in live) / n,
                         sum(t.velocity_enu_m_s[1] for t in live) / n)
        route = self._route
        if route is None:
            return
        arc, _ = route.project([[self.position.x_m, self.position.y_m]])
        self.progress_m = float(arc[0])
        if self.driving:
            self.heading_rad = float(route.heading_at(min(self.progress_m, route.length_m - 1e-6)))
        last = self.route[-1]
        if self.started and self.position.distance_xy_m(last) <= self.config.arrival_tolerance_m:
            self.arrived = True

    def is_within_detection(self, threat: Threat) -> bool:
        route = self._route
        if route is None:
            return False
        found = threats_ahead(route, [[threat.position.x_m, threat.position.y_m]],
                              self.progress_m, self.config.detection_range_m, 1)
        return bool(found)

    def remaining_route(self) -> tuple[EnuPoint, ...]:
        route = self._route
        if route is None:
            return self.route
        if route.length_m - self.progress_m < 1e-3:
            return (self.route[-1],)
        sub = route.sub_route(self.progress_m)
        return tuple(EnuPoint(float(x), float(y)) for x, y in sub.waypoints_m)

    def _driven_planner(self) -> Route | None:
        """The planner's polyline of ``driven_route`` (built once per route: read every tick)."""
        if self._driven is None or self._driven[0] is not self.driven_route:
            self._driven = (self.driven_route, planner_route(self.driven_route))
        return self._driven[1]

    def driven_progress_m(self) -> float:
        """The convoy's arc length along the route its rovers drive."""
        driven = self._driven_planner()
        if driven is None:
            return 0.0
        arc, _ = driven.project([[self.position.x_m, self.position.y_m]])
        return float(arc[0])

    def safe_arc_m(self, circles: tuple[tuple[float, float, float], ...]) -> float | None:
        """How far along the route its rovers drive the convoy may go while its planned route is
        not yet on them: the arc length (on the driven route) of the last point from which a
        rover could still join the planned route, straight to the planned route's next waypoint,
        without entering a keep-out circle ``(x_m, y_m, radius_m)``.  None when that holds all
        the way (or the two routes agree).  Computed once per pair of routes and circles.
        """
        key = (self.driven_route, self.route, circles)
        if self._safe is not None and self._safe[0] == key:
            return self._safe[1]
        driven, planned = self._driven_planner(), self._route
        found: float | None = None
        if driven is not None and planned is not None and circles and (
            self.driven_route != self.route
        ):
            start = self.driven_progress_m()
            n = max(2, math.ceil((driven.length_m - start) / REROUTE_SAMPLE_M) + 1)
            arcs = np.linspace(start, driven.length_m, n)
            here = driven.point_at(arcs)
            on_planned, _ = planned.project(here)
            # the planned route's next waypoint beyond each point's projection onto it
            nxt = np.searchsorted(planned.cumulative_m, on_planned + 1e-6, side="left")
            target = planned.waypoints_m[np.minimum(nxt, len(planned.waypoints_m) - 1)]
            c = np.array(circles, dtype=np.float64).reshape(-1, 3)
            clear = _segment_clearance_m(here, target, c)
            bad = np.flatnonzero(clear < 0.0)
            if bad.size:
                found = float(arcs[max(0, int(bad[0]) - 1)])
        self._safe = (key, found)
        return found

    def set_route(self, points: tuple[EnuPoint, ...]) -> None:
        self.route = points
        self._route = planner_route(points)
        if self._route is not None:
            arc, _ = self._route.project([[self.position.x_m, self.position.y_m]])
            self.progress_m = float(arc[0])
        self.arrived = False

    def set_operator_route(
        self, points: tuple[EnuPoint, ...], now_s: float
    ) -> tuple[EnuPoint, ...]:
        if not points:
            raise InputError("the route needs at least one waypoint")
        try:
            planner_route(points)
        except ValueError as exc:
            raise InputError(f"the new route is not valid: {exc}") from exc
        self.original_route = points
        self.set_route(points)
        return points

    def state(self) -> ConvoyState:
        route = self._route
        return ConvoyState(
            rover_ids=self.rover_ids,
            position=self.position,
            velocity_enu_m_s=self.velocity,
            heading_rad=self.heading_rad,
            route=self.route,
            original_route=self.original_route,
            progress_m=self.progress_m,
            route_length_m=0.0 if route is None else route.length_m,
            cruise_speed_m_s=self.config.convoy_speed_m_s,
            holding=self.holding,
            arrived=self.arrived,
            taken_over=tuple(sorted(self.taken_over)),
        )


def _segment_clearance_m(a: np.ndarray, b: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Per segment ``a[i]``-``b[i]``: the least (distance to a circle's centre - its radius)."""
    d = b - a  # (n, 2)
    seg2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)[:, None]  # (n, 1)
    rel = circles[None, :, :2] - a[:, None, :]  # (n, k, 2)
    t = np.clip(np.einsum("ikj,ij->ik", rel, d) / seg2, 0.0, 1.0)  # (n, k)
    foot = a[:, None, :] + t[..., None] * d[:, None, :]
    dist = np.hypot(*(circles[None, :, :2] - foot).transpose(2, 0, 1))
    out: np.ndarray = np.min(dist - circles[None, :, 2], axis=1)
    return out


def point_array(points: tuple[EnuPoint, ...]) -> np.ndarray:
    return np.array([[p.x_m, p.y_m] for p in points], dtype=np.float64).reshape(-1, 2)


def finite_point(p: EnuPoint) -> bool:
    return math.isfinite(p.x_m) and math.isfinite(p.y_m)
