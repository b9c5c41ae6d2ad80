"""The station's plain data (local ENU) as the API's JSON (WGS84, GeoJSON): one conversion edge.

Each function returns a plain dict shaped like the matching ``*Public`` model of
:mod:`gcs.api.schemas` (plain dicts so the live stream can serialise a snapshot once for every
subscriber).  :class:`GeoView` converts all points of a snapshot in one vectorised call.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import pymap3d
from starlette.responses import Response

from gcs.api.mission_facts import (
    CoverageWindow,
    RouteCache,
    StationFacts,
    busy_threats,
    distances_ahead_m,
    threat_wait,
    uav_task,
)
from gcs.geo import EnuPoint, GeoPoint, LocalFrame, heading_rad_to_compass_deg
from gcs.planner.route import Route
from gcs.station.state import (
    ConvoyState,
    Decision,
    Event,
    Geofence,
    MissionSnapshot,
    ProtectionStatus,
    Threat,
    UavRole,
    UavState,
)

Coords = list[float]
RESOLVED_IN_SNAPSHOT = 20  # a snapshot carries every open threat and this many resolved ones


class JsonBody(Response):
    """A JSON answer already shaped like its ``*Public`` model (routes still declare the model
    for the OpenAPI schema; the tests validate answers against it), serialised once, compactly."""

    media_type = "application/json"

    def render(self, content: Any) -> bytes:
        return json.dumps(content, separators=(",", ":"), allow_nan=False).encode()


class GeoView:
    """ENU -> ``[lon, lat, alt_m]`` at the mission origin."""

    def __init__(self, frame: LocalFrame) -> None:
        self.frame = frame
        o = frame.origin
        self._origin = (o.lat_deg, o.lon_deg, o.alt_m)

    def coords(self, points: Sequence[EnuPoint]) -> list[Coords]:
        if not points:
            return []
        xyz = np.array([(p.x_m, p.y_m, p.z_m) for p in points], dtype=float)
        lat, lon, alt = pymap3d.enu2geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2], *self._origin)
        return [[round(float(a), 8), round(float(b), 8), round(float(c), 2)]
                for a, b, c in zip(np.atleast_1d(lon), np.atleast_1d(lat), np.atleast_1d(alt),
                                   strict=True)]

    def to_enu(self, lat_deg: float, lon_deg: float) -> EnuPoint:
        e = self.frame.to_enu(GeoPoint(lat_deg, lon_deg, self.frame.origin.alt_m))
        return EnuPoint(e.x_m, e.y_m, 0.0)


def _point(c: Coords) -> dict[str, Any]:
    return {"type": "Point", "coordinates": c}


def _line(cs: list[Coords]) -> dict[str, Any]:
    return {"type": "LineString", "coordinates": cs}


def _finite(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (inf, -inf, NaN) anywhere inside dicts, lists and
    tuples replaced by ``None``: JSON has no such numbers, and the station's data may hold them
    (an unreachable UAV's projected cost is infinite).  The one rule for every answer that
    carries the station's numbers as they are (event data, decision costs).  A new object; the
    input is not changed."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def uav_view(u: UavState, c: Coords) -> dict[str, Any]:
    return {
        "id": u.uav_id, "kind": str(u.kind.value), "role": u.role.value, "position": _point(c),
        "altitude_m": round(u.position.z_m, 2),
        "heading_deg": round(heading_rad_to_compass_deg(u.heading_rad), 2),
        "speed_m_s": round(u.speed_m_s, 3), "mode": u.mode, "link_ok": u.link_ok,
        "in_air": u.in_air, "altitude_layer_m": u.altitude_layer_m,
        "fuel_used": u.fuel_used, "fuel_left": u.fuel_left, "fuel_capacity": u.fuel_capacity,
        "energy_used_wh": _finite(u.energy_used_wh),
        "battery_remaining_frac": _finite(u.battery_remaining_frac),
        "assigned_threat_id": u.assigned_threat_id,
        "taken_over": u.role == UavRole.TAKEN_OVER,
    }


def threat_view(t: Threat, c: Coords) -> dict[str, Any]:
    return {
        "id": t.threat_id, "position": _point(c), "state": t.state.value, "source": t.source,
        "reported_at_s": t.reported_at_s, "updated_at_s": t.updated_at_s, "note": t.note,
        "assigned_uav_id": t.assigned_uav_id, "persistent": t.persistent,
        "keep_out_radius_m": t.keep_out_radius_m,
    }


def decision_view(d: Decision) -> dict[str, Any]:
    return {
        "id": d.decision_id, "time_s": d.time_s, "threat_id": d.threat_id,
        "chosen_uav_id": d.chosen_uav_id, "policy": d.policy, "reason": d.reason,
        "costs": [{
            "uav_id": c.uav_id, "fuel_now": _finite(c.fuel_now),
            "time_to_clear_s": _finite(c.time_to_clear_s),
            "time_to_rejoin_s": _finite(c.time_to_rejoin_s),
            "projected_fuel_if_chosen": _finite(c.projected_fuel_if_chosen),
            "projected_max_fuel_if_chosen": _finite(c.projected_max_fuel_if_chosen),
            "can_reach_in_time": c.can_reach_in_time,
        } for c in d.costs],
    }


def event_view(e: Event, geo: GeoView) -> dict[str, Any]:
    """An event; a local position in its data (``x_m``, ``y_m``) also as ``lat_deg``/``lon_deg``;
    non-finite numbers in the data as ``None`` (:func:`json_safe`: ``GET /api/events`` and the
    stream both render events here)."""
    return event_views([e], geo)[0]


def _local_xy(data: dict[str, Any]) -> EnuPoint | None:
    x, y = data.get("x_m"), data.get("y_m")
    if (isinstance(x, int | float) and isinstance(y, int | float) and "lat_deg" not in data
            and math.isfinite(x) and math.isfinite(y)):
        return EnuPoint(float(x), float(y))
    return None


def event_views(events: Sequence[Event], geo: GeoView) -> list[dict[str, Any]]:
    """:func:`event_view` of many events, their positions converted in one vectorised call
    (one ``pymap3d`` call per page, not per event)."""
    datas = [json_safe(e.data) for e in events]
    at = [(i, p) for i, d in enumerate(datas) if (p := _local_xy(d)) is not None]
    for (i, _), (lon, lat, _alt) in zip(at, geo.coords([p for _, p in at]), strict=True):
        datas[i] = {**datas[i], "lat_deg": lat, "lon_deg": lon}
    return [{"seq": e.seq, "time_s": e.time_s, "kind": e.kind.value, "message": e.message,
             "data": d} for e, d in zip(events, datas, strict=True)]


def uav_extras(u: UavState, snap: MissionSnapshot, facts: StationFacts,
               route: Route | None = None) -> dict[str, Any]:
    """What the dashboard's vehicle list shows beyond :func:`uav_view`: the age of the last
    telemetry, the fuel reserve, the current task toward what, and its ETA (a returning
    plane's with the convoy driving on along ``route``, when given)."""
    task, target, eta = uav_task(u, snap, facts, route)
    seen = u.last_telemetry_s
    return {
        "armed": u.armed, "last_telemetry_s": seen,
        "telemetry_age_s": None if seen is None else round(max(0.0, snap.time_s - seen), 2),
        "fuel_reserve": u.fuel_capacity * facts.fuel_reserve_frac,
        "task": task, "task_target": target, "task_eta_s": eta,
    }


class SnapshotView:
    """A whole :class:`MissionSnapshot` in one conversion (the stream and ``GET /snapshot``),
    with the dashboard's derived fields (:mod:`gcs.api.mission_facts`)."""

    def __init__(self, geo: GeoView, facts: StationFacts | None = None,
                 coverage: CoverageWindow | None = None) -> None:
        self.geo = geo
        self.facts = facts or StationFacts()
        self.coverage = coverage or CoverageWindow()
        self._route = RouteCache()

    def threats_extras(self, threats: Sequence[Threat], s: MissionSnapshot
                       ) -> list[dict[str, Any]]:
        """The dashboard's fields of each threat (:func:`~gcs.api.mission_facts.threat_wait`)."""
        aheads = distances_ahead_m(list(threats), s, self._route.get(s.convoy.route))
        busy = busy_threats(s)
        out = []
        for t, ahead in zip(threats, aheads, strict=True):
            awaiting, reason = threat_wait(t, s, self.facts, ahead, busy)
            out.append({"awaiting_verdict": awaiting, "ahead_m": ahead, "waiting_reason": reason})
        return out

    def threat_extras(self, t: Threat, s: MissionSnapshot) -> dict[str, Any]:
        return self.threats_extras([t], s)[0]

    def snapshot(self, s: MissionSnapshot) -> dict[str, Any]:
        cv = s.convoy
        threats = snapshot_threats(s.threats)
        pts: list[EnuPoint] = [u.position for u in s.uavs]
        pts += [cv.position, *cv.route, *cv.original_route]
        pts += [t.position for t in threats]
        pts += [slot.reference for slot in s.protection.slots]
        cs = self.geo.coords(pts)
        n_u, n_r, n_o = len(s.uavs), len(cv.route), len(cv.original_route)
        i = n_u
        convoy_c, i = cs[i], i + 1
        route_c, i = cs[i:i + n_r], i + n_r
        orig_c, i = cs[i:i + n_o], i + n_o
        threat_c, i = cs[i:i + len(threats)], i + len(threats)
        slot_c = cs[i:]
        protection = protection_view(s.protection, slot_c)
        protection["covered_last_min_frac"] = self.coverage.fraction(s.time_s)
        route = self._route.get(cv.route) if s.uavs else None
        return {
            "time_s": s.time_s, "phase": s.phase.value, "replans": s.replans,
            "mission_id": self.facts.mission_id,
            "detection_range_m": self.facts.detection_range_m,
            "uavs": [{**uav_view(u, c), **uav_extras(u, s, self.facts, route)}
                     for u, c in zip(s.uavs, cs[:n_u], strict=True)],
            "convoy": convoy_view(cv, convoy_c, route_c, orig_c),
            "threats": [{**threat_view(t, c), **x} for t, c, x in zip(
                threats, threat_c, self.threats_extras(threats, s), strict=True)],
            "protection": protection,
            "last_decision": decision_view(s.last_decision) if s.last_decision else None,
        }


def snapshot_threats(threats: Sequence[Threat]) -> list[Threat]:
    """Every open threat and the most recently updated resolved ones (bounded payload)."""
    resolved = sorted((t for t in threats if not t.state.is_open),
                      key=lambda t: t.updated_at_s)[-RESOLVED_IN_SNAPSHOT:]
    keep = {t.threat_id for t in resolved}
    return [t for t in threats if t.state.is_open or t.threat_id in keep]


def convoy_view(cv: ConvoyState, c: Coords, route: list[Coords], orig: list[Coords]
                ) -> dict[str, Any]:
    return {
        "rover_ids": list(cv.rover_ids), "position": _point(c),
        "speed_m_s": round(cv.speed_m_s, 3),
        "heading_deg": round(heading_rad_to_compass_deg(cv.heading_rad), 2),
        "cruise_speed_m_s": cv.cruise_speed_m_s, "route": _line(route),
        "original_route": _line(orig), "progress_m": round(cv.progress_m, 2),
        "route_length_m": round(cv.route_length_m, 2), "holding": cv.holding,
        "arrived": cv.arrived, "taken_over": list(cv.taken_over),
    }


def protection_view(p: ProtectionStatus, slot_c: list[Coords]) -> dict[str, Any]:
    return {
        "mode": p.mode.value, "team_needed": p.team_needed, "team_present": p.team_present,
        "covered_now": p.covered_now, "period_s": _finite(p.period_s) or 0.0,
        "camera_radius_m": p.camera_radius_m, "turn_radius_m": p.turn_radius_m,
        "slots": [{"uav_id": sl.uav_id, "phase_s": sl.phase_s, "reference": _point(c),
                   "in_convoy_circle": sl.in_convoy_circle,
                   "orbit_center_m": None if sl.orbit_center is None else [
                       round(sl.orbit_center.x_m, 2), round(sl.orbit_center.y_m, 2)],
                   "orbit_radius_m": sl.orbit_radius_m, "orbit_clockwise": sl.orbit_clockwise}
                  for sl, c in zip(p.slots, slot_c, strict=True)],
    }


def route_view(geo: GeoView, route: Sequence[EnuPoint], driven: Sequence[EnuPoint]
               ) -> dict[str, Any]:
    cs = geo.coords(list(route))
    return {"waypoints": [{"lat_deg": c[1], "lon_deg": c[0], "alt_m": c[2]} for c in cs],
            "geometry": _line(cs), "driven": _line(geo.coords(list(driven)))}


def geofence_view(geo: GeoView, fence: Geofence) -> dict[str, Any]:
    ring = geo.coords(list(fence.vertices))
    if ring:
        ring.append(ring[0])  # GeoJSON rings are closed
    return {"type": "Polygon", "coordinates": [ring]}
