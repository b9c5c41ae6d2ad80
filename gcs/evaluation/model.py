"""The chapter's decision model (Section 3, eq. 23-27) as a deterministic event-by-event simulator.

The mission is played on the model the chapter states its policy on, with the planner's own
functions (the code the station decides with): UAVs fly straight at ``Va``; a dispatched UAV
flies to the threat, hovers ``inspection_time_s`` over it and then intercepts the convoy, which
keeps moving along its piecewise-linear route at ``Vg``
(:func:`gcs.planner.route.intercept_times_s`); an escorting UAV is *on* the convoy.  Fuel is
``Q(Va)`` while a UAV is away (dispatched, inspecting, returning) and ``Q(Vg)`` while it
escorts, with ``Q`` the fuel model at the fleet's weight and escort altitude: exactly the two
rates :func:`gcs.planner.dispatch.decide_dispatch` computes.  Every decision is
:func:`decide_dispatch` itself (threat choice, A3 screen, ``T_i``, ``S_j``, P / P1 costs); only
the UAV is picked by a pluggable *rule*.

The event rules mirror the station's mission (:mod:`gcs.station.mission`,
:mod:`gcs.station.dispatching`), on exact times instead of 0.1 s ticks:

* a threat is *detected* when it has popped up and lies within ``D`` ahead of the convoy along
  the route (never, if the convoy has passed it before it pops up);
* an event (a detection, an inspection finished, a UAV back over the convoy) asks for one
  decision; events at the same instant ask for one;
* a decision is taken only when more than ``min_escorts_remaining`` UAVs are free; threats that
  :func:`decide_dispatch` finds uninspectable in time (A3) are lost;
* a waiting threat is also lost when the convoy comes within ``keep_out_radius_m + Vg
  (safety_margin_s + 2)`` of it along the route (the station's overrun check);
* the mission ends when the convoy has reached the route's end and no threat is waiting or
  being inspected; every UAV burns fuel until then.

What the model leaves out on purpose (the chapter's model does): turn radius and the escorts'
weaving (an escort is at the convoy and burns ``Q(Vg)``), take-off and joining (the team starts
formed at the route's start with ``start_fuel_kg``), the station's re-plan of the route around a
threat it lost (the convoy keeps the route), and the tick.

To predict the station (:mod:`gcs.evaluation.modelcheck`) the fuel can be charged as the
station flies it, without changing any decision (those keep the planner's own ``Q(Vg)`` and
``Q(Va)``): ``escort_rate_kg_s`` for an escort (the station's escorts weave at cruise speed and
more), ``hover_rate_kg_s`` over a threat (the station charges a hovering copter at its
minimum-power floor), and ``end_lag_s`` (the station's convoy arrives later).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.planner import baselines
from gcs.planner import dispatch as pd
from gcs.planner.fuel import FuelModel
from gcs.planner.route import Route, intercept_times_s
from gcs.scenario import Scenario
from gcs.station.config import config_from_scenario

# UAV roles (the planner's values) and threat states of the model
ESC, RET, DIS = int(pd.UavRole.ESCORTING), int(pd.UavRole.RETURNING), int(pd.UavRole.DISPATCHED)
INS = int(pd.UavRole.INSPECTING)
PENDING, WAITING, ASSIGNED, INSPECTED, LOST = range(5)


@dataclass(frozen=True, eq=False)
class ModelScenario:
    """Everything the model needs; build it from a station scenario with :meth:`from_scenario`."""

    route: Route
    convoy_speed_m_s: float  # Vg
    dash_speed_m_s: float  # Va
    threats_m: npt.NDArray[np.float64]  # (m, 2), in the station's order (T1, T2, ...)
    appear_s: tuple[float, ...]  # pop-up times on the convoy's clock (0: the convoy sets off)
    uav_ids: tuple[str, ...]
    start_fuel_kg: tuple[float, ...]
    fuel_model: FuelModel
    weight_kg: float
    altitude_m: float
    detection_range_m: float
    max_threats: int
    inspection_time_s: float
    safety_margin_s: float
    keep_out_radius_m: float
    min_escorts_remaining: int
    policy: str = "P"  # the chapter's rule: "P" (P where certified, else P1) or "P1"
    # the fuel as flown (issue 13, predicting the station); None / 0: the chapter's Q(Vg), Q(Va)
    escort_rate_kg_s: float | None = None  # an escort's rate (the chapter: Q(Vg))
    hover_rate_kg_s: float | None = None  # hovering over a threat (the chapter: Q(Va))
    end_lag_s: float = 0.0  # the mission ends no earlier than the convoy's arrival + this
    q_dispatch_kg_s: float = field(init=False)
    q_escort_kg_s: float = field(init=False)
    q_hover_kg_s: float = field(init=False)
    threat_arc_m: tuple[float, ...] = field(init=False)
    threat_offset_m: tuple[float, ...] = field(init=False)
    detect_s: tuple[float, ...] = field(init=False)
    overrun_s: tuple[float, ...] = field(init=False)

    def __post_init__(self) -> None:
        rates = np.asarray(self.fuel_model.rate(
            np.array([self.dash_speed_m_s, self.convoy_speed_m_s]), self.weight_kg,
            self.altitude_m))
        set_ = object.__setattr__
        for name, value in (("escort_rate_kg_s", self.escort_rate_kg_s),
                            ("hover_rate_kg_s", self.hover_rate_kg_s)):
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be a positive number of kg/s, got {value}.")
        if not (math.isfinite(self.end_lag_s) and self.end_lag_s >= 0.0):
            raise ValueError(f"end_lag_s must be a finite number >= 0, got {self.end_lag_s}.")
        set_(self, "q_dispatch_kg_s", float(rates[0]))
        set_(self, "q_escort_kg_s", float(rates[1]) if self.escort_rate_kg_s is None
             else float(self.escort_rate_kg_s))
        set_(self, "q_hover_kg_s", float(rates[0]) if self.hover_rate_kg_s is None
             else float(self.hover_rate_kg_s))
        if len(self.threats_m):
            arc, off = self.route.project(self.threats_m)
        else:
            arc, off = np.zeros(0), np.zeros(0)
        set_(self, "threat_arc_m", tuple(arc.tolist()))
        set_(self, "threat_offset_m", tuple(off.tolist()))
        vg, d = self.convoy_speed_m_s, self.detection_range_m
        detect = []
        for s, t0 in zip(self.threat_arc_m, self.appear_s, strict=True):
            ahead = s - min(vg * t0, self.route.length_m)
            detect.append(math.inf if ahead < 0.0 else t0 if ahead <= d else (s - d) / vg)
        set_(self, "detect_s", tuple(detect))
        margin = self.keep_out_radius_m + vg * (self.safety_margin_s + 2.0)
        set_(self, "overrun_s", tuple((s - margin) / vg for s in self.threat_arc_m))

    @property
    def arrival_s(self) -> float:
        """When the convoy reaches the route's end."""
        return self.route.length_m / self.convoy_speed_m_s

    @property
    def end_s(self) -> float:
        """The earliest end of the mission: the convoy's arrival plus ``end_lag_s``."""
        return self.arrival_s + self.end_lag_s

    @classmethod
    def from_scenario(cls, scenario: Scenario, start_fuel_kg: Any = None,
                      policy: str | None = None, **flown: Any) -> ModelScenario:
        """``flown``: ``escort_rate_kg_s``, ``hover_rate_kg_s``, ``end_lag_s`` (the fuel and
        end as the station flies them, :mod:`gcs.evaluation.modelcheck`)."""
        cfg = config_from_scenario(scenario)
        n = len(cfg.uav_ids)
        fuel = (0.0,) * n if start_fuel_kg is None else tuple(float(f) for f in start_fuel_kg)
        if len(fuel) != n:
            raise ValueError("start_fuel_kg must have one value per UAV.")
        return cls(
            route=Route.from_waypoints([[p.x_m, p.y_m] for p in cfg.route]),
            convoy_speed_m_s=cfg.convoy_speed_m_s, dash_speed_m_s=cfg.dash_speed_m_s,
            threats_m=np.array([t.position for t in scenario.threats], dtype=float).reshape(-1, 2),
            appear_s=tuple(float(t.appear_s) for t in scenario.threats), uav_ids=cfg.uav_ids,
            start_fuel_kg=fuel, fuel_model=cfg.fuel_model, weight_kg=cfg.uav_mass_kg,
            altitude_m=cfg.home_alt_amsl_m + cfg.escort_altitude_m,
            detection_range_m=cfg.detection_range_m, max_threats=cfg.max_threats_ahead,
            inspection_time_s=cfg.inspection_time_s,
            safety_margin_s=cfg.dispatch_safety_margin_s, keep_out_radius_m=cfg.keep_out_radius_m,
            min_escorts_remaining=cfg.min_escorts_remaining,
            policy=policy or cfg.policy, **flown,
        )  # fmt: skip


