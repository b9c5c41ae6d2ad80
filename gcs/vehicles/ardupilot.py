"""How each ArduPilot firmware is flown: small strategy classes picked through a registry.

The MAVSDK driver (:mod:`gcs.vehicles.mavsdk_driver`) owns the connection, the telemetry and the
error translation; everything that differs between ArduCopter, ArduPlane and ArduRover lives here:

- **ArduCopter**: GUIDED before arming, then NAV_TAKEOFF to a set altitude right after the arm
  (an armed copter left on the ground disarms itself after DISARM_DELAY, 10 s: one second of
  wall time at a 10x speed-up, and every command a lossy link drops costs a resend); a take-off
  refused because an earlier copy already got through (the copter climbs) counts as done;
  follows offboard position+velocity setpoints (MAVSDK maps GUIDED to its Offboard mode; one
  setpoint is sent before offboard is started); a loiter setpoint becomes a circle-tracking
  position+velocity setpoint; hold is BRAKE (17); RTL is 6.
- **ArduPlane**: ``takeoff()`` fails on ArduPlane, so take-off sets ``TKOFF_ALT`` (an integer
  parameter, set as one) and switches to TAKEOFF (13), then to GUIDED (15) once at altitude; a
  loiter setpoint is DO_CHANGE_SPEED (airspeed) plus DO_REPOSITION with the loiter radius in
  param3 (ArduPlane takes it only when positive) and the direction in param4 (0 clockwise,
  1 counter-clockwise), each resent only when it changes; a position setpoint is a reposition to
  that point; hold is LOITER (12); RTL is 11.  ``flight_limits`` reads AIRSPEED_MIN/MAX and
  ROLL_LIMIT_DEG (the names before 4.5: ARSPD_FBW_MIN/MAX, LIM_ROLL_CD).  With
  ``land_on_return`` a return is ArduPlane's own landing (a DO_LAND_START / approach / NAV_LAND
  mission flown in AUTO) instead of RTL's loiter over home.
  A plane's first arm right after it reports healthy can be refused, so arming retries.
- **ArduRover**: no take-off; missions through MissionRaw (item 0 is home, a DO_CHANGE_SPEED,
  then the waypoints) that may be replaced while driving or held mid-route (the rover is then
  pointed at the first waypoint still ahead of it, :func:`waypoint_ahead`); a position
  setpoint is a GUIDED reposition; hold is HOLD (4); RTL is 11.

Strategies talk to the vehicle only through :class:`FirmwareLink`, so they are tested against a
recording fake as well as against the simulator.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar, Protocol

from gcs.errors import CommandRejected
from gcs.geo import EnuPoint, GeoPoint, LocalFrame, heading_rad_to_compass_deg
from gcs.vehicles.base import (
    FlightLimits,
    LoiterSetpoint,
    PositionVelocitySetpoint,
    Setpoint,
    Telemetry,
    VehicleKind,
)

# MAVLink numbers used below (common.xml).
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_LAND = 21
MAV_CMD_DO_LAND_START = 189
LAND_APPROACH_M = 400.0  # a plane's landing: the approach waypoint this far from home
LAND_APPROACH_ALT_M = 40.0
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_REPOSITION = 192
MAV_FRAME_GLOBAL = 0  # in COMMAND_INT / MISSION_ITEM_INT: lat/lon * 1e7, altitude AMSL
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
REPOSITION_CHANGE_MODE = 1.0  # MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
SPEED_TYPE_AIRSPEED = 0.0
SPEED_TYPE_GROUNDSPEED = 1.0
FIRST_WAYPOINT_SEQ = 2  # 0 is home, 1 the speed
MAX_ARM_BACKOFF_S = 4.0
ARMED_CONFIRM_TIMEOUT_S = 5.0
TAKEN_OFF_ABOVE_HOME_M = 0.3  # a copter this far above home after a take-off command climbs


@dataclass(frozen=True)
class MissionItemSpec:
    """One MISSION_ITEM_INT, independent of MAVSDK's classes (x, y are lat/lon * 1e7)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1


