"""What a simulated fleet is: vehicle specs, home location, and the addresses each instance uses.

Shared by the built-in simulator and the real ArduPilot SITL launcher so that both print the
same addresses (ArduPilot SITL's conventions: instance ``I`` has system id ``I + 1`` and listens
on TCP ``5760 + 10 * I``).  Each instance also has its own UDP port ``14550 + 10 * I`` (one socket
per vehicle).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

TCP_BASE_PORT = 5760
UDP_BASE_PORT = 14550
PORT_STRIDE = 10
MAX_INSTANCES = 254
HOME_SPACING_M = 5.0  # homes of several vehicles are offset so they do not start on each other


class VehicleType(StrEnum):
    COPTER = "copter"
    PLANE = "plane"
    ROVER = "rover"


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL
    heading_deg: float  # compass, clockwise from north (ArduPilot's --home convention)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -90.0 <= self.lat_deg <= 90.0):
            raise ValueError(f"home latitude {self.lat_deg} is not in [-90, 90] degrees")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise ValueError(f"home longitude {self.lon_deg} is not in [-180, 180] degrees")
        if not math.isfinite(self.alt_m) or not math.isfinite(self.heading_deg):
            raise ValueError("home altitude and heading must be finite numbers")

    def as_arg(self) -> str:
        """The ``LAT,LON,ALT,HEADING`` form ArduPilot SITL's ``--home`` takes."""
        return f"{self.lat_deg:.7f},{self.lon_deg:.7f},{self.alt_m:g},{self.heading_deg:g}"

    def offset(self, east_m: float, north_m: float) -> Home:
        """This home moved by a small local offset (flat-earth; offsets are metres)."""
        r_earth_m = 6378137.0
        dlat = math.degrees(north_m / r_earth_m)
        dlon = math.degrees(east_m / (r_earth_m * math.cos(math.radians(self.lat_deg))))
        return Home(self.lat_deg + dlat, self.lon_deg + dlon, self.alt_m, self.heading_deg)


DEFAULT_HOME = Home(-35.363261, 149.165230, 584.0, 353.0)  # ArduPilot SITL's CMAC default


@dataclass(frozen=True)
class VehicleSpec:
    type: VehicleType
    instance: int  # 0-based, ArduPilot's -I

    @property
    def sysid(self) -> int:
        return self.instance + 1

    @property
    def tcp_port(self) -> int:
        return TCP_BASE_PORT + PORT_STRIDE * self.instance

    @property
    def udp_port(self) -> int:
        return UDP_BASE_PORT + PORT_STRIDE * self.instance

    def home(self, base: Home) -> Home:
        """Instance I starts HOME_SPACING_M * I east of the fleet's home."""
        return base if self.instance == 0 else base.offset(HOME_SPACING_M * self.instance, 0.0)


def parse_vehicles(text: str) -> list[VehicleSpec]:
    """Parse ``copter:3,rover:1`` into specs numbered 0..n-1 in the order given."""
    specs: list[VehicleSpec] = []
    if not text.strip():
        raise ValueError("no vehicles given: use a list like copter:3,rover:1")
    for part in text.split(","):
        name, _, count_text = part.strip().partition(":")
        try:
            vtype = VehicleType(name.strip().lower())
        except ValueError:
            kinds = ", ".join(t.value for t in VehicleType)
            raise ValueError(f"unknown vehicle type {name!r}: use one of {kinds}") from None
        count_text = count_text.strip() or "1"
        if not count_text.isdigit() or int(count_text) < 1:
            raise ValueError(
                f"vehicle count {count_text!r} for {vtype.value} is not a whole number >= 1"
            )
        for _ in range(int(count_text)):
            specs.append(VehicleSpec(vtype, len(specs)))
    if len(specs) > MAX_INSTANCES:
        raise ValueError(
            f"{len(specs)} vehicles asked for; at most {MAX_INSTANCES} fit in MAVLink system ids"
        )
    return specs


def parse_home(text: str) -> Home:
    """Parse ``LAT,LON,ALT,HEADING`` (degrees, metres AMSL, compass degrees)."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 4:
        raise ValueError(f"home {text!r} is not LAT,LON,ALT,HEADING")
    try:
        lat, lon, alt, hdg = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"home {text!r} has a part that is not a number") from None
    return Home(lat, lon, alt, hdg)
