"""The MAVSDK driver against the built-in simulator over real sockets (TCP on 127.0.0.1).

Each test starts its own simulated world on ports the OS chooses (``tcp_base_port=0``; the
addresses come from the world's address lines) and connects to it through one MAVSDK hub.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import statistics
import time
from collections.abc import AsyncIterator, Callable

import pytest

from gcs.errors import CommandRejected, LinkLost, VehicleTimeout
from gcs.geo import EnuPoint, GeoPoint, LocalFrame
from gcs.vehicles.base import LoiterSetpoint, PositionVelocitySetpoint, Telemetry, VehicleKind
from gcs.vehicles.fleet import Fleet, open_fleet, parse_address_line

world_module = pytest.importorskip("sitl.world")
spec_module = pytest.importorskip("sitl.spec")

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(120)]

HOME = spec_module.DEFAULT_HOME
FRAME = LocalFrame(GeoPoint(HOME.lat_deg, HOME.lon_deg, HOME.alt_m))


@contextlib.asynccontextmanager
async def sim_world(vehicles: str, *, speedup: float = 1.0, position_delay_s: float = 0.5,
                    udp: bool = False):
    specs = spec_module.parse_vehicles(vehicles)
    async with world_module.World(specs, HOME, speedup=speedup, tcp_base_port=0,
                                  udp_base_port=0 if udp else None,
                                  position_delay_s=position_delay_s) as world:
        yield world


@contextlib.asynccontextmanager
async def sim_fleet(
    vehicles: str, *, speedup: float = 1.0, position_delay_s: float = 0.5,
    timeout_s: float = 20.0, from_address_lines: bool = False,
) -> AsyncIterator[tuple[object, Fleet]]:
    """A world and a fleet connected to it: by discovery, or from the launcher's address lines."""
    async with sim_world(vehicles, speedup=speedup, position_delay_s=position_delay_s) as world:
        announced = [parse_address_line(line) for line in world.address_lines()]
        urls = [a.url for a in announced]
        system_ids = [a.system_id for a in announced] if from_address_lines else None
        async with open_fleet(urls, FRAME, timeout_s=timeout_s, system_ids=system_ids) as fleet:
            yield world, fleet


async def until(vehicle, done: Callable[[Telemetry], bool], timeout_s: float) -> Telemetry:
    async with asyncio.timeout(timeout_s):
        async for snap in vehicle.telemetry():
            if done(snap):
                return snap
    raise AssertionError("telemetry ended")


def cross_z(rel: tuple[float, float], vel: tuple[float, float, float]) -> float:
    return rel[0] * vel[1] - rel[1] * vel[0]


async def test_fleet_discovers_each_vehicle_and_streams_local_telemetry() -> None:
    async with sim_fleet("copter:2,rover:1") as (_world, fleet):
        assert [v.system_id for v in fleet] == [1, 2, 3]
        assert [v.kind for v in fleet] == [VehicleKind.COPTER, VehicleKind.COPTER,
                                           VehicleKind.ROVER]
        assert fleet["rover-3"].kind is VehicleKind.ROVER
        for v in fleet:  # homes are offset 5 m east per instance (sitl.spec)
            first = await until(v, lambda s: True, 3.0)
            assert first.position.distance_xy_m(EnuPoint(5.0 * (v.system_id - 1), 0.0)) < 0.5
            assert first.link_ok and not first.armed
        # The copter streams because we asked: count snapshots over one vehicle-clock second.
        copter = fleet.vehicles[0]
        first = await until(copter, lambda s: True, 3.0)
        last = await until(copter, lambda s: s.time_s >= first.time_s + 2.0, 5.0)
        assert last.time_s > first.time_s
        count = 0
        async with asyncio.timeout(5.0):
            async for snap in copter.telemetry():
                count += 1
                if snap.time_s >= last.time_s + 1.0:
                    break
        assert 7 <= count <= 13  # 10 Hz on the vehicle's clock


