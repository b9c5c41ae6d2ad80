"""Dashes fly at Va whatever the age of the telemetry the setpoints are computed from: the fast
path's telemetry is of this very tick, a flown vehicle's is up to a report period old and its
setpoint arrives later still (the cause of fast and flown runs disagreeing on arrival times)."""

from __future__ import annotations

import collections
import dataclasses
import math

import pytest

from gcs.geo import EnuPoint
from gcs.station.guidance import dash_setpoint
from gcs.station.mission import UavRecord
from gcs.vehicles.base import Telemetry, VehicleKind
from gcs.vehicles.simulated import SimulatedVehicle, SimulatedWorld

VA_M_S = 9.0
TICK_S = 0.1


async def _mean_dash_speed(lag_ticks: int) -> float:
    world = SimulatedWorld()
    v = SimulatedVehicle(world, "uav-1", VehicleKind.COPTER, EnuPoint(0.0, 0.0))
    v.state = dataclasses.replace(v.state, alt_m=30.0, on_ground=False)
    v.armed, v.mode = True, "GUIDED"
    uav = UavRecord("uav-1", 30.0)
    target = EnuPoint(2000.0, 300.0)
    past: collections.deque[Telemetry] = collections.deque(maxlen=lag_ticks + 1)
    track: list[tuple[float, float, float]] = []
    for _ in range(300):
        past.append(v.snapshot())
        uav.tel = past[0]  # the report ``lag_ticks`` ticks old
        await v.follow(dash_setpoint(uav, target, VA_M_S, world.time_s))
        world.step(TICK_S)
        track.append((world.time_s, v.state.x_m, v.state.y_m))
    # after the acceleration and the catching up: a copter (as ArduCopter, jerk-limited) falls
    # ~5 m behind the carrot while it speeds up and has closed on it ~12 s after the start
    (t0, x0, y0), (t1, x1, y1) = track[150], track[-1]
    return math.hypot(x1 - x0, y1 - y0) / (t1 - t0)


@pytest.mark.parametrize("lag_ticks", [0, 1, 2])
async def test_a_dash_flies_at_va_whatever_the_telemetry_age(lag_ticks: int) -> None:
    assert await _mean_dash_speed(lag_ticks) == pytest.approx(VA_M_S, rel=0.01)
