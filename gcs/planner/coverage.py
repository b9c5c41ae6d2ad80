"""Coverage evaluation: how much of the time some UAV keeps the convoy centroid in view.

Given sampled UAV positions ``uav_x_m``/``uav_y_m`` of shape ``(n_uavs, n_samples)`` and the
convoy centroid ``convoy_x_m``/``convoy_y_m`` of shape ``(n_samples,)`` at increasing times
``t_s``, a sample is *covered* when some UAV is within ``camera_radius_m`` of the centroid (a
relative tolerance of ``1e-9`` absorbs rounding at hand-overs).

* ``fraction_covered``: covered samples / samples.
* ``longest_gap_s``: the longest run of uncovered samples, measured from its first sample to the
  next covered sample (to the last sample if the run reaches the end) - so a gap seen in one
  sample counts one sample interval.  The estimate is within one sample interval of the truth.

Public API: :func:`evaluate_coverage` and :func:`schedule_coverage` (samples a
:class:`gcs.planner.reference.ProtectionSchedule` over a given convoy track first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gcs.planner.geometry_inputs import finite_array, positive
from gcs.planner.reference import ProtectionSchedule

FloatArray = NDArray[np.float64]
COVERAGE_REL_TOL = 1e-9


@dataclass(frozen=True)
class CoverageReport:
    """Result of :func:`evaluate_coverage`."""

    fraction_covered: float
    longest_gap_s: float
    covered: NDArray[np.bool_]  # per sample
    n_samples: int


def evaluate_coverage(
    t_s: ArrayLike,
    uav_x_m: ArrayLike,
    uav_y_m: ArrayLike,
    convoy_x_m: ArrayLike,
    convoy_y_m: ArrayLike,
    *,
    camera_radius_m: float,
    rel_tol: float = COVERAGE_REL_TOL,
) -> CoverageReport:
    """Fraction of sampled times the centroid is within ``camera_radius_m`` of some UAV, and
    the longest uncovered gap in seconds (see the module docstring)."""
    r = positive("camera_radius_m", camera_radius_m)
    t = finite_array("t_s", t_s)
    if t.ndim != 1 or t.size == 0:
        raise ValueError("t_s must be a non-empty one-dimensional array of sample times.")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("t_s must be strictly increasing.")
    ux = np.atleast_2d(finite_array("uav_x_m", uav_x_m))
    uy = np.atleast_2d(finite_array("uav_y_m", uav_y_m))
    cx = np.broadcast_to(finite_array("convoy_x_m", convoy_x_m), t.shape)
    cy = np.broadcast_to(finite_array("convoy_y_m", convoy_y_m), t.shape)
    if ux.shape != uy.shape or ux.shape[-1] != t.size:
        raise ValueError(
            f"uav_x_m and uav_y_m must both have shape (n_uavs, {t.size}); "
            f"got {ux.shape} and {uy.shape}."
        )
    distance = np.hypot(ux - cx, uy - cy)
    covered = np.any(distance <= r * (1.0 + rel_tol), axis=0)
    return CoverageReport(
        fraction_covered=float(np.mean(covered)),
        longest_gap_s=_longest_gap(t, covered),
        covered=covered,
        n_samples=int(t.size),
    )


def _longest_gap(t: FloatArray, covered: NDArray[np.bool_]) -> float:
    uncovered = ~covered
    if not np.any(uncovered):
        return 0.0
    padded = np.concatenate(([False], uncovered, [False])).astype(np.int8)
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)  # first uncovered sample of each run
    stops = np.flatnonzero(edges == -1)  # first covered sample after it (may be t.size)
    ends = t[np.minimum(stops, t.size - 1)]
    return float(np.max(ends - t[starts]))


def schedule_coverage(
    schedule: ProtectionSchedule,
    t_s: ArrayLike,
    convoy_x_m: ArrayLike,
    convoy_y_m: ArrayLike,
    *,
    camera_radius_m: float,
) -> CoverageReport:
    """Sample ``schedule.reference`` over the convoy track and evaluate its coverage."""
    t = finite_array("t_s", t_s)
    refs = schedule.reference(t, convoy_x_m, convoy_y_m)
    return evaluate_coverage(
        t, refs.x_m, refs.y_m, convoy_x_m, convoy_y_m, camera_radius_m=camera_radius_m
    )