async def test_connect_gives_up_with_a_sentence_when_the_vehicle_never_gets_a_position() -> None:
    with pytest.raises(VehicleTimeout, match=r"not ready to arm .*global position"):
        async with sim_fleet("copter:1", position_delay_s=600.0, timeout_s=3.0):
            pass


async def test_a_command_the_vehicle_refuses_is_command_rejected() -> None:
    async with sim_fleet("rover:1,copter:1", from_address_lines=True) as (_world, fleet):
        copter = fleet["copter-2"]
        refused = r"copter-2: taking off to 5 m was refused"
        with pytest.raises(CommandRejected, match=refused) as info:
            await copter.takeoff(5.0)  # not armed: ArduCopter refuses NAV_TAKEOFF
        assert str(info.value).endswith("then try again.")
        assert not copter.latest.in_air
        rover = fleet["rover-1"]
        with pytest.raises(CommandRejected, match=r"rover-1: starting the mission was refused"):
            await rover.start_mission()  # there is no mission: AUTO is refused
        assert rover.latest.mode != "AUTO"


async def test_copter_arms_takes_off_follows_setpoints_and_returns() -> None:
    async with sim_fleet("copter:1", speedup=3.0) as (_world, fleet):
        copter = fleet.vehicles[0]
        await copter.arm()
        await copter.takeoff(10.0)
        assert copter.latest.position.z_m >= 9.4 and copter.latest.in_air
        target = EnuPoint(25.0, 15.0, 12.0)
        async with asyncio.timeout(40):
            while copter.latest.position.distance_xy_m(target) > 1.0 or \
                    abs(copter.latest.position.z_m - target.z_m) > 0.7:
                await copter.follow(PositionVelocitySetpoint(target))
                await asyncio.sleep(0.1 / 3.0)  # 10 Hz on the vehicle's clock
        assert copter.latest.mode == "GUIDED"
        # Velocity feed-forward: fly along y = 15 m eastward at 4 m/s.
        t0 = copter.latest.time_s
        samples = []
        while copter.latest.time_s < t0 + 14.0:
            dt = copter.latest.time_s - t0
            await copter.follow(PositionVelocitySetpoint(
                EnuPoint(25.0 + 4.0 * dt, 15.0, 12.0), (4.0, 0.0, 0.0)))
            samples.append(copter.latest)
            await asyncio.sleep(0.1 / 3.0)
        # after it has caught up with the point (jerk-limited, as ArduCopter: ~7 s from rest)
        late = [s for s in samples if s.time_s > t0 + 10.0]
        assert statistics.median(s.velocity_enu_m_s[0] for s in late) == pytest.approx(4.0,
                                                                                       abs=0.5)
        assert max(abs(s.position.y_m - 15.0) for s in late) < 1.0
        await copter.return_to_launch()
        back = await until(copter, lambda s: s.mode == "RTL", 5.0)
        home_dist = back.position.distance_xy_m(EnuPoint(0, 0))
        later = await until(copter, lambda s: s.time_s > back.time_s + 6.0, 10.0)
        assert later.position.distance_xy_m(EnuPoint(0, 0)) < home_dist - 5.0
        # Following again after RTL takes it back into GUIDED (offboard is restarted).
        await copter.follow(PositionVelocitySetpoint(EnuPoint(0.0, 20.0, 12.0)))
        assert (await until(copter, lambda s: s.mode == "GUIDED", 5.0)).in_air


