"""Dispatch (Section 3): which UAV inspects the closest threat, by P1 (eq. 24) or P (eq. 27).

Times, per UAV (the chapter's model: UAVs fly straight at ``Va``, ignoring turn radius; a
fixed-wing team, ``decide_dispatch(..., plane=PlaneTiming(...))`` with the team's headings, has
them with its turns instead: :mod:`gcs.planner.plane_times`):

* ``T_i`` (:func:`round_trip_times_s`): fly from the UAV's position to the threat, inspect it for
  ``inspection_time_s``, then intercept the convoy that kept moving along the route.
* ``S_j`` (:func:`rejoin_times_s`): intercept the convoy directly; ``0`` for an escorting UAV.

Costs (fuel in kg; ``f`` = fuel used so far, ``Qa = Q(Va, w*, h*)``, ``Qg = Q(Vg, w*, h*)``):

* eq. 27, ``P``: ``f_i + Qa T_i`` (:func:`p_costs_kg`);
* eq. 25, the fuel of UAV ``j`` if ``i`` goes: ``f_i + Qa T_i`` for ``j = i``, else
  ``f_j + Qa S_j + Qg (T_i - S_j)`` (as printed, also when ``T_i < S_j``);
  eq. 24, ``P1``: the assignment whose worst eq. 25 value is least (:func:`p1_cost_matrix_kg`,
  ``O(n^2)``; :func:`p1_costs_kg` gives the same numbers in ``O(n)`` with a leave-one-out max).

Which UAVs take part (``UavRole``): ESCORTING and RETURNING UAVs are *free*: they are candidates
for the threat (a returning UAV with its own ``T`` from where it is, and its ``S`` as the time to
rejoin) and their fuel enters the max of eq. 24.  DISPATCHED and INSPECTING UAVs are busy with
their own task and LOST ones are gone: neither is assignable nor part of eq. 24's max.

Lemma 3.1 as printed (``Qa > Qg`` implies ``P == P1``) does not hold for arbitrary ``T_i``: with
``Qa = 2, Qg = 1.5`` and two escorting UAVs ``(f, T) = (0, 100)`` and ``(181, 10)``, ``P`` sends
the first (200 < 201) while the second's eq. 25 max is 201 < 331.  It does hold (P's choice
attains the min-max of eq. 24) when ``Qa >= Qg`` and P's choice also has the least ``T`` among
the candidates, e.g. in the chapter's picture where every free UAV flies with the convoy so all
``T_i`` are equal; the proof uses ``S_j <= T_j``, true because ``S_j`` is the earliest
interception.  :func:`p_is_certified` checks exactly that (with ``Qa > Qg`` as in eq. 26) and
the decision uses ``P`` only when it does, otherwise ``P1``.

Assumption A3 (:func:`decide_dispatch`): a threat cannot be inspected in time when no free UAV
can reach it and finish inspecting before ``convoy arrival time - safety_margin_s``; such threats
are reported (for re-planning) and the decision targets the closest threat that can be.
Only UAVs that make it in time are candidates for that threat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Literal

import numpy as np
import numpy.typing as npt

from gcs.planner import plane_times
from gcs.planner.fuel import FuelModel
from gcs.planner.plane_times import PlaneTiming
from gcs.planner.reach import screen_threats
from gcs.planner.route import (
    Route,
    ThreatAhead,
    ThreatWindow,
    intercept_times_s,
    select_threats_ahead,
)

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


class UavRole(IntEnum):
    """What a UAV is doing when the decision is taken."""

    ESCORTING = 0
    RETURNING = 1
    DISPATCHED = 2
    INSPECTING = 3
    LOST = 4


@dataclass(frozen=True, eq=False)
class Team:
    """The UAVs as arrays: ``positions_m`` ``(n, 2)``, ``fuel_used_kg`` and ``roles`` ``(n,)``;
    ``headings_rad`` ``(n,)`` for planes (None: the copter model, no heading constraint)."""

    positions_m: FloatArray
    fuel_used_kg: FloatArray
    roles: npt.NDArray[np.int8]
    headings_rad: FloatArray | None = None

    @classmethod
    def from_arrays(
        cls,
        positions_m: npt.ArrayLike,
        fuel_used_kg: npt.ArrayLike,
        roles: npt.ArrayLike,
        headings_rad: npt.ArrayLike | None = None,
    ) -> Team:
        """Validate shapes, finiteness and non-negative fuel; ``roles`` are ``UavRole`` values."""
        pos = np.array(positions_m, dtype=np.float64).reshape(-1, 2)
        fuel = np.array(fuel_used_kg, dtype=np.float64).reshape(-1)
        role = np.array(roles, dtype=np.int8).reshape(-1)
        if not pos.shape[0] == fuel.shape[0] == role.shape[0]:
            raise ValueError("positions_m, fuel_used_kg and roles must describe the same UAVs.")
        head = None
        if headings_rad is not None:
            head = np.array(headings_rad, dtype=np.float64).reshape(-1)
            if head.shape[0] != pos.shape[0] or not np.all(np.isfinite(head)):
                raise ValueError("headings_rad must be one finite heading per UAV.")
            head.setflags(write=False)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(fuel))):
            raise ValueError("UAV positions and fuel used must be finite.")
        if np.any(fuel < 0.0):
            raise ValueError("fuel_used_kg must not be negative.")
        if np.any((role < 0) | (role > max(UavRole))):
            raise ValueError("roles must be UavRole values.")
        for arr in (pos, fuel, role):
            arr.setflags(write=False)
        return cls(pos, fuel, role, head)

    @property
    def free(self) -> BoolArray:
        """ESCORTING or RETURNING: assignable, and counted in eq. 24's max."""
        out: BoolArray = self.roles <= UavRole.RETURNING
        return out


