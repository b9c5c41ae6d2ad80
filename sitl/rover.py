"""ArduRover 4.x behaviour: the ground convoy.

Mode numbers are ArduRover's (MANUAL 0, HOLD 4, LOITER 5, AUTO 10, RTL 11, SMART_RTL 12,
GUIDED 15).  It drives only when armed; AUTO follows the mission's waypoints at WP_SPEED (5 m/s,
or a DO_CHANGE_SPEED: any positive speed is taken, driven up to 20 m/s, the top speed of real
ArduRover SITL's rover at full throttle), reaching each within WP_RADIUS, and at the end
changes to HOLD (MIS_DONE_BEHAVE 0).  A mission uploaded while it drives replaces the old one
at once, and it continues from the current item.  GUIDED drives to a DO_REPOSITION / position
target and stops.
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
from sitl.params import INT8, INT32, ParamDef, ParamTable
from sitl.spec import VehicleType

if TYPE_CHECKING:
    from sitl.mission import MissionItem
    from sitl.vehicle import SimVehicle

MANUAL, ACRO, STEERING, HOLD, LOITER, AUTO, RTL, SMART_RTL, GUIDED = 0, 1, 3, 4, 5, 10, 11, 12, 15


def _set_mode_to(mode: int) -> CommandHandler:
    def handler(self: RoverBehaviour, v: SimVehicle, cmd: Command) -> int:
        return self.set_mode(v, mode)
    return handler


class RoverBehaviour(Behaviour):
    vehicle_type = VehicleType.ROVER
    mav_type = mav.MAV_TYPE_GROUND_ROVER
    mode_names: ClassVar[dict[int, str]] = {
        MANUAL: "MANUAL", ACRO: "ACRO", STEERING: "STEERING", HOLD: "HOLD", LOITER: "LOITER",
        AUTO: "AUTO", RTL: "RTL", SMART_RTL: "SMART_RTL", GUIDED: "GUIDED",
    }
    initial_mode = MANUAL
    position_modes = frozenset({LOITER, AUTO, RTL, SMART_RTL, GUIDED})
    armable_modes = frozenset(mode_names)
    default_stream_hz = 1.0
    auto_mode = AUTO
    guided_mode = GUIDED
    battery_actions: ClassVar[dict[int, int]] = {1: RTL, 2: HOLD, 3: SMART_RTL}
    # any positive DO_CHANGE_SPEED is ACCEPTED (measured with 15, 30 and 50 m/s in AUTO) and
    # driven up to what the vehicle can (SITL's rover: 20 m/s at full throttle)
    speed_above_max_taken: ClassVar[bool] = True

    def __init__(self) -> None:
        super().__init__()

    def param_defs(self) -> dict[str, ParamDef]:
        p = physics.RoverParams()
        return {
            "WP_SPEED": ParamDef(p.cruise_speed_m_s), "CRUISE_SPEED": ParamDef(p.cruise_speed_m_s),
            "WP_RADIUS": ParamDef(2.0), "ATC_ACCEL_MAX": ParamDef(p.accel_m_s2),
            "MIS_DONE_BEHAVE": ParamDef(0, INT8),
            "BATT_CAPACITY": ParamDef(self.battery_capacity_mah, INT32),
        }

    def physics_from_params(self, phys: physics.VehicleParams,
                            params: ParamTable) -> physics.VehicleParams:
        assert isinstance(phys, physics.RoverParams)
        cruise = params["WP_SPEED"] or params["CRUISE_SPEED"]
        return replace(phys, cruise_speed_m_s=cruise, accel_m_s2=params["ATC_ACCEL_MAX"])

    def max_speed_m_s(self, v: SimVehicle) -> float:
        assert isinstance(v.phys, physics.RoverParams)
        return v.phys.max_speed_m_s

    def drive_speed_m_s(self, v: SimVehicle) -> float:
        return self.speed_m_s or v.params["WP_SPEED"] or v.params["CRUISE_SPEED"]

    def stop(self, v: SimVehicle) -> physics.Target:
        return self.hold_here(v)

    # -- modes ---------------------------------------------------------------------------------

    def on_mode_entered(self, v: SimVehicle, mode: int) -> None:
        self.guided = None
        if mode == AUTO:
            # ArduRover's AUTO starts at WP_SPEED (measured: after a DO_CHANGE_SPEED of 30 m/s,
            # HOLD and AUTO again with a mission without one, it drove 5.0 m/s)
            self.speed_m_s = None
            self.start_mission(v)

    def fallback_target(self, v: SimVehicle) -> physics.Target:
        return self.stop(v)

    def on_mission_changed(self, v: SimVehicle) -> None:
        """A mission replaced while driving in AUTO takes effect at once."""
        if v.mode == AUTO and len(v.mission.items) > 1 and not v.mission.started:
            self.start_mission(v)
        else:
            super().on_mission_changed(v)

    def _guided_target(self, v: SimVehicle) -> physics.Target:
        return self.guided if self.guided is not None else self.stop(v)

    def _rtl_target(self, v: SimVehicle) -> physics.Target:
        if distance_xy_m(v, v.home_x_m, v.home_y_m) <= v.params["WP_RADIUS"]:
            return self.stop(v)
        return physics.GoTo(v.home_x_m, v.home_y_m, 0.0, speed_m_s=self.drive_speed_m_s(v))

    mode_targets: ClassVar[dict[int, ModeTarget]] = {
        GUIDED: _guided_target, RTL: _rtl_target, SMART_RTL: _rtl_target,
        AUTO: Behaviour.auto_target,
    }

    def after_step(self, v: SimVehicle) -> None:
        g = self.guided
        if isinstance(g, physics.GoTo) and distance_xy_m(v, g.x_m, g.y_m) <= v.params["WP_RADIUS"]:
            self.guided = None  # arrived: stop there
        super().after_step(v)

    def may_disarm(self, v: SimVehicle) -> bool:
        return True

    def landed_state(self, v: SimVehicle) -> int:
        return int(mav.MAV_LANDED_STATE_ON_GROUND)

    # -- commands ------------------------------------------------------------------------------

    def goto(self, v: SimVehicle, x_m: float, y_m: float, speed_m_s: float | None) -> None:
        self.guided = physics.GoTo(x_m, y_m, 0.0, speed_m_s=speed_m_s or self.drive_speed_m_s(v))

    def cmd_reposition(self, v: SimVehicle, cmd: Command) -> int:
        flags = int(cmd.params[1]) if math.isfinite(cmd.params[1]) else 0
        if v.mode != GUIDED and not flags & mav.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE:
            return DENIED
        point = command_point(v, cmd)
        if point is None:
            return DENIED
        speed = cmd.params[0] if cmd.params[0] > 0 else None
        speed = min(speed, self.max_speed_m_s(v)) if speed else self.drive_speed_m_s(v)
        target = physics.GoTo(point[0], point[1], 0.0, speed_m_s=speed)
        if v.mode != GUIDED and self.set_mode(v, GUIDED) != ACCEPTED:
            return FAILED
        self.guided = target
        return ACCEPTED

    commands: ClassVar[dict[int, CommandHandler]] = {
        mav.MAV_CMD_DO_REPOSITION: cmd_reposition,
        mav.MAV_CMD_NAV_RETURN_TO_LAUNCH: _set_mode_to(RTL),
        mav.MAV_CMD_NAV_LOITER_UNLIM: _set_mode_to(LOITER),
        mav.MAV_CMD_DO_CHANGE_SPEED: Behaviour.cmd_change_speed,
        mav.MAV_CMD_MISSION_START: Behaviour.cmd_mission_start,
        mav.MAV_CMD_DO_PAUSE_CONTINUE: Behaviour.cmd_pause_continue,
    }

    def on_position_target(self, v: SimVehicle, t: PositionTarget) -> None:
        if v.mode != GUIDED:
            return
        if t.use_position:
            self.goto(v, t.x_m, t.y_m, None)
        elif t.use_velocity:
            self.guided = physics.VelocityTarget(t.ve_m_s, t.vn_m_s, 0.0)

    # -- missions ------------------------------------------------------------------------------

    def idle_target(self, v: SimVehicle) -> physics.Target:
        return self.stop(v)

    def item_entered(self, v: SimVehicle, item: MissionItem) -> None:
        if item.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.set_mode(v, RTL)

    def item_target(self, v: SimVehicle, item: MissionItem) -> physics.Target:
        if item.command in (mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND):
            return self.stop(v)
        x, y, _ = self.item_point(v, item)
        return physics.GoTo(x, y, 0.0, speed_m_s=self.drive_speed_m_s(v))

    def item_done(self, v: SimVehicle, item: MissionItem) -> bool:
        if item.command in (mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LAND):
            return True
        if item.command in (mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return False
        x, y, _ = self.item_point(v, item)
        return distance_xy_m(v, x, y) <= max(v.params["WP_RADIUS"], 0.5)

    def mission_end(self, v: SimVehicle) -> None:
        v.statustext(mav.MAV_SEVERITY_INFO, "Mission Complete")
        self.set_mode(v, HOLD)
