"""Moving convoy (Section 2.3): the weaving strategy, Lemma 2.4, Theorem 2.5, Corollary 2.6.

The convoy centroid moves in a straight line at ``V_G`` (``convoy_speed_m_s``) with heading
``phi`` (``convoy_heading_rad``, any direction).  A UAV at speed ``v`` (``speed_m_s``) starts on
top of the convoy with heading ``phi - beta`` and flies maximal turns L, R, L, ... each turning
by ``2 beta``; it meets the convoy at the end of every turn when ``V_G / v = sin(beta) / beta``
(Lemma 2.4, :func:`beta_from_speed_ratio`).  With ``gamma`` the angle turned since the last
meeting, the UAV-convoy distance is (:func:`weave_distance`)::

    d(gamma) = R * hypot(sin b + sin(gamma - b) - gamma sin(b)/b,  cos b - cos(gamma - b))

which grows on ``[0, beta]`` to ``R (1 - cos beta)`` at the middle of the turn and is symmetric
about it.  Hence (Theorem 2.5, :func:`critical_convoy_speed`) one UAV keeps the convoy in view
for ``V_G >= V*_G = v sqrt(2 r R - r^2) / (R arccos(1 - r/R))`` (``V*_G = 0`` once
``r >= 2R``).  Below it, the UAV sees the convoy only within ``gamma*`` of a meeting, where
``d(gamma*) = r`` (:func:`gamma_star`), and ``N = ceil(beta / gamma*)`` UAVs whose meeting times
are ``2 R beta / (v N)`` apart cover it all the time (Corollary 2.6).  ``V_G >= v``: beta = 0 and
the UAV flies on top of the convoy (at the convoy's speed, so ``V_G > v`` asks the UAV to fly
faster than ``v``: see ``MovingProtection.required_uav_speed_m_s``).  The chapter assumes
``r < R``; these formulas do not need it, so any ``r > 0`` is accepted here.

Reference-trajectory API for the guidance (see :mod:`gcs.planner.reference`)::

    schedule = moving_schedule(camera_radius_m=50, turn_radius_m=100, speed_m_s=20,
                               convoy_speed_m_s=5, convoy_heading_rad=phi, start_time_s=t0)
    refs = schedule.reference(t_s, convoy_x_m, convoy_y_m,
                              convoy_heading_rad=phi_now, convoy_speed_m_s=vg_now)

UAV ``k`` meets the convoy at ``start_time_s + meeting_offsets_s[k] + j * meeting_period_s``.
The pattern is rigid in the convoy's frame: positions are the convoy position plus the weave
offset rotated to the convoy's current heading; velocities are the offset's rate plus the
convoy's current velocity (``convoy_heading_rad`` / ``convoy_speed_m_s`` default to the design
values).  If the convoy's speed changes materially, build a new schedule (beta depends on it).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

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
from gcs.planner.static import robust_ceil

FloatArray = NDArray[np.float64]
_BISECTION_STEPS = 200


def beta_from_speed_ratio(speed_ratio: float) -> float:
    """Lemma 2.4 inverted: the ``beta`` in ``[0, pi)`` with ``sin(beta)/beta = V_G / v``.

    Ratios ``>= 1`` give 0 (fly on top of the convoy); the ratio must be > 0.
    """
    ratio = positive("speed ratio V_G / v", speed_ratio)
    if ratio >= 1.0:
        return 0.0
    low, high = 0.0, math.pi  # sin(b)/b falls from 1 to 0 on [0, pi]
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (low + high)
        if math.sin(mid) / mid > ratio:
            low = mid
        else:
            high = mid
        if high - low <= 4e-16 * high:
            break
    return 0.5 * (low + high)


def critical_convoy_speed(
    camera_radius_m: float, turn_radius_m: float, speed_m_s: float = 1.0
) -> float:
    """Theorem 2.5: the lowest convoy speed at which one weaving UAV suffices."""
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    v = positive("speed_m_s", speed_m_s)
    if r >= 2.0 * big_r:
        return 0.0
    return v * math.sqrt(2.0 * r * big_r - r * r) / (big_r * math.acos(1.0 - r / big_r))


def weave_distance(gamma_rad: ArrayLike, beta_rad: float, turn_radius_m: float) -> FloatArray:
    """``d(gamma)``: UAV-convoy distance after turning ``gamma`` since the last meeting."""
    gamma = finite_array("gamma_rad", gamma_rad)
    beta = positive("beta_rad", beta_rad)
    big_r = positive("turn_radius_m", turn_radius_m)
    sin_b = math.sin(beta)
    dx = sin_b + np.sin(gamma - beta) - gamma * (sin_b / beta)
    dy = math.cos(beta) - np.cos(gamma - beta)
    distance: FloatArray = big_r * np.hypot(dx, dy)
    return distance


def gamma_star(beta_rad: float, camera_radius_m: float, turn_radius_m: float) -> float | None:
    """The turn ``gamma*`` in ``(0, beta)`` with ``d(gamma*) = r``; None if ``d <= r`` always."""
    beta = positive("beta_rad", beta_rad)
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    if big_r * (1.0 - math.cos(beta)) <= r:
        return None
    low, high = 0.0, beta  # d(0) = 0 < r < d(beta) and d rises on [0, beta]
    for _ in range(_BISECTION_STEPS):
        mid = 0.5 * (low + high)
        if float(weave_distance(mid, beta, big_r)) < r:
            low = mid
        else:
            high = mid
        if high - low <= 4e-16 * beta:
            break
    return 0.5 * (low + high)


@dataclass(frozen=True)
class MovingProtection:
    """Section 2.3 in numbers for one camera radius, turn radius, UAV speed and convoy speed."""

    camera_radius_m: float
    turn_radius_m: float
    speed_m_s: float
    convoy_speed_m_s: float
    critical_speed_m_s: float  # Theorem 2.5
    beta_rad: float  # Lemma 2.4 (0: fly on top of the convoy)
    gamma_star_rad: float | None  # None when one UAV suffices
    min_uavs: int  # Corollary 2.6 (1 when V_G >= V*_G)
    meeting_period_s: float | None  # 2 R beta / v between meetings; None on top of the convoy
    time_in_view_per_meeting_s: float | None  # 2 R gamma* / v; None when always in view
    required_uav_speed_m_s: float  # max(v, V_G)


def moving_protection(
    camera_radius_m: float,
    turn_radius_m: float,
    speed_m_s: float = 1.0,
    *,
    convoy_speed_m_s: float,
) -> MovingProtection:
    """Lemma 2.4, Theorem 2.5, ``gamma*`` and Corollary 2.6 for a convoy moving at ``V_G``."""
    r = positive("camera_radius_m", camera_radius_m)
    big_r = positive("turn_radius_m", turn_radius_m)
    v = positive("speed_m_s", speed_m_s)
    vg = positive("convoy_speed_m_s", convoy_speed_m_s)
    beta = beta_from_speed_ratio(vg / v)
    g_star = None if beta == 0.0 else gamma_star(beta, r, big_r)
    return MovingProtection(
        camera_radius_m=r,
        turn_radius_m=big_r,
        speed_m_s=v,
        convoy_speed_m_s=vg,
        critical_speed_m_s=critical_convoy_speed(r, big_r, v),
        beta_rad=beta,
        gamma_star_rad=g_star,
        min_uavs=1 if g_star is None else robust_ceil(beta / g_star),
        meeting_period_s=None if beta == 0.0 else 2.0 * big_r * beta / v,
        time_in_view_per_meeting_s=None if g_star is None else 2.0 * big_r * g_star / v,
        required_uav_speed_m_s=max(v, vg),
    )


@dataclass(frozen=True)
class MovingSchedule:
    """A team weaving over a moving convoy (see the module docstring for the API)."""

    protection: MovingProtection
    convoy_heading_rad: float  # design heading phi
    first_turn: Turn  # LEFT: start at phi - beta (the chapter's case); RIGHT: mirrored
    meeting_offsets_s: tuple[float, ...]
    altitudes_m: tuple[float, ...]
    start_time_s: float
    layer_spacing_m: float

    @property
    def n_uavs(self) -> int:
        return len(self.meeting_offsets_s)

    @property
    def covers_continuously(self) -> bool:
        """True if at every time some UAV is within the camera radius of the convoy."""
        p = self.protection
        if p.meeting_period_s is None or p.time_in_view_per_meeting_s is None:
            return True
        return self.longest_gap_s <= 1e-9 * p.meeting_period_s

    @property
    def longest_gap_s(self) -> float:
        """Longest time with no UAV within the camera radius of the convoy (0 = continuous)."""
        p = self.protection
        if p.meeting_period_s is None or p.time_in_view_per_meeting_s is None:
            return 0.0
        meetings = np.sort(np.mod(np.asarray(self.meeting_offsets_s), p.meeting_period_s))
        spans = np.diff(np.append(meetings, meetings[0] + p.meeting_period_s))
        return float(max(0.0, float(np.max(spans)) - p.time_in_view_per_meeting_s))

    def reference(
        self,
        t_s: ArrayLike,
        convoy_x_m: ArrayLike = 0.0,
        convoy_y_m: ArrayLike = 0.0,
        convoy_heading_rad: ArrayLike | None = None,
        convoy_speed_m_s: ArrayLike | None = None,
    ) -> ReferenceStates:
        """Reference states at absolute times ``t_s`` for the convoy at (x, y) at those times."""
        scalars = (t_s, convoy_x_m, convoy_y_m, convoy_heading_rad, convoy_speed_m_s)
        if all(v is None or isinstance(v, float | int) for v in scalars):
            return self._reference_at(t_s, convoy_x_m, convoy_y_m,  # type: ignore[arg-type]
                                      convoy_heading_rad, convoy_speed_m_s)  # type: ignore[arg-type]
        p = self.protection
        t = finite_array("t_s", t_s)
        cx = finite_array("convoy_x_m", convoy_x_m)
        cy = finite_array("convoy_y_m", convoy_y_m)
        phi = finite_array(
            "convoy_heading_rad",
            self.convoy_heading_rad if convoy_heading_rad is None else convoy_heading_rad,
        )
        vg = finite_array(
            "convoy_speed_m_s", p.convoy_speed_m_s if convoy_speed_m_s is None else convoy_speed_m_s
        )
        shape = np.broadcast(t, cx, cy, phi, vg).shape
        n = self.n_uavs
        along = np.zeros((n, *shape))
        across = np.zeros((n, *shape))
        rate_along = np.zeros((n, *shape))  # offset rates in the convoy frame (0 on top)
        rate_across = np.zeros((n, *shape))
        if p.meeting_period_s is not None:
            beta, big_r, v = p.beta_rad, p.turn_radius_m, p.speed_m_s
            since_start = np.broadcast_to(t - self.start_time_s, shape)
            for k, offset in enumerate(self.meeting_offsets_s):
                elapsed = since_start - offset
                turn_index = np.floor(elapsed / p.meeting_period_s)
                gamma = (elapsed - turn_index * p.meeting_period_s) * (v / big_r)
                side = np.where(np.mod(turn_index, 2.0) == 0.0, 1.0, -1.0) * float(self.first_turn)
                rel = gamma - beta
                along[k] = big_r * (math.sin(beta) + np.sin(rel) - gamma * math.sin(beta) / beta)
                across[k] = side * big_r * (math.cos(beta) - np.cos(rel))
                rate_along[k] = v * np.cos(rel)
                rate_across[k] = side * v * np.sin(rel)
            rate_along -= p.convoy_speed_m_s
        cos_phi, sin_phi = np.cos(phi), np.sin(phi)
        vx = cos_phi * rate_along - sin_phi * rate_across + vg * cos_phi
        vy = sin_phi * rate_along + cos_phi * rate_across + vg * sin_phi
        return ReferenceStates(
            t_s=np.broadcast_to(t, shape).astype(np.float64),
            x_m=cx + cos_phi * along - sin_phi * across,
            y_m=cy + sin_phi * along + cos_phi * across,
            heading_rad=np.arctan2(vy, vx),
            vx_m_s=vx,
            vy_m_s=vy,
            altitude_m=np.asarray(self.altitudes_m, dtype=np.float64),
        )

    def _reference_at(self, t_s: float, convoy_x_m: float, convoy_y_m: float,
                      convoy_heading_rad: float | None, convoy_speed_m_s: float | None,
                      ) -> ReferenceStates:
        """:meth:`reference` at one time, in scalar arithmetic: the same operations in the same
        order (``math.sin``/``cos`` equal NumPy's float64 ones; ``arctan2`` stays NumPy's), so
        the same result to the bit, without NumPy's per-call cost on 0-d arrays (the station
        samples one time per tick)."""
        p = self.protection
        phi = self.convoy_heading_rad if convoy_heading_rad is None else convoy_heading_rad
        vg = p.convoy_speed_m_s if convoy_speed_m_s is None else convoy_speed_m_s
        for name, value in (("t_s", t_s), ("convoy_x_m", convoy_x_m), ("convoy_y_m", convoy_y_m),
                            ("convoy_heading_rad", phi), ("convoy_speed_m_s", vg)):
            finite(name, value)  # the array path's checks, with its messages
        t, cx, cy, phi, vg = float(t_s), float(convoy_x_m), float(convoy_y_m), float(phi), float(vg)
        n = self.n_uavs
        along, across = [0.0] * n, [0.0] * n
        rate_along, rate_across = [0.0] * n, [0.0] * n
        if p.meeting_period_s is not None:
            beta, big_r, v = p.beta_rad, p.turn_radius_m, p.speed_m_s
            period = p.meeting_period_s
            since_start = t - self.start_time_s
            for k, offset in enumerate(self.meeting_offsets_s):
                elapsed = since_start - offset
                turn_index = float(math.floor(elapsed / period))
                gamma = (elapsed - turn_index * period) * (v / big_r)
                side = (1.0 if turn_index % 2.0 == 0.0 else -1.0) * float(self.first_turn)
                rel = gamma - beta
                along[k] = big_r * (math.sin(beta) + math.sin(rel) - gamma * math.sin(beta) / beta)
                across[k] = side * big_r * (math.cos(beta) - math.cos(rel))
                rate_along[k] = v * math.cos(rel) - p.convoy_speed_m_s
                rate_across[k] = side * v * math.sin(rel)
        cos_phi, sin_phi = math.cos(phi), math.sin(phi)
        vx = np.array([cos_phi * ra - sin_phi * rc + vg * cos_phi
                       for ra, rc in zip(rate_along, rate_across, strict=True)])
        vy = np.array([sin_phi * ra + cos_phi * rc + vg * sin_phi
                       for ra, rc in zip(rate_along, rate_across, strict=True)])
        return ReferenceStates(
            t_s=np.array(t),
            x_m=np.array([cx + cos_phi * a - sin_phi * c for a, c in zip(along, across,
                                                                       strict=True)]),
            y_m=np.array([cy + sin_phi * a + cos_phi * c for a, c in zip(along, across,
                                                                       strict=True)]),
            heading_rad=np.arctan2(vy, vx),
            vx_m_s=vx,
            vy_m_s=vy,
            altitude_m=np.asarray(self.altitudes_m, dtype=np.float64),
        )

    def rephased(self, n_uavs: int, *, keep: Iterable[int] | None = None) -> MovingSchedule:
        """A schedule for ``n_uavs`` UAVs with meeting times evenly spaced.

        UAVs in ``keep`` (default: the first ``min(n_uavs, self.n_uavs)``) become UAVs
        ``0, 1, ...`` and keep their altitude; their meeting offsets move as little as the even
        spacing allows.  New UAVs get the lowest free altitude layers.
        """
        n = team_size("n_uavs", n_uavs)
        kept = list(range(min(n, self.n_uavs))) if keep is None else [int(k) for k in keep]
        if len(set(kept)) != len(kept) or any(not 0 <= k < self.n_uavs for k in kept):
            raise ValueError(f"keep must list distinct UAV indices in 0..{self.n_uavs - 1}.")
        period = self.protection.meeting_period_s
        if period is None:
            offsets: tuple[float, ...] = (0.0,) * n
            slot_of: tuple[int, ...] = tuple(range(len(kept)))
        else:
            offsets, slot_of = rephase_offsets(
                [self.meeting_offsets_s[k] for k in kept], n, period
            )
        free_slots = [j for j in range(n) if j not in slot_of]
        new_altitudes = altitude_layers(
            n - len(kept),
            min(self.altitudes_m),
            self.layer_spacing_m,
            [self.altitudes_m[k] for k in kept],
        )
        return MovingSchedule(
            protection=self.protection,
            convoy_heading_rad=self.convoy_heading_rad,
            first_turn=self.first_turn,
            meeting_offsets_s=tuple(offsets[j] for j in [*slot_of, *free_slots]),
            altitudes_m=tuple(self.altitudes_m[k] for k in kept) + new_altitudes,
            start_time_s=self.start_time_s,
            layer_spacing_m=self.layer_spacing_m,
        )


def moving_schedule(
    camera_radius_m: float,
    turn_radius_m: float,
    speed_m_s: float = 1.0,
    *,
    convoy_speed_m_s: float,
    convoy_heading_rad: float = 0.0,
    n_uavs: int | None = None,
    start_time_s: float = 0.0,
    base_altitude_m: float = 100.0,
    layer_spacing_m: float = 10.0,
    first_turn: Turn = Turn.LEFT,
) -> MovingSchedule:
    """Corollary 2.6's team: ``n_uavs`` (default ``min_uavs``) weaving UAVs whose meetings with
    the convoy are ``meeting_period_s / n_uavs`` apart; UAV ``k`` at ``base + k * spacing``.

    UAV 0 is on top of the convoy at ``start_time_s``.  Fewer UAVs than ``min_uavs`` leave gaps
    (``covers_continuously`` is False).
    """
    protection = moving_protection(
        camera_radius_m, turn_radius_m, speed_m_s, convoy_speed_m_s=convoy_speed_m_s
    )
    n = protection.min_uavs if n_uavs is None else team_size("n_uavs", n_uavs)
    turn = Turn(first_turn)
    if turn is Turn.STRAIGHT:
        raise ValueError("first_turn must be Turn.LEFT or Turn.RIGHT.")
    period = protection.meeting_period_s
    return MovingSchedule(
        protection=protection,
        convoy_heading_rad=finite("convoy_heading_rad", convoy_heading_rad),
        first_turn=turn,
        meeting_offsets_s=(0.0,) * n if period is None else even_offsets(n, period),
        altitudes_m=altitude_layers(n, base_altitude_m, layer_spacing_m),
        start_time_s=finite("start_time_s", start_time_s),
        layer_spacing_m=positive("layer_spacing_m", layer_spacing_m),
    )