def round_trip_times_s(
    route: Route,
    positions_m: npt.ArrayLike,
    threat_m: npt.ArrayLike,
    convoy_arc_m: float,
    convoy_speed_m_s: float,
    dispatch_speed_m_s: float,
    inspection_time_s: float = 0.0,
) -> FloatArray:
    """``T_i``: to the threat at ``Va``, inspect, then intercept the moving convoy at ``Va``."""
    if not (math.isfinite(inspection_time_s) and inspection_time_s >= 0.0):
        raise ValueError("inspection_time_s must be finite and non-negative.")
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    threat = np.asarray(threat_m, dtype=np.float64).reshape(2)
    outbound = np.hypot(*(pos - threat).T) / dispatch_speed_m_s + inspection_time_s
    arc_then = convoy_arc_m + convoy_speed_m_s * outbound
    back = intercept_times_s(route, threat, arc_then, convoy_speed_m_s, dispatch_speed_m_s)
    out: FloatArray = outbound + back
    return out


def rejoin_times_s(
    route: Route,
    positions_m: npt.ArrayLike,
    escorting: npt.ArrayLike,
    convoy_arc_m: float,
    convoy_speed_m_s: float,
    dispatch_speed_m_s: float,
) -> FloatArray:
    """``S_j``: 0 for an escorting UAV, else the time to intercept the convoy at ``Va``."""
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    away = ~np.asarray(escorting, dtype=bool).reshape(-1)
    out: FloatArray = np.zeros(pos.shape[0])
    if np.any(away):
        out[away] = intercept_times_s(
            route, pos[away], convoy_arc_m, convoy_speed_m_s, dispatch_speed_m_s
        )
    return out


def p_costs_kg(fuel_used_kg: FloatArray, round_trip_s: FloatArray, q_dispatch: float) -> FloatArray:
    """Eq. 27's objective ``f_i + Qa T_i``."""
    out: FloatArray = fuel_used_kg + q_dispatch * round_trip_s
    return out


def p1_cost_matrix_kg(
    fuel_used_kg: FloatArray,
    round_trip_s: FloatArray,
    rejoin_s: FloatArray,
    q_dispatch: float,
    q_escort: float,
) -> FloatArray:
    """Eq. 25 for every pair: entry ``[i, j]`` is UAV ``j``'s fuel if UAV ``i`` is sent."""
    others = (fuel_used_kg + (q_dispatch - q_escort) * rejoin_s)[None, :] + (
        q_escort * round_trip_s
    )[:, None]
    out: FloatArray = others.copy()
    np.fill_diagonal(out, fuel_used_kg + q_dispatch * round_trip_s)
    return out


def p1_costs_kg(
    fuel_used_kg: FloatArray,
    round_trip_s: FloatArray,
    rejoin_s: FloatArray,
    q_dispatch: float,
    q_escort: float,
) -> FloatArray:
    """Eq. 24's inner max for each ``i`` in ``O(n)``: equal to the row max of the eq. 25 matrix."""
    own = fuel_used_kg + q_dispatch * round_trip_s
    n = own.shape[0]
    if n == 1:
        return own.copy()
    base = fuel_used_kg + (q_dispatch - q_escort) * rejoin_s
    order = np.argpartition(-base, 1)[:2]
    first, second = (order[0], order[1]) if base[order[0]] >= base[order[1]] else order[::-1]
    others_max = np.full(n, base[first])
    others_max[first] = base[second]
    out: FloatArray = np.maximum(own, others_max + q_escort * round_trip_s)
    return out


