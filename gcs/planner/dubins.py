"""Dubins kinematics (the chapter's eq. 1) for any constant speed and minimum turn radius.

A UAV is a planar Dubins vehicle at constant altitude::

    x' = v cos(theta),   y' = v sin(theta),   theta' = omega,   |omega| <= v / R

with speed ``v`` (``speed_m_s``) and minimum turn radius ``R`` (``turn_radius_m``).  The chapter
normalises ``v`` to 1; here every function takes ``v`` explicitly.  Paths are built from three
motion primitives: ``Turn.LEFT`` (omega = +v/R, counter-clockwise), ``Turn.RIGHT``
(omega = -v/R, clockwise) and ``Turn.STRAIGHT``.

Frame: local east-north metres, heading in radians counter-clockwise from east.

Public API (all vectorised: scalars or numpy arrays that broadcast together):

* :func:`dubins_rates` - the right-hand side of eq. 1 for a primitive.
* :func:`turn_center` - centre of the turn circle of a state and a turn direction.
* :func:`propagate` - closed-form state after flying one primitive for a duration.
* :func:`propagate_path` - end state after a sequence of ``(Turn, duration_s)`` segments.
* :func:`sample_path` - states along a segment sequence at given times.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.planner.geometry_inputs import finite_array, non_negative, positive

FloatArray = NDArray[np.float64]


class Turn(IntEnum):
    """A motion primitive; the value is the sign of the turn rate (+1 is counter-clockwise)."""

    RIGHT = -1
    STRAIGHT = 0
    LEFT = 1

    @property
    def letter(self) -> str:
        """The chapter's letter: ``"L"``, ``"R"`` or ``"S"``."""
        return {Turn.LEFT: "L", Turn.RIGHT: "R", Turn.STRAIGHT: "S"}[self]


@dataclass(frozen=True)
class DubinsStates:
    """Dubins states (arrays of one common shape): position in metres and heading in radians."""

    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray


def _turn_signs(turn: ArrayLike) -> FloatArray:
    signs = np.asarray(turn, dtype=np.float64)
    if not np.all(np.isin(signs, (-1.0, 0.0, 1.0))):
        raise ValueError("turn must be Turn.LEFT (+1), Turn.STRAIGHT (0) or Turn.RIGHT (-1).")
    return signs