async def test_plane_takes_off_and_loiters_about_the_commanded_point() -> None:
    async with sim_fleet("plane:1", speedup=10.0) as (_world, fleet):
        plane = fleet.vehicles[0]
        await plane.arm()
        await plane.takeoff(40.0)
        assert plane.latest.mode == "GUIDED" and plane.latest.position.z_m >= 37.0
        center, radius_m = EnuPoint(50.0, 250.0, 60.0), 90.0
        await plane.follow(LoiterSetpoint(center, radius_m, clockwise=False, speed_m_s=18.0))
        # Settle onto the circle, then record one full orbit (2 pi r / v ~ 31 s).
        start = await until(plane, lambda s: abs(s.position.distance_xy_m(center) - radius_m)
                            < 5.0, 12.0)
        settled = await until(plane, lambda s: s.time_s > start.time_s + 15.0, 6.0)
        track = []
        async with asyncio.timeout(8.0):
            async for snap in plane.telemetry():
                track.append(snap)
                if snap.time_s > settled.time_s + 2 * math.pi * radius_m / 18.0:
                    break
        distances = [s.position.distance_xy_m(center) for s in track]
        # ArduPlane flies a loiter wider than commanded (EAS2TAS^2 at 644 m above sea level and
        # its L1 controller; the built-in plane models both): the station trims the command
        # (gcs.station.plane_guidance.RadiusTrim); here the raw command is flown as ArduPlane does
        assert radius_m <= statistics.median(distances) <= 1.2 * radius_m
        turning = [cross_z((s.position.x_m - center.x_m, s.position.y_m - center.y_m),
                           s.velocity_enu_m_s) for s in track]
        assert sum(1 for c in turning if c > 0) >= 0.95 * len(turning)  # counter-clockwise
        airspeed = statistics.median(math.hypot(*s.velocity_enu_m_s[:2]) for s in track)
        assert airspeed == pytest.approx(18.0, rel=0.1)  # DO_CHANGE_SPEED reached it
        await plane.return_to_launch()
        assert (await until(plane, lambda s: s.mode == "RTL", 3.0)).in_air


async def test_rover_mission_upload_start_and_replace_while_driving() -> None:
    async with sim_fleet("rover:1", speedup=10.0) as (_world, fleet):
        rover = fleet.vehicles[0]
        route = [EnuPoint(0.0, 40.0), EnuPoint(40.0, 40.0), EnuPoint(40.0, 80.0)]
        await rover.upload_mission(route, speed_m_s=3.0)
        await rover.arm()
        await rover.start_mission()
        driving = await until(rover, lambda s: s.mode == "AUTO" and s.position.y_m > 10.0, 6.0)
        later = await until(rover, lambda s: s.time_s > driving.time_s + 5.0, 3.0)
        speed = (later.position.y_m - driving.position.y_m) / (later.time_s - driving.time_s)
        assert speed == pytest.approx(3.0, rel=0.1)
        assert later.mission_item == 2  # item 0 home, 1 speed, 2 the first waypoint
        # Replace the mission while it drives: a new route west.
        new_route = [EnuPoint(-40.0, 30.0), EnuPoint(-40.0, 0.0)]
        await rover.upload_mission(new_route, speed_m_s=4.0)
        arrived = await until(rover, lambda s: s.position.distance_xy_m(new_route[0]) < 3.0,
                              8.0)
        assert arrived.mode == "AUTO" and arrived.position.x_m < -35.0
        done = await until(rover, lambda s: s.position.distance_xy_m(new_route[1]) < 3.0, 6.0)
        assert done.mission_item is not None and done.mission_item >= 3
        await rover.hold()
        assert (await until(rover, lambda s: s.mode == "HOLD", 3.0)).mode == "HOLD"


