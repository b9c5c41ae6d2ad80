"""Stationary convoy: optimal protection orbits (Problem 2.2, Definition 2.2, Theorem 2.2),
team size (Corollary 2.3) and an evenly timed, altitude-layered team schedule.

The convoy centroid is stationary; ``r`` = ``camera_radius_m``, ``R`` = ``turn_radius_m``,
``v`` = ``speed_m_s``.  For ``r < R``:

* the globally optimal entry (Problem 2.2) enters and leaves the convoy circle on a diameter;
  continuing the turn closes a circle of radius ``R`` whose centre is ``sqrt(R^2 - r^2)`` from the
  centroid - the *optimal convoy protection path* (Definition 2.2, :class:`ProtectionOrbit`);
* one pass inside lasts ``2 R asin(r/R) / v``, one lap ``2 pi R / v``; their ratio
  ``asin(r/R) / pi`` is the best coverage ratio of any simple closed path (Theorem 2.2);
* ``N = ceil(pi / asin(r/R))`` UAVs (Corollary 2.3, :func:`min_uavs_static`; a quotient within
  ``1e-9`` of an integer counts as that integer, so ``r/R = 0.5`` gives exactly 6) entering
  ``2 pi R / (v N)`` apart keep the centroid in view all the time.

For ``R <= r`` the problem is trivial: one UAV circling the centroid at radius ``R`` sees it all the
time (:func:`overhead_orbit`; :func:`min_uavs_static` returns 1, :func:`static_schedule` uses it).

Reference-trajectory API for the guidance (see :mod:`gcs.planner.reference`)::

    schedule = static_schedule(camera_radius_m=50, turn_radius_m=100, speed_m_s=20,
                               start_time_s=t0, base_altitude_m=80, layer_spacing_m=15)
    refs = schedule.reference(t_s, convoy_x_m, convoy_y_m)   # arrays (n_uavs,) + shape(t_s)
    bigger = schedule.rephased(schedule.n_uavs + 1, keep=range(schedule.n_uavs))

UAV ``k`` flies ``orbits[k]`` (centre relative to the convoy centroid) at ``altitudes_m[k]`` and
is at its orbit's entry point at ``start_time_s + entry_offsets_s[k] + j * period_s``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.planner.dubins import Turn
from gcs.planner.geometry_inputs import finite, finite_array, positive, team_size
from gcs.planner.reference import (
    ReferenceStates,
    altitude_layers,
    even_offsets,
    rephase_offsets,
)

FloatArray = NDArray[np.float64]
#: A quotient this close (relatively) to an integer is taken as that integer before a ceiling.
CEILING_REL_TOL = 1e-9


def robust_ceil(value: float) -> int:
    """``ceil(value)``, except that values within ``CEILING_REL_TOL`` of an integer round to it."""
    nearest = round(value)
    if abs(value - nearest) <= CEILING_REL_TOL * max(1.0, abs(value)):
        return int(nearest)
    return math.ceil(value)


def _needs_r_below_r(r: float, big_r: float, what: str) -> None:
    if r >= big_r:
        raise ValueError(
            f"{what} needs camera_radius_m < turn_radius_m (got r={r:g}, R={big_r:g}); "
            "with R <= r one UAV circling the convoy centroid at radius R sees it all the time "
            "(min_uavs = 1)."
        )


@dataclass(frozen=True)
class ProtectionOrbit:
    """A circular orbit of radius ``radius_m`` flown at ``speed_m_s``, fixed to the convoy.

    ``center_x_m``/``center_y_m`` are relative to the convoy centroid; at elapsed time 0 the UAV
    is at angle ``entry_angle_rad`` seen from the centre (for a protection orbit: the point
    where it enters the convoy circle).  ``time_inside_s`` is the time per lap within the camera
    radius of the centroid (starting at elapsed time 0).
    """

    center_x_m: float
    center_y_m: float
    radius_m: float
    turn: Turn
    speed_m_s: float
    entry_angle_rad: float
    time_inside_s: float

    @property
    def period_s(self) -> float:
        return 2.0 * math.pi * self.radius_m / self.speed_m_s

    def state(
        self, elapsed_s: ArrayLike
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """``(x, y, heading, vx, vy)`` relative to the centroid after ``elapsed_s`` on the orbit."""
        elapsed = finite_array("elapsed_s", elapsed_s)
        sign = float(self.turn)
        angle = self.entry_angle_rad + sign * self.speed_m_s * elapsed / self.radius_m
        x = self.center_x_m + self.radius_m * np.cos(angle)
        y = self.center_y_m + self.radius_m * np.sin(angle)
        tangent = angle + sign * 0.5 * math.pi
        heading = np.arctan2(np.sin(tangent), np.cos(tangent))  # (-pi, pi], as in moving.py
        return x, y, heading, self.speed_m_s * np.cos(heading), self.speed_m_s * np.sin(heading)


def protection_orbit(
    camera_radius_m: float,
    turn_radius_m: float,
    speed_m_s: float = 1.0,
    *,
    diameter_angle_rad: float = 0.0,
    turn: Turn = Turn.LEFT,
) -> ProtectionOrbit:
    """Definition 2.2: the orbit entering the convoy circle at angle ``diameter_angle_rad``
    (seen from the centroid) and leaving it at the opposite end of that diameter."""
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    v = positive("speed_m_s", speed_m_s)
    psi = finite("diameter_angle_rad", diameter_angle_rad)
    _needs_r_below_r(r, big_r, "a protection orbit")
    turn = Turn(turn)
    if turn is Turn.STRAIGHT:
        raise ValueError("a protection orbit turns: use Turn.LEFT or Turn.RIGHT.")
    sign = float(turn)
    distance = math.sqrt(big_r * big_r - r * r)
    cx = sign * distance * math.sin(psi)
    cy = -sign * distance * math.cos(psi)
    entry_angle = math.atan2(r * math.sin(psi) - cy, r * math.cos(psi) - cx)
    return ProtectionOrbit(
        center_x_m=cx,
        center_y_m=cy,
        radius_m=big_r,
        turn=turn,
        speed_m_s=v,
        entry_angle_rad=entry_angle,
        time_inside_s=2.0 * big_r * math.asin(r / big_r) / v,
    )


def overhead_orbit(
    turn_radius_m: float, speed_m_s: float = 1.0, *, turn: Turn = Turn.LEFT
) -> ProtectionOrbit:
    """The trivial case ``R <= r``: a circle of radius ``R`` centred on the convoy centroid."""
    big_r = positive("turn_radius_m", turn_radius_m)
    v = positive("speed_m_s", speed_m_s)
    turn = Turn(turn)
    if turn is Turn.STRAIGHT:
        raise ValueError("an orbit turns: use Turn.LEFT or Turn.RIGHT.")
    return ProtectionOrbit(0.0, 0.0, big_r, turn, v, 0.0, 2.0 * math.pi * big_r / v)


@dataclass(frozen=True)
class StaticProtection:
    """Closed-form quantities of Section 2.2 for one camera radius, turn radius and speed."""

    camera_radius_m: float
    turn_radius_m: float
    speed_m_s: float
    min_uavs: int  # Corollary 2.3
    orbit_center_distance_m: float  # sqrt(R^2 - r^2)
    time_inside_s: float  # one optimal pass: 2 R asin(r/R) / v
    orbit_period_s: float  # 2 pi R / v
    coverage_ratio: float  # time inside / period = asin(r/R) / pi (Theorem 2.2)
    optimal_relative_heading_rad: float  # theta - atan2(y, x) of an optimal L entry


def min_uavs_static(camera_radius_m: float, turn_radius_m: float) -> int:
    """Corollary 2.3: ``ceil(pi / asin(r/R))`` for ``r < R``; 1 for ``R <= r``."""
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    if big_r <= r:
        return 1
    return robust_ceil(math.pi / math.asin(r / big_r))


def static_protection(
    camera_radius_m: float, turn_radius_m: float, speed_m_s: float = 1.0
) -> StaticProtection:
    """Problem 2.2 / Definition 2.2 / Theorem 2.2 / Corollary 2.3 in numbers (needs ``r < R``)."""
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    v = positive("speed_m_s", speed_m_s)
    _needs_r_below_r(r, big_r, "the static protection orbit")
    half_angle = math.asin(r / big_r)
    return StaticProtection(
        camera_radius_m=r,
        turn_radius_m=big_r,
        speed_m_s=v,
        min_uavs=min_uavs_static(r, big_r),
        orbit_center_distance_m=math.sqrt(big_r * big_r - r * r),
        time_inside_s=2.0 * big_r * half_angle / v,
        orbit_period_s=2.0 * math.pi * big_r / v,
        coverage_ratio=half_angle / math.pi,
        optimal_relative_heading_rad=math.pi - half_angle,
    )


@dataclass(frozen=True)
class StaticSchedule:
    """A team of UAVs on protection orbits around a stationary convoy (see module docstring)."""

    camera_radius_m: float
    orbits: tuple[ProtectionOrbit, ...]
    entry_offsets_s: tuple[float, ...]
    altitudes_m: tuple[float, ...]
    start_time_s: float
    layer_spacing_m: float

    @property
    def n_uavs(self) -> int:
        return len(self.orbits)

    @property
    def period_s(self) -> float:
        return self.orbits[0].period_s

    @property
    def time_inside_s(self) -> float:
        return self.orbits[0].time_inside_s

    @property
    def longest_gap_s(self) -> float:
        """Longest time per period with no UAV inside the convoy circle (0 = continuous)."""
        entries = np.sort(np.mod(np.asarray(self.entry_offsets_s), self.period_s))
        spans = np.diff(np.append(entries, entries[0] + self.period_s))
        return float(max(0.0, float(np.max(spans)) - self.time_inside_s))

    @property
    def covers_continuously(self) -> bool:
        return self.longest_gap_s <= 1e-9 * self.period_s

    def reference(
        self, t_s: ArrayLike, convoy_x_m: ArrayLike = 0.0, convoy_y_m: ArrayLike = 0.0
    ) -> ReferenceStates:
        """Reference states of every UAV at absolute times ``t_s`` over the convoy at (x, y)."""
        t = finite_array("t_s", t_s)
        cx = finite_array("convoy_x_m", convoy_x_m)
        cy = finite_array("convoy_y_m", convoy_y_m)
        shape = np.broadcast(t, cx, cy).shape
        rows = [
            orbit.state(np.broadcast_to(t - self.start_time_s - offset, shape))
            for orbit, offset in zip(self.orbits, self.entry_offsets_s, strict=True)
        ]
        x, y, heading, vx, vy = (np.stack([row[i] for row in rows]) for i in range(5))
        return ReferenceStates(
            t_s=np.broadcast_to(t, shape).astype(np.float64),
            x_m=x + cx,
            y_m=y + cy,
            heading_rad=heading,
            vx_m_s=vx,
            vy_m_s=vy,
            altitude_m=np.asarray(self.altitudes_m, dtype=np.float64),
        )

    def rephased(self, n_uavs: int, *, keep: Iterable[int] | None = None) -> StaticSchedule:
        """A schedule for ``n_uavs`` UAVs evenly spaced in entry time.

        The UAVs listed in ``keep`` (indices into this schedule; default: the first
        ``min(n_uavs, self.n_uavs)``) become UAVs ``0, 1, ...`` of the new schedule and keep
        their orbit and altitude; their entry offsets move as little as the even spacing allows.
        New UAVs get new orbits (rotated to fill the gaps) and the lowest free altitude layers.
        """
        n = team_size("n_uavs", n_uavs)
        kept = list(range(min(n, self.n_uavs))) if keep is None else [int(k) for k in keep]
        if len(set(kept)) != len(kept) or any(not 0 <= k < self.n_uavs for k in kept):
            raise ValueError(f"keep must list distinct UAV indices in 0..{self.n_uavs - 1}.")
        offsets, slot_of = rephase_offsets(
            [self.entry_offsets_s[k] for k in kept], n, self.period_s
        )
        free_slots = [j for j in range(n) if j not in slot_of]
        n_new = n - len(kept)
        candidates = _layout_orbits(self.orbits[0], self.camera_radius_m, n, "rotated")
        kept_angles = [_diameter_angle(self.orbits[k]) for k in kept]

        def clearance(orbit: ProtectionOrbit) -> float:
            angle = _diameter_angle(orbit)
            return min(
                (abs(math.remainder(angle - other, 2.0 * math.pi)) for other in kept_angles),
                default=math.pi,
            )

        spare = sorted(candidates, key=clearance, reverse=True)
        new_altitudes = altitude_layers(
            n_new, min(self.altitudes_m), self.layer_spacing_m, [self.altitudes_m[k] for k in kept]
        )
        return StaticSchedule(
            camera_radius_m=self.camera_radius_m,
            orbits=tuple(self.orbits[k] for k in kept) + tuple(spare[:n_new]),
            entry_offsets_s=tuple(offsets[j] for j in [*slot_of, *free_slots]),
            altitudes_m=tuple(self.altitudes_m[k] for k in kept) + new_altitudes,
            start_time_s=self.start_time_s,
            layer_spacing_m=self.layer_spacing_m,
        )


def _diameter_angle(orbit: ProtectionOrbit) -> float:
    """Angle (seen from the centroid) of the orbit's entry point into the convoy circle."""
    x = orbit.center_x_m + orbit.radius_m * math.cos(orbit.entry_angle_rad)
    y = orbit.center_y_m + orbit.radius_m * math.sin(orbit.entry_angle_rad)
    return math.atan2(y, x)


