"""Other protection maneuvers in the chapter's model, to compare with Corollaries 2.3 and 2.6.

The chapter's model: every UAV flies at constant speed ``v`` with turn radius at least ``R``;
the convoy moves at ``V_G`` in a fixed direction; a UAV protects when it is within ``r`` of the
convoy.  Units here: ``R = 1``, ``v = 1`` (so ``V = V_G / v`` and ``rho = r / R``).

**Drifting orbit** (:func:`drifting_orbit`): each UAV flies a circle of radius ``rho`` *in the
convoy's frame* (a static protection orbit carried along with the convoy), evenly spaced in
time like Corollary 2.3's team.  In that frame the UAV's relative velocity along the circle's
tangent ``u`` is ``s(u) u`` with ``|s u + V e| = 1`` (constant airspeed), so
``s = -V (e . u) + sqrt(1 - V^2 (1 - (e . u)^2))``.  Its ground track must turn no tighter than
``R``: the ground heading's rate is ``h(alpha) s / rho`` per unit time with ``h`` independent of
``rho``, so the smallest feasible circle is ``rho_min(V) = max_alpha h(alpha) s(alpha)``
(``= 1`` at ``V = 0``: Definition 2.2's orbit).  For ``rho >= rho_min`` the best placement of
the circle's centre (distance ``delta``, bearing ``psi`` from the convoy) maximises the share of
the revolution's *time* spent within ``r``; the team then needs ``ceil(1 / share)`` UAVs.  A
circle with ``rho <= r`` around the convoy itself keeps one UAV in view all the time.

At ``V = 0`` this reduces to Theorem 2.2 / Corollary 2.3 exactly (checked in the tests).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad
from scipy.optimize import minimize

from gcs.planner.static import robust_ceil

_ALPHA = np.linspace(0.0, 2.0 * math.pi, 2881)[:-1]


def _relative_speed(speed_ratio: float) -> np.ndarray:
    e_dot_u = -np.sin(_ALPHA)  # convoy direction e = +x, tangent u = (-sin a, cos a) (CCW)
    return -speed_ratio * e_dot_u + np.sqrt(1.0 - speed_ratio**2 * (1.0 - e_dot_u**2))


def min_drift_radius(speed_ratio: float) -> float:
    """``rho_min(V)`` in units of R: the smallest relative circle the ground track can fly."""
    if not 0.0 <= speed_ratio < 1.0:
        raise ValueError("speed_ratio V_G / v must be in [0, 1).")
    s = _relative_speed(speed_ratio)
    gx = s * -np.sin(_ALPHA) + speed_ratio
    gy = s * np.cos(_ALPHA)
    heading = np.unwrap(np.arctan2(gy, gx))
    dh = np.gradient(heading, _ALPHA)
    return float(np.max(np.abs(dh) * s))


@dataclass(frozen=True)
class DriftingOrbit:
    speed_ratio: float
    radius_ratio: float  # rho / R of the best circle found
    center_offset_ratio: float  # delta / R
    share_in_view: float  # time within r / time of a revolution (per UAV)
    min_uavs: int


def _inv_speed(alpha: float, speed_ratio: float) -> float:
    e_dot_u = -math.sin(alpha)
    return 1.0 / (-speed_ratio * e_dot_u + math.sqrt(1.0 - speed_ratio**2 * (1.0 - e_dot_u**2)))


def share_in_view(camera_ratio: float, speed_ratio: float, rho: float, delta: float,
                  psi: float) -> float:
    """Time share within r of the convoy on the relative circle (centre at distance ``delta``,
    bearing ``psi``): the arc where ``|c + rho e(alpha)| <= r`` is centred on ``psi + pi``."""
    r = camera_ratio
    if delta + rho <= r:
        return 1.0
    if delta <= 1e-12 or abs(delta - rho) >= r:
        return 0.0
    cos_w = (delta * delta + rho * rho - r * r) / (2.0 * rho * delta)
    w = math.acos(max(-1.0, min(1.0, cos_w)))
    inside = quad(_inv_speed, psi + math.pi - w, psi + math.pi + w, args=(speed_ratio,),
                  limit=200, epsabs=1e-13, epsrel=1e-12)[0]
    total = quad(_inv_speed, 0.0, 2.0 * math.pi, args=(speed_ratio,), limit=200,
                 epsabs=1e-13, epsrel=1e-12)[0]
    return float(inside / total)


def drifting_orbit(camera_ratio: float, speed_ratio: float, *, radii: int = 12) -> DriftingOrbit:
    """The best drifting orbit over radii ``rho_min .. 3 rho_min`` (centre placement optimised)."""
    if not camera_ratio > 0.0:
        raise ValueError("camera_ratio r / R must be positive.")
    rho_min = min_drift_radius(speed_ratio)
    r = camera_ratio
    if rho_min <= r:
        return DriftingOrbit(speed_ratio, rho_min, 0.0, 1.0, 1)
    best = DriftingOrbit(speed_ratio, rho_min, 0.0, 0.0, 0)
    for rho in rho_min * np.geomspace(1.0, 3.0, radii):
        rho = float(rho)

        def neg(x: np.ndarray, rho: float = rho) -> float:
            return -share_in_view(r, speed_ratio, rho, float(x[0]), float(x[1]))

        starts = [(d, p) for d in np.linspace(abs(rho - r) + 1e-6, rho + r - 1e-6, 7)
                  for p in np.linspace(0.0, 2.0 * math.pi, 8, endpoint=False)]
        x0 = min(starts, key=lambda x: neg(np.array(x)))
        res = minimize(neg, np.array(x0), method="Nelder-Mead",
                       options={"xatol": 1e-10, "fatol": 1e-13, "maxiter": 4000})
        share = -float(res.fun)
        if share > best.share_in_view:
            best = DriftingOrbit(speed_ratio, rho, float(res.x[0]), share, 0)
    return DriftingOrbit(best.speed_ratio, best.radius_ratio, best.center_offset_ratio,
                         best.share_in_view, robust_ceil(1.0 / best.share_in_view))
