"""ArduCopter 4.x behaviour: modes, GUIDED take-off and targets, RTL, LAND, AUTO missions.

Mode numbers are ArduCopter's (STABILIZE 0, AUTO 3, GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17,
...).  GUIDED take-off needs GUIDED, armed and landed (else FAILED).  Velocity targets (and the
velocity part of position+velocity targets) expire after GUID_TIMEOUT seconds, after which the
copter brakes to a hover.  Landing in LAND / RTL / a mission LAND disarms; an armed copter that
sits on the ground for DISARM_DELAY seconds disarms itself.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import physics
from sitl.modes import (
    ACCEPTED,
    DENIED,
    FAILED,
    Behaviour,
    Command,
    CommandHandler,
    ModeTarget,
    PositionTarget,
    command_point,
    distance_xy_m,
)
from sitl.params import INT8, INT16, INT32, ParamDef, ParamTable
from sitl.spec import VehicleType

if TYPE_CHECKING:
    from sitl.mission import MissionItem
    from sitl.vehicle import SimVehicle

STABILIZE, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, CIRCLE, LAND = 0, 2, 3, 4, 5, 6, 7, 9
POSHOLD, BRAKE, SMART_RTL = 16, 17, 21
_LANDING_MODES = frozenset({LAND, RTL, SMART_RTL})


class CopterBehaviour(Behaviour):
    vehicle_type = VehicleType.COPTER
    mav_type = mav.MAV_TYPE_QUADROTOR
    mode_names: ClassVar[dict[int, str]] = {
        STABILIZE: "STABILIZE", ALT_HOLD: "ALT_HOLD", AUTO: "AUTO", GUIDED: "GUIDED",
        LOITER: "LOITER", RTL: "RTL", CIRCLE: "CIRCLE", LAND: "LAND", POSHOLD: "POSHOLD",
        BRAKE: "BRAKE", SMART_RTL: "SMART_RTL",
    }
    initial_mode = STABILIZE
    position_modes = frozenset({AUTO, GUIDED, LOITER, RTL, CIRCLE, POSHOLD, BRAKE, SMART_RTL})
    armable_modes = frozenset({STABILIZE, ALT_HOLD, GUIDED, LOITER, POSHOLD})
    default_stream_hz = 0.0  # ArduCopter SITL streams nothing until a station asks
    auto_mode = AUTO
    guided_mode = GUIDED
    battery_actions: ClassVar[dict[int, int]] = {1: LAND, 2: RTL, 3: SMART_RTL}

    def __init__(self) -> None:
        super().__init__()
        self.guided_velocity_s: float | None = None  # when the last velocity target came
        self.takeoff_alt_m: float | None = None
        self.rtl_phase = "climb"
        self.on_ground_since_s = 0.0
        self.arrived_s: float | None = None

    def param_defs(self) -> dict[str, ParamDef]:
        p = physics.CopterParams()
        return {
            "WPNAV_SPEED": ParamDef(p.max_speed_m_s * 100), "WPNAV_ACCEL": ParamDef(250.0),
            "WPNAV_SPEED_UP": ParamDef(p.climb_m_s * 100),
            "WPNAV_SPEED_DN": ParamDef(p.descent_m_s * 100), "WPNAV_RADIUS": ParamDef(200.0),
            "LAND_SPEED": ParamDef(p.land_speed_m_s * 100, INT16), "RTL_ALT": ParamDef(1500, INT32),
            "GUID_TIMEOUT": ParamDef(3.0), "DISARM_DELAY": ParamDef(10, INT8),
            "BATT_CAPACITY": ParamDef(self.battery_capacity_mah, INT32),
            "FRAME_CLASS": ParamDef(1, INT8),
            "FS_EKF_ACTION": ParamDef(1, INT8), "FS_EKF_THRESH": ParamDef(0.8),
        }

    def physics_from_params(self, phys: physics.VehicleParams,
                            params: ParamTable) -> physics.VehicleParams:
        assert isinstance(phys, physics.CopterParams)
        return replace(  # ValueError for values the physics cannot fly: PARAM_SET refuses them
            phys, max_speed_m_s=params["WPNAV_SPEED"] / 100,
            max_accel_m_s2=params["WPNAV_ACCEL"] / 100,
            climb_m_s=params["WPNAV_SPEED_UP"] / 100,
            descent_m_s=params["WPNAV_SPEED_DN"] / 100,
            land_speed_m_s=params["LAND_SPEED"] / 100,
        )

    def max_speed_m_s(self, v: SimVehicle) -> float:
        return 20.0

    # -- modes ---------------------------------------------------------------------------------

    def on_mode_entered(self, v: SimVehicle, mode: int) -> None:
        self.guided = None
        self.guided_velocity_s = None
        self.takeoff_alt_m = None
        self.rtl_phase = "climb" if self.flying else "land"
        super().on_mode_entered(v, mode)

    def fallback_target(self, v: SimVehicle) -> physics.Target:
        return self.hold_here(v) if self.flying else physics.Idle()

    def _guided_target(self, v: SimVehicle) -> physics.Target:
        if self.takeoff_alt_m is not None:
            return physics.Takeoff(self.takeoff_alt_m)
        if not self.flying or self.guided is None:
            return self.fallback_target(v)
        timeout_s = v.params["GUID_TIMEOUT"]
        if self.guided_velocity_s is not None and v.now_s - self.guided_velocity_s > timeout_s:
            self.guided, self.guided_velocity_s = None, None  # targets stopped: brake
            return self.hold_here(v)
        return self.guided

    def _land_target(self, v: SimVehicle) -> physics.Target:
        return physics.Land() if self.flying else physics.Idle()

    def _rtl_target(self, v: SimVehicle) -> physics.Target:
        if not self.flying:
            return physics.Idle()
        s = v.state
        rtl_alt = max(v.home_alt_m + v.params["RTL_ALT"] / 100, s.alt_m)
        if self.rtl_phase == "climb":
            self.rtl_alt_m = rtl_alt
            if s.alt_m >= rtl_alt - 0.5:
                self.rtl_phase = "return"
            return physics.GoTo(s.x_m, s.y_m, rtl_alt)
        if self.rtl_phase == "return":
            if distance_xy_m(v, v.home_x_m, v.home_y_m) < 1.0 and s.ground_speed_m_s < 0.5:
                self.rtl_phase = "land"
            return physics.GoTo(v.home_x_m, v.home_y_m, self.rtl_alt_m)
        return physics.Land()

    mode_targets: ClassVar[dict[int, ModeTarget]] = {
        GUIDED: _guided_target, AUTO: Behaviour.auto_target, RTL: _rtl_target,
        SMART_RTL: _rtl_target, LAND: _land_target,
    }

    # -- the step ------------------------------------------------------------------------------

    def after_step(self, v: SimVehicle) -> None:
        s = v.state
        if self.takeoff_alt_m is not None and s.alt_m >= self.takeoff_alt_m - 0.1:
            self.guided = physics.GoTo(s.x_m, s.y_m, self.takeoff_alt_m)
            self.takeoff_alt_m = None
        if not s.on_ground and v.armed:
            self.flying = True
        elif self.flying and s.on_ground:
            self.flying = False
            self.on_ground_since_s = v.now_s
            if v.mode in _LANDING_MODES or (v.mode == AUTO and self._landing_item(v)):
                v.statustext(mav.MAV_SEVERITY_INFO, "Land complete, disarming")
                self.disarm(v)
        super().after_step(v)
        idle_on_ground = not self.flying and self.takeoff_alt_m is None and not v.mission.started
        if v.armed and idle_on_ground and (
                v.now_s - self.on_ground_since_s > v.params["DISARM_DELAY"] > 0):
            v.statustext(mav.MAV_SEVERITY_INFO, "Disarming motors (auto disarm)")
            self.disarm(v)

    def on_armed(self, v: SimVehicle) -> None:
        self.on_ground_since_s = v.now_s

    def ekf_failsafe(self, v: SimVehicle, action: int) -> str | None:
        """ArduCopter's failsafe_ekf_event: only in a mode that needs a position (unless
        FS_EKF_ACTION is 3, "land even in STABILIZE"); 2: ALT_HOLD, else LAND."""
        if v.mode not in self.position_modes and action != 3:
            return None
        mode = ALT_HOLD if action == 2 else LAND
        if self.set_mode(v, mode) != ACCEPTED:
            self.set_mode(v, LAND)
        return self.mode_names[v.mode]

    def landed_state(self, v: SimVehicle) -> int:
        if self.takeoff_alt_m is not None:
            return int(mav.MAV_LANDED_STATE_TAKEOFF)
        if self.flying and ((v.mode in _LANDING_MODES and self.rtl_phase == "land")
                            or v.mode == LAND):
            return int(mav.MAV_LANDED_STATE_LANDING)
        return super().landed_state(v)

    # -- commands ------------------------------------------------------------------------------

    def cmd_takeoff(self, v: SimVehicle, cmd: Command) -> int:
        alt_rel_m = cmd.params[6]
        if v.mode != GUIDED or not v.armed or self.flying or not math.isfinite(alt_rel_m):
            return FAILED
        if alt_rel_m <= 0:
            return DENIED
        self.takeoff_alt_m = v.home_alt_m + alt_rel_m
        self.guided = None
        return ACCEPTED

    def cmd_reposition(self, v: SimVehicle, cmd: Command) -> int:
        change_mode = int(cmd.params[1]) & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE \
            if math.isfinite(cmd.params[1]) else 0
        if v.mode != GUIDED and not change_mode:
            return DENIED
        point = command_point(v, cmd)
        if point is None:
            return DENIED
        speed = cmd.params[0] if cmd.params[0] > 0 else self.speed_m_s
        target = physics.GoTo(*point, speed_m_s=speed)  # ValueError before anything changes
        if v.mode != GUIDED and self.set_mode(v, GUIDED) != ACCEPTED:
            return FAILED
        self.guided = target
        self.guided_velocity_s = None
        self.takeoff_alt_m = None  # a new destination ends a take-off, as in ArduCopter
        return ACCEPTED

    def cmd_land(self, v: SimVehicle, cmd: Command) -> int:
        return self.set_mode(v, LAND)

    def cmd_rtl(self, v: SimVehicle, cmd: Command) -> int:
        return self.set_mode(v, RTL)

    def cmd_loiter_unlim(self, v: SimVehicle, cmd: Command) -> int:
        return self.set_mode(v, LOITER)

    def cmd_condition_yaw(self, v: SimVehicle, cmd: Command) -> int:
        return ACCEPTED if v.mode == GUIDED and math.isfinite(cmd.params[0]) else FAILED

    commands: ClassVar[dict[int, CommandHandler]] = {
        mav.MAV_CMD_NAV_TAKEOFF: cmd_takeoff,
        mav.MAV_CMD_DO_REPOSITION: cmd_reposition,
        mav.MAV_CMD_NAV_LAND: cmd_land,
        mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: cmd_rtl,
        mav.MAV_CMD_NAV_LOITER_UNLIM: cmd_loiter_unlim,
        mav.MAV_CMD_CONDITION_YAW: cmd_condition_yaw,
        mav.MAV_CMD_DO_CHANGE_SPEED: Behaviour.cmd_change_speed,
        mav.MAV_CMD_MISSION_START: Behaviour.cmd_mission_start,
        mav.MAV_CMD_DO_PAUSE_CONTINUE: Behaviour.cmd_pause_continue,
    }

    def on_position_target(self, v: SimVehicle, t: PositionTarget) -> None:
        if v.mode != GUIDED or not self.flying:
            return
        self.takeoff_alt_m = None
        if t.use_position and t.use_velocity:
            self.guided = physics.PosVelTarget(t.x_m, t.y_m, t.alt_m, t.ve_m_s, t.vn_m_s,
                                               t.vu_m_s, None, t.ae_m_s2, t.an_m_s2)
            self.guided_velocity_s = v.now_s
        elif t.use_position:
            self.guided = physics.GoTo(t.x_m, t.y_m, t.alt_m, speed_m_s=self.speed_m_s)
            self.guided_velocity_s = None
        else:
            self.guided = physics.VelocityTarget(t.ve_m_s, t.vn_m_s, t.vu_m_s)
            self.guided_velocity_s = v.now_s

    # -- missions ------------------------------------------------------------------------------

    def _landing_item(self, v: SimVehicle) -> bool:
        item = v.mission.item(v.mission.current_seq)
        return item is not None and item.command == mav.MAV_CMD_NAV_LAND

    def item_entered(self, v: SimVehicle, item: MissionItem) -> None:
        self.arrived_s = None
        if item.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.set_mode(v, RTL)

    def item_target(self, v: SimVehicle, item: MissionItem) -> physics.Target:
        x, y, alt = self.item_point(v, item)
        if item.command == mav.MAV_CMD_NAV_TAKEOFF:
            if not self.flying:
                return physics.Takeoff(alt) if v.state.on_ground else physics.GoTo(x, y, alt)
            return physics.GoTo(v.state.x_m, v.state.y_m, alt)
        if not self.flying:
            return physics.Idle()  # ArduCopter needs a take-off item to leave the ground
        if item.command == mav.MAV_CMD_NAV_LAND:
            if (item.x == 0 and item.y == 0) or distance_xy_m(v, x, y) < 1.0:
                return physics.Land()
            return physics.GoTo(x, y, v.state.alt_m, speed_m_s=self.speed_m_s)
        return physics.GoTo(x, y, alt, speed_m_s=self.speed_m_s)

    def item_done(self, v: SimVehicle, item: MissionItem) -> bool:
        x, y, alt = self.item_point(v, item)
        s = v.state
        if item.command == mav.MAV_CMD_NAV_TAKEOFF:
            return self.flying and s.alt_m >= alt - 0.5
        if item.command == mav.MAV_CMD_NAV_LAND:
            return not self.flying
        if item.command in (mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return False
        radius_m = max(v.params["WPNAV_RADIUS"] / 100, 0.5)
        if self.arrived_s is None:
            if math.hypot(distance_xy_m(v, x, y), s.alt_m - alt) <= radius_m:
                self.arrived_s = v.now_s
            else:
                return False
        hold_s = item.params[0] if item.command in (mav.MAV_CMD_NAV_WAYPOINT,
                                                    mav.MAV_CMD_NAV_LOITER_TIME) else 0.0
        return v.now_s - self.arrived_s >= max(hold_s, 0.0)