class FirmwareLink(Protocol):
    """What a strategy may use of one connected vehicle (implemented by the MAVSDK driver)."""

    @property
    def vehicle_id(self) -> str: ...

    @property
    def frame(self) -> LocalFrame: ...

    @property
    def latest(self) -> Telemetry | None: ...

    @property
    def home(self) -> GeoPoint | None: ...

    async def set_mode(self, custom_mode: int, what: str) -> None: ...

    async def command_long(self, command: int, params: Sequence[float], what: str) -> None: ...

    async def command_int(
        self, command: int, params: Sequence[float], point: GeoPoint, what: str
    ) -> None: ...

    async def set_param_float(self, name: str, value: float) -> None: ...

    async def set_param_int(self, name: str, value: int) -> None: ...

    async def get_param(self, name: str) -> float | None:
        """A parameter's value (any type), or None if the vehicle has no such parameter."""

    async def arm_once(self) -> None: ...

    async def offboard_follow(self, setpoint: PositionVelocitySetpoint, yaw_deg: float) -> None:
        """Send one setpoint; start Offboard (GUIDED) after it if it is not active."""

    async def upload_mission_items(self, items: Sequence[MissionItemSpec]) -> None: ...

    async def set_current_mission_item(self, seq: int) -> None: ...

    async def start_uploaded_mission(self) -> None: ...

    async def wait_until(
        self, done: Callable[[Telemetry], bool], timeout_s: float, what: str
    ) -> Telemetry: ...


def altitude_above_home_m(link: FirmwareLink, snap: Telemetry) -> float:
    home = link.home
    home_alt_m = home.alt_m if home is not None else link.frame.origin.alt_m
    return link.frame.origin.alt_m + snap.position.z_m - home_alt_m


def mission_items(
    home: GeoPoint, points: Sequence[GeoPoint], home_alt_m: float, speed_m_s: float,
    speed_type: float,
) -> list[MissionItemSpec]:
    """Item 0 is ArduPilot's home placeholder, item 1 sets the speed, then the waypoints."""
    items = [
        MissionItemSpec(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, x=_e7(home.lat_deg),
                        y=_e7(home.lon_deg), z=home.alt_m, current=1),
        MissionItemSpec(1, MAV_FRAME_MISSION, MAV_CMD_DO_CHANGE_SPEED, param1=speed_type,
                        param2=speed_m_s, param3=-1.0),
    ]
    for seq, point in enumerate(points, start=FIRST_WAYPOINT_SEQ):
        items.append(MissionItemSpec(seq, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_WAYPOINT,
                                     x=_e7(point.lat_deg), y=_e7(point.lon_deg),
                                     z=point.alt_m - home_alt_m))
    return items


def _e7(deg: float) -> int:
    return round(deg * 1e7)


# Frames that differ only in how x/y are carried (float degrees vs degE7): the same on download.
_FRAME_FAMILY = {0: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}


def same_mission(sent: Sequence[MissionItemSpec], got: Sequence[MissionItemSpec]) -> bool:
    """Whether a mission read back from a vehicle is the one uploaded: the same number of items
    and, from item 1 on (item 0 is ArduPilot's home, which the vehicle fills in itself), the same
    commands at the same places (lat/lon to 1e-7 degrees, altitude to 1 cm) and the same speed
    in a DO_CHANGE_SPEED.  A NAV item's other parameters are not compared: ArduPilot stores
    some of them packed and reads them back rounded."""
    if len(sent) != len(got):
        return False
    for a, b in zip(sent[1:], got[1:], strict=True):
        if a.seq != b.seq or a.command != b.command:
            return False
        if _FRAME_FAMILY.get(a.frame, a.frame) != _FRAME_FAMILY.get(b.frame, b.frame):
            return False
        if a.command == MAV_CMD_DO_CHANGE_SPEED:
            if not math.isclose(a.param2, b.param2, rel_tol=1e-5, abs_tol=1e-3):
                return False
            continue
        if a.x != b.x or a.y != b.y or not math.isclose(a.z, b.z, abs_tol=0.01):
            return False
    return True


def waypoint_ahead(start: EnuPoint, waypoints: Sequence[EnuPoint], here: EnuPoint) -> int:
    """Index of the first of ``waypoints`` not yet passed by a vehicle now at ``here`` that was
    at ``start`` (ahead of which the waypoints begin) when it was given them: ``here`` is
    projected onto the path ``start`` -> waypoints[0] -> waypoints[1] ... (ties go to the earlier
    leg), and the waypoint that ends that leg is next (the one after it if ``here`` is on it)."""
    path = [start, *waypoints]
    best_leg, best_t, best_d2 = 0, 0.0, math.inf
    for k in range(len(waypoints)):
        t, d2 = _foot(path[k], path[k + 1], here)
        if d2 < best_d2 - 1e-9:
            best_leg, best_t, best_d2 = k, t, d2
    if best_t >= 1.0:
        return min(best_leg + 1, len(waypoints) - 1)
    return best_leg


