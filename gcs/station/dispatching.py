"""Dispatch and re-planning for the mission rules: the planner's Section 3 applied to the fleet.

* :meth:`Dispatcher.evaluate` runs on an *event* (a threat detected or reported within D, a
  threat resolved, a UAV back over the convoy or gone): it asks
  :func:`gcs.planner.dispatch.decide_dispatch` for the closest threat and the UAV of P (or P1
  when P is not certified, or when the scenario asks for P1), records the decision with every
  free UAV's projected cost, and sends that UAV.  Threats no free UAV can inspect in time (A3)
  are marked not-inspected-in-time and the route is re-planned around them.
* :meth:`Dispatcher.check_overrun`: while no UAV can be spared, a waiting threat the convoy is
  about to reach is also marked not-inspected-in-time.
* :meth:`Dispatcher.replan`: the convoy's route from where it is, around every persistent or
  uninspected threat's keep-out circle (:func:`gcs.planner.detour.plan_detour`), inside the
  geofence; the mission uploads it to the rovers while they drive.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np

from gcs.geo import EnuPoint
from gcs.planner import baselines
from gcs.planner import dispatch as pd
from gcs.planner.detour import OperatingArea, plan_detour
from gcs.planner.route import Route
from gcs.station import plane_guidance
from gcs.station.config import MissionConfig
from gcs.station.state import Decision, EventKind, ThreatState, UavCost, UavRole
from gcs.vehicles.base import VehicleKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission, UavRecord

_ROLE_FOR_PLANNER = {
    UavRole.ESCORTING: pd.UavRole.ESCORTING,
    UavRole.RETURNING: pd.UavRole.RETURNING,
    UavRole.DISPATCHED: pd.UavRole.DISPATCHED,
    UavRole.INSPECTING: pd.UavRole.INSPECTING,
}
_KEEP_OUT_STATES = (
    ThreatState.PERSISTENT, ThreatState.AVOIDED_BY_REPLAN, ThreatState.NOT_INSPECTED_IN_TIME,
)

# issue 6: an evaluation may script the choice (member ids, decision) -> index into members
Chooser = Callable[[Sequence[str], pd.DispatchDecision], int]


class Dispatcher:
    def __init__(self, config: MissionConfig) -> None:
        self.config = config
        self._area = OperatingArea.polygon([[p.x_m, p.y_m] for p in config.geofence.vertices])
        self._decision_counter = 0
        self.chooser: Chooser | None = None  # issue 6 (evaluation): overrides the policy
        self._last_rank: int | None = None  # round-robin's last UAV (index in config.uav_ids)

    def evaluate(self, m: Mission) -> None:
        cfg = self.config
        route = m.convoy.planner
        waiting = [t for t in m.threats.values() if t.state == ThreatState.DETECTED]
        if route is None or not waiting:
            return
        members = [u for u in m.uavs.values() if u.tel is not None and u.tel.in_air]
        roles = [_ROLE_FOR_PLANNER.get(u.role, pd.UavRole.LOST) for u in members]
        free = sum(r in (pd.UavRole.ESCORTING, pd.UavRole.RETURNING) for r in roles)
        if free <= cfg.min_escorts_remaining:
            return  # nobody can be spared; the next event (a UAV back) re-evaluates
        # planes: their headings and turns enter every time (gcs.planner.plane_times)
        plane = (plane_guidance.dispatch_timing(cfg, m.plane.limits)
                 if cfg.uav_kind == VehicleKind.PLANE else None)
        team = pd.Team.from_arrays(
            [[u.tel.position.x_m, u.tel.position.y_m] for u in members if u.tel],
            [u.fuel_used_kg for u in members], [int(r) for r in roles],
            None if plane is None else [u.tel.heading_rad for u in members if u.tel],
        )
        arc = min(max(m.convoy.progress_m, 0.0), route.length_m)
        dec = pd.decide_dispatch(
            route, arc, cfg.convoy_speed_m_s, cfg.dash_speed_m_s, team,
            [[t.position.x_m, t.position.y_m] for t in waiting], cfg.fuel_model,
            weight_kg=cfg.uav_mass_kg, altitude_m=cfg.home_alt_amsl_m + cfg.escort_altitude_m,
            detection_range_m=cfg.detection_range_m, max_threats=cfg.max_threats_ahead,
            inspection_time_s=cfg.inspection_time_s,
            safety_margin_s=cfg.dispatch_safety_margin_s, plane=plane,
        )
        late = [waiting[u.threat.index] for u in dec.uninspectable]
        for threat in late:
            m._set_threat(threat, state=ThreatState.NOT_INSPECTED_IN_TIME,
                          keep_out_radius_m=cfg.keep_out_radius_m)
            m.emit(EventKind.NOT_INSPECTED_IN_TIME,
                   f"no UAV can inspect threat {threat.threat_id} before the convoy reaches it",
                   threat_id=threat.threat_id)
        if late:
            m._replan(reason="threats not inspected in time")
        if dec.threat is None or dec.chosen_uav is None:
            return
        chosen = dec.uav_by_p1 if cfg.policy == "P1" else dec.chosen_uav
        policy: str = "P1" if cfg.policy == "P1" else (dec.authoritative_policy or "P1")
        if self.chooser is not None or cfg.dispatch_policy != baselines.CHAPTER:
            chosen, policy = self._other_choice(members, dec)
        assert chosen is not None
        threat = waiting[dec.threat.index]
        uav = members[chosen]
        self._last_rank = cfg.uav_ids.index(uav.uav_id)
        costs = tuple(
            UavCost(
                uav_id=u.uav_id, fuel_now=u.fuel_used_kg,
                time_to_clear_s=float(dec.round_trip_times_s[i]),
                time_to_rejoin_s=float(dec.rejoin_times_s[i]),
                projected_fuel_if_chosen=float(dec.p_costs_kg[i]),
                projected_max_fuel_if_chosen=float(dec.p1_costs_kg[i]),
                can_reach_in_time=bool(np.isfinite(dec.p_costs_kg[i])),
            )
            for i, u in enumerate(members) if not math.isnan(dec.round_trip_times_s[i])
        )
        self._decision_counter += 1
        decision = Decision(
            decision_id=f"D{len(m.decisions) + 1}", time_s=m.time_s, threat_id=threat.threat_id,
            chosen_uav_id=uav.uav_id, policy=policy, costs=costs,
            reason=(f"{uav.uav_id} minimises the projected fuel "
                    f"{'f_i + Q(Va) T_i (P, certified)' if policy == 'P' else 'max of eq. 24 (P1)'}"
                    f" for threat {threat.threat_id}") if policy in ("P", "P1") else
                   f"{uav.uav_id} chosen by the {policy} policy for threat {threat.threat_id}",
        )
        m.decisions.append(decision)
        m._out.decisions.append(decision)
        uav.threat_id = threat.threat_id
        m._set_role(uav, UavRole.DISPATCHED, f"sent to threat {threat.threat_id} ({policy})")
        m._set_threat(threat, state=ThreatState.ASSIGNED, assigned_uav_id=uav.uav_id)
        m.emit(EventKind.DECISION, decision.reason, decision_id=decision.decision_id,
               threat_id=threat.threat_id, uav_id=uav.uav_id, policy=policy,
               costs=[c.__dict__ for c in costs])

    def _other_choice(self, members: list[UavRecord], dec: pd.DispatchDecision
                      ) -> tuple[int, str]:
        """Issue 6: the evaluation's scripted chooser, or a baseline of the scenario."""
        if self.chooser is not None:
            return self.chooser([u.uav_id for u in members], dec), "scripted"
        assert dec.threat is not None
        index = baselines.baseline_uav(
            self.config.dispatch_policy,
            positions_m=[[u.tel.position.x_m, u.tel.position.y_m] for u in members if u.tel],
            fuel_used_kg=[u.fuel_used_kg for u in members], threat_m=(dec.threat.x_m,
                                                                       dec.threat.y_m),
            candidates=baselines.candidates_of(dec),
            ranks=[self.config.uav_ids.index(u.uav_id) for u in members],
            last_rank=self._last_rank,
        )
        return index, self.config.dispatch_policy

    def check_overrun(self, m: Mission) -> None:
        cfg = self.config
        route = m.convoy.planner
        if route is None or not m.convoy.driving:
            return
        late = []
        for threat in m.threats.values():
            if threat.state != ThreatState.DETECTED:
                continue
            # also off-road ones: a threat the convoy passes uninspected must not stay open
            arc, _offset = route.project([[threat.position.x_m, threat.position.y_m]])
            ahead = float(arc[0]) - m.convoy.progress_m - cfg.keep_out_radius_m
            if ahead <= cfg.convoy_speed_m_s * (cfg.dispatch_safety_margin_s + 2.0):
                late.append(threat)
        for threat in late:
            m._set_threat(threat, state=ThreatState.NOT_INSPECTED_IN_TIME,
                          keep_out_radius_m=cfg.keep_out_radius_m)
            m.emit(EventKind.NOT_INSPECTED_IN_TIME,
                   f"threat {threat.threat_id} was not inspected before the convoy got close",
                   threat_id=threat.threat_id)
        if late:
            m._replan(reason="threats not inspected in time")

    def replan(self, m: Mission, reason: str) -> bool:
        """Re-plan the convoy's route around all keep-out circles; True if a new route was set.

        Every re-plan that sets a route is counted in ``m.replans`` (whatever caused it: an
        operator's route edit, a persistent threat, threats not inspected in time) and its
        ``route re-planned`` event carries that count as ``replan_count``: the number the
        dashboard shows is the number of those events in the log.  A failed re-plan (the convoy
        holds) is not counted, nor are the stages of one (the hold for its upload, confirmed)."""
        cfg = self.config
        keep = [t for t in m.threats.values() if t.state in _KEEP_OUT_STATES]
        base = self._base_route(m)
        if len(base) < 2:
            return False
        inside = [t for t in keep if min(t.position.distance_xy_m(base[0]),
                                         t.position.distance_xy_m(base[-1]))
                  < (t.keep_out_radius_m or cfg.keep_out_radius_m) + cfg.detour_margin_m]
        if inside:  # too late to keep out of these: the convoy (or the goal) is already in them
            m.emit(EventKind.REPLAN,
                   "the convoy (or its destination) is already within the keep-out circle of "
                   f"{', '.join(t.threat_id for t in inside)}; the re-plan avoids the others",
                   ok=True, reason=reason, unavoidable=[t.threat_id for t in inside])
            keep = [t for t in keep if t not in inside]
        centres = [[t.position.x_m, t.position.y_m] for t in keep]
        # the rovers cut corners by up to their waypoint radius: plan with a margin
        radii = [(t.keep_out_radius_m or cfg.keep_out_radius_m) + cfg.detour_margin_m
                 for t in keep]
        try:
            route = Route.from_waypoints([[p.x_m, p.y_m] for p in base])
            detour = plan_detour(
                route, np.array(centres).reshape(-1, 2), np.array(radii), self._area
            )
        except ValueError as exc:
            m.emit(EventKind.REPLAN, f"re-plan failed ({reason}): {exc} The convoy holds.",
                   ok=False, reason=reason)
            if m.convoy.started and not m.convoy.holding:
                m.hold_convoy()
            return False
        new = tuple(EnuPoint(float(x), float(y)) for x, y in detour.route.waypoints_m)
        m.convoy.set_route(new)
        for t in keep:
            if t.state == ThreatState.PERSISTENT:
                m._set_threat(t, state=ThreatState.AVOIDED_BY_REPLAN)
        m.replans += 1
        m.emit(EventKind.REPLAN,
               f"route re-planned ({reason}): {len(new)} waypoints, "
               f"{detour.added_length_m:+.0f} m (re-plan {m.replans})",
               ok=True, reason=reason, replan_count=m.replans, route=[[p.x_m, p.y_m] for p in new],
               added_length_m=detour.added_length_m,
               keep_out=[[c[0], c[1], t.keep_out_radius_m] for c, t in zip(centres, keep,
                                                                           strict=True)])
        return True

    def _base_route(self, m: Mission) -> list[EnuPoint]:
        original = m.convoy.original_route
        if len(original) < 2:
            return list(original)
        if not m.convoy.started:
            return list(original)
        route = Route.from_waypoints([[p.x_m, p.y_m] for p in original])
        arc, _ = route.project([[m.convoy.position.x_m, m.convoy.position.y_m]])
        start = m.convoy.position
        points = [start]
        if route.length_m - float(arc[0]) > 1e-3:
            for x, y in route.sub_route(float(arc[0])).waypoints_m[1:]:
                points.append(EnuPoint(float(x), float(y)))
        else:
            points.append(original[-1])
        out = [points[0]]
        for p in points[1:]:
            if p.distance_xy_m(out[-1]) > 0.5:
                out.append(p)
        return out