async def test_a_rover_held_mid_route_resumes_at_the_missions_speed() -> None:
    """Held, re-routed and started again (the station's re-plan hold): the new mission resumes
    past its speed item and ArduRover's AUTO starts at WP_SPEED (5 m/s, measured on real
    ArduRover), so the driver sends the mission's speed after the start."""
    async with sim_fleet("rover:1", speedup=10.0) as (_world, fleet):
        rover = fleet.vehicles[0]
        await rover.upload_mission([EnuPoint(0.0, 300.0)], speed_m_s=3.0)
        await rover.arm()
        await rover.start_mission()
        await until(rover, lambda s: s.mode == "AUTO" and s.position.y_m > 10.0, 6.0)
        await rover.hold()
        held = await until(rover, lambda s: s.mode == "HOLD"
                           and math.hypot(*s.velocity_enu_m_s[:2]) < 0.1, 6.0)
        await rover.upload_mission([EnuPoint(0.0, 100.0), EnuPoint(0.0, 300.0)], speed_m_s=3.0)
        await rover.start_mission()
        going = await until(rover, lambda s: s.mode == "AUTO"
                            and s.position.y_m > held.position.y_m + 10.0, 6.0)
        later = await until(rover, lambda s: s.time_s > going.time_s + 5.0, 3.0)
        speed = (later.position.y_m - going.position.y_m) / (later.time_s - going.time_s)
        assert speed == pytest.approx(3.0, rel=0.1)  # not WP_SPEED's 5 m/s


async def test_link_loss_is_seen_about_3_s_after_the_last_heartbeat_and_recovers() -> None:
    async with sim_fleet("copter:1,rover:1") as (world, fleet):
        copter, rover = fleet.vehicles
        await until(copter, lambda s: True, 3.0)
        dropped_at = time.monotonic()
        world.drop_link(copter.system_id)
        lost = await until(copter, lambda s: not s.link_ok, 6.0)
        lost_after_s = time.monotonic() - dropped_at
        assert 1.8 <= lost_after_s <= 4.5  # 3 s after the last 1 Hz heartbeat
        assert not lost.link_ok and rover.latest.link_ok  # the other vehicle is unaffected
        started = time.monotonic()
        with pytest.raises(LinkLost, match="no heartbeat"):
            await copter.arm()
        assert time.monotonic() - started < 0.5  # refused at once, not after MAVSDK's retries
        world.restore_link(copter.system_id)
        await until(copter, lambda s: s.link_ok, 4.0)
        await copter.arm()  # commands work again
        assert (await until(copter, lambda s: s.armed, 3.0)).armed


async def test_a_new_station_takes_over_a_vehicle_that_is_already_flying() -> None:
    async with sim_world("copter:1", speedup=3.0) as world:
        url = parse_address_line(world.address_lines()[0]).url
        async with open_fleet([url], FRAME, timeout_s=20) as fleet:
            await fleet.vehicles[0].arm()
            await fleet.vehicles[0].takeoff(8.0)
        started = time.monotonic()  # a restarted station: new hub, new connection
        async with open_fleet([url], FRAME, timeout_s=20) as fleet:
            copter = fleet.vehicles[0]
            assert time.monotonic() - started < 10.0
            assert copter.latest.armed and copter.latest.in_air
            await copter.follow(PositionVelocitySetpoint(EnuPoint(5.0, 5.0, 8.0)))
            near = await until(copter, lambda s: s.position.distance_xy_m(EnuPoint(5, 5)) < 1.5,
                               10.0)
            assert near.mode == "GUIDED"


async def test_a_vehicle_connects_over_its_udp_address_too() -> None:
    async with sim_world("rover:1,copter:1", udp=True) as world:
        announced = [parse_address_line(line) for line in world.address_lines()]
        assert all(a.udp_url for a in announced)
        urls = [a.udp_url for a in announced if a.udp_url is not None]
        async with open_fleet(urls, FRAME, timeout_s=20,
                              system_ids=[a.system_id for a in announced]) as fleet:
            assert [v.kind for v in fleet] == [VehicleKind.ROVER, VehicleKind.COPTER]
            copter = fleet["copter-2"]
            await copter.arm()
            assert (await until(copter, lambda s: s.armed, 3.0)).link_ok



