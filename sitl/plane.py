"""ArduPlane 4.x behaviour: a fixed wing that cannot hover.

Mode numbers are ArduPlane's (MANUAL 0, CIRCLE 1, FBWA 5, AUTO 10, RTL 11, LOITER 12, TAKEOFF 13,
GUIDED 15, ...).  It takes off only in TAKEOFF mode (climb along its heading to TKOFF_ALT, then
loiter TKOFF_DIST ahead of home) or from a mission's NAV_TAKEOFF in AUTO; a NAV_TAKEOFF command
is not supported (ArduPlane answers it UNSUPPORTED, it does not take off in GUIDED).  GUIDED
loiters about a point: DO_REPOSITION sets it, with the loiter radius in param3 (> 0 clockwise,
< 0 counter-clockwise, 0: WP_LOITER_RAD).  The physics flies max(radius, minimum turn radius).
DO_CHANGE_SPEED sets the airspeed, refused (FAILED) outside [AIRSPEED_MIN, AIRSPEED_MAX].
At the end of a mission it changes to RTL, as ArduPlane does.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import physics
from sitl.modes import (
    ACCEPTED,
    FAILED,
    Behaviour,
    Command,
    CommandHandler,
    ModeTarget,
    PositionTarget,
    command_point,
    distance_xy_m,
)
from sitl.params import INT16, INT32, ParamDef, ParamTable
from sitl.spec import VehicleType

if TYPE_CHECKING:
    from sitl.mission import MissionItem
    from sitl.vehicle import SimVehicle

MANUAL, CIRCLE, STABILIZE, FBWA, FBWB, CRUISE = 0, 1, 2, 5, 6, 7
AUTO, RTL, LOITER, TAKEOFF, GUIDED = 10, 11, 12, 13, 15


class PlaneBehaviour(Behaviour):
    vehicle_type = VehicleType.PLANE
    mav_type = mav.MAV_TYPE_FIXED_WING
    mode_names: ClassVar[dict[int, str]] = {
        MANUAL: "MANUAL", CIRCLE: "CIRCLE", STABILIZE: "STABILIZE", FBWA: "FBWA", FBWB: "FBWB",
        CRUISE: "CRUISE", AUTO: "AUTO", RTL: "RTL", LOITER: "LOITER", TAKEOFF: "TAKEOFF",
        GUIDED: "GUIDED",
    }
    initial_mode = MANUAL
    position_modes = frozenset({AUTO, RTL, LOITER, TAKEOFF, GUIDED, CRUISE})
    armable_modes = frozenset(mode_names)
    default_stream_hz = 1.0
    auto_mode = AUTO
    guided_mode = GUIDED
    battery_actions: ClassVar[dict[int, int]] = {1: RTL}

    def __init__(self) -> None:
        super().__init__()
        self.loiter_center: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.takeoff_heading_rad = 0.0
        self.arrived_s: float | None = None

    def param_defs(self) -> dict[str, ParamDef]:
        p = physics.PlaneParams()
        return {
            "AIRSPEED_CRUISE": ParamDef(p.airspeed_cruise_m_s),
            "AIRSPEED_MIN": ParamDef(p.airspeed_min_m_s, INT16),
            "AIRSPEED_MAX": ParamDef(p.airspeed_max_m_s, INT16),
            "ROLL_LIMIT_DEG": ParamDef(p.bank_max_deg),
            "WP_LOITER_RAD": ParamDef(p.loiter_radius_m, INT16),
            "WP_RADIUS": ParamDef(90, INT16), "RTL_RADIUS": ParamDef(0, INT16),
            "ALT_HOLD_RTL": ParamDef(10000, INT32), "TKOFF_ALT": ParamDef(50, INT16),
            "TKOFF_DIST": ParamDef(200.0), "TECS_CLMB_MAX": ParamDef(p.climb_m_s),
            "TECS_SINK_MAX": ParamDef(p.sink_m_s),
            "BATT_CAPACITY": ParamDef(self.battery_capacity_mah),
        }

    def physics_from_params(self, phys: physics.VehicleParams,
                            params: ParamTable) -> physics.VehicleParams:
        assert isinstance(phys, physics.PlaneParams)
        return replace(
            phys, airspeed_min_m_s=params["AIRSPEED_MIN"], airspeed_max_m_s=params["AIRSPEED_MAX"],
            airspeed_cruise_m_s=params["AIRSPEED_CRUISE"], bank_max_deg=params["ROLL_LIMIT_DEG"],
            loiter_radius_m=max(abs(params["WP_LOITER_RAD"]), 1.0),
            climb_m_s=params["TECS_CLMB_MAX"], sink_m_s=params["TECS_SINK_MAX"],
        )

    def max_speed_m_s(self, v: SimVehicle) -> float:
        return float(v.params["AIRSPEED_MAX"])

    def airspeed_m_s(self, v: SimVehicle) -> float:
        return self.speed_m_s or v.params["AIRSPEED_CRUISE"]

    def loiter(self, v: SimVehicle, x: float, y: float, alt: float,
               radius_m: float = 0.0) -> physics.Loiter:
        """Loiter about a point; radius 0: WP_LOITER_RAD; a negative radius: counter-clockwise."""
        if radius_m == 0.0:
            radius_m = v.params["WP_LOITER_RAD"] or 60.0
        return physics.Loiter(x, y, alt, abs(radius_m), radius_m > 0, self.airspeed_m_s(v))

    # -- modes ---------------------------------------------------------------------------------

    def on_mode_entered(self, v: SimVehicle, mode: int) -> None:
        s = v.state
        self.loiter_center = (s.x_m, s.y_m, s.alt_m)
        self.guided = self.loiter(v, *self.loiter_center) if self.flying else None
        if mode == TAKEOFF and not self.flying:
            self.takeoff_heading_rad = s.heading_rad
        super().on_mode_entered(v, mode)

    def fallback_target(self, v: SimVehicle) -> physics.Target:
        if not self.flying:
            return physics.Idle()
        return self.loiter(v, *self.loiter_center)

    def _guided_target(self, v: SimVehicle) -> physics.Target:
        if not self.flying or self.guided is None:
            return self.fallback_target(v)
        return self.guided

    def _takeoff_target(self, v: SimVehicle) -> physics.Target:
        alt = v.home_alt_m + v.params["TKOFF_ALT"]
        if not self.flying or (v.state.alt_m < alt - 2.0 and self.guided is None):
            return physics.Takeoff(alt)
        if self.guided is None:
            dist = v.params["TKOFF_DIST"]
            h = self.takeoff_heading_rad
            self.guided = self.loiter(v, v.home_x_m + dist * math.cos(h),
                                      v.home_y_m + dist * math.sin(h), alt)
        return self.guided

    def _rtl_target(self, v: SimVehicle) -> physics.Target:
        if not self.flying:
            return physics.Idle()
        alt_cm = v.params["ALT_HOLD_RTL"]
        alt = v.home_alt_m + alt_cm / 100 if alt_cm >= 0 else v.state.alt_m
        radius = v.params["RTL_RADIUS"] or 0.0
        return self.loiter(v, v.home_x_m, v.home_y_m, alt, radius)

    mode_targets: ClassVar[dict[int, ModeTarget]] = {
        GUIDED: _guided_target, TAKEOFF: _takeoff_target, RTL: _rtl_target,
        AUTO: Behaviour.auto_target,
    }

    def after_step(self, v: SimVehicle) -> None:
        s = v.state
        if not s.on_ground and v.armed:
            self.flying = True
        elif self.flying and s.on_ground:
            self.flying = False
            v.statustext(mav.MAV_SEVERITY_INFO, "Landed")
            if v.mode == AUTO:
                self.disarm(v)
        super().after_step(v)

    # -- commands ------------------------------------------------------------------------------

    def cmd_reposition(self, v: SimVehicle, cmd: Command) -> int:
        flags = int(cmd.params[1]) if math.isfinite(cmd.params[1]) else 0
        if v.mode != GUIDED and not flags & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            return FAILED
        point = command_point(v, cmd)
        radius = -abs(cmd.params[2]) if math.isfinite(cmd.params[3]) and cmd.params[3] else cmd.params[2]  # ArduPlane: param4 != 0 is counter-clockwise  # noqa: E501
        if point is None or not math.isfinite(radius):
            return FAILED
        target = self.loiter(v, *point, radius)  # ValueError before anything changes
        if v.mode != GUIDED and self.set_mode(v, GUIDED) != ACCEPTED:
            return FAILED
        self.guided = target
        return ACCEPTED

    def cmd_change_speed(self, v: SimVehicle, cmd: Command) -> int:
        speed = cmd.params[1]
        if speed in (-1, -2) or cmd.params[0] not in (0, 1):
            return ACCEPTED if speed in (-1, -2) else FAILED
        if not v.params["AIRSPEED_MIN"] <= speed <= v.params["AIRSPEED_MAX"]:
            return FAILED
        self.speed_m_s = speed
        if isinstance(self.guided, physics.Loiter):
            self.guided = replace(self.guided, speed_m_s=speed)
        return ACCEPTED

    def cmd_rtl(self, v: SimVehicle, cmd: Command) -> int:
        return self.set_mode(v, RTL)

    def cmd_loiter_unlim(self, v: SimVehicle, cmd: Command) -> int:
        return self.set_mode(v, LOITER)

    commands: ClassVar[dict[int, CommandHandler]] = {
        mav.MAV_CMD_DO_REPOSITION: cmd_reposition,
        mav.MAV_CMD_DO_CHANGE_SPEED: cmd_change_speed,
        mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: cmd_rtl,
        mav.MAV_CMD_NAV_LOITER_UNLIM: cmd_loiter_unlim,
        mav.MAV_CMD_MISSION_START: Behaviour.cmd_mission_start,
        mav.MAV_CMD_DO_PAUSE_CONTINUE: Behaviour.cmd_pause_continue,
    }

    def on_position_target(self, v: SimVehicle, t: PositionTarget) -> None:
        if v.mode == GUIDED and self.flying and t.use_position:
            self.guided = self.loiter(v, t.x_m, t.y_m, t.alt_m)

    def hold_here(self, v: SimVehicle) -> physics.Target:
        """Loiter about the current point (call once and keep it: the centre must not move)."""
        s = v.state
        return self.loiter(v, s.x_m, s.y_m, s.alt_m)

    def idle_target(self, v: SimVehicle) -> physics.Target:
        """AUTO with nothing to fly: loiter about where the mode began (a fixed centre)."""
        return self.fallback_target(v)

    # -- missions ------------------------------------------------------------------------------

    def item_entered(self, v: SimVehicle, item: MissionItem) -> None:
        self.arrived_s = None
        if item.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.set_mode(v, RTL)

    def item_target(self, v: SimVehicle, item: MissionItem) -> physics.Target:
        x, y, alt = self.item_point(v, item)
        cmd = item.command
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return physics.Takeoff(alt)
        if not self.flying:
            return physics.Idle()
        if cmd == mav.MAV_CMD_NAV_LAND:
            return physics.Land() if distance_xy_m(v, x, y) < 200.0 else physics.GoTo(x, y, alt)
        if cmd in (mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TIME,
                   mav.MAV_CMD_NAV_LOITER_TURNS):
            return self.loiter(v, x, y, alt, item.params[2])
        return physics.GoTo(x, y, alt, speed_m_s=self.airspeed_m_s(v))

    def item_done(self, v: SimVehicle, item: MissionItem) -> bool:
        x, y, alt = self.item_point(v, item)
        cmd = item.command
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return self.flying and v.state.alt_m >= alt - 2.0
        if cmd == mav.MAV_CMD_NAV_LAND:
            return not self.flying
        if cmd in (mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return False
        if cmd in (mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_LOITER_TURNS):
            radius = abs(item.params[2]) or v.params["WP_LOITER_RAD"]
            if self.arrived_s is None:
                if distance_xy_m(v, x, y) <= abs(radius) * 1.1:
                    self.arrived_s = v.now_s
                return False
            if cmd == mav.MAV_CMD_NAV_LOITER_TIME:
                wait_s = item.params[0]
            else:
                wait_s = item.params[0] * 2 * math.pi * abs(radius) / self.airspeed_m_s(v)
            return v.now_s - self.arrived_s >= wait_s
        return distance_xy_m(v, x, y) <= max(v.params["WP_RADIUS"], 5.0)

    def mission_end(self, v: SimVehicle) -> None:
        v.statustext(mav.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL")
        self.set_mode(v, RTL)
