"""A3's screen for the chapter's straight-line UAVs (:func:`gcs.planner.dispatch.decide_dispatch`).

Which considered threats no free UAV can finish inspecting before their deadline, computed
without the full (UAV, threat) distance matrix where one UAV already makes it in time.
(Planes: :func:`gcs.planner.plane_times.inspected_by_s`, the full matrix of their times.)
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


def screen_threats(
    pos: FloatArray, txy: FloatArray, deadline_s: FloatArray, va: float, inspection_s: float
) -> tuple[BoolArray, FloatArray]:
    """A3 for every threat: ``late`` (no UAV finishes inspecting by its deadline) and the
    earliest finish (exact wherever the threat is not certainly in time, else ``NaN``).

    A threat that the UAV nearest the team's centroid can make in time is certainly fine; only
    the others need the exact nearest UAV, computed by brute force over the team.
    """
    m = txy.shape[0]
    late = np.ones(m, dtype=bool)
    earliest = np.full(m, np.inf)
    if pos.shape[0] == 0:
        return late, earliest
    centre = pos.mean(axis=0)
    p0 = pos[int(np.argmin(np.hypot(pos[:, 0] - centre[0], pos[:, 1] - centre[1])))]
    certain = np.hypot(txy[:, 0] - p0[0], txy[:, 1] - p0[1]) / va + inspection_s <= deadline_s
    late[certain] = False
    earliest[certain] = np.nan
    check = np.flatnonzero(~certain)
    if check.size:
        dist = np.hypot(
            pos[None, :, 0] - txy[check, 0, None], pos[None, :, 1] - txy[check, 1, None]
        )
        earliest[check] = np.min(dist, axis=1) / va + inspection_s
        late[check] = earliest[check] > deadline_s[check]
    return late, earliest