def _argmin(costs: FloatArray, candidates: BoolArray) -> int | None:
    if not np.any(candidates):
        return None
    return int(np.argmin(np.where(candidates, costs, np.inf)))


def p_is_certified(
    round_trip_s: FloatArray,
    candidates: BoolArray,
    chosen_by_p: int,
    q_dispatch: float,
    q_escort: float,
) -> bool:
    """Sufficient condition (proved in the module doc) for ``P``'s choice to solve eq. 24."""
    if not q_dispatch > q_escort:
        return False
    fastest = float(np.min(round_trip_s[candidates]))
    return bool(round_trip_s[chosen_by_p] <= fastest * (1.0 + 1e-12))


@dataclass(frozen=True)
class UninspectableThreat:
    """A3: no free UAV finishes inspecting before ``convoy_arrival_s - safety_margin_s``."""

    threat: ThreatAhead
    convoy_arrival_s: float
    earliest_inspected_s: float


@dataclass(frozen=True, eq=False)
class DispatchDecision:
    """The outcome of one event.  Per-UAV arrays are indexed like the team (NaN if not free).

    ``p1_costs_kg`` is eq. 24's inner max (eq. 25 worst case) per candidate, ``p_costs_kg`` eq.
    27's objective per candidate (both ``inf`` for free UAVs that cannot make it in time).
    """

    threat: ThreatAhead | None
    uav_by_p: int | None
    uav_by_p1: int | None
    authoritative_policy: Literal["P", "P1"] | None
    chosen_uav: int | None
    fuel_condition_holds: bool
    q_dispatch_kg_s: float
    q_escort_kg_s: float
    threats_considered: ThreatWindow
    uninspectable: tuple[UninspectableThreat, ...]
    round_trip_times_s: FloatArray
    rejoin_times_s: FloatArray
    p_costs_kg: FloatArray
    p1_costs_kg: FloatArray


