"""Where a fresh static schedule starts for a team of planes: matched to where the planes are.

A plane holds its time slot by airspeed only (:func:`~gcs.station.plane_guidance.slot_speed_m_s`,
a few m/s either side of ``v``), so a slot half a lap away takes a minute or more to reach
(a 754 m lap at R = 120 m).  A copter just flies to its slot; a plane is better served by a
schedule whose phase puts every slot where its plane will join the orbit.  The static
schedule (Corollary 2.3) is periodic in its start time with the orbit's period, and shifting it
moves every reference along its orbit together, so the search is one dimension (the shift,
:data:`PHASE_STEPS` of a period) times the assignments of planes to orbits (every permutation
up to :data:`MAX_PERMUTED` planes, greedy beyond).

For plane ``j`` and orbit ``k`` (a circle of radius ``R`` about the convoy's centre + the
orbit's offset, in its direction): it joins the circle by a turn at its tightest turn and a
tangent (:func:`gcs.planner.plane_times.join_circle`) at ``v``, taking ``t_jk``, at the point
angle ``a_jk``; the reference is then at angle ``entry_k + s_k v (t_jk + shift - offset_k) / R``
(the orbit's own closed form), so the along-track gap ``e`` is known, and the plane closes it
by catching up (``e / (v_max - v)``) or dropping back (``(lap - e) / (v - v_min)``), whichever
is quicker, as the slot law does.  The schedule chosen minimises the latest of ``t_jk`` + that,
over the team (then their sum).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import replace

import numpy as np

from gcs.planner.plane_times import join_circle
from gcs.planner.static import StaticSchedule

PHASE_STEPS = 72  # shifts tried per period
MAX_PERMUTED = 6  # up to this many planes every assignment is tried (720 at 6)


def arrival_times_s(schedule: StaticSchedule, convoy_xy_m: tuple[float, float],
                    positions_m: np.ndarray, headings_rad: np.ndarray, speed_m_s: float,
                    turn_radius_m: float, faster_m_s: float, slower_m_s: float,
                    shifts_s: np.ndarray) -> np.ndarray:
    """``(planes, orbits, shifts)``: when plane ``j`` would be on orbit ``k``'s slot with the
    schedule started ``shift`` earlier than ``schedule.start_time_s`` (seconds from now, the
    schedule starting now)."""
    pos = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
    head = np.asarray(headings_rad, dtype=np.float64).reshape(-1)
    cx, cy = convoy_xy_m
    v = float(speed_m_s)
    out = np.empty((pos.shape[0], schedule.n_uavs, shifts_s.shape[0]))
    for k, (orbit, offset) in enumerate(zip(schedule.orbits, schedule.entry_offsets_s,
                                            strict=True)):
        ox, oy, radius = cx + orbit.center_x_m, cy + orbit.center_y_m, orbit.radius_m
        s = float(orbit.turn)
        _sign, turn, straight, at = join_circle(pos[:, 0], pos[:, 1], head, ox, oy, radius,
                                                s < 0, turn_radius_m)
        inside = ~np.isfinite(turn)  # no tangent path: counted as on the circle where it is
        at = np.where(inside, np.arctan2(pos[:, 1] - oy, pos[:, 0] - ox), at)
        t_join = np.where(inside, 0.0, (turn_radius_m * np.nan_to_num(turn)
                                        + np.nan_to_num(straight)) / v)
        ref = orbit.entry_angle_rad + s * v * (t_join[:, None] + shifts_s[None, :] - offset
                                               ) / radius
        lap = 2.0 * math.pi * radius
        ahead = np.mod(s * (ref - at[:, None]) * radius, lap)  # reference ahead, in [0, lap)
        catch = np.minimum(ahead / max(faster_m_s, 1e-6), (lap - ahead) / max(slower_m_s, 1e-6))
        out[:, k, :] = t_join[:, None] + catch
    return out


def best_assignment(times_s: np.ndarray) -> tuple[int, list[int], float]:
    """``(shift index, orbit of each plane, latest arrival)`` minimising the latest arrival of
    ``times_s`` ``(planes, orbits, shifts)`` (then the total), planes <= orbits."""
    n_planes, n_orbits, n_shifts = times_s.shape
    best: tuple[float, float, int, list[int]] = (math.inf, math.inf, 0, list(range(n_planes)))
    if n_planes <= MAX_PERMUTED:
        perms = [list(p) for p in itertools.permutations(range(n_orbits), n_planes)]
        rows = np.arange(n_planes)
        for perm in perms:
            t = times_s[rows, perm, :]  # (planes, shifts)
            worst, total = t.max(axis=0), t.sum(axis=0)
            i = int(np.lexsort((total, worst))[0])
            if (worst[i], total[i]) < best[:2]:
                best = (float(worst[i]), float(total[i]), i, perm)
        return best[2], best[3], best[0]
    for i in range(n_shifts):  # greedy: the quickest pair first
        t = times_s[:, :, i]
        orbit_of = [-1] * n_planes
        used: set[int] = set()
        for flat in np.argsort(t, axis=None):
            j, k = divmod(int(flat), n_orbits)
            if orbit_of[j] < 0 and k not in used:
                orbit_of[j] = k
                used.add(k)
        arrivals = [t[j, orbit_of[j]] for j in range(n_planes)]
        if (max(arrivals), sum(arrivals)) < best[:2]:
            best = (float(max(arrivals)), float(sum(arrivals)), i, orbit_of)
    return best[2], best[3], best[0]


def matched_schedule(schedule: StaticSchedule, convoy_xy_m: tuple[float, float],
                     escorts: list[str], positions_m: np.ndarray, headings_rad: np.ndarray,
                     speed_m_s: float, turn_radius_m: float, faster_m_s: float,
                     slower_m_s: float) -> tuple[StaticSchedule, list[str], float]:
    """The schedule shifted (its start time) and the escorts in slot order (``ids[k]`` flies
    orbit ``k``) for the earliest formation; and that predicted latest arrival (s)."""
    if len(escorts) != schedule.n_uavs:
        raise ValueError("matched_schedule needs one escort per orbit of the schedule.")
    shifts = np.linspace(0.0, schedule.period_s, PHASE_STEPS, endpoint=False)
    times = arrival_times_s(schedule, convoy_xy_m, positions_m, headings_rad, speed_m_s,
                            turn_radius_m, faster_m_s, slower_m_s, shifts)
    i, orbit_of, latest = best_assignment(times)
    ids = [""] * schedule.n_uavs
    for j, k in enumerate(orbit_of):
        ids[k] = escorts[j]
    return replace(schedule, start_time_s=schedule.start_time_s - float(shifts[i])), ids, latest