async def _rover_driving_past_its_first_waypoint(url: str) -> None:
    async with open_fleet([url], FRAME, timeout_s=20) as fleet:
        rover = fleet.vehicles[0]
        route = [EnuPoint(0.0, 30.0), EnuPoint(0.0, 60.0), EnuPoint(0.0, 90.0),
                 EnuPoint(0.0, 120.0)]
        await rover.upload_mission(route, speed_m_s=3.0)
        await rover.arm()
        await rover.start_mission()
        # past its first waypoint: the current item is 3 (the second waypoint) or later
        await until(rover, lambda s: s.mission_item is not None and s.mission_item >= 3
                    and s.position.y_m > 35.0, 20.0)


async def _goes_to_first_of(rover, new_route: list[EnuPoint], here: EnuPoint) -> None:  # type: ignore[no-untyped-def]
    first = await until(rover, lambda s: s.position.distance_xy_m(new_route[0]) < 3.0
                        or s.position.y_m > here.y_m + 10.0, 15.0)
    assert first.position.distance_xy_m(new_route[0]) < 3.0, first.position  # not skipped
    assert first.mode == "AUTO"


async def test_a_fresh_driver_re_routes_a_rover_already_driving_its_mission() -> None:
    """A restarted station (new hub, new connection) replaces the mission of a rover that is
    driving in AUTO: the rover goes to the new mission's first waypoint (it must not skip it)."""
    async with sim_world("rover:1", speedup=10.0) as world:
        url = parse_address_line(world.address_lines()[0]).url
        await _rover_driving_past_its_first_waypoint(url)
        async with open_fleet([url], FRAME, timeout_s=20) as fleet:  # the restarted station
            rover = fleet.vehicles[0]
            assert rover.latest is not None and rover.latest.mode == "AUTO"
            here = rover.latest.position
            new_route = [EnuPoint(-30.0, here.y_m), EnuPoint(-30.0, here.y_m + 40.0)]
            await rover.upload_mission(new_route, speed_m_s=4.0)
            await _goes_to_first_of(rover, new_route, here)


