"""A vehicle's local frame: metres east/north of its EKF origin (its boot home), altitude up.

Equirectangular with the WGS84 radii of curvature at the origin: within a few kilometres it agrees
with a true ENU tangent plane to centimetres, and it costs a few multiplications per message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

_A_M = 6378137.0
_E2 = 6.69437999014e-3


@dataclass(frozen=True)
class LocalOrigin:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL

    @property
    def _radii_m(self) -> tuple[float, float]:
        s = math.sin(math.radians(self.lat_deg))
        w = math.sqrt(1.0 - _E2 * s * s)
        r_north = _A_M * (1.0 - _E2) / (w * w * w)
        r_east = _A_M / w * math.cos(math.radians(self.lat_deg))
        return r_north, r_east

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """(east_m, north_m) of a geodetic point."""
        r_north, r_east = self._radii_m
        dlon = (lon_deg - self.lon_deg + 180.0) % 360.0 - 180.0
        return math.radians(dlon) * r_east, math.radians(lat_deg - self.lat_deg) * r_north

    def to_geo(self, east_m: float, north_m: float) -> tuple[float, float]:
        """(lat_deg, lon_deg) of a local point."""
        r_north, r_east = self._radii_m
        return (
            self.lat_deg + math.degrees(north_m / r_north),
            self.lon_deg + math.degrees(east_m / r_east),
        )
