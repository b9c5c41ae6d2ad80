"""Well-formed MAVLink with impossible values, at the driver's edge and the station's clock.

A GLOBAL_POSITION_INT can pass every CRC and length check and still be impossible: latitude and
longitude 0 (what ArduPilot sends before it has a fix), altitudes of thousands of kilometres,
or a ``time_boot_ms`` that jumps by weeks.  Nothing like that may reach the mission: one such
snapshot moves the vehicle thousands of kilometres, and its clock would move the station's
mission clock by weeks, so every *other* UAV would look silent and be declared lost.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

import pytest

from gcs.geo import EnuPoint, GeoPoint, LocalFrame
from gcs.station.clock import VehicleClock
from gcs.vehicles.base import Telemetry, VehicleKind
from gcs.vehicles.mavsdk_telemetry import TelemetryCache

FRAME = LocalFrame(GeoPoint(-35.363261, 149.165230, 584.0))
GOOD = {"time_boot_ms": 60_000, "lat": -353632610, "lon": 1491652300, "alt": 614_000,
        "relative_alt": 30_000, "vx": 100, "vy": 0, "vz": 0, "hdg": 9000}
IMPOSSIBLE = [
    {"lat": 0, "lon": 0, "alt": 0, "relative_alt": 0},  # no fix
    {"alt": 2**31 - 1, "relative_alt": 2**31 - 1},  # 2,147 km up
    {"alt": -(2**31), "relative_alt": -(2**31)},
    {"lat": 900_000_000, "lon": -1_800_000_000},  # a pole, the other side of the world
    {"time_boot_ms": 2**32 - 1},  # the clock jumps by 49 days
    {"time_boot_ms": 0},  # and back to boot
]


def _cache() -> TelemetryCache:
    loop = asyncio.new_event_loop()
    return TelemetryCache(loop, "uav-2", VehicleKind.COPTER, FRAME, lambda m: f"MODE{m}", 2)


def _snapshot_after(cache: TelemetryCache, fields: dict[str, Any]) -> Telemetry | None:
    cache._on_position({**GOOD, **fields})
    try:
        return cache._snapshot()
    except ValueError:
        return None  # refused (the way an out-of-range latitude is refused today)


def _possible(tel: Telemetry, last_good: Telemetry) -> bool:
    p = tel.position
    jump_m = p.distance_xy_m(last_good.position)
    return (all(math.isfinite(v) for v in (p.x_m, p.y_m, p.z_m, tel.time_s))
            and jump_m < 1_000.0 and abs(p.z_m - last_good.position.z_m) < 1_000.0
            and abs(tel.time_s - last_good.time_s) < 60.0)


def test_a_good_position_converts() -> None:
    cache = _cache()
    tel = _snapshot_after(cache, {})
    assert tel is not None and tel.position.distance_xy_m(EnuPoint(0.0, 0.0)) < 1.0
    assert tel.position.z_m == pytest.approx(30.0, abs=0.5)


@pytest.mark.parametrize("fields", IMPOSSIBLE, ids=[str(sorted(f)) for f in IMPOSSIBLE])
def test_an_impossible_position_message_never_becomes_a_snapshot(fields: dict[str, Any]) -> None:
    cache = _cache()
    good = _snapshot_after(cache, {})
    assert good is not None
    tel = _snapshot_after(cache, fields)
    assert tel is None or _possible(tel, good), tel


def test_one_vehicles_clock_jump_does_not_move_the_mission_clock() -> None:
    clock = VehicleClock(0.1, 1.0)

    def tel(vid: str, t: float) -> Telemetry:
        return Telemetry(vehicle_id=vid, kind=VehicleKind.COPTER, time_s=t,
                         position=EnuPoint(0, 0, 10), velocity_enu_m_s=(0, 0, 0),
                         heading_rad=0.0, armed=True, in_air=True, mode="GUIDED", link_ok=True)

    for t in (10.0, 10.1, 10.2):
        clock.observe(tel("uav-1", t))
        clock.observe(tel("uav-2", t))
    clock.observe(tel("uav-2", 4_294_967.295))  # one corrupt time_boot_ms
    assert clock.now_s() < 10.2 + 5.0
