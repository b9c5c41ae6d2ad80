"""The firmware strategies against a recording link: what each sends to fly, hold and RTL."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import pytest

from gcs.errors import CommandRejected, VehicleTimeout
from gcs.geo import EnuPoint, GeoPoint, LocalFrame
from gcs.vehicles import ardupilot
from gcs.vehicles.ardupilot import (
    ArduCopter,
    ArduPlane,
    ArduRover,
    MissionItemSpec,
    circle_setpoint,
    strategy_for,
)
from gcs.vehicles.base import LoiterSetpoint, PositionVelocitySetpoint, Telemetry, VehicleKind

FRAME = LocalFrame(GeoPoint(-35.363261, 149.165230, 584.0))
HOME = GeoPoint(-35.363261, 149.165230, 584.0)


def snapshot(kind: VehicleKind, mode: str, z_m: float = 0.0, **kw) -> Telemetry:
    base = dict(vehicle_id="v", kind=kind, time_s=1.0, position=EnuPoint(0.0, 0.0, z_m),
                velocity_enu_m_s=(0.0, 0.0, 0.0), heading_rad=0.0, armed=True, in_air=z_m > 1,
                mode=mode, link_ok=True)
    base.update(kw)
    return Telemetry(**base)


class RecordingLink:
    """A FirmwareLink that records what a strategy asks for and plays a scripted vehicle."""

    def __init__(self, latest: Telemetry | None, home: GeoPoint | None = HOME) -> None:
        self.params: dict[str, float] = {}
        self.vehicle_id = "v"
        self.frame = FRAME
        self.latest = latest
        self.home = home
        self.calls: list[tuple] = []
        self.after_mode: dict[int, Telemetry] = {}  # the telemetry the vehicle shows next
        self.arm_refusals = 0  # how many arm requests the vehicle refuses before accepting
        self.arm_refusal_arms = False  # a refused arm request armed it all the same (a resend)
        self.refuse: set[int] = set()  # COMMAND_LONG ids the vehicle answers with FAILED
        self.after_command: dict[int, Telemetry] = {}  # the telemetry after such a command

    async def set_mode(self, custom_mode: int, what: str) -> None:
        self.calls.append(("mode", custom_mode))
        if custom_mode in self.after_mode:
            self.latest = self.after_mode[custom_mode]

    async def command_long(self, command: int, params: Sequence[float], what: str) -> None:
        self.calls.append(("long", command, tuple(params)))
        if command in self.refuse:
            raise CommandRejected(f"{what} was refused (failed)", vehicle="v")
        if command in self.after_command:
            self.latest = self.after_command[command]

    async def command_int(self, command: int, params: Sequence[float], point: GeoPoint,
                          what: str) -> None:
        self.calls.append(("int", command, tuple(params), point))

    async def set_param_float(self, name: str, value: float) -> None:
        self.calls.append(("param", name, value))

    async def set_param_int(self, name: str, value: int) -> None:
        self.calls.append(("param_int", name, value))

    async def get_param(self, name: str) -> float | None:
        self.calls.append(("get", name))
        return self.params.get(name)

    async def arm_once(self) -> None:
        self.calls.append(("arm",))
        if self.arm_refusals > 0:
            self.arm_refusals -= 1
            if self.arm_refusal_arms:
                assert self.latest is not None
                self.latest = dataclasses.replace(self.latest, armed=True)
            raise CommandRejected("arming was refused (command denied)", vehicle="v")
        assert self.latest is not None
        self.latest = dataclasses.replace(self.latest, armed=True)

    async def offboard_follow(self, setpoint: PositionVelocitySetpoint, yaw_deg: float) -> None:
        self.calls.append(("offboard", setpoint, yaw_deg))

    async def upload_mission_items(self, items: Sequence[MissionItemSpec]) -> None:
        self.calls.append(("upload", list(items)))

    async def set_current_mission_item(self, seq: int) -> None:
        self.calls.append(("current", seq))

    async def start_uploaded_mission(self) -> None:
        self.calls.append(("start",))

    async def wait_until(self, done: Callable[[Telemetry], bool], timeout_s: float,
                         what: str) -> Telemetry:
        if self.latest is not None and done(self.latest):
            return self.latest
        raise VehicleTimeout(f"{what} did not finish", vehicle="v")


def test_registry_gives_a_fresh_strategy_per_kind() -> None:
    assert isinstance(strategy_for(VehicleKind.COPTER), ArduCopter)
    assert isinstance(strategy_for(VehicleKind.PLANE), ArduPlane)
    assert isinstance(strategy_for(VehicleKind.ROVER), ArduRover)
    assert strategy_for(VehicleKind.PLANE) is not strategy_for(VehicleKind.PLANE)


@pytest.mark.parametrize(("strategy", "guided", "hold", "rtl", "auto"), [
    (ArduCopter(), 4, 17, 6, 3), (ArduPlane(), 15, 12, 11, 10), (ArduRover(), 15, 4, 11, 10)])
def test_mode_numbers_are_arduPilots(strategy, guided, hold, rtl, auto) -> None:
    assert strategy.mode_name(guided) == "GUIDED"
    assert strategy.mode_name(rtl) == "RTL"
    assert strategy.mode_name(auto) == "AUTO"
    assert (strategy.hold_mode, strategy.rtl_mode) == (hold, rtl)
    assert strategy.mode_name(99) == "MODE99"


TAKEOFF = ardupilot.MAV_CMD_NAV_TAKEOFF


def _climbed(z_m: float) -> Telemetry:
    return snapshot(VehicleKind.COPTER, "GUIDED", z_m=z_m)


async def test_copter_takes_off_with_nav_takeoff_to_the_altitude_and_waits_for_it() -> None:
    link = RecordingLink(snapshot(VehicleKind.COPTER, "GUIDED"))
    link.after_command[TAKEOFF] = _climbed(12.0)
    await ArduCopter().takeoff(link, 12.0, timeout_s=5)
    assert len(link.calls) == 1
    kind, command, params = link.calls[0]
    assert (kind, command, params[6]) == ("long", TAKEOFF, 12.0)


async def test_copter_switches_to_guided_before_arming_so_only_the_takeoff_follows_the_arm(
) -> None:
    link = RecordingLink(snapshot(VehicleKind.COPTER, "STABILIZE", armed=False))
    link.after_mode[4] = snapshot(VehicleKind.COPTER, "GUIDED", armed=False)
    await ArduCopter().arm(link)
    assert link.calls == [("mode", 4), ("arm",)]


async def test_an_armed_copter_or_one_in_guided_is_not_switched_again() -> None:
    link = RecordingLink(snapshot(VehicleKind.COPTER, "GUIDED", armed=False))
    await ArduCopter().arm(link)
    assert link.calls == [("arm",)]
    armed = RecordingLink(snapshot(VehicleKind.COPTER, "STABILIZE", armed=True))
    await ArduCopter().arm(armed)
    assert armed.calls == []


async def test_a_refused_resend_of_an_arm_that_got_through_counts_as_armed() -> None:
    link = RecordingLink(snapshot(VehicleKind.COPTER, "GUIDED", armed=False))
    link.arm_refusals, link.arm_refusal_arms = 1, True
    await ArduCopter().arm(link)
    assert link.calls == [("arm",)]  # no second request, no back-off


async def test_a_refused_takeoff_while_the_copter_climbs_counts_as_taken_off() -> None:
    """A resent NAV_TAKEOFF (its first answer lost) is refused by a copter already climbing."""
    link = RecordingLink(snapshot(VehicleKind.COPTER, "GUIDED", z_m=3.0))
    link.refuse.add(TAKEOFF)
    with pytest.raises(VehicleTimeout):  # it climbs (3 m) but the fake never gets higher
        await ArduCopter().takeoff(link, 12.0, timeout_s=5)
    link.latest = _climbed(12.0)
    await ArduCopter().takeoff(link, 12.0, timeout_s=5)  # refused, climbing: fine


async def test_a_refused_takeoff_on_the_ground_is_raised() -> None:
    link = RecordingLink(snapshot(VehicleKind.COPTER, "GUIDED", armed=False))
    link.refuse.add(TAKEOFF)
    with pytest.raises(CommandRejected):
        await ArduCopter().takeoff(link, 12.0, timeout_s=5)


async def test_plane_takes_off_in_takeoff_mode_then_guided() -> None:
    link = RecordingLink(snapshot(VehicleKind.PLANE, "FBWA"))
    link.after_mode[13] = snapshot(VehicleKind.PLANE, "TAKEOFF", z_m=40.0)
    await ArduPlane().takeoff(link, 40.0, timeout_s=5)
    # TKOFF_ALT is an integer parameter on ArduPlane: set as one (a float set is refused)
    assert link.calls == [("param_int", "TKOFF_ALT", 40), ("mode", 13), ("mode", 15)]


async def test_plane_that_never_climbs_times_out_without_switching_to_guided() -> None:
    link = RecordingLink(snapshot(VehicleKind.PLANE, "FBWA"))
    with pytest.raises(VehicleTimeout):
        await ArduPlane().takeoff(link, 40.0, timeout_s=5)
    assert ("mode", 15) not in link.calls


async def test_plane_loiter_is_change_speed_and_reposition_with_radius_and_direction() -> None:
    link = RecordingLink(snapshot(VehicleKind.PLANE, "GUIDED", z_m=50))
    plane = ArduPlane()
    center = EnuPoint(100.0, -50.0, 60.0)
    await plane.follow(link, LoiterSetpoint(center, 80.0, clockwise=False, speed_m_s=18.0))
    (_, cmd, params, point), (_, speed_cmd, speed_params) = link.calls  # circle, then speed
    assert speed_cmd == ardupilot.MAV_CMD_DO_CHANGE_SPEED and speed_params[:2] == (0.0, 18.0)
    assert cmd == ardupilot.MAV_CMD_DO_REPOSITION
    assert params[1] == ardupilot.REPOSITION_CHANGE_MODE
    # ArduPlane takes a positive radius in param3 and the direction from param4 (non-zero:
    # counter-clockwise); a negative radius would be ignored (WP_LOITER_RAD, clockwise)
    assert params[2] == 80.0 and params[3] == 1.0
    back = FRAME.to_enu(point)
    assert math.dist((back.x_m, back.y_m, back.z_m), (100.0, -50.0, 60.0)) < 0.01

    link.calls.clear()  # the same loiter again is not resent while the plane is in GUIDED
    await plane.follow(link, LoiterSetpoint(EnuPoint(100.3, -50.0, 60.0), 80.0, False, 18.0))
    assert link.calls == []
    await plane.follow(link, LoiterSetpoint(center, 80.0, clockwise=True, speed_m_s=18.0))
    assert [c[0] for c in link.calls] == ["int"] and link.calls[0][2][2:] == (80.0, 0.0)
    link.calls.clear()  # a new airspeed alone is a DO_CHANGE_SPEED, not a new circle
    await plane.follow(link, LoiterSetpoint(center, 80.0, clockwise=True, speed_m_s=19.0))
    assert [c[:2] for c in link.calls] == [("long", ardupilot.MAV_CMD_DO_CHANGE_SPEED)]
    link.calls.clear()  # ... and one within 0.2 m/s of the last is not resent
    await plane.follow(link, LoiterSetpoint(center, 80.0, clockwise=True, speed_m_s=19.1))
    assert link.calls == []


async def test_plane_flight_limits_come_from_its_parameters() -> None:
    link = RecordingLink(snapshot(VehicleKind.PLANE, "GUIDED", z_m=50))
    link.params = {"AIRSPEED_MIN": 10.0, "AIRSPEED_MAX": 30.0, "ROLL_LIMIT_DEG": 65.0}
    limits = await ArduPlane().flight_limits(link)
    assert limits is not None
    assert (limits.min_airspeed_m_s, limits.max_airspeed_m_s, limits.bank_limit_deg) == (
        10.0, 30.0, 65.0)
    # R_min = v^2 / (g tan(bank)): 20 m/s at 65 deg is 400 / (9.80665 * 2.1445) = 19.02 m
    assert limits.min_turn_radius_m(20.0) == pytest.approx(19.02, abs=0.01)
    assert limits.l1_period_s is None  # no NAVL1_* read: no L1 turn
    link.params.update({"NAVL1_PERIOD": 15.0, "NAVL1_DAMPING": 0.75})
    l1 = await ArduPlane().flight_limits(link)
    assert l1 is not None and (l1.l1_period_s, l1.l1_damping) == (15.0, 0.75)
    # L1's tightest turn at 20 m/s: 20 * 15 / (4 pi 0.75) = 31.8 m, wider than R_min's 19.0
    assert l1.l1_turn_radius_m(20.0) == pytest.approx(31.83, abs=0.01)
    link.params = {"ARSPD_FBW_MIN": 9.0, "ARSPD_FBW_MAX": 22.0, "LIM_ROLL_CD": 4500.0}
    old = await ArduPlane().flight_limits(link)  # the names before ArduPlane 4.5
    assert old is not None and old.bank_limit_deg == pytest.approx(45.0)
    assert old.min_turn_radius_m(20.0) == pytest.approx(400 / 9.80665, rel=1e-9)
    link.params = {}
    assert await ArduPlane().flight_limits(link) is None
    assert await ArduCopter().flight_limits(link) is None


async def test_plane_loiter_is_resent_after_the_plane_leaves_guided() -> None:
    link = RecordingLink(snapshot(VehicleKind.PLANE, "GUIDED", z_m=50))
    plane = ArduPlane()
    loiter = LoiterSetpoint(EnuPoint(0, 0, 50), 70.0, clockwise=True)
    await plane.follow(link, loiter)
    await plane.hold(link)
    link.calls.clear()
    link.latest = snapshot(VehicleKind.PLANE, "LOITER", z_m=50)
    await plane.follow(link, loiter)
    assert [c[0] for c in link.calls] == ["int"]


async def test_plane_position_setpoint_becomes_a_reposition_to_that_point() -> None:
    link = RecordingLink(snapshot(VehicleKind.PLANE, "GUIDED", z_m=50))
    await ArduPlane().follow(link, PositionVelocitySetpoint(EnuPoint(10, 20, 50)))
    [(_, cmd, params, point)] = link.calls
    assert cmd == ardupilot.MAV_CMD_DO_REPOSITION and params[2] == 0.0
    assert FRAME.to_enu(point).distance_xy_m(EnuPoint(10, 20)) < 0.01
    link.calls.clear()  # with a velocity: its magnitude is the airspeed
    await ArduPlane().follow(link, PositionVelocitySetpoint(EnuPoint(10, 20, 50), (12, 16, 0)))
    assert link.calls[0][1] == ardupilot.MAV_CMD_DO_REPOSITION
    assert link.calls[1][:3] == ("long", ardupilot.MAV_CMD_DO_CHANGE_SPEED, (0.0, 20.0, -1.0))


async def test_plane_refuses_a_non_positive_loiter_radius_before_sending() -> None:
    link = RecordingLink(snapshot(VehicleKind.PLANE, "GUIDED", z_m=50))
    with pytest.raises(CommandRejected, match="radius"):
        await ArduPlane().follow(link, LoiterSetpoint(EnuPoint(0, 0, 50), 0.0, True))
    assert link.calls == []


async def test_copter_follows_offboard_with_yaw_along_the_velocity() -> None:
    link = RecordingLink(snapshot(VehicleKind.COPTER, "GUIDED", z_m=10))
    setpoint = PositionVelocitySetpoint(EnuPoint(5, 5, 10), (0.0, 3.0, 0.0))
    await ArduCopter().follow(link, setpoint)
    assert link.calls == [("offboard", setpoint, 0.0)]  # moving north: compass 0
    east = PositionVelocitySetpoint(EnuPoint(5, 5, 10), (0.0, 0.0, 0.0), heading_rad=0.0)
    await ArduCopter().follow(link, east)
    assert link.calls[-1][2] == 90.0


def test_circle_setpoint_is_on_the_circle_and_tangent() -> None:
    loiter = LoiterSetpoint(EnuPoint(10, 10, 20), 30.0, clockwise=False, speed_m_s=6.0)
    for angle in (0.0, 1.0, 2.5, -2.0):
        here = EnuPoint(10 + 45 * math.cos(angle), 10 + 45 * math.sin(angle), 20)
        sp = circle_setpoint(loiter, here, 5.0, 0.15)
        rel = (sp.position.x_m - 10, sp.position.y_m - 10)
        assert math.hypot(*rel) == pytest.approx(30.0)
        assert math.hypot(*sp.velocity_enu_m_s[:2]) == pytest.approx(6.0)
        assert rel[0] * sp.velocity_enu_m_s[0] + rel[1] * sp.velocity_enu_m_s[1] == \
            pytest.approx(0.0, abs=1e-9)
        cross = rel[0] * sp.velocity_enu_m_s[1] - rel[1] * sp.velocity_enu_m_s[0]
        assert cross > 0  # counter-clockwise
        ahead = math.atan2(rel[1], rel[0]) - angle
        assert 0 < math.remainder(ahead, math.tau) <= 0.15 + 1e-12
    cw = circle_setpoint(dataclasses.replace(loiter, clockwise=True), EnuPoint(50, 10), 5, 0.15)
    rel = (cw.position.x_m - 10, cw.position.y_m - 10)
    assert rel[0] * cw.velocity_enu_m_s[1] - rel[1] * cw.velocity_enu_m_s[0] < 0


async def test_rover_mission_has_home_placeholder_speed_then_waypoints() -> None:
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD", armed=False))
    waypoints = [EnuPoint(0, 100), EnuPoint(50, 150), EnuPoint(100, 100)]
    await ArduRover().upload_mission(link, waypoints, speed_m_s=3.0)
    [(tag, items)] = link.calls
    assert tag == "upload"
    assert [i.seq for i in items] == list(range(len(waypoints) + 2))
    home_item, speed_item, *wp_items = items
    assert home_item.command == ardupilot.MAV_CMD_NAV_WAYPOINT
    assert (home_item.x, home_item.y) == (round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7))
    assert speed_item.command == ardupilot.MAV_CMD_DO_CHANGE_SPEED
    assert (speed_item.param1, speed_item.param2) == (ardupilot.SPEED_TYPE_GROUNDSPEED, 3.0)
    for item, wp in zip(wp_items, waypoints, strict=True):
        geo = GeoPoint(item.x / 1e7, item.y / 1e7, HOME.alt_m + item.z)
        assert FRAME.to_enu(geo).distance_xy_m(wp) < 0.02
        assert item.frame == ardupilot.MAV_FRAME_GLOBAL_RELATIVE_ALT
        # On the ground: only the earth's curvature (r^2 / 2R, < 2 mm here) lifts the ENU plane.
        r_m = math.hypot(wp.x_m, wp.y_m)
        assert 0.0 <= item.z <= r_m**2 / (2 * 6.371e6) * 1.01


async def test_rover_mission_replaced_while_driving_continues_on_the_new_route() -> None:
    link = RecordingLink(snapshot(VehicleKind.ROVER, "AUTO", mission_item=3))
    await ArduRover().upload_mission(link, [EnuPoint(0, 10), EnuPoint(0, 20)], 2.0)
    assert [c[0] for c in link.calls] == ["upload", "current", "long"]
    assert link.calls[1][1] == ardupilot.FIRST_WAYPOINT_SEQ
    assert link.calls[2][1:] == (ardupilot.MAV_CMD_DO_CHANGE_SPEED, (1.0, 2.0, -1.0))
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD", armed=False))
    await ArduRover().upload_mission(link, [EnuPoint(0, 10)], 2.0)
    assert [c[0] for c in link.calls] == ["upload"]


async def test_rover_mission_resumed_from_hold_is_given_its_speed_once_started() -> None:
    """Held mid-route, the new mission resumes past its speed item, and real ArduRover's AUTO
    starts at WP_SPEED (5 m/s): the speed is sent after the start, once."""
    rover = ArduRover()
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD", mission_item=3))
    await rover.upload_mission(link, [EnuPoint(0, 10), EnuPoint(0, 20)], 4.0)
    assert [c[0] for c in link.calls] == ["upload", "current"]
    await rover.start_mission(link)
    assert link.calls[2:] == [("start",), ("long", ardupilot.MAV_CMD_DO_CHANGE_SPEED,
                                           (1.0, 4.0, -1.0))]
    await rover.start_mission(link)
    assert link.calls[4:] == [("start",)]


async def test_mission_input_errors_upload_nothing() -> None:
    rover = ArduRover()
    for waypoints, speed, match in (([], 2.0, "waypoint"), ([EnuPoint(0, 1)], 0.0, "speed")):
        link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD"))
        with pytest.raises(CommandRejected, match=match):
            await rover.upload_mission(link, waypoints, speed)
        assert link.calls == []
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD"), home=None)
    with pytest.raises(CommandRejected, match="home"):
        await rover.upload_mission(link, [EnuPoint(0, 1)], 2.0)


async def test_rover_position_setpoint_is_a_ground_reposition_at_the_setpoint_speed() -> None:
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD"))
    await ArduRover().follow(link, PositionVelocitySetpoint(EnuPoint(30, 40, 25), (3.0, 4.0, 0)))
    (_, speed_cmd, speed_params), (_, cmd, _params, point) = link.calls
    assert speed_cmd == ardupilot.MAV_CMD_DO_CHANGE_SPEED and speed_params[:2] == (1.0, 5.0)
    assert cmd == ardupilot.MAV_CMD_DO_REPOSITION
    assert point.alt_m == pytest.approx(HOME.alt_m, abs=0.01)


async def test_rover_takeoff_does_nothing() -> None:
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD"))
    await ArduRover().takeoff(link, 10.0, timeout_s=1)
    assert link.calls == []


@pytest.mark.parametrize(("strategy", "hold", "rtl"), [
    (ArduCopter(), 17, 6), (ArduPlane(), 12, 11), (ArduRover(), 4, 11)])
async def test_hold_and_rtl_switch_to_the_firmware_modes(strategy, hold, rtl) -> None:
    link = RecordingLink(snapshot(strategy.kind, "GUIDED"))
    await strategy.hold(link)
    await strategy.return_to_launch(link)
    await strategy.start_mission(link)
    assert link.calls == [("mode", hold), ("mode", rtl), ("start",)]


async def test_a_plane_refused_right_after_healthy_is_armed_on_a_later_try() -> None:
    plane = ArduPlane()
    plane.arm_backoff_s = 0.001
    link = RecordingLink(snapshot(VehicleKind.PLANE, "FBWA", armed=False))
    link.arm_refusals = 3
    await plane.arm(link)
    assert link.calls == [("arm",)] * 4 and link.latest.armed


async def test_arming_gives_up_after_its_bounded_attempts_with_the_refusal() -> None:
    for strategy in (ArduPlane(), ArduCopter()):
        strategy.arm_backoff_s = 0.001
        link = RecordingLink(snapshot(strategy.kind, "GUIDED", armed=False))
        link.arm_refusals = 100
        with pytest.raises(CommandRejected, match="arming was refused"):
            await strategy.arm(link)
        assert len(link.calls) == strategy.arm_attempts
    assert ArduPlane.arm_attempts > ArduCopter.arm_attempts


async def test_an_armed_vehicle_is_not_armed_again() -> None:
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD", armed=True))
    await ArduRover().arm(link)
    assert link.calls == []


def test_same_mission_compares_what_the_route_is_made_of() -> None:
    from dataclasses import replace

    from gcs.vehicles.ardupilot import mission_items, same_mission

    home = GeoPoint(47.0, 8.0, 400.0)
    points = [GeoPoint(47.001, 8.0, 410.0), GeoPoint(47.002, 8.001, 410.0)]
    sent = mission_items(home, points, 400.0, 4.0, 1.0)
    # what a vehicle reads back: its own home in item 0, INT frames, NAV params rounded
    back = [replace(sent[0], x=sent[0].x + 1234, z=380.0),
            replace(sent[1], param3=0.0),
            *(replace(it, frame=6, param2=2.0) for it in sent[2:])]
    assert same_mission(sent, back)
    assert not same_mission(sent, back[:-1])  # an item short
    assert not same_mission(sent, [*back[:2], replace(back[2], x=back[2].x + 1), *back[3:]])
    assert not same_mission(sent, [*back[:2], replace(back[2], z=back[2].z + 0.5), *back[3:]])
    assert not same_mission(sent, [back[0], replace(back[1], param2=5.0), *back[2:]])
    assert not same_mission(sent, [*back[:3], replace(back[3], command=21)])  # LAND
    assert not same_mission(sent, [*back[:2], replace(back[2], frame=0), *back[3:]])  # AMSL


async def test_plane_return_lands_with_arduplanes_landing_sequence_or_loiters_home() -> None:
    """land_on_return: DO_LAND_START, an approach 400 m south at 40 m, NAV_LAND at home, flown in
    AUTO from the approach; without it, RTL (ArduPlane loiters over home)."""
    link = RecordingLink(snapshot(VehicleKind.PLANE, "GUIDED", z_m=100))
    plane = ArduPlane()
    plane.land_on_return = True
    await plane.return_to_launch(link)
    (_, items), current, mode = link.calls
    assert [i.command for i in items] == [ardupilot.MAV_CMD_NAV_WAYPOINT,
                                          ardupilot.MAV_CMD_DO_LAND_START,
                                          ardupilot.MAV_CMD_NAV_WAYPOINT,
                                          ardupilot.MAV_CMD_NAV_LAND]
    approach = FRAME.to_enu(GeoPoint(items[2].x / 1e7, items[2].y / 1e7, HOME.alt_m))
    home = FRAME.to_enu(HOME)
    assert approach.y_m - home.y_m == pytest.approx(-400.0, abs=0.5)
    assert items[2].z == 40.0 and items[3].z == 0.0
    assert (items[3].x, items[3].y) == (round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7))
    assert current == ("current", 2) and mode == ("mode", 10)  # AUTO
    link.calls.clear()
    await ArduPlane().return_to_launch(link)
    assert link.calls == [("mode", 11)]  # RTL
