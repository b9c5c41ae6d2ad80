"""Dubins kinematics (eq. 1): closed-form propagation against numerical integration."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.planner.dubins import (
    Turn,
    dubins_rates,
    propagate,
    propagate_path,
    sample_path,
    turn_center,
)


def _rk4(x, y, th, sign, duration, v, radius, steps=2000):
    """Integrate eq. 1 with classical RK4 (an oracle independent of the closed form)."""
    state = np.stack([x, y, th]).astype(float)
    h = duration / steps

    def rhs(s):
        return np.stack([v * np.cos(s[2]), v * np.sin(s[2]), sign * v / radius + 0 * s[2]])

    for _ in range(steps):
        k1 = rhs(state)
        k2 = rhs(state + 0.5 * h * k1)
        k3 = rhs(state + 0.5 * h * k2)
        k4 = rhs(state + h * k3)
        state = state + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return state


@pytest.mark.parametrize("speed", [1.0, 17.5])
def test_propagate_matches_integration_of_eq1(speed: float) -> None:
    rng = np.random.default_rng(1)
    n = 50
    x, y = rng.uniform(-100, 100, n), rng.uniform(-100, 100, n)
    th = rng.uniform(-np.pi, np.pi, n)
    sign = rng.choice([-1.0, 0.0, 1.0], n)
    radius = 40.0
    duration = rng.uniform(0, 3 * 2 * np.pi * radius / speed, n)
    got = propagate(x, y, th, sign, duration, speed_m_s=speed, turn_radius_m=radius)
    want = _rk4(x, y, th, sign, duration, speed, radius)
    np.testing.assert_allclose(got.x_m, want[0], atol=1e-6)
    np.testing.assert_allclose(got.y_m, want[1], atol=1e-6)
    np.testing.assert_allclose(got.heading_rad, want[2], atol=1e-9)


def test_turns_stay_on_their_turn_circle_and_rates_match() -> None:
    rng = np.random.default_rng(2)
    x, y, th = rng.uniform(-5, 5, 30), rng.uniform(-5, 5, 30), rng.uniform(-4, 4, 30)
    for turn in (Turn.LEFT, Turn.RIGHT):
        cx, cy = turn_center(x, y, th, turn, turn_radius_m=3.0)
        t = rng.uniform(0, 20, 30)
        s = propagate(x, y, th, turn, t, speed_m_s=2.0, turn_radius_m=3.0)
        np.testing.assert_allclose(np.hypot(s.x_m - cx, s.y_m - cy), 3.0, rtol=1e-12)
        np.testing.assert_allclose(s.heading_rad - th, turn * 2.0 * t / 3.0, atol=1e-12)
        dx, dy, dth = dubins_rates(th, turn, speed_m_s=2.0, turn_radius_m=3.0)
        np.testing.assert_allclose(np.hypot(dx, dy), 2.0)
        np.testing.assert_allclose(dth, turn * 2.0 / 3.0)
    # LEFT turns counter-clockwise: the centre is to the left of the heading
    cx, cy = turn_center(0.0, 0.0, 0.0, Turn.LEFT, turn_radius_m=1.0)
    assert (float(cx), float(cy)) == (0.0, 1.0)


def test_path_and_samples_are_consistent() -> None:
    segments = [(Turn.LEFT, 2.0), (Turn.STRAIGHT, 1.5), (Turn.RIGHT, 3.0)]
    end = propagate_path(1.0, 2.0, 0.3, segments, speed_m_s=4.0, turn_radius_m=5.0)
    kw = {"speed_m_s": 4.0, "turn_radius_m": 5.0}
    step = propagate(1.0, 2.0, 0.3, Turn.LEFT, 2.0, **kw)
    step = propagate(step.x_m, step.y_m, step.heading_rad, 0, 1.5, **kw)
    step = propagate(step.x_m, step.y_m, step.heading_rad, -1, 3.0, **kw)
    np.testing.assert_allclose([end.x_m, end.y_m, end.heading_rad],
                               [step.x_m, step.y_m, step.heading_rad])
    t = np.linspace(0.0, 6.5, 6501)
    samples = sample_path(1.0, 2.0, 0.3, segments, t, speed_m_s=4.0, turn_radius_m=5.0)
    np.testing.assert_allclose(samples.x_m[-1], end.x_m, atol=1e-12)
    # continuous path at unit speed 4 m/s: consecutive samples 1 ms apart are <= 4 mm apart
    gaps = np.hypot(np.diff(samples.x_m), np.diff(samples.y_m))
    assert gaps.max() <= 4.0 * 1e-3 + 1e-12


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"turn": 1, "duration_s": -1.0}, "negative"),
        ({"turn": 2, "duration_s": 1.0}, "turn must be"),
        ({"turn": 1, "duration_s": float("nan")}, "finite"),
    ],
)
def test_bad_input_raises_value_error(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        propagate(0.0, 0.0, 0.0, speed_m_s=1.0, turn_radius_m=1.0, **kwargs)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="turn_radius_m"):
        propagate(0.0, 0.0, 0.0, 1, 1.0, speed_m_s=1.0, turn_radius_m=0.0)