def _foot(a: EnuPoint, b: EnuPoint, p: EnuPoint) -> tuple[float, float]:
    """Where ``p`` projects onto the segment a-b: the fraction (0..1) and the squared distance."""
    dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
    seg2 = dx * dx + dy * dy
    t = 0.0 if seg2 == 0 else ((p.x_m - a.x_m) * dx + (p.y_m - a.y_m) * dy) / seg2
    t = min(1.0, max(0.0, t))
    return t, (p.x_m - a.x_m - t * dx) ** 2 + (p.y_m - a.y_m - t * dy) ** 2


class FirmwareStrategy:
    """The behaviour shared by the ArduPilot firmwares; subclasses override what differs."""

    kind: ClassVar[VehicleKind]
    modes: ClassVar[Mapping[int, str]]
    hold_mode: ClassVar[int]
    rtl_mode: ClassVar[int]
    guided_mode: ClassVar[int]
    auto_mode: ClassVar[int]
    mission_speed_type: ClassVar[float] = SPEED_TYPE_GROUNDSPEED
    arm_attempts: ClassVar[int] = 2
    arm_backoff_s: ClassVar[float] = 1.0

    def __init__(self) -> None:
        self._last_reposition: tuple[float, float, float, float, float | None] | None = None
        # a mission put on a vehicle held mid-route resumes past its speed item: its speed,
        # sent once the mission is started again (AUTO starts at WP_SPEED on ArduRover)
        self._resume_speed_m_s: float | None = None

    def mode_name(self, custom_mode: int) -> str:
        return self.modes.get(custom_mode, f"MODE{custom_mode}")

    async def arm(self, link: FirmwareLink) -> None:
        """Arm, retrying a refusal ``arm_attempts`` times with a doubling back-off (<= 4 s)."""
        if link.latest is not None and link.latest.armed:
            return
        for attempt in range(self.arm_attempts):
            try:
                await link.arm_once()
                break
            except CommandRejected:
                if link.latest is not None and link.latest.armed:
                    break  # the refusal answered a resent copy: the first one armed it
                if attempt + 1 == self.arm_attempts:
                    raise
                await asyncio.sleep(min(MAX_ARM_BACKOFF_S, self.arm_backoff_s * 2**attempt))
        await link.wait_until(lambda s: s.armed, ARMED_CONFIRM_TIMEOUT_S,
                              "waiting for the armed state")

    async def takeoff(self, link: FirmwareLink, altitude_m: float, timeout_s: float) -> None:
        raise NotImplementedError

    async def flight_limits(self, link: FirmwareLink) -> FlightLimits | None:
        """A fixed-wing's airspeed and bank limits (None: the vehicle can hover or stop)."""
        return None

    async def follow(self, link: FirmwareLink, setpoint: Setpoint) -> None:
        raise NotImplementedError

    async def hold(self, link: FirmwareLink) -> None:
        self._last_reposition = None
        await link.set_mode(self.hold_mode, f"switching to {self.mode_name(self.hold_mode)}")

    async def return_to_launch(self, link: FirmwareLink) -> None:
        self._last_reposition = None
        await link.set_mode(self.rtl_mode, "switching to RTL")

    async def upload_mission(
        self, link: FirmwareLink, waypoints: Sequence[EnuPoint], speed_m_s: float
    ) -> None:
        if not waypoints:
            raise CommandRejected("a mission needs at least one waypoint; nothing was uploaded",
                                  vehicle=link.vehicle_id)
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise CommandRejected(f"mission speed {speed_m_s} m/s must be positive; "
                                  "nothing was uploaded", vehicle=link.vehicle_id)
        home = link.home
        if home is None:
            raise CommandRejected("the vehicle has not reported its home position yet; "
                                  "wait for it to become healthy and upload again",
                                  vehicle=link.vehicle_id)
        points = [link.frame.to_geo(w) for w in waypoints]
        items = mission_items(home, points, home.alt_m, speed_m_s, self.mission_speed_type)
        before = link.latest
        await link.upload_mission_items(items)
        driving = before is not None and before.mode == self.mode_name(self.auto_mode)
        held = before is not None and before.mode == self.mode_name(self.hold_mode)
        if before is None or not before.armed or not (driving or held):
            return  # a mission not yet begun starts at its first item
        # Replaced while driving, or while held mid-route: the vehicle keeps its old current
        # index (and drives on towards that item of the new mission, or resumes there): point
        # it at the first waypoint still ahead of it, worked out from where it is now, at once
        # (over a lossy link the upload took a while and it drove on meanwhile, so the route's
        # first waypoint may lie behind it by now).
        now = link.latest or before
        ahead = waypoint_ahead(before.position, waypoints, now.position)
        await link.set_current_mission_item(FIRST_WAYPOINT_SEQ + ahead)
        if driving:
            # The speed item is skipped, so it is sent as a command: ArduPilot reports the next
            # NAV item as current after a DO item, so MAVSDK's set_current(1) would never see
            # its answer.
            await link.command_long(MAV_CMD_DO_CHANGE_SPEED,
                                    (self.mission_speed_type, speed_m_s, -1.0),
                                    f"setting the speed to {speed_m_s:g} m/s")
        else:
            # held: skipped too, and a speed sent now would be forgotten by AUTO (real
            # ArduRover starts AUTO at WP_SPEED: after 30 m/s, HOLD, AUTO it drove 5.0 m/s)
            self._resume_speed_m_s = speed_m_s

    async def start_mission(self, link: FirmwareLink) -> None:
        self._last_reposition = None
        await link.start_uploaded_mission()
        speed, self._resume_speed_m_s = self._resume_speed_m_s, None
        if speed is not None:
            await link.command_long(MAV_CMD_DO_CHANGE_SPEED,
                                    (self.mission_speed_type, speed, -1.0),
                                    f"setting the speed to {speed:g} m/s")

    async def reposition(
        self, link: FirmwareLink, point: EnuPoint, radius_m: float, speed_m_s: float | None,
        speed_type: float,
    ) -> None:
        """DO_CHANGE_SPEED (when given) and DO_REPOSITION, resent only when something changed."""
        snap = link.latest
        in_guided = snap is not None and snap.mode == self.mode_name(self.guided_mode)
        key = (point.x_m, point.y_m, point.z_m, radius_m, speed_m_s)
        last = self._last_reposition
        if in_guided and last is not None and _same_reposition(last, key):
            return
        if speed_m_s is not None and (last is None or last[4] != speed_m_s or not in_guided):
            await link.command_long(MAV_CMD_DO_CHANGE_SPEED, (speed_type, speed_m_s, -1.0),
                                    f"setting the speed to {speed_m_s:g} m/s")
        await link.command_int(
            MAV_CMD_DO_REPOSITION, (-1.0, REPOSITION_CHANGE_MODE, radius_m, math.nan),
            link.frame.to_geo(point), "repositioning",
        )
        self._last_reposition = key

    async def wait_altitude(
        self, link: FirmwareLink, altitude_m: float, timeout_s: float
    ) -> None:
        target_m = altitude_m - max(0.5, 0.05 * altitude_m)
        await link.wait_until(lambda s: altitude_above_home_m(link, s) >= target_m, timeout_s,
                              f"climbing to {altitude_m:g} m")


