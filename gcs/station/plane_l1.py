"""What ArduPlane's L1 loiter flies when it is asked for a circle, and what to ask for a circle.

ArduPlane's loiter (AP_L1_Control::update_loiter) scales the commanded radius by EAS2TAS^2
(``r0 = s r_cmd``: 7 % at 684 m above sea level) and, on the circle, asks for the centripetal
acceleration ``v^2 / r`` plus the PD term ``Kx (r - r0)``, ``Kx = (2 pi / NAVL1_PERIOD)^2``.
The airframe achieves a fraction ``eta`` of the demand (:data:`L1_ACCEL_FRACTION`, fitted to
real ArduPlane SITL at 16-28 m/s and radii 30-250 m by ``bench.bench_plane_sim``; the built-in
simulator's plane is fitted to the same numbers), so the circle it settles on solves

    r = r0 + c v^2 / r,   c = (1 / eta - 1) / Kx,

``r = (r0 + sqrt(r0^2 + 4 c v^2)) / 2`` (:func:`flown_radius_m`), and the radius to command
for a circle flown at ``r`` is ``r_cmd = (r - c v^2 / r) / s`` (:func:`command_radius_m`),
which exists for ``r > sqrt(c) v`` (:func:`min_flown_radius_m`: 33 m at 22 m/s, the smallest
circle real ArduPlane SITL flew at that speed).  At the escorts' speed and radius the
station's :class:`~gcs.station.plane_guidance.RadiusTrim` learns the same offset by
measurement; a dispatched plane's inspection circle lasts a few seconds, too short to learn
it, so it is commanded by this closed form.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from gcs.vehicles.base import FlightLimits

L1_ACCEL_FRACTION = 0.72  # eta: the share of the L1 loiter's acceleration demand achieved


def _positive(name: str, value: float) -> float:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be positive and finite, not {value}.")
    return float(value)


def eas2tas_squared(amsl_m: float) -> float:
    """(true / equivalent airspeed)^2 = sea-level density / density (ISA troposphere)."""
    if not math.isfinite(amsl_m):
        raise ValueError(f"amsl_m must be finite, not {amsl_m}.")
    ratio = max(1.0 - 0.0065 * amsl_m / 288.15, 0.1)
    return float(ratio ** -4.2559)


def _c_s2(l1_period_s: float) -> float:
    kx = (2.0 * math.pi / _positive("l1_period_s", l1_period_s)) ** 2
    return (1.0 / L1_ACCEL_FRACTION - 1.0) / kx


def flown_radius_m(command_m: float, speed_m_s: float, amsl_m: float,
                   l1_period_s: float) -> float:
    """The circle ArduPlane settles on when asked to loiter at ``command_m``."""
    r0 = eas2tas_squared(amsl_m) * _positive("command_m", command_m)
    cv2 = _c_s2(l1_period_s) * _positive("speed_m_s", speed_m_s) ** 2
    return 0.5 * (r0 + math.sqrt(r0 * r0 + 4.0 * cv2))


def min_flown_radius_m(speed_m_s: float, l1_period_s: float) -> float:
    """The limit of :func:`flown_radius_m` as the commanded radius goes to 0."""
    return math.sqrt(_c_s2(l1_period_s)) * _positive("speed_m_s", speed_m_s)


def command_radius_m(flown_m: float, speed_m_s: float, amsl_m: float,
                     l1_period_s: float) -> float | None:
    """The radius to command so that ArduPlane flies ``flown_m`` (the inverse of
    :func:`flown_radius_m`); None when no commanded radius flies a circle that small."""
    flown = _positive("flown_m", flown_m)
    cv2 = _c_s2(l1_period_s) * _positive("speed_m_s", speed_m_s) ** 2
    r0 = flown - cv2 / flown
    if r0 <= 0.0:
        return None
    return r0 / eas2tas_squared(amsl_m)


def capture_turn_radius_m(limits: FlightLimits, speed_m_s: float) -> float:
    """The tightest turn a plane flies when sent somewhere (a dispatch, a return): the larger
    of ``R_min`` at its bank limit and, with an L1 controller, the turn of L1's largest demand
    ``4 pi zeta v / T`` (:meth:`FlightLimits.l1_turn_radius_m`) of which the airframe achieves
    :data:`L1_ACCEL_FRACTION`: ``v T / (4 pi zeta eta)``, 48.6 m at 22 m/s (real ArduPlane SITL
    flew its turns back from an inspection at 49.8 m, figure12-plane)."""
    l1 = limits.l1_turn_radius_m(speed_m_s) / L1_ACCEL_FRACTION
    return max(limits.min_turn_radius_m(speed_m_s), l1)

