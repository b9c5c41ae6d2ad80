"""Input checks shared by the geometric planner modules (dubins, entry, static, moving, coverage).

Each check raises ``ValueError`` with one sentence naming the parameter, its value and what is
expected, so that a caller (CLI, API) can show it to an operator unchanged.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def positive(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite and > 0, else raise ``ValueError``."""
    number = float(value)
    if not math.isfinite(number) or number <= 0.0:
        raise ValueError(f"{name} must be a finite number greater than 0, got {value!r}.")
    return number


def finite(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite, else raise ``ValueError``."""
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}.")
    return number


def non_negative(name: str, value: float) -> float:
    """Return ``value`` as a float if it is finite and >= 0, else raise ``ValueError``."""
    number = float(value)
    if not math.isfinite(number) or number < 0.0:
        raise ValueError(f"{name} must be a finite number of at least 0, got {value!r}.")
    return number


def finite_array(name: str, values: ArrayLike) -> NDArray[np.float64]:
    """Return ``values`` as a float64 array if every element is finite, else raise."""
    array = np.asarray(values, dtype=np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must contain only finite numbers.")
    return array


def team_size(name: str, value: int) -> int:
    """Return ``value`` if it is an int >= 1 (bools are refused), else raise ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a whole number of at least 1, got {value!r}.")
    return int(value)


def wrap_angle(angle_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wrap angles to [-pi, pi)."""
    wrapped: NDArray[np.float64] = np.mod(angle_rad + np.pi, 2.0 * np.pi) - np.pi
    return wrapped