def _taking_off(link: FirmwareLink) -> bool:
    snap = link.latest
    return snap is not None and snap.armed and (
        snap.in_air or altitude_above_home_m(link, snap) > TAKEN_OFF_ABOVE_HOME_M)


def _same_reposition(
    a: tuple[float, float, float, float, float | None],
    b: tuple[float, float, float, float, float | None],
) -> bool:
    moved_m = math.dist(a[:3], b[:3])
    return moved_m < 1.0 and abs(a[3] - b[3]) < 0.5 and a[4] == b[4]


class ArduCopter(FirmwareStrategy):
    kind = VehicleKind.COPTER
    modes: ClassVar[Mapping[int, str]] = {
        0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
        7: "CIRCLE", 9: "LAND", 16: "POSHOLD", 17: "BRAKE", 21: "SMART_RTL",
    }
    hold_mode, rtl_mode, guided_mode, auto_mode = 17, 6, 4, 3
    loiter_speed_m_s = 5.0  # default speed on a loiter circle when none is given
    loiter_lead_rad = 0.15  # how far ahead on the circle the position setpoint is placed

    async def arm(self, link: FirmwareLink) -> None:
        """GUIDED first (ArduCopter arms in GUIDED once it has a position), then arm: so that
        only the take-off itself is left between arming and leaving the ground."""
        snap = link.latest
        if not (snap is not None and snap.armed) and not (
            snap is not None and snap.mode == self.mode_name(self.guided_mode)
        ):
            await link.set_mode(self.guided_mode, "switching to GUIDED for the take-off")
        await super().arm(link)

    async def takeoff(self, link: FirmwareLink, altitude_m: float, timeout_s: float) -> None:
        try:
            await link.command_long(MAV_CMD_NAV_TAKEOFF,
                                    (0.0, 0.0, 0.0, math.nan, 0.0, 0.0, altitude_m),
                                    f"taking off to {altitude_m:g} m")
        except CommandRejected:
            # ArduCopter refuses NAV_TAKEOFF once it flies, so a resent copy (its first answer
            # lost) is refused while the first one is being carried out.
            if not _taking_off(link):
                raise
        await self.wait_altitude(link, altitude_m, timeout_s)

    async def follow(self, link: FirmwareLink, setpoint: Setpoint) -> None:
        if isinstance(setpoint, LoiterSetpoint):
            snap = link.latest
            here = snap.position if snap is not None else setpoint.center
            setpoint = circle_setpoint(setpoint, here, self.loiter_speed_m_s,
                                       self.loiter_lead_rad)
        await link.offboard_follow(setpoint, self._yaw_deg(link, setpoint))

    @staticmethod
    def _yaw_deg(link: FirmwareLink, setpoint: PositionVelocitySetpoint) -> float:
        if setpoint.heading_rad is not None:
            return heading_rad_to_compass_deg(setpoint.heading_rad)
        ve, vn, _ = setpoint.velocity_enu_m_s
        if math.hypot(ve, vn) > 0.5:
            return heading_rad_to_compass_deg(math.atan2(vn, ve))
        snap = link.latest
        return heading_rad_to_compass_deg(snap.heading_rad) if snap is not None else 0.0