async def test_a_re_upload_whose_caller_is_cancelled_still_re_points_the_rover(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """What a station stopped mid-command does (a restarted station's first run ends as soon as
    every vehicle reported): the caller is cancelled while the upload is in MAVSDK's hands.
    The new mission must not be left with the old current item (the rover would skip)."""
    from gcs.vehicles.mavsdk_link import MavsdkLink

    uploading = asyncio.Event()
    inner = MavsdkLink.upload_mission_items

    async def upload_items(self, items):  # type: ignore[no-untyped-def]
        uploading.set()
        await inner(self, items)

    monkeypatch.setattr(MavsdkLink, "upload_mission_items", upload_items)
    async with sim_world("rover:1", speedup=10.0) as world:
        url = parse_address_line(world.address_lines()[0]).url
        await _rover_driving_past_its_first_waypoint(url)
        async with open_fleet([url], FRAME, timeout_s=20) as fleet:
            rover = fleet.vehicles[0]
            here = rover.latest.position
            new_route = [EnuPoint(-30.0, here.y_m), EnuPoint(-30.0, here.y_m + 40.0)]
            uploading.clear()
            caller = asyncio.ensure_future(rover.upload_mission(new_route, speed_m_s=4.0))
            await asyncio.wait_for(uploading.wait(), 5.0)
            caller.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await caller
            await _goes_to_first_of(rover, new_route, here)


def _lose_the_final_mission_ack(monkeypatch: pytest.MonkeyPatch, *, store: bool) -> list[int]:
    """The simulated vehicle completes the next mission upload (``store``: keeps the mission;
    else drops it) but its one final MISSION_ACK is lost on the way.  Returns a list that gets
    the number of items of every upload the vehicle completed."""
    from sitl.mission import MissionStore

    completed: list[int] = []
    inner = MissionStore._replace

    def replace_then_lose_ack(self, v, mtype, items):  # type: ignore[no-untyped-def]
        if mtype == 0:
            completed.append(len(items))
        if store or mtype != 0:
            inner(self, v, mtype, items)
        if mtype == 0 and len(completed) == 1:
            def lost(*args: object, **kw: object) -> None:
                del v.mav.mission_ack_send  # only this one
            v.mav.mission_ack_send = lost

    monkeypatch.setattr(MissionStore, "_replace", replace_then_lose_ack)
    return completed


async def test_an_upload_whose_final_ack_is_lost_is_confirmed_by_reading_the_mission_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """ArduPilot sends the upload's final MISSION_ACK once; when it is lost MAVSDK times out
    although the vehicle has the mission.  The driver reads the mission back and, as it is the
    one sent, the upload counts as done (no error, no second upload)."""
    completed = _lose_the_final_mission_ack(monkeypatch, store=True)
    async with sim_fleet("rover:1", speedup=5.0) as (world, fleet):
        rover = fleet.vehicles[0]
        route = [EnuPoint(20.0, 30.0), EnuPoint(-10.0, 60.0), EnuPoint(0.0, 90.0)]
        await rover.upload_mission(route, speed_m_s=3.0)
        assert completed == [2 + len(route)]  # home, speed, waypoints; uploaded once
        stored = world.vehicles[0].mission.items
        assert len(stored) == 2 + len(route)
        got = [FRAME.to_enu(GeoPoint(it.lat_deg, it.lon_deg, HOME.alt_m)) for it in stored[2:]]
        for want, have in zip(route, got, strict=True):
            assert want.distance_xy_m(have) < 0.05


async def test_an_upload_whose_final_ack_is_lost_and_that_did_not_take_still_times_out(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The same lost ACK, but the vehicle did not keep the mission: reading it back shows the
    old one, so the driver reports the timeout (the station retries)."""
    completed = _lose_the_final_mission_ack(monkeypatch, store=False)
    async with sim_fleet("rover:1", speedup=5.0) as (world, fleet):
        rover = fleet.vehicles[0]
        with pytest.raises(VehicleTimeout):
            await rover.upload_mission([EnuPoint(20.0, 30.0)], speed_m_s=3.0)
        assert completed == [3]
        assert len(world.vehicles[0].mission.items) <= 1


def test_mavsdk_timeout_follows_the_vehicles_clock() -> None:
    from gcs.vehicles.mavsdk_hub import MAVSDK_TIMEOUT_S, MIN_SCALED_TIMEOUT_S, transfer_timeout_s

    assert transfer_timeout_s(1.0) == MAVSDK_TIMEOUT_S
    assert transfer_timeout_s(2.0) == pytest.approx(MAVSDK_TIMEOUT_S / 2)
    assert transfer_timeout_s(0.5) == pytest.approx(2 * MAVSDK_TIMEOUT_S)  # slow motion
    assert transfer_timeout_s(100.0) == MIN_SCALED_TIMEOUT_S  # floored
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError):
            transfer_timeout_s(bad)


async def test_a_sped_up_fleet_gives_up_on_a_deaf_vehicle_sooner() -> None:
    """MAVSDK's exchange timeout is set on the C library (the Python wrapper lacks the call):
    an upload to a vehicle that hears nothing (every packet to it lost; it still streams) gives
    up in well under half the time at a speed-up of 5 (0.1 s per try) than at 1 (0.5 s)."""
    async with sim_world("rover:1", speedup=1.0) as world:
        url = parse_address_line(world.address_lines()[0]).url
        took = {}
        for speedup in (1.0, 5.0):
            async with open_fleet([url], FRAME, timeout_s=20, speedup=speedup) as fleet:
                rover = fleet.vehicles[0]
                await until(rover, lambda s: True, 5.0)
                world.set_packet_loss(1, 100.0, 0.0)
                started = time.monotonic()
                with pytest.raises(VehicleTimeout):
                    await rover.upload_mission([EnuPoint(20.0, 30.0)], speed_m_s=3.0)
                took[speedup] = time.monotonic() - started
                world.set_packet_loss(1, 0.0, 0.0)
        assert took[5.0] < 0.5 * took[1.0], took