def decide_dispatch(
    route: Route,
    convoy_arc_m: float,
    convoy_speed_m_s: float,
    dispatch_speed_m_s: float,
    team: Team,
    threats_m: npt.ArrayLike,
    fuel_model: FuelModel,
    *,
    weight_kg: float,
    altitude_m: float,
    detection_range_m: float,
    max_threats: int,
    inspection_time_s: float = 0.0,
    safety_margin_s: float = 0.0,
    corridor_half_width_m: float = math.inf,
    plane: PlaneTiming | None = None,
) -> DispatchDecision:
    """One event of the task allocation algorithm: pick the threat, then the UAV (P or P1).

    With ``plane`` (and the team's headings) every time is a plane's (A3's reach as well as
    ``T_i`` and ``S_j``: :mod:`gcs.planner.plane_times`); without it the chapter's lines."""
    if not (math.isfinite(dispatch_speed_m_s) and dispatch_speed_m_s > 0.0):
        raise ValueError("dispatch_speed_m_s (Va) must be a finite positive speed.")
    if not (math.isfinite(convoy_speed_m_s) and 0.0 < convoy_speed_m_s < dispatch_speed_m_s):
        raise ValueError("convoy_speed_m_s (Vg) must be finite, positive and below Va.")
    if not (math.isfinite(convoy_arc_m) and 0.0 <= convoy_arc_m <= route.length_m):
        raise ValueError("convoy_arc_m must lie on the route.")
    if not (math.isfinite(safety_margin_s) and safety_margin_s >= 0.0):
        raise ValueError("safety_margin_s must be finite and non-negative.")
    if not (math.isfinite(inspection_time_s) and inspection_time_s >= 0.0):
        raise ValueError("inspection_time_s must be finite and non-negative.")
    rates = np.asarray(
        fuel_model.rate(np.array([dispatch_speed_m_s, convoy_speed_m_s]), weight_kg, altitude_m)
    )
    q_a, q_g = float(rates[0]), float(rates[1])
    n = team.roles.shape[0]
    nan = np.full(n, np.nan)
    considered = select_threats_ahead(
        route, threats_m, convoy_arc_m, detection_range_m, max_threats, corridor_half_width_m
    )
    free = team.free
    free_idx = np.flatnonzero(free)
    pos = team.positions_m[free_idx]
    heads = None
    if plane is not None:
        if team.headings_rad is None:
            raise ValueError("a plane's dispatch times need the team's headings_rad.")
        heads = team.headings_rad[free_idx]
    # A3: who can finish inspecting each considered threat before the convoy gets there?
    uninspectable: list[UninspectableThreat] = []
    target: ThreatAhead | None = None
    in_time = np.zeros(free_idx.shape[0], dtype=bool)
    if len(considered):
        txy = considered.positions_m
        arrival = considered.ahead_m / convoy_speed_m_s
        deadline = arrival - safety_margin_s
        reach = None  # planes: (free UAV, threat) time until the inspection is done
        if heads is None:
            late, earliest = screen_threats(
                pos, txy, deadline, dispatch_speed_m_s, inspection_time_s
            )
        else:
            assert plane is not None
            reach = plane_times.inspected_by_s(
                pos, heads, txy, plane, dispatch_speed_m_s, inspection_time_s
            )
            earliest = np.min(reach, axis=0, initial=np.inf)
            late = earliest > deadline
        for k in np.flatnonzero(~late).tolist():
            if reach is None:
                dist = np.hypot(pos[:, 0] - txy[k, 0], pos[:, 1] - txy[k, 1])
                finish = dist / dispatch_speed_m_s + inspection_time_s
            else:
                finish = reach[:, k]
            ok = finish <= deadline[k]
            if np.any(ok):
                target, in_time = considered.threat(k), ok
                break
            late[k] = True  # not reached: the screen uses the same arithmetic
            earliest[k] = float(np.min(finish))
        uninspectable = [
            UninspectableThreat(considered.threat(k), float(arrival[k]), float(earliest[k]))
            for k in np.flatnonzero(late).tolist()
        ]
    fuel_ok = q_a > q_g
    if target is None:
        return DispatchDecision(
            threat=None, uav_by_p=None, uav_by_p1=None, authoritative_policy=None,
            chosen_uav=None, fuel_condition_holds=fuel_ok, q_dispatch_kg_s=q_a,
            q_escort_kg_s=q_g, threats_considered=considered, uninspectable=tuple(uninspectable),
            round_trip_times_s=nan, rejoin_times_s=nan.copy(), p_costs_kg=nan.copy(),
            p1_costs_kg=nan.copy(),
        )  # fmt: skip
    escorting = team.roles[free_idx] == UavRole.ESCORTING
    threat_xy = (target.x_m, target.y_m)
    vg, va = convoy_speed_m_s, dispatch_speed_m_s
    if heads is None:
        t_free = round_trip_times_s(route, pos, threat_xy, convoy_arc_m, vg, va, inspection_time_s)
        s_free = rejoin_times_s(route, pos, escorting, convoy_arc_m, vg, va)
    else:
        assert plane is not None
        t_free = plane_times.round_trip_times_s(
            route, pos, heads, threat_xy, convoy_arc_m, vg, va, plane, inspection_time_s
        )
        s_free = plane_times.rejoin_times_s(
            route, pos, heads, escorting, convoy_arc_m, vg, va, plane
        )
    f_free = team.fuel_used_kg[free_idx]
    p_free = np.where(in_time, p_costs_kg(f_free, t_free, q_a), np.inf)
    p1_free = np.where(in_time, p1_costs_kg(f_free, t_free, s_free, q_a, q_g), np.inf)
    by_p = _argmin(p_free, in_time)
    by_p1 = _argmin(p1_free, in_time)
    assert by_p is not None and by_p1 is not None  # target has at least one in-time UAV
    certified = p_is_certified(t_free, in_time, by_p, q_a, q_g)
    policy: Literal["P", "P1"] = "P" if certified else "P1"
    arrays = []
    for values in (t_free, s_free, p_free, p1_free):
        full = nan.copy()
        full[free_idx] = values
        arrays.append(full)
    uav_p, uav_p1 = int(free_idx[by_p]), int(free_idx[by_p1])
    return DispatchDecision(
        threat=target, uav_by_p=uav_p, uav_by_p1=uav_p1, authoritative_policy=policy,
        chosen_uav=uav_p if certified else uav_p1, fuel_condition_holds=fuel_ok,
        q_dispatch_kg_s=q_a, q_escort_kg_s=q_g, threats_considered=considered,
        uninspectable=tuple(uninspectable), round_trip_times_s=arrays[0],
        rejoin_times_s=arrays[1], p_costs_kg=arrays[2], p1_costs_kg=arrays[3],
    )  # fmt: skip