def circle_setpoint(
    loiter: LoiterSetpoint, here: EnuPoint, default_speed_m_s: float, lead_rad: float
) -> PositionVelocitySetpoint:
    """A point a little ahead of ``here`` on the loiter circle, with the tangential velocity."""
    angle = math.atan2(here.y_m - loiter.center.y_m, here.x_m - loiter.center.x_m)
    sign = -1.0 if loiter.clockwise else 1.0  # counter-clockwise is positive in ENU
    speed = loiter.speed_m_s if loiter.speed_m_s is not None else default_speed_m_s
    lead = sign * min(lead_rad, speed / max(loiter.radius_m, 1e-6))
    target = angle + lead
    position = EnuPoint(loiter.center.x_m + loiter.radius_m * math.cos(target),
                        loiter.center.y_m + loiter.radius_m * math.sin(target),
                        loiter.center.z_m)
    velocity = (-sign * speed * math.sin(target), sign * speed * math.cos(target), 0.0)
    return PositionVelocitySetpoint(position, velocity)


class ArduPlane(FirmwareStrategy):
    kind = VehicleKind.PLANE
    modes: ClassVar[Mapping[int, str]] = {
        0: "MANUAL", 5: "FBWA", 10: "AUTO", 11: "RTL", 12: "LOITER", 13: "TAKEOFF",
        15: "GUIDED",
    }
    hold_mode, rtl_mode, guided_mode, auto_mode = 12, 11, 15, 10
    takeoff_mode = 13
    mission_speed_type = SPEED_TYPE_AIRSPEED
    arm_attempts = 6
    arm_backoff_s = 1.0
    speed_resend_m_s = 0.2  # an airspeed demand this close to the last one is not resent
    land_on_return = False  # True: return_to_launch lands (a landing sequence) instead of RTL
    # (name in ArduPlane 4.5+, older name, scale to SI)
    limit_params: ClassVar[Mapping[str, tuple[str, str, float]]] = {
        "min": ("AIRSPEED_MIN", "ARSPD_FBW_MIN", 1.0),
        "max": ("AIRSPEED_MAX", "ARSPD_FBW_MAX", 1.0),
        "bank": ("ROLL_LIMIT_DEG", "LIM_ROLL_CD", 0.01),
    }

    def __init__(self) -> None:
        super().__init__()
        self._circle: tuple[float, float, float, float] | None = None  # x, y, z, signed radius
        self._speed_m_s: float | None = None

    async def takeoff(self, link: FirmwareLink, altitude_m: float, timeout_s: float) -> None:
        self._circle, self._speed_m_s = None, None
        # TKOFF_ALT is an integer parameter on ArduPlane: set with its own type (as a float,
        # MAVSDK's set is refused "Wrong type in param set")
        await link.set_param_int("TKOFF_ALT", max(1, round(altitude_m)))
        await link.set_mode(self.takeoff_mode, "switching to TAKEOFF")
        await self.wait_altitude(link, altitude_m, timeout_s)
        await link.set_mode(self.guided_mode, "switching to GUIDED after take-off")

    async def flight_limits(self, link: FirmwareLink) -> FlightLimits | None:
        values: dict[str, float] = {}
        for key, (name, old_name, scale) in self.limit_params.items():
            value = await link.get_param(name)
            if value is None:
                value = await link.get_param(old_name)
                if value is None:
                    return None
                value *= scale
            values[key] = value
        # the L1 controller's tuning (its tightest turn towards a point); absent: no L1
        period, damping = (await link.get_param("NAVL1_PERIOD"),
                           await link.get_param("NAVL1_DAMPING"))
        if period is None or damping is None or period <= 0.0 or damping <= 0.0:
            period = damping = None
        return FlightLimits(values["min"], values["max"], values["bank"], period, damping)

    async def follow(self, link: FirmwareLink, setpoint: Setpoint) -> None:
        """A loiter setpoint is a GUIDED loiter circle (DO_REPOSITION with the signed radius,
        positive clockwise) flown at an airspeed (DO_CHANGE_SPEED); each is resent only when it
        changed (or the plane left GUIDED).  A position setpoint is a reposition to that point
        (the plane flies straight to it and circles it at WP_LOITER_RAD), at the airspeed of
        its velocity's magnitude when it has one."""
        if isinstance(setpoint, LoiterSetpoint):
            if not (math.isfinite(setpoint.radius_m) and setpoint.radius_m > 0):
                raise CommandRejected(f"loiter radius {setpoint.radius_m} m must be positive",
                                      vehicle=link.vehicle_id)
            signed_radius_m = setpoint.radius_m if setpoint.clockwise else -setpoint.radius_m
            await self._circle_at(link, setpoint.center, signed_radius_m, setpoint.speed_m_s)
        else:  # the velocity's magnitude is the airspeed (none: it stays as it is)
            ve, vn, _ = setpoint.velocity_enu_m_s
            speed = math.hypot(ve, vn)
            await self._circle_at(link, setpoint.position, 0.0, speed if speed > 0.5 else None)

    async def _circle_at(self, link: FirmwareLink, center: EnuPoint, signed_radius_m: float,
                         speed_m_s: float | None) -> None:
        """The circle first (a reposition switches to GUIDED), then the airspeed: ArduPlane
        refuses DO_CHANGE_SPEED outside GUIDED and AUTO (FAILED), so after a hold (LOITER) or
        an RTL a speed sent first would be refused for ever."""
        snap = link.latest
        in_guided = snap is not None and snap.mode == self.mode_name(self.guided_mode)
        circle = (center.x_m, center.y_m, center.z_m, signed_radius_m)
        last = self._circle
        if not (in_guided and last is not None and math.dist(last[:3], circle[:3]) < 1.0
                and abs(last[3] - circle[3]) < 0.5):
            # ArduPlane takes the radius in param3 only when positive, the direction from
            # param4 (0 or NaN clockwise, anything else counter-clockwise): a negative radius
            # is ignored and WP_LOITER_RAD flown clockwise instead
            ccw = 1.0 if signed_radius_m < 0 else 0.0
            await link.command_int(
                MAV_CMD_DO_REPOSITION, (-1.0, REPOSITION_CHANGE_MODE, abs(signed_radius_m), ccw),
                link.frame.to_geo(center), "repositioning",
            )
            self._circle = circle
        if speed_m_s is not None and (
            not in_guided or self._speed_m_s is None
            or abs(self._speed_m_s - speed_m_s) >= self.speed_resend_m_s
        ):
            await link.command_long(MAV_CMD_DO_CHANGE_SPEED,
                                    (SPEED_TYPE_AIRSPEED, speed_m_s, -1.0),
                                    f"setting the airspeed to {speed_m_s:.1f} m/s")
            self._speed_m_s = speed_m_s

    async def hold(self, link: FirmwareLink) -> None:
        self._circle, self._speed_m_s = None, None
        await super().hold(link)

    async def return_to_launch(self, link: FirmwareLink) -> None:
        """Home: ArduPlane's own landing (``land_on_return``) or RTL (it loiters over home)."""
        self._circle, self._speed_m_s = None, None
        if not self.land_on_return:
            await super().return_to_launch(link)
            return
        home = link.home
        if home is None:
            raise CommandRejected("the plane has not reported its home position; cannot land",
                                  vehicle=link.vehicle_id)
        await link.upload_mission_items(landing_items(link.frame, home))
        # the approach waypoint, not DO_LAND_START: ArduPilot reports the next NAV item as
        # current after a DO item, so a set_current to the DO item is never answered
        await link.set_current_mission_item(2)
        await link.set_mode(self.auto_mode, "switching to AUTO for the landing")


