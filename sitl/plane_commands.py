"""The simulated ArduPlane's command handlers and its GUIDED state, as real ArduPlane answers them.

Every result below was measured against real ArduPlane SITL (``python -m bench.bench_plane_sim``)
and follows ArduPlane's GCS_MAVLink_Plane / mode_guided logic:

* DO_REPOSITION: COMMAND_INT only (COMMAND_LONG: UNSUPPORTED); an invalid location DENIED;
  outside GUIDED without the CHANGE_MODE flag FAILED; param3 > 0 sets the loiter radius (kept
  until the mode changes), param4 != 0 loiters counter-clockwise.
* DO_CHANGE_SPEED: only in GUIDED or AUTO (else FAILED); an airspeed in [AIRSPEED_MIN,
  AIRSPEED_MAX] (inclusive), -2 (back to cruise), a ground speed or a throttle in (0, 100]
  are ACCEPTED, anything else FAILED; every mode change forgets it.
* MAV_CMD_GUIDED_CHANGE_SPEED / _ALTITUDE / _HEADING: only in GUIDED (else FAILED); a speed
  type other than airspeed, an altitude of 0 or -1, an invalid frame, a heading outside
  [0, 360) or an unknown heading type DENIED; an airspeed outside the range FAILED.  They hold
  until the mode changes (a later DO_REPOSITION does not change the altitude they set).
* NAV_TAKEOFF: for quadplanes only: FAILED (COMMAND_INT in a frame other than
  LOCAL_OFFSET_NED: DENIED).  DO_LAND_START: AUTO from the mission's landing sequence, FAILED
  when there is none.  MISSION_START: AUTO (ACCEPTED even without a mission; param1/2 != 0
  DENIED).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import physics
from sitl.modes import (
    ACCEPTED,
    DENIED,
    FAILED,
    UNSUPPORTED,
    Behaviour,
    Command,
    CommandHandler,
    command_point,
    global_alt_to_local,
)

if TYPE_CHECKING:
    from sitl.plane import PlaneBehaviour
    from sitl.vehicle import SimVehicle

GUIDED, AUTO, LOITER, RTL = 15, 10, 12, 11  # ArduPlane mode numbers (as sitl.plane)
_ALT_FRAMES = frozenset({
    mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
})
SPEED_TYPE_AIRSPEED, SPEED_TYPE_GROUNDSPEED = 0, 1
HEADING_TYPE_COG, HEADING_TYPE_HEADING, HEADING_TYPE_DEFAULT = 0, 1, 2
HEADING_ALT_GAIN_1_S = 0.5  # climb rate per metre while holding a heading


@dataclass
class PlaneGuided:
    """ArduPlane's GUIDED state: the loiter point (next_WP_loc), its active radius (0:
    WP_LOITER_RAD) and direction, and the offboard targets of the GUIDED_CHANGE_* commands."""

    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    radius_m: float = 0.0
    ccw: bool = False
    alt_m: float | None = None  # GUIDED_CHANGE_ALTITUDE
    airspeed_m_s: float | None = None  # GUIDED_CHANGE_SPEED
    course_rad: float | None = None  # GUIDED_CHANGE_HEADING (ENU, counter-clockwise from east)

    def target(self, b: PlaneBehaviour, v: SimVehicle) -> physics.Target:
        cx, cy, alt = self.center
        if self.alt_m is not None:
            alt = self.alt_m
        if self.course_rad is not None:
            speed = b.airspeed_m_s(v)
            p = v.phys
            assert isinstance(p, physics.PlaneParams)
            vz = min(max(HEADING_ALT_GAIN_1_S * (alt - v.state.alt_m), -p.sink_m_s), p.climb_m_s)
            return physics.VelocityTarget(speed * math.cos(self.course_rad),
                                          speed * math.sin(self.course_rad), vz)
        return b.loiter(v, cx, cy, alt, self.radius_m, self.ccw)


def _flag(value: float) -> bool:
    return math.isfinite(value) and value != 0.0


def cmd_reposition(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    if not cmd.is_int:
        return UNSUPPORTED
    point = command_point(v, cmd)
    if point is None:
        return DENIED
    flags = int(cmd.params[1]) if math.isfinite(cmd.params[1]) else 0
    if v.mode != GUIDED and not flags & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
        return FAILED
    if v.mode != GUIDED and b.set_mode(v, GUIDED) != ACCEPTED:
        return FAILED
    g = b.g
    ccw = _flag(cmd.params[3])
    g.center, g.course_rad = point, None
    g.ccw = ccw or v.params["WP_LOITER_RAD"] < 0
    radius = cmd.params[2]
    if math.isfinite(radius) and radius > 0:
        g.radius_m, g.ccw = min(radius, 65535.0), ccw
    return ACCEPTED


def cmd_change_speed(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    if v.mode not in (GUIDED, AUTO):
        return FAILED
    kind, speed, throttle = cmd.params[0], cmd.params[1], cmd.params[2]
    if kind == SPEED_TYPE_AIRSPEED:
        if speed == -2.0:
            b.speed_m_s = None
            return ACCEPTED
        if v.params["AIRSPEED_MIN"] <= speed <= v.params["AIRSPEED_MAX"]:
            b.speed_m_s = speed
            v.statustext(mav.MAV_SEVERITY_INFO, f"Set airspeed {int(speed)} m/s")
            return ACCEPTED
    elif kind == SPEED_TYPE_GROUNDSPEED and math.isfinite(speed):
        return ACCEPTED  # a minimum ground speed: no wind here, nothing to change
    return ACCEPTED if 0 < throttle <= 100 else FAILED


def cmd_guided_change_speed(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    if v.mode != GUIDED:
        return FAILED
    if not math.isfinite(cmd.params[0]) or int(cmd.params[0]) != SPEED_TYPE_AIRSPEED:
        return DENIED
    speed = cmd.params[1]
    if not v.params["AIRSPEED_MIN"] <= speed <= v.params["AIRSPEED_MAX"]:
        return FAILED
    b.g.airspeed_m_s = speed
    return ACCEPTED


def cmd_guided_change_altitude(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    if v.mode != GUIDED:
        return FAILED
    z = cmd.params[6]
    if not math.isfinite(z) or z in (0.0, -1.0) or cmd.frame not in _ALT_FRAMES:
        return DENIED
    b.g.alt_m = global_alt_to_local(v, cmd.frame, z)
    return ACCEPTED


def cmd_guided_change_heading(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    if v.mode != GUIDED:
        return FAILED
    kind, heading_deg = cmd.params[0], cmd.params[1]
    if not 0.0 <= heading_deg < 360.0:
        return DENIED
    if kind == HEADING_TYPE_DEFAULT:
        b.g.course_rad = None
        return ACCEPTED
    if kind not in (HEADING_TYPE_COG, HEADING_TYPE_HEADING):
        return DENIED
    b.g.course_rad = math.pi / 2 - math.radians(heading_deg)  # compass -> ENU
    return ACCEPTED


def cmd_nav_takeoff(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    if cmd.is_int and cmd.frame != mav.MAV_FRAME_LOCAL_OFFSET_NED:
        return DENIED
    return FAILED  # a quadplane's take-off; this is a plain fixed wing


def cmd_land_start(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    """AUTO from the landing sequence (the DO_LAND_START item nearest the plane)."""
    m = v.mission
    starts = [item for item in m.items if item.command == mav.MAV_CMD_DO_LAND_START]
    if not v.position_ok or not starts:
        v.statustext(mav.MAV_SEVERITY_WARNING, "Unable to start landing sequence")
        return FAILED

    def distance(item: object) -> float:
        x, y, _ = b.item_point(v, item)  # type: ignore[arg-type]
        return math.hypot(x - v.state.x_m, y - v.state.y_m)

    start = min(starts, key=distance)
    was_auto = v.mode == AUTO
    m.current_seq, m.complete = start.seq, False
    if not was_auto and b.set_mode(v, AUTO) != ACCEPTED:
        return FAILED
    if was_auto or not m.started:
        b.start_mission(v)
    return ACCEPTED


def cmd_mission_start(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    if _flag(cmd.params[0]) or _flag(cmd.params[1]):
        return DENIED
    return ACCEPTED if b.set_mode(v, AUTO) == ACCEPTED else FAILED


def cmd_rtl(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    return b.set_mode(v, RTL)


def cmd_loiter_unlim(b: PlaneBehaviour, v: SimVehicle, cmd: Command) -> int:
    return b.set_mode(v, LOITER)


COMMANDS: dict[int, CommandHandler] = {
    mav.MAV_CMD_DO_REPOSITION: cmd_reposition,
    mav.MAV_CMD_DO_CHANGE_SPEED: cmd_change_speed,
    mav.MAV_CMD_GUIDED_CHANGE_SPEED: cmd_guided_change_speed,
    mav.MAV_CMD_GUIDED_CHANGE_ALTITUDE: cmd_guided_change_altitude,
    mav.MAV_CMD_GUIDED_CHANGE_HEADING: cmd_guided_change_heading,
    mav.MAV_CMD_NAV_TAKEOFF: cmd_nav_takeoff,
    mav.MAV_CMD_DO_LAND_START: cmd_land_start,
    mav.MAV_CMD_MISSION_START: cmd_mission_start,
    mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: cmd_rtl,
    mav.MAV_CMD_NAV_LOITER_UNLIM: cmd_loiter_unlim,
    mav.MAV_CMD_DO_PAUSE_CONTINUE: Behaviour.cmd_pause_continue,
}
