"""Reference trajectories that the guidance loop samples, shared by static and moving schedules.

A *schedule* (:class:`gcs.planner.static.StaticSchedule`,
:class:`gcs.planner.moving.MovingSchedule`) is a periodic plan for a team of UAVs, fixed relative
to the convoy and anchored at an absolute ``start_time_s``.  Both satisfy
:class:`ProtectionSchedule`::

    refs = schedule.reference(t_s, convoy_x_m, convoy_y_m)     # + heading/speed when moving
    refs.x_m[k], refs.y_m[k]          # where UAV k should be at the times t_s (metres, local EN)
    refs.heading_rad[k]               # its heading there (rad CCW from east)
    refs.vx_m_s[k], refs.vy_m_s[k]    # its velocity (feed-forward for the setpoint)
    refs.altitude_m[k]                # its altitude layer

``t_s`` is a scalar or an array of absolute times (same clock as ``start_time_s``);
``convoy_x_m`` / ``convoy_y_m`` are the convoy centroid at those times (scalars or arrays that
broadcast with ``t_s``).  Every array of :class:`ReferenceStates` has shape
``(n_uavs,) + shape(t_s)``.  Schedules are defined for all times (also before ``start_time_s``):
they are periodic, so the guidance can sample them at any rate.

Team changes: :func:`rephase_offsets` picks evenly spaced time offsets for a new team size while
moving the UAVs that stay as little as it can (largest phase change minimised over the comb's
rotation); the schedules' ``rephased(...)`` methods use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.planner.geometry_inputs import finite, positive, team_size

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ReferenceStates:
    """Reference states of every UAV of a schedule at sampled times.

    ``x_m``, ``y_m``, ``heading_rad``, ``vx_m_s``, ``vy_m_s`` have shape ``(n_uavs,) +
    shape(t_s)``; ``altitude_m`` has shape ``(n_uavs,)``.
    """

    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    heading_rad: FloatArray
    vx_m_s: FloatArray
    vy_m_s: FloatArray
    altitude_m: FloatArray

    @property
    def n_uavs(self) -> int:
        return int(self.altitude_m.shape[0])


class ProtectionSchedule(Protocol):
    """What the guidance needs from a schedule (static or moving)."""

    @property
    def n_uavs(self) -> int: ...

    @property
    def start_time_s(self) -> float: ...

    @property
    def altitudes_m(self) -> tuple[float, ...]: ...

    def reference(
        self, t_s: ArrayLike, convoy_x_m: ArrayLike = 0.0, convoy_y_m: ArrayLike = 0.0
    ) -> ReferenceStates: ...


def even_offsets(n_uavs: int, period_s: float, first_offset_s: float = 0.0) -> tuple[float, ...]:
    """``n_uavs`` offsets spaced ``period_s / n_uavs`` apart, the first at ``first_offset_s``."""
    n = team_size("n_uavs", n_uavs)
    period = positive("period_s", period_s)
    first = finite("first_offset_s", first_offset_s)
    return tuple(float(np.mod(first + k * period / n, period)) for k in range(n))


def altitude_layers(
    n_uavs: int, base_altitude_m: float, layer_spacing_m: float, taken: Sequence[float] = ()
) -> tuple[float, ...]:
    """The ``n_uavs`` lowest layers ``base + j * spacing`` (j = 0, 1, ...) not in ``taken``."""
    if isinstance(n_uavs, bool) or n_uavs < 0:
        raise ValueError(f"n_uavs must be a whole number of at least 0, got {n_uavs!r}.")
    n = int(n_uavs)
    base = finite("base_altitude_m", base_altitude_m)
    spacing = positive("layer_spacing_m", layer_spacing_m)
    layers: list[float] = []
    j = 0
    while len(layers) < n:
        altitude = base + j * spacing
        if all(abs(altitude - other) > 1e-6 * spacing for other in taken):
            layers.append(altitude)
        j += 1
    return tuple(layers)


def _circular(values: FloatArray, period: float) -> FloatArray:
    wrapped: FloatArray = np.mod(values + 0.5 * period, period) - 0.5 * period
    return wrapped


def _matching(allowed: NDArray[np.bool_]) -> list[int] | None:
    """A matching of every row to a distinct allowed column (Kuhn's augmenting paths)."""
    rows, cols = allowed.shape
    owner = [-1] * cols

    def augment(i: int, seen: list[bool]) -> bool:
        for j in range(cols):
            if allowed[i, j] and not seen[j]:
                seen[j] = True
                if owner[j] < 0 or augment(owner[j], seen):
                    owner[j] = i
                    return True
        return False

    for i in range(rows):
        if not augment(i, [False] * cols):
            return None
    slot_of = [-1] * rows
    for j, i in enumerate(owner):
        if i >= 0:
            slot_of[i] = j
    return slot_of


def _assign(kept: FloatArray, slots: FloatArray, period: float) -> tuple[float, list[int]]:
    """Bottleneck assignment of kept offsets to distinct slots: (largest shift, slot of each)."""
    cost = np.abs(_circular(slots[None, :] - kept[:, None], period))
    levels = np.unique(cost)
    low = int(np.searchsorted(levels, cost.min(axis=1).max()))  # no shift can beat this
    high = levels.size - 1  # the full cost matrix always admits a matching
    best = _matching(cost <= levels[high])
    while low < high:
        mid = (low + high) // 2
        found = _matching(cost <= levels[mid])
        if found is None:
            low = mid + 1
        else:
            high, best = mid, found
    assert best is not None
    return float(levels[high]), best


def rephase_offsets(
    kept_offsets_s: Sequence[float], n_uavs: int, period_s: float
) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """Evenly spaced offsets for ``n_uavs`` that keep the listed offsets nearly where they are.

    Returns ``(offsets, slot_of_kept)``: ``offsets`` are ``n_uavs`` values spaced
    ``period_s / n_uavs`` (mod ``period_s``); kept UAV ``i`` takes ``offsets[slot_of_kept[i]]``.
    The comb's rotation is searched on a grid of ``period / (n * clip(2048 // n, 8, 256))``
    (plus up to 16 of the kept offsets' residues); for each rotation the kept UAVs get the slots
    that minimise the largest circular shift (a bottleneck assignment); the best rotation wins.
    """
    n = team_size("n_uavs", n_uavs)
    period = positive("period_s", period_s)
    kept = np.array([finite("kept offset", value) for value in kept_offsets_s], dtype=np.float64)
    if kept.size > n:
        raise ValueError(f"cannot keep {kept.size} UAVs in a schedule for {n} UAVs.")
    spacing = period / n
    base = np.arange(n) * spacing
    if kept.size == 0:
        return tuple(float(v) for v in base), ()
    residues = np.mod(kept, spacing)
    grid = int(np.clip(2048 // n, 8, 256))  # finer for small teams; bounded work for large ones
    rotations = [*residues[:16].tolist(), *(np.arange(grid) * (spacing / grid)).tolist()]
    best: tuple[float, FloatArray, list[int]] | None = None
    for rotation in rotations:
        slots = np.mod(base + rotation, period)
        worst, slot_of = _assign(kept, slots, period)
        if best is None or worst < best[0] - 1e-12 * period:
            best = (worst, slots, slot_of)
    assert best is not None
    return tuple(float(v) for v in best[1]), tuple(best[2])