def landing_items(frame: LocalFrame, home: GeoPoint) -> list[MissionItemSpec]:
    """ArduPlane's landing sequence: DO_LAND_START, an approach waypoint ``LAND_APPROACH_M``
    south of home at ``LAND_APPROACH_ALT_M``, NAV_LAND at home (landing northwards)."""
    h = frame.to_enu(home)
    approach = frame.to_geo(EnuPoint(h.x_m, h.y_m - LAND_APPROACH_M, h.z_m))
    return [
        MissionItemSpec(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, x=_e7(home.lat_deg),
                        y=_e7(home.lon_deg), z=home.alt_m, current=1),
        MissionItemSpec(1, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_DO_LAND_START,
                        x=_e7(home.lat_deg), y=_e7(home.lon_deg), z=0.0),
        MissionItemSpec(2, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_WAYPOINT,
                        x=_e7(approach.lat_deg), y=_e7(approach.lon_deg), z=LAND_APPROACH_ALT_M),
        MissionItemSpec(3, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_LAND,
                        x=_e7(home.lat_deg), y=_e7(home.lon_deg), z=0.0),
    ]


class ArduRover(FirmwareStrategy):
    kind = VehicleKind.ROVER
    modes: ClassVar[Mapping[int, str]] = {
        0: "MANUAL", 4: "HOLD", 5: "LOITER", 10: "AUTO", 11: "RTL", 12: "SMART_RTL",
        15: "GUIDED",
    }
    hold_mode, rtl_mode, guided_mode, auto_mode = 4, 11, 15, 10

    async def takeoff(self, link: FirmwareLink, altitude_m: float, timeout_s: float) -> None:
        return None  # a rover has nothing to take off from

    async def follow(self, link: FirmwareLink, setpoint: Setpoint) -> None:
        if isinstance(setpoint, LoiterSetpoint):  # a rover cannot circle a point: go to it
            target, speed = setpoint.center, setpoint.speed_m_s
        else:
            target = setpoint.position
            ve, vn, _ = setpoint.velocity_enu_m_s
            speed = math.hypot(ve, vn) or None
        ground = EnuPoint(target.x_m, target.y_m, self._ground_z_m(link))
        await self.reposition(link, ground, 0.0, speed, SPEED_TYPE_GROUNDSPEED)

    @staticmethod
    def _ground_z_m(link: FirmwareLink) -> float:
        home = link.home
        return 0.0 if home is None else home.alt_m - link.frame.origin.alt_m


STRATEGIES: dict[VehicleKind, type[FirmwareStrategy]] = {
    VehicleKind.COPTER: ArduCopter,
    VehicleKind.PLANE: ArduPlane,
    VehicleKind.ROVER: ArduRover,
}


def strategy_for(kind: VehicleKind) -> FirmwareStrategy:
    """A fresh strategy (it keeps per-vehicle state such as the last reposition) for ``kind``."""
    try:
        return STRATEGIES[kind]()
    except KeyError:
        raise ValueError(f"no ArduPilot strategy for vehicle kind {kind!r}") from None
