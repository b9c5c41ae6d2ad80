"""End to end: one MAVSDK 4.1 instance flies 3 simulated copters and a rover at once.

Each vehicle is discovered on its own ``tcpout://`` connection, reports its position, arms,
takes off (copters), goes to a location, follows offboard position setpoints and flies an
uploaded MissionRaw mission (home placeholder at item 0), all concurrently.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Awaitable, Callable
from typing import Any

import pytest
from mavsdk.asyncio import Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.component_type import ComponentType
from mavsdk.plugins.mission_raw import MissionItem
from mavsdk.plugins.offboard import PositionNedYaw

from sitl.frame import LocalOrigin
from sitl.spec import VehicleType, parse_vehicles
from sitl.vehicle import SimVehicle
from tests.sitl.sim_support import HOME, running_world

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]
SPEEDUP = 5.0


async def _first(gen: AsyncIterator[Any], where: Callable[[Any], bool],
                 timeout_s: float) -> Any:
    async def scan() -> Any:
        async for item in gen:
            if where(item):
                return item
        raise AssertionError("stream ended")
    return await asyncio.wait_for(scan(), timeout_s)


def _near(v: SimVehicle, east_m: float, north_m: float, tol_m: float) -> Callable[[Any], bool]:
    def check(p: Any) -> bool:
        x, y = v.origin.to_local(p.latitude_deg, p.longitude_deg)
        return math.hypot(x - east_m, y - north_m) <= tol_m
    return check


async def _fly(system: Any, v: SimVehicle, log: list[str]) -> None:
    tel, act = TelemetryAsync(system), ActionAsync(system)
    off, mission = OffboardAsync(system), MissionRawAsync(system)
    copter = v.spec.type is VehicleType.COPTER
    for rate in (tel.set_rate_position, tel.set_rate_health, tel.set_rate_gps_info):
        await rate(10.0)
    await _first(tel.subscribe_health(), lambda h: h.is_global_position_ok
                 and h.is_home_position_ok and h.is_armable, 20)
    pos = await _first(tel.subscribe_position(), lambda p: p.latitude_deg != 0.0, 5)
    home = v.spec.home(HOME)
    assert math.isclose(pos.latitude_deg, home.lat_deg, abs_tol=1e-6)
    assert math.isclose(pos.longitude_deg, home.lon_deg, abs_tol=1e-6)
    log.append(f"{v.sysid} position")

    await act.arm()
    assert v.armed
    if copter:
        await act.set_takeoff_altitude(10.0)
        await act.takeoff()
        await _first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 9.0, 20)
    log.append(f"{v.sysid} airborne")

    # goto: 20 m north of home
    target_lat, target_lon = v.origin.to_geo(0.0, 20.0)
    alt_amsl = v.origin.alt_m + (10.0 if copter else 0.0)
    await act.goto_location(target_lat, target_lon, alt_amsl, math.nan)
    await _first(tel.subscribe_position(), _near(v, 0.0, 20.0, 2.5), 30)
    log.append(f"{v.sysid} goto")

    # offboard position setpoints (MAVSDK's Offboard = ArduPilot GUIDED): 15 m east
    await off.set_position_ned(PositionNedYaw(20.0, 15.0, -12.0 if copter else 0.0, 0.0))
    await off.start()
    await _first(tel.subscribe_position(), _near(v, 15.0, 20.0, 2.5), 30)
    if copter:
        assert abs(v.state.alt_m - 12.0) < 1.0
    await off.stop()
    log.append(f"{v.sysid} offboard")

    # a mission: home placeholder, then three waypoints going north
    origin = LocalOrigin(v.origin.lat_deg, v.origin.lon_deg, v.origin.alt_m)
    items = [MissionItem(0, 0, 16, 1, 1, 0, 0, 0, 0, 0, 0, 0.0, 0)]
    for seq, north_m in enumerate((30.0, 40.0, 50.0), start=1):
        lat, lon = origin.to_geo(15.0, north_m)
        items.append(MissionItem(seq, 6, 16, 0, 1, 0, 0, 0, 0, round(lat * 1e7),
                                 round(lon * 1e7), 10.0 if copter else 0.0, 0))
    await mission.upload_mission(items)
    downloaded = await mission.download_mission()
    assert len(downloaded) == 4 and downloaded[0].x != 0  # item 0 came back as home
    await mission.start_mission()
    await _first(mission.subscribe_mission_progress(), lambda p: p.current == p.total == 4, 40)
    await _first(tel.subscribe_position(), _near(v, 15.0, 50.0, 3.0), 10)
    log.append(f"{v.sysid} mission")


async def test_one_mavsdk_flies_three_copters_and_a_rover() -> None:
    specs = parse_vehicles("copter:3,rover:1")
    async with running_world(specs, speedup=SPEEDUP, position_delay_s=2.0) as world:
        config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        async with Mavsdk(config) as drone_kit:
            for v in world.vehicles:
                await drone_kit.add_any_connection(f"tcpout://127.0.0.1:{v.config.tcp_port}")

            async def all_systems() -> list[Any]:
                while True:
                    systems = await drone_kit.get_systems()
                    if len(systems) == len(specs):
                        return systems
                    await asyncio.sleep(0.1)
            systems = await asyncio.wait_for(all_systems(), 15)
            by_id = {await s.get_system_id(): s for s in systems}
            assert sorted(by_id) == [1, 2, 3, 4]
            log: list[str] = []
            flights: list[Awaitable[None]] = [_fly(by_id[v.sysid], v, log)
                                              for v in world.vehicles]
            async with asyncio.TaskGroup() as tg:
                for flight in flights:
                    tg.create_task(flight)  # type: ignore[arg-type]
            for v in world.vehicles:
                assert f"{v.sysid} mission" in log
