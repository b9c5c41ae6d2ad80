"""Problem 2.1 and Theorem 2.1: the longest stay inside a stationary convoy circle from an entry.

The convoy centroid is the origin; the convoy circle has radius ``r`` (``camera_radius_m``); the
UAV has turn radius ``R > r`` (``turn_radius_m``) and speed ``v`` (``speed_m_s``).  An *entry
state* is a position on the convoy circle and a heading.

Feasible entries.  Eq. 8 of the chapter prints the feasible entry set as
``-pi/2 < theta - atan2(y, x) < pi/2``: that is the set of headings pointing *out of* the circle.
Here an entry is feasible when the heading points strictly *into* the circle, i.e.
``cos(theta - atan2(y, x)) < 0`` (``pi/2 < theta - atan2(y, x) < 3 pi/2`` mod 2 pi).  A tangent
or outward heading gets ``feasible=False``, no sequence and ``time_inside_s = 0``.

Optimal sequences (Theorem 2.1): at most one switch, no straight segments, so the answer is one
of ``L``, ``R``, ``LR``, ``RL``.  Everything depends only on the relative heading
``alpha = theta - atan2(y, x)``.  With ``s = +1`` for L and ``-1`` for R:

* a single arc stays inside for the turn angle ``2 atan2(-r cos(alpha), R - s r sin(alpha))``;
* a switched path (first turn ``s``) is stationary when the switch point, the centre and the exit
  point are collinear (the chapter's characterisation).  With ``D^2 = r^2 + R^2 - 2 s R r
  sin(alpha)`` the squared distance of the first turn centre from the origin, the switch point
  lies at distance ``rho = (sqrt(r^2 + 8 (D^2 - R^2)) - r) / 4`` from the centre, which exists
  for ``-r/R < s sin(alpha) <= r/(2R)``; the first arc turns by ``b(r) - b(rho)`` with
  ``b(q) = arccos((R^2 + D^2 - q^2) / (2 R D))`` and the second by ``2 arcsin((rho + r)/(2R))``.

The optimum is the longest of these four candidates (a switch shorter than ``1e-9`` rad of turn
counts as no switch).  For heading ``pi/2`` this reproduces Figure 3: LR for ``x(0)`` in
``(-r^2/R, 0]``, RL for ``[0, r^2/R)``, L for ``[r^2/R, r)``, R otherwise.

Public API:

* :func:`optimal_entry` - one entry state -> :class:`EntryPlan`.
* :func:`optimal_entry_batch` - arrays of entry states -> :class:`EntryPlanBatch` (vectorised).
* :func:`is_inward_entry`, :func:`relative_entry_heading`, :func:`project_onto_convoy_circle`,
  :func:`single_arc_time_inside`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.planner.dubins import Turn
from gcs.planner.geometry_inputs import finite_array, positive, wrap_angle

FloatArray = NDArray[np.float64]

#: Sequence codes of :class:`EntryPlanBatch` (0 = infeasible entry).
SEQUENCE_CODES: dict[int, str | None] = {0: None, 1: "L", 2: "R", 3: "LR", 4: "RL"}
#: Relative tolerance within which an entry position counts as being on the convoy circle.
ON_CIRCLE_REL_TOL = 1e-6
#: Switches turning less than this (rad) before the switch count as no switch.
MIN_SWITCH_TURN_RAD = 1e-9


@dataclass(frozen=True)
class EntryPlan:
    """The optimal path inside the convoy circle from one entry state."""

    feasible: bool
    sequence: str | None  # "L", "R", "LR", "RL"; None when the entry is not feasible
    switch_time_s: float | None  # time after entry of the switch; None without a switch
    time_inside_s: float

    @property
    def segments(self) -> tuple[tuple[Turn, float], ...]:
        """The plan as ``(Turn, duration_s)`` segments, e.g. for :func:`dubins.propagate_path`."""
        if self.sequence is None:
            return ()
        turns = [Turn.LEFT if letter == "L" else Turn.RIGHT for letter in self.sequence]
        if self.switch_time_s is None:
            return ((turns[0], self.time_inside_s),)
        return (
            (turns[0], self.switch_time_s),
            (turns[1], self.time_inside_s - self.switch_time_s),
        )


@dataclass(frozen=True)
class EntryPlanBatch:
    """Optimal plans for many entry states (arrays of the broadcast input shape).

    ``sequence_code`` uses :data:`SEQUENCE_CODES`; ``switch_time_s`` is NaN without a switch;
    ``time_inside_s`` is 0 for infeasible entries.
    """

    feasible: NDArray[np.bool_]
    sequence_code: NDArray[np.int8]
    switch_time_s: FloatArray
    time_inside_s: FloatArray

    def __len__(self) -> int:
        return int(self.feasible.size)

    def plan(self, index: int | tuple[int, ...]) -> EntryPlan:
        """The plan of one entry state as an :class:`EntryPlan`."""
        switch = float(self.switch_time_s[index])
        return EntryPlan(
            feasible=bool(self.feasible[index]),
            sequence=SEQUENCE_CODES[int(self.sequence_code[index])],
            switch_time_s=None if math.isnan(switch) else switch,
            time_inside_s=float(self.time_inside_s[index]),
        )


def _radii(camera_radius_m: float, turn_radius_m: float, speed_m_s: float) -> tuple[float, ...]:
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    v = positive("speed_m_s", speed_m_s)
    if r >= big_r:
        raise ValueError(
            f"entry planning needs camera_radius_m < turn_radius_m (got r={r:g}, R={big_r:g}); "
            "with R <= r the trivial plan is one UAV circling the convoy centroid at radius R, "
            "which sees it all the time."
        )
    return r, big_r, v


def relative_entry_heading(x_m: ArrayLike, y_m: ArrayLike, heading_rad: ArrayLike) -> FloatArray:
    """``theta - atan2(y, x)`` wrapped to [-pi, pi): the heading relative to the outward normal."""
    x = finite_array("x_m", x_m)
    y = finite_array("y_m", y_m)
    heading = finite_array("heading_rad", heading_rad)
    return wrap_angle(heading - np.arctan2(y, x))


def is_inward_entry(x_m: ArrayLike, y_m: ArrayLike, heading_rad: ArrayLike) -> NDArray[np.bool_]:
    """True where the heading points strictly into the circle (the corrected eq. 8)."""
    inward: NDArray[np.bool_] = np.cos(relative_entry_heading(x_m, y_m, heading_rad)) < 0.0
    return inward


def project_onto_convoy_circle(
    x_m: ArrayLike, y_m: ArrayLike, *, camera_radius_m: float, rel_tol: float = ON_CIRCLE_REL_TOL
) -> tuple[FloatArray, FloatArray]:
    """Project entry positions onto the convoy circle; refuse any farther than ``rel_tol * r``."""
    r = positive("camera_radius_m", camera_radius_m)
    x = finite_array("x_m", x_m)
    y = finite_array("y_m", y_m)
    distance = np.hypot(x, y)
    error = np.abs(distance - r) / r
    if np.any(~(error <= rel_tol)):
        worst = float(np.max(distance.flat[int(np.argmax(error))]))
        raise ValueError(
            f"entry position at {worst:g} m from the convoy centroid is not on the convoy circle "
            f"of radius {r:g} m (allowed relative error {rel_tol:g})."
        )
    scale = r / distance
    return x * scale, y * scale


def single_arc_time_inside(
    relative_heading_rad: ArrayLike,
    turn: Turn,
    *,
    camera_radius_m: float,
    turn_radius_m: float,
    speed_m_s: float = 1.0,
) -> FloatArray:
    """Time inside the circle flying one arc from an inward entry (0 for non-inward entries)."""
    r, big_r, v = _radii(camera_radius_m, turn_radius_m, speed_m_s)
    alpha = finite_array("relative_heading_rad", relative_heading_rad)
    sign = float(Turn(turn))
    if sign == 0.0:
        raise ValueError("turn must be Turn.LEFT or Turn.RIGHT for an arc.")
    cos_a = np.cos(alpha)
    angle = 2.0 * np.arctan2(-r * cos_a, big_r - sign * r * np.sin(alpha))
    time: FloatArray = np.where(cos_a < 0.0, angle, 0.0) * (big_r / v)
    return time


def _switched(
    sin_a: FloatArray, sign: float, r: float, big_r: float
) -> tuple[FloatArray, FloatArray]:
    """(first-arc turn, total turn) of the collinear switched path; NaN where it does not exist."""
    s_sin = sign * sin_a
    exists = (s_sin > -r / big_r) & (s_sin <= r / (2.0 * big_r))
    d2 = r * r + big_r * big_r - 2.0 * sign * big_r * r * sin_a
    rho = 0.25 * (np.sqrt(np.maximum(9.0 * r * r - 16.0 * big_r * r * s_sin, 0.0)) - r)
    rho = np.clip(rho, 0.0, r)
    d = np.sqrt(d2)
    two_rd = 2.0 * big_r * d
    base = big_r * big_r + d2
    b_entry = np.arccos(np.clip((base - r * r) / two_rd, -1.0, 1.0))
    b_switch = np.arccos(np.clip((base - rho * rho) / two_rd, -1.0, 1.0))
    first = b_entry - b_switch
    total = first + 2.0 * np.arcsin(np.minimum((rho + r) / (2.0 * big_r), 1.0))
    nan = np.float64(np.nan)
    return np.where(exists, first, nan), np.where(exists, total, nan)


def _plan_angles(
    alpha: FloatArray, r: float, big_r: float
) -> tuple[NDArray[np.bool_], NDArray[np.int8], FloatArray, FloatArray]:
    """Feasibility, sequence code, switch turn angle and total turn angle for relative headings."""
    sin_a = np.sin(alpha)
    cos_a = np.cos(alpha)
    feasible = cos_a < 0.0
    along = -r * cos_a
    left = 2.0 * np.arctan2(along, big_r - r * sin_a)
    right = 2.0 * np.arctan2(along, big_r + r * sin_a)
    lr_first, lr_total = _switched(sin_a, 1.0, r, big_r)
    rl_first, rl_total = _switched(sin_a, -1.0, r, big_r)
    lr_ok = lr_first > MIN_SWITCH_TURN_RAD
    rl_ok = rl_first > MIN_SWITCH_TURN_RAD
    best = np.where(right > left, right, left)
    code = np.where(right > left, np.int8(2), np.int8(1)).astype(np.int8)
    switch = np.full(alpha.shape, np.nan)
    take_lr = lr_ok & (lr_total > best)
    best = np.where(take_lr, lr_total, best)
    code[take_lr] = 3
    switch = np.where(take_lr, lr_first, switch)
    take_rl = rl_ok & (rl_total > best)
    best = np.where(take_rl, rl_total, best)
    code[take_rl] = 4
    switch = np.where(take_rl, rl_first, switch)
    code[~feasible] = 0
    best = np.where(feasible, best, 0.0)
    switch = np.where(feasible, switch, np.nan)
    return feasible, code, switch, best


def optimal_entry_batch(
    x_m: ArrayLike,
    y_m: ArrayLike,
    heading_rad: ArrayLike,
    *,
    camera_radius_m: float,
    turn_radius_m: float,
    speed_m_s: float = 1.0,
    rel_tol: float = ON_CIRCLE_REL_TOL,
) -> EntryPlanBatch:
    """Optimal plans (Theorem 2.1) for arrays of entry states relative to the convoy centroid.

    Positions farther than ``rel_tol * r`` from the convoy circle raise ``ValueError``.
    """
    r, big_r, v = _radii(camera_radius_m, turn_radius_m, speed_m_s)
    x, y = project_onto_convoy_circle(x_m, y_m, camera_radius_m=r, rel_tol=rel_tol)
    heading = finite_array("heading_rad", heading_rad)
    alpha = wrap_angle(heading - np.arctan2(y, x))
    feasible, code, switch_angle, total_angle = _plan_angles(alpha, r, big_r)
    seconds_per_rad = big_r / v
    return EntryPlanBatch(
        feasible=feasible,
        sequence_code=code,
        switch_time_s=switch_angle * seconds_per_rad,
        time_inside_s=total_angle * seconds_per_rad,
    )


def optimal_entry(
    x_m: float,
    y_m: float,
    heading_rad: float,
    *,
    camera_radius_m: float,
    turn_radius_m: float,
    speed_m_s: float = 1.0,
    rel_tol: float = ON_CIRCLE_REL_TOL,
) -> EntryPlan:
    """Optimal plan (Theorem 2.1) for one entry state relative to the convoy centroid."""
    batch = optimal_entry_batch(
        np.array([float(x_m)]),
        np.array([float(y_m)]),
        np.array([float(heading_rad)]),
        camera_radius_m=camera_radius_m,
        turn_radius_m=turn_radius_m,
        speed_m_s=speed_m_s,
        rel_tol=rel_tol,
    )
    return batch.plan(0)