@dataclass(frozen=True)
class Uav:
    """One UAV: role, fuel at ``t_fuel_s``, and (away) its straight leg ``p0 -> p1``."""

    role: int
    fuel_kg: float
    t_fuel_s: float
    leg: tuple[float, float, float, float, float, float] = (0.0,) * 6  # x0, y0, t0, x1, y1, t1
    threat: int = -1  # the threat it was sent to (DIS / INS)
    busy_until_s: float = math.inf  # DIS/INS: the inspection's end; RET: back over the convoy


@dataclass(frozen=True)
class ModelOutcome:
    fuel_used_kg: tuple[float, ...]
    max_fuel_kg: float
    uninspected: int
    assignments: tuple[int, ...]  # the UAV (index) sent at each decision
    assigned_threats: tuple[int, ...]  # the threat (index) of each decision
    decision_times_s: tuple[float, ...]
    end_time_s: float

    @property
    def key(self) -> tuple[int, float]:
        """Lexicographic objective: fewer uninspected threats first, then less max fuel."""
        return (self.uninspected, self.max_fuel_kg)


class ModelState:
    """The mission between events; :meth:`advance` stops at the next decision (or the end)."""

    __slots__ = ("assigned", "choices", "dec_times", "decision", "done", "last_rank", "s",
                 "states", "t", "uavs", "waiting")

    def __init__(self, s: ModelScenario) -> None:
        self.s = s
        self.t = 0.0
        self.uavs = [Uav(ESC, f, 0.0) for f in s.start_fuel_kg]
        self.states = [PENDING] * len(s.appear_s)
        self.choices: list[int] = []
        self.assigned: list[int] = []
        self.dec_times: list[float] = []
        self.last_rank: int | None = None
        self.decision: pd.DispatchDecision | None = None
        self.waiting: list[int] = []  # the threats the pending decision was taken over
        self.done = False

    def copy(self) -> ModelState:
        c = ModelState.__new__(ModelState)
        c.s, c.t, c.uavs, c.states = self.s, self.t, list(self.uavs), list(self.states)
        c.choices, c.assigned, c.dec_times = list(self.choices), list(self.assigned), list(
            self.dec_times)
        c.last_rank, c.decision, c.done = self.last_rank, self.decision, self.done
        c.waiting = self.waiting
        return c

    # ---- kinematics and fuel -------------------------------------------------------------

    def convoy_xy(self, t: float) -> tuple[float, float]:
        p = self.s.route.point_at(min(self.s.convoy_speed_m_s * t, self.s.route.length_m))
        return float(p[0]), float(p[1])

    def position(self, u: Uav, t: float) -> tuple[float, float]:
        if u.role == ESC:
            return self.convoy_xy(t)
        x0, y0, t0, x1, y1, t1 = u.leg
        if t >= t1 or t1 <= t0:
            return x1, y1
        f = (t - t0) / (t1 - t0)
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)

    def fuel_at(self, u: Uav, t: float) -> float:
        s = self.s
        if u.role == ESC:
            return u.fuel_kg + s.q_escort_kg_s * (t - u.t_fuel_s)
        if u.role == RET:
            return u.fuel_kg + s.q_dispatch_kg_s * (t - u.t_fuel_s)
        over = max(u.leg[5], u.t_fuel_s)  # dispatched: at Va to the threat, then the hover
        return (u.fuel_kg + s.q_dispatch_kg_s * (min(t, over) - u.t_fuel_s)
                + s.q_hover_kg_s * max(0.0, t - over))

    def _set(self, i: int, t: float, role: int, **kw: Any) -> None:
        u = self.uavs[i]
        self.uavs[i] = Uav(role, self.fuel_at(u, t), t, **kw)

    # ---- events --------------------------------------------------------------------------

    def next_event_s(self) -> float:
        s = self.s
        nxt = math.inf
        for k, st in enumerate(self.states):
            if st == PENDING:
                nxt = min(nxt, s.detect_s[k])
            elif st == WAITING and s.overrun_s[k] < s.arrival_s:
                nxt = min(nxt, max(s.overrun_s[k], self.t))
        for u in self.uavs:
            if u.role != ESC:
                nxt = min(nxt, u.busy_until_s)
        if self.t < s.arrival_s:
            nxt = min(nxt, s.arrival_s)
        elif self.t < s.end_s:
            nxt = min(nxt, s.end_s)
        return nxt

    def advance(self) -> pd.DispatchDecision | None:
        """Play events until a decision with a threat to assign (returned, also kept in
        ``self.decision``) or the end (``None``, ``self.done``)."""
        s = self.s
        while True:
            t = self.next_event_s()
            open_ = any(st in (WAITING, ASSIGNED) for st in self.states)
            if math.isinf(t) or (self.t >= s.end_s and not open_ and t > self.t):
                self._finish(max(self.t, s.end_s))
                return None
            self.t = t
            pending = False
            for k, st in enumerate(self.states):  # detections
                if st == PENDING and s.detect_s[k] <= t:
                    self.states[k] = WAITING
                    pending = True
            for i, u in enumerate(self.uavs):  # task progress
                if u.role in (DIS, INS) and u.busy_until_s <= t:
                    self.states[u.threat] = INSPECTED
                    self._return(i, t)
                    pending = True
                elif u.role == RET and u.busy_until_s <= t:
                    self._set(i, t, ESC)
                    pending = True
            dec = self._evaluate() if pending else None
            if dec is not None:
                self.decision = dec
                return dec
            self._overrun()
            if t >= s.end_s and not any(st in (WAITING, ASSIGNED) for st in self.states):
                self._finish(t)
                return None

    def _overrun(self) -> None:
        s = self.s
        if self.t >= s.arrival_s:
            return
        for k, st in enumerate(self.states):
            if st == WAITING and s.overrun_s[k] <= self.t:
                self.states[k] = LOST

    def _return(self, i: int, t: float) -> None:
        s = self.s
        x, y = (float(v) for v in s.threats_m[self.uavs[i].threat])
        arc = min(s.convoy_speed_m_s * t, s.route.length_m)
        back = float(intercept_times_s(s.route, (x, y), arc, s.convoy_speed_m_s,
                                       s.dash_speed_m_s)[0])
        mx, my = self.convoy_xy(t + back)
        self._set(i, t, RET, leg=(x, y, t, mx, my, t + back), busy_until_s=t + back)

    def _team(self) -> pd.Team:
        t = self.t
        roles = [INS if u.role == DIS and t >= u.leg[5] else u.role for u in self.uavs]
        return pd.Team.from_arrays([self.position(u, t) for u in self.uavs],
                                   [self.fuel_at(u, t) for u in self.uavs], roles)

    def _evaluate(self) -> pd.DispatchDecision | None:
        s = self.s
        waiting = [k for k, st in enumerate(self.states) if st == WAITING]
        if not waiting:
            return None
        free = sum(u.role in (ESC, RET) for u in self.uavs)
        if free <= s.min_escorts_remaining:
            return None
        dec = pd.decide_dispatch(
            s.route, min(s.convoy_speed_m_s * self.t, s.route.length_m), s.convoy_speed_m_s,
            s.dash_speed_m_s, self._team(), s.threats_m[waiting], s.fuel_model,
            weight_kg=s.weight_kg, altitude_m=s.altitude_m, detection_range_m=s.detection_range_m,
            max_threats=s.max_threats, inspection_time_s=s.inspection_time_s,
            safety_margin_s=s.safety_margin_s,
        )  # fmt: skip
        for late in dec.uninspectable:
            self.states[waiting[late.threat.index]] = LOST
        if dec.threat is None or dec.chosen_uav is None:
            return None
        self.waiting = waiting
        return dec

    def candidates(self) -> list[int]:
        """The UAVs the pending decision may send (free and in time)."""
        assert self.decision is not None
        return np.flatnonzero(baselines.candidates_of(self.decision)).tolist()

    def choose(self, i: int) -> None:
        """Send UAV ``i`` to the pending decision's threat (it must be a candidate)."""
        dec, s, t = self.decision, self.s, self.t
        assert dec is not None and dec.threat is not None
        if not math.isfinite(dec.p_costs_kg[i]):
            raise ValueError(f"UAV {i} is not a candidate for this decision.")
        k = self.waiting[dec.threat.index]
        x0, y0 = self.position(self.uavs[i], t)
        x1, y1 = dec.threat.x_m, dec.threat.y_m
        t1 = t + math.hypot(x1 - x0, y1 - y0) / s.dash_speed_m_s
        self._set(i, t, DIS, leg=(x0, y0, t, x1, y1, t1), threat=k,
                  busy_until_s=t1 + s.inspection_time_s)
        self.states[k] = ASSIGNED
        self.choices.append(i)
        self.assigned.append(k)
        self.dec_times.append(t)
        self.last_rank = i
        self.decision = None
        self._overrun()

    def _finish(self, t_end: float) -> None:
        self.uavs = [Uav(u.role, self.fuel_at(u, t_end), t_end, u.leg, u.threat, u.busy_until_s)
                     for u in self.uavs]
        self.t = t_end
        self.done = True

    def outcome(self) -> ModelOutcome:
        assert self.done
        fuel = tuple(u.fuel_kg for u in self.uavs)
        return ModelOutcome(
            fuel_used_kg=fuel, max_fuel_kg=max(fuel),
            uninspected=sum(st != INSPECTED for st in self.states),
            assignments=tuple(self.choices), assigned_threats=tuple(self.assigned),
            decision_times_s=tuple(self.dec_times), end_time_s=self.t,
        )