def _layout_orbits(
    template: ProtectionOrbit, r: float, n: int, layout: Literal["rotated", "shared"]
) -> tuple[ProtectionOrbit, ...]:
    if template.center_x_m == 0.0 and template.center_y_m == 0.0:  # overhead (R <= r)
        return (template,) * n
    base_psi = _diameter_angle(template)
    if layout == "shared":
        return (template,) * n
    return tuple(
        protection_orbit(
            r,
            template.radius_m,
            template.speed_m_s,
            diameter_angle_rad=base_psi + 2.0 * math.pi * k / n,
            turn=template.turn,
        )
        for k in range(n)
    )


def static_schedule(
    camera_radius_m: float,
    turn_radius_m: float,
    speed_m_s: float = 1.0,
    *,
    n_uavs: int | None = None,
    start_time_s: float = 0.0,
    base_altitude_m: float = 100.0,
    layer_spacing_m: float = 10.0,
    diameter_angle_rad: float = 0.0,
    turn: Turn = Turn.LEFT,
    layout: Literal["rotated", "shared"] = "rotated",
) -> StaticSchedule:
    """Corollary 2.3's timing: ``n_uavs`` (default :func:`min_uavs_static`) UAVs whose entries
    into the convoy circle are ``period / n_uavs`` apart, UAV ``k`` at altitude
    ``base_altitude_m + k * layer_spacing_m``.

    ``layout="rotated"`` turns UAV ``k``'s orbit by ``2 pi k / n_uavs`` about the centroid (the
    orbits cross above the convoy, hence the altitude layers); ``"shared"`` puts every UAV on the
    same circle.  With fewer than :func:`min_uavs_static` UAVs the schedule has gaps
    (``covers_continuously`` is False).  For ``R <= r`` every UAV circles overhead.
    """
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    v = positive("speed_m_s", speed_m_s)
    n = min_uavs_static(r, big_r) if n_uavs is None else team_size("n_uavs", n_uavs)
    start = finite("start_time_s", start_time_s)
    if layout not in ("rotated", "shared"):
        raise ValueError(f"layout must be 'rotated' or 'shared', got {layout!r}.")
    if big_r <= r:
        template = overhead_orbit(big_r, v, turn=turn)
    else:
        template = protection_orbit(r, big_r, v, diameter_angle_rad=diameter_angle_rad, turn=turn)
    return StaticSchedule(
        camera_radius_m=r,
        orbits=_layout_orbits(template, r, n, layout),
        entry_offsets_s=even_offsets(n, template.period_s),
        altitudes_m=altitude_layers(n, base_altitude_m, layer_spacing_m),
        start_time_s=start,
        layer_spacing_m=positive("layer_spacing_m", layer_spacing_m),
    )
