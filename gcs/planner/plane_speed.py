"""Distance a plane loses speeding up from its cruise speed to ``Va`` when it is dispatched.

The planner's plane times (:mod:`gcs.planner.plane_times`) are flown at ``Va`` from the start;
a dispatched escort is at about ``v`` and its airspeed follows the new demand as ArduPlane's
TECS does (measured on real ArduPlane SITL, and so the built-in plane,
``sitl.physics_model.PlaneParams``): a first-order lag of time constant ``tau``, its rate
limited to ``a``.  With the error ``e = Va - v(t)``: ``de/dt = -min(a, e / tau)``, so the
rate limit holds while ``e > a tau``, then the lag closes the rest.  The distance lost against
flying at ``Va`` throughout is the integral of ``e``:

    e0 > a tau:  (e0^2 - (a tau)^2) / (2 a) + a tau^2
    e0 <= a tau: e0 tau

(about 14.6 m, 0.66 s at 22 m/s, from 18 m/s with a = 0.7 m/s^2 and tau = 3 s).
"""

from __future__ import annotations

import math


def speed_up_lost_m(from_m_s: float, to_m_s: float, accel_m_s2: float, tau_s: float) -> float:
    """Distance (m) lost to the airspeed ramp from ``from_m_s`` up to ``to_m_s``; 0 when it
    is already that fast."""
    for name, value in (("from_m_s", from_m_s), ("to_m_s", to_m_s)):
        if not (math.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} must be a finite speed >= 0, not {value}.")
    for name, value in (("accel_m_s2", accel_m_s2), ("tau_s", tau_s)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be positive and finite, not {value}.")
    e0 = to_m_s - from_m_s
    if e0 <= 0.0:
        return 0.0
    e_lag = accel_m_s2 * tau_s  # below this error the lag, not the rate limit, sets the rate
    if e0 <= e_lag:
        return e0 * tau_s
    return (e0 * e0 - e_lag * e_lag) / (2.0 * accel_m_s2) + e_lag * tau_s