Rule = Callable[[ModelState, pd.DispatchDecision], int]


def chapter_rule(state: ModelState, dec: pd.DispatchDecision) -> int:
    """The station's chapter policy: P where certified, else P1 (``policy = "P1"``: P1)."""
    chosen = dec.uav_by_p1 if state.s.policy == "P1" else dec.chosen_uav
    assert chosen is not None
    return chosen


def p1_rule(state: ModelState, dec: pd.DispatchDecision) -> int:
    assert dec.uav_by_p1 is not None
    return dec.uav_by_p1


def baseline_rule(name: str) -> Rule:
    def rule(state: ModelState, dec: pd.DispatchDecision) -> int:
        assert dec.threat is not None
        t = state.t
        return baselines.baseline_uav(
            name, positions_m=[state.position(u, t) for u in state.uavs],
            fuel_used_kg=[state.fuel_at(u, t) for u in state.uavs],
            threat_m=(dec.threat.x_m, dec.threat.y_m), candidates=baselines.candidates_of(dec),
            ranks=list(range(len(state.uavs))), last_rank=state.last_rank,
        )

    return rule


RULES: dict[str, Rule] = {
    "chapter": chapter_rule, "P1": p1_rule,
    **{name: baseline_rule(name) for name in baselines.BASELINES},
}


def play(s: ModelScenario, rule: Rule | str | list[int]) -> ModelOutcome:
    """The mission on the model with ``rule`` (a name of :data:`RULES`, a rule, or a script of
    UAV indices, one per decision; a script that names a non-candidate raises ``ValueError``)."""
    state = ModelState(s)
    script = list(rule) if isinstance(rule, list) else None
    fn = RULES[rule] if isinstance(rule, str) else rule
    while (dec := state.advance()) is not None:
        if script is not None:
            if len(state.choices) >= len(script):
                raise ValueError("the script has fewer choices than the mission has decisions.")
            state.choose(script[len(state.choices)])
        else:
            assert callable(fn)
            state.choose(fn(state, dec))
    return state.outcome()
