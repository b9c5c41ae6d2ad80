"""The drifting-orbit comparison against closed forms: Theorem 2.2 at V = 0, and the smallest
relative circle (1 + V)^2 R (ground curvature (1 + V)^2 / rho where the UAV heads upwind)."""

import math

import numpy as np
import pytest

from gcs.evaluation.maneuvers import drifting_orbit, min_drift_radius, share_in_view
from gcs.planner.static import min_uavs_static


@pytest.mark.parametrize("ratio", [0.3, 0.5, 0.667, 0.8])
def test_stopped_convoy_reduces_to_theorem_2_2(ratio: float) -> None:
    best = drifting_orbit(ratio, 0.0, radii=3)
    assert best.share_in_view == pytest.approx(math.asin(ratio) / math.pi, rel=1e-7)
    assert best.radius_ratio == pytest.approx(1.0, rel=1e-3)
    assert best.center_offset_ratio == pytest.approx(math.sqrt(1 - ratio**2), rel=1e-4)
    assert best.min_uavs == min_uavs_static(ratio, 1.0)


@pytest.mark.parametrize("v", [0.0, 0.1, 0.3, 0.6, 0.9])
def test_smallest_relative_circle_is_one_plus_v_squared(v: float) -> None:
    assert min_drift_radius(v) == pytest.approx((1.0 + v) ** 2, rel=2e-3)


def test_share_in_view_against_a_dense_grid() -> None:
    rho, delta, psi, r, v = 2.0, 1.7, 0.8, 0.5, 0.4
    alpha = np.linspace(0.0, 2 * math.pi, 400001)[:-1]
    e_dot_u = -np.sin(alpha)
    dt = 1.0 / (-v * e_dot_u + np.sqrt(1.0 - v**2 * (1.0 - e_dot_u**2)))
    inside = np.hypot(delta * math.cos(psi) + rho * np.cos(alpha),
                      delta * math.sin(psi) + rho * np.sin(alpha)) <= r
    brute = float((dt * inside).sum() / dt.sum())
    assert share_in_view(r, v, rho, delta, psi) == pytest.approx(brute, abs=2e-5)
    assert share_in_view(0.5, v, 0.2, 0.1, 0.0) == 1.0  # a circle inside the camera disk
