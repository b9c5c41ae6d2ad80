"""WGS84 <-> the mission's local east-north-up frame (metres), used only at the edges.

The station, the planner and the guidance work in :class:`EnuPoint` (metres east / north / up of
the mission origin).  Vehicles, the API and scenario files speak :class:`GeoPoint` (WGS84
latitude/longitude in degrees, altitude in metres AMSL).  :class:`LocalFrame` converts between
them once, where data enters or leaves the station.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pymap3d


@dataclass(frozen=True)
class GeoPoint:
    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0  # metres above mean sea level

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -90.0 <= self.lat_deg <= 90.0):
            raise ValueError(f"latitude {self.lat_deg} is not in [-90, 90] degrees")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"longitude {self.lon_deg} is not in [-180, 180] degrees")
        if not math.isfinite(self.alt_m):
            raise ValueError(f"altitude {self.alt_m} is not a finite number of metres")


@dataclass(frozen=True)
class EnuPoint:
    x_m: float  # east
    y_m: float  # north
    z_m: float = 0.0  # up, relative to the origin's altitude

    def distance_xy_m(self, other: EnuPoint) -> float:
        return math.hypot(self.x_m - other.x_m, self.y_m - other.y_m)


@dataclass(frozen=True)
class LocalFrame:
    """The mission origin and the conversions to and from it."""

    origin: GeoPoint

    def to_enu(self, point: GeoPoint) -> EnuPoint:
        e, n, u = pymap3d.geodetic2enu(
            point.lat_deg, point.lon_deg, point.alt_m,
            self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m,
        )
        return EnuPoint(float(e), float(n), float(u))

    def to_geo(self, point: EnuPoint) -> GeoPoint:
        lat, lon, alt = pymap3d.enu2geodetic(
            point.x_m, point.y_m, point.z_m,
            self.origin.lat_deg, self.origin.lon_deg, self.origin.alt_m,
        )
        return GeoPoint(float(lat), float(lon), float(alt))


def compass_deg_to_heading_rad(compass_deg: float) -> float:
    """Compass heading (degrees clockwise from north) -> radians counter-clockwise from east."""
    return math.remainder(math.radians(90.0 - compass_deg), math.tau)


def heading_rad_to_compass_deg(heading_rad: float) -> float:
    """Radians counter-clockwise from east -> compass degrees clockwise from north in [0, 360)."""
    return (90.0 - math.degrees(heading_rad)) % 360.0