def dubins_rates(
    heading_rad: ArrayLike, turn: ArrayLike, *, speed_m_s: float, turn_radius_m: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Eq. 1: ``(x', y', theta')`` for the given headings and primitives."""
    v = positive("speed_m_s", speed_m_s)
    radius = positive("turn_radius_m", turn_radius_m)
    heading = finite_array("heading_rad", heading_rad)
    signs = _turn_signs(turn)
    dx = v * np.cos(heading)
    dy = v * np.sin(heading)
    dtheta = np.broadcast_to(signs * (v / radius), np.broadcast(heading, signs).shape)
    return dx, dy, np.array(dtheta, dtype=np.float64)


def turn_center(
    x_m: ArrayLike, y_m: ArrayLike, heading_rad: ArrayLike, turn: ArrayLike, *, turn_radius_m: float
) -> tuple[FloatArray, FloatArray]:
    """Centre of the circle of radius ``turn_radius_m`` flown by a LEFT (+1) or RIGHT (-1) turn."""
    radius = positive("turn_radius_m", turn_radius_m)
    signs = _turn_signs(turn)
    if np.any(signs == 0.0):
        raise ValueError("a straight segment has no turn centre; use Turn.LEFT or Turn.RIGHT.")
    heading = np.asarray(heading_rad, dtype=np.float64)
    cx = np.asarray(x_m, dtype=np.float64) - signs * radius * np.sin(heading)
    cy = np.asarray(y_m, dtype=np.float64) + signs * radius * np.cos(heading)
    return cx, cy


def propagate(
    x_m: ArrayLike,
    y_m: ArrayLike,
    heading_rad: ArrayLike,
    turn: ArrayLike,
    duration_s: ArrayLike,
    *,
    speed_m_s: float,
    turn_radius_m: float,
) -> DubinsStates:
    """Exact solution of eq. 1 after flying ``turn`` for ``duration_s`` (>= 0) from each state.

    All array arguments broadcast together; headings are returned unwrapped (not reduced mod 2 pi).
    """
    v = positive("speed_m_s", speed_m_s)
    radius = positive("turn_radius_m", turn_radius_m)
    x = finite_array("x_m", x_m)
    y = finite_array("y_m", y_m)
    heading = finite_array("heading_rad", heading_rad)
    duration = finite_array("duration_s", duration_s)
    if np.any(duration < 0.0):
        raise ValueError("duration_s must not be negative; Dubins vehicles do not fly backwards.")
    signs = _turn_signs(turn)
    distance = v * duration
    new_heading = heading + signs * distance / radius
    # Chord form: exact for turns and reduces to the straight line when the sign is 0.
    half_turn = 0.5 * distance / radius
    chord_over_distance = np.where(signs == 0.0, 1.0, np.sinc(half_turn / np.pi))
    mid_heading = heading + signs * half_turn
    new_x = x + distance * chord_over_distance * np.cos(mid_heading)
    new_y = y + distance * chord_over_distance * np.sin(mid_heading)
    shape = np.broadcast(x, y, heading, signs, duration).shape
    return DubinsStates(
        x_m=np.broadcast_to(new_x, shape).astype(np.float64),
        y_m=np.broadcast_to(new_y, shape).astype(np.float64),
        heading_rad=np.broadcast_to(new_heading, shape).astype(np.float64),
    )


def _check_segments(segments: Sequence[tuple[Turn, float]]) -> list[tuple[Turn, float]]:
    checked = []
    for turn, duration in segments:
        checked.append((Turn(turn), non_negative("segment duration_s", duration)))
    return checked


def propagate_path(
    x_m: ArrayLike,
    y_m: ArrayLike,
    heading_rad: ArrayLike,
    segments: Sequence[tuple[Turn, float]],
    *,
    speed_m_s: float,
    turn_radius_m: float,
) -> DubinsStates:
    """End state after flying ``segments`` (``(Turn, duration_s)`` pairs) in order."""
    state = DubinsStates(
        finite_array("x_m", x_m), finite_array("y_m", y_m), finite_array("heading_rad", heading_rad)
    )
    for turn, duration in _check_segments(segments):
        state = propagate(
            state.x_m,
            state.y_m,
            state.heading_rad,
            int(turn),
            duration,
            speed_m_s=speed_m_s,
            turn_radius_m=turn_radius_m,
        )
    return state


def sample_path(
    x_m: float,
    y_m: float,
    heading_rad: float,
    segments: Sequence[tuple[Turn, float]],
    t_s: ArrayLike,
    *,
    speed_m_s: float,
    turn_radius_m: float,
) -> DubinsStates:
    """States at times ``t_s`` (0 = start of the first segment) along a segment sequence.

    Times after the last segment continue along the last primitive.
    """
    checked = _check_segments(segments)
    if not checked:
        raise ValueError("segments must contain at least one (Turn, duration_s) pair.")
    times = finite_array("t_s", t_s)
    if np.any(times < 0.0):
        raise ValueError("t_s must not be negative; time 0 is the start of the path.")
    starts = np.cumsum([0.0] + [duration for _, duration in checked[:-1]])
    index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(checked) - 1)
    start_states = [DubinsStates(np.array(x_m), np.array(y_m), np.array(heading_rad))]
    for turn, duration in checked[:-1]:
        last = start_states[-1]
        start_states.append(
            propagate(
                last.x_m, last.y_m, last.heading_rad, int(turn), duration,
                speed_m_s=speed_m_s, turn_radius_m=turn_radius_m,
            )
        )
    sx = np.array([float(s.x_m) for s in start_states])[index]
    sy = np.array([float(s.y_m) for s in start_states])[index]
    sh = np.array([float(s.heading_rad) for s in start_states])[index]
    signs = np.array([int(turn) for turn, _ in checked], dtype=np.float64)[index]
    return propagate(
        sx, sy, sh, signs, times - starts[index], speed_m_s=speed_m_s, turn_radius_m=turn_radius_m
    )
