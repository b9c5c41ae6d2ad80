"""What a vehicle type does with modes, commands and missions: the behaviour strategies.

A :class:`Behaviour` is one vehicle's firmware personality (ArduCopter, ArduPlane, ArduRover).
Each holds that vehicle's guidance state and answers, every physics step, which physics target
to fly (``target``), through a table from mode number to a method, not an ``if`` chain.  The
common parts live here: the AUTO mission runner (nav items become targets, DO items run at
once, MISSION_ITEM_REACHED / MISSION_CURRENT on progress, DO_JUMP), arming rules, mode changes
that need a position, and DO_CHANGE_SPEED.  :func:`behaviour_for` picks the class for a type.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import physics
from sitl.params import ParamDef, ParamTable
from sitl.spec import VehicleType

if TYPE_CHECKING:
    from sitl.mission import MissionItem
    from sitl.vehicle import SimVehicle

ACCEPTED: int = mav.MAV_RESULT_ACCEPTED
DENIED: int = mav.MAV_RESULT_DENIED
FAILED: int = mav.MAV_RESULT_FAILED
UNSUPPORTED: int = mav.MAV_RESULT_UNSUPPORTED
_RELATIVE_FRAMES = frozenset({
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
    mav.MAV_FRAME_MISSION,
})
_NAV_COMMANDS = frozenset({
    mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TURNS,
    mav.MAV_CMD_NAV_LOITER_TIME, mav.MAV_CMD_NAV_RETURN_TO_LAUNCH, mav.MAV_CMD_NAV_LAND,
    mav.MAV_CMD_NAV_TAKEOFF, mav.MAV_CMD_NAV_LOITER_TO_ALT, mav.MAV_CMD_NAV_SPLINE_WAYPOINT,
})


@dataclass(frozen=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT; for COMMAND_INT params[4:6] are x/1e7, y/1e7."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int
    is_int: bool


@dataclass(frozen=True)
class PositionTarget:
    """A decoded SET_POSITION_TARGET_*, in the vehicle's local ENU frame."""

    x_m: float
    y_m: float
    alt_m: float
    ve_m_s: float
    vn_m_s: float
    vu_m_s: float
    use_position: bool
    use_velocity: bool
    ae_m_s2: float = 0.0  # acceleration feed-forward (zero when the mask ignores it)
    an_m_s2: float = 0.0


CommandHandler = Callable[[Any, "SimVehicle", Command], int]
ModeTarget = Callable[[Any, "SimVehicle"], physics.Target]


class Behaviour:
    """Base of the per-type strategies; subclasses fill the class-level tables."""

    vehicle_type: ClassVar[VehicleType]
    mav_type: ClassVar[int]
    mode_names: ClassVar[dict[int, str]]
    initial_mode: ClassVar[int]
    position_modes: ClassVar[frozenset[int]]  # modes that refuse to start without a position
    armable_modes: ClassVar[frozenset[int]]
    default_stream_hz: ClassVar[float]
    commands: ClassVar[dict[int, CommandHandler]] = {}
    mode_targets: ClassVar[dict[int, ModeTarget]] = {}  # mode -> target; others: fallback
    battery_actions: ClassVar[dict[int, int]] = {}  # BATT_FS_CRT_ACT value -> mode
    # DO_CHANGE_SPEED above max_speed_m_s: refused (FAILED), or taken and driven at the most
    # the vehicle can (ArduRover)
    speed_above_max_taken: ClassVar[bool] = False

    def __init__(self) -> None:
        self.flying = False
        self.guided: physics.Target | None = None  # what GUIDED flies
        self.speed_m_s: float | None = None  # DO_CHANGE_SPEED for guided and AUTO
        self.mode_entered_s = 0.0
        self.item_started_s = 0.0
        self.jump_counts: dict[int, int] = {}
        self.paused = False

    # -- tables the subclasses provide ---------------------------------------------------------

    def fallback_target(self, v: SimVehicle) -> physics.Target:
        raise NotImplementedError

    def default_physics(self) -> physics.VehicleParams:
        return physics.default_params(self.vehicle_type)

    def param_defs(self) -> dict[str, ParamDef]:
        return {}

    def physics_from_params(self, phys: physics.VehicleParams,
                            params: ParamTable) -> physics.VehicleParams:
        return phys

    @property
    def battery_capacity_mah(self) -> float:
        p = self.default_physics()
        return round(p.battery_capacity_wh / p.battery_nominal_v * 1000)

    @property
    def battery_cells(self) -> int:
        return max(1, round(self.default_physics().battery_nominal_v / 3.7))

    # -- the step ------------------------------------------------------------------------------

    def target(self, v: SimVehicle) -> physics.Target:
        if not v.armed:
            return physics.Idle()
        return self.mode_targets.get(v.mode, type(self).fallback_target)(self, v)

    def after_step(self, v: SimVehicle) -> None:
        if v.mode == self.auto_mode and v.armed and v.mission.started and not self.paused:
            self._auto_progress(v)

    def hold_here(self, v: SimVehicle) -> physics.Target:
        s = v.state
        return physics.Hold(s.x_m, s.y_m, s.alt_m)

    # -- modes ---------------------------------------------------------------------------------

    auto_mode: ClassVar[int]
    guided_mode: ClassVar[int]

    def set_mode(self, v: SimVehicle, mode: int) -> int:
        if mode not in self.mode_names:
            v.statustext(mav.MAV_SEVERITY_WARNING, f"Unknown mode {mode}")
            return FAILED
        if mode in self.position_modes and not v.position_ok:
            name = self.mode_names[mode]
            v.statustext(mav.MAV_SEVERITY_WARNING, f"Mode change failed: {name} requires position")
            return FAILED
        if mode == v.mode:
            return ACCEPTED
        v.mode = mode
        self.mode_entered_s = v.now_s
        self.paused = False
        self.on_mode_entered(v, mode)
        return ACCEPTED

    def on_mode_entered(self, v: SimVehicle, mode: int) -> None:
        if mode == self.auto_mode and self.flying:
            self.start_mission(v)

    # -- arming --------------------------------------------------------------------------------

    def arm_failure(self, v: SimVehicle) -> str | None:
        if not v.position_ok:
            return "GPS 1: Bad fix" if v.params["ARMING_CHECK"] else None
        if v.battery.critical:
            return "Battery 1 below minimum arming capacity"
        if v.mode not in self.armable_modes:
            return "Mode not armable"
        return None

    def on_armed(self, v: SimVehicle) -> None:
        self.armed_s = v.now_s

    def may_disarm(self, v: SimVehicle) -> bool:
        return not self.flying

    def disarm(self, v: SimVehicle) -> None:
        v.armed = False
        self.flying = False
        v.mission.started = False

    def battery_failsafe(self, v: SimVehicle, action: int | None = None) -> None:
        """A battery failsafe: do what ``action`` (BATT_FS_LOW_ACT / BATT_FS_CRT_ACT) says;
        None: BATT_FS_CRT_ACT (0, the default: nothing)."""
        if action is None:
            action = int(v.params["BATT_FS_CRT_ACT"])
        mode = self.battery_actions.get(action)
        if mode is not None and v.armed:
            v.statustext(mav.MAV_SEVERITY_WARNING, "Battery Failsafe")  # ArduCopter 4.7's words
            self.set_mode(v, mode)

    def ekf_failsafe(self, v: SimVehicle, action: int) -> str | None:
        """The EKF lost its position in flight (FS_EKF_ACTION): the name of the mode switched
        to, or None (nothing done; only ArduCopter's EKF failsafe is simulated)."""
        return None

    def landed_state(self, v: SimVehicle) -> int:
        if not self.flying:
            return int(mav.MAV_LANDED_STATE_ON_GROUND)
        return int(mav.MAV_LANDED_STATE_IN_AIR)

    # -- commands ------------------------------------------------------------------------------

    def handle_command(self, v: SimVehicle, cmd: Command) -> int:
        handler = self.commands.get(cmd.command)
        if handler is None:
            return UNSUPPORTED
        return handler(self, v, cmd)

    def on_position_target(self, v: SimVehicle, target: PositionTarget) -> None:
        """SET_POSITION_TARGET_*: ignored outside GUIDED, as ArduPilot does."""

    def cmd_change_speed(self, v: SimVehicle, cmd: Command) -> int:
        speed = cmd.params[1]
        if speed == -1 or speed == -2:
            return ACCEPTED  # "no change" / "return to default"
        if not (math.isfinite(speed) and speed > 0):
            return FAILED
        if speed > self.max_speed_m_s(v):
            if not self.speed_above_max_taken:
                return FAILED
            speed = self.max_speed_m_s(v)
        self.speed_m_s = speed
        if isinstance(self.guided, physics.GoTo):  # applies to the leg being flown, too
            self.guided = replace(self.guided, speed_m_s=speed)
        return ACCEPTED

    def max_speed_m_s(self, v: SimVehicle) -> float:
        raise NotImplementedError

    def cmd_mission_start(self, v: SimVehicle, cmd: Command) -> int:
        if len(v.mission.items) <= 1 or not v.armed:
            return FAILED
        if self.set_mode(v, self.auto_mode) != ACCEPTED:
            return FAILED
        self.start_mission(v)
        return ACCEPTED

    def cmd_pause_continue(self, v: SimVehicle, cmd: Command) -> int:
        if v.mode != self.auto_mode:
            return FAILED
        self.paused = cmd.params[0] == 0
        self.pause_point = self.hold_here(v)
        return ACCEPTED

    # -- missions ------------------------------------------------------------------------------

    def start_mission(self, v: SimVehicle) -> None:
        m = v.mission
        if len(m.items) <= 1:
            return
        if m.complete or not 0 < m.current_seq < len(m.items):
            m.current_seq = 1
        m.complete = False
        m.started = True
        self.jump_counts.clear()
        self._enter_item(v, m.current_seq)

    def on_mission_changed(self, v: SimVehicle) -> None:
        """A new mission or a new current item: AUTO continues from the current item."""
        if v.mode == self.auto_mode and v.mission.started and len(v.mission.items) > 1:
            self._enter_item(v, v.mission.current_seq)
        elif len(v.mission.items) <= 1:
            v.mission.started = False

    def item_point(self, v: SimVehicle, item: MissionItem) -> tuple[float, float, float]:
        """Local (x, y, alt) of a mission item; lat/lon 0 means here, alt 0 in a relative
        frame means the current altitude for items that take one."""
        s = v.state
        if item.x == 0 and item.y == 0:
            x, y = s.x_m, s.y_m
        else:
            x, y = v.origin.to_local(item.lat_deg, item.lon_deg)
        alt = global_alt_to_local(v, item.frame, item.z)
        return x, y, alt

    def _enter_item(self, v: SimVehicle, seq: int) -> None:
        m = v.mission
        while True:
            item = m.item(seq)
            if item is None:
                m.complete = True
                m.started = False
                v.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)
                self.mission_end(v)
                return
            if item.command in _NAV_COMMANDS:
                break
            next_seq = self._run_do_item(v, item)
            seq = next_seq if next_seq is not None else seq + 1
        m.current_seq = seq
        self.item_started_s = v.now_s
        self.item_entered(v, item)
        v.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)

    def _run_do_item(self, v: SimVehicle, item: MissionItem) -> int | None:
        if item.command == mav.MAV_CMD_DO_CHANGE_SPEED and item.params[1] > 0:
            self.speed_m_s = min(item.params[1], self.max_speed_m_s(v))
        elif item.command == mav.MAV_CMD_DO_JUMP:
            target, repeat = int(item.params[0]), int(item.params[1])
            done = self.jump_counts.get(item.seq, 0)
            if 0 < target < len(v.mission.items) and (repeat < 0 or done < repeat):
                self.jump_counts[item.seq] = done + 1
                return target
        return None

    def _auto_progress(self, v: SimVehicle) -> None:
        m = v.mission
        item = m.item(m.current_seq)
        if item is None or m.complete:
            return
        if self.item_done(v, item):
            m.reached(v, item.seq)
            self._enter_item(v, item.seq + 1)

    def auto_target(self, v: SimVehicle) -> physics.Target:
        m = v.mission
        item = m.item(m.current_seq)
        if not m.started or item is None:
            return self.idle_target(v)
        if self.paused:
            return self.pause_point
        return self.item_target(v, item)

    def idle_target(self, v: SimVehicle) -> physics.Target:
        return self.hold_here(v) if self.flying else physics.Idle()

    def item_entered(self, v: SimVehicle, item: MissionItem) -> None:
        """Hook: a nav item became current."""

    def item_target(self, v: SimVehicle, item: MissionItem) -> physics.Target:
        raise NotImplementedError

    def item_done(self, v: SimVehicle, item: MissionItem) -> bool:
        raise NotImplementedError

    def mission_end(self, v: SimVehicle) -> None:
        """Hook: the last item is done."""


def command_point(v: SimVehicle, cmd: Command) -> tuple[float, float, float] | None:
    """Local (x, y, alt) of a command's location (params 5..7); NaN altitude keeps the current
    one; None when the location is not a valid position."""
    lat, lon, alt = cmd.params[4], cmd.params[5], cmd.params[6]
    if not (math.isfinite(lat) and math.isfinite(lon)) or (lat == 0 and lon == 0):
        return None
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return None
    x, y = v.origin.to_local(lat, lon)
    if math.isnan(alt):
        return x, y, v.state.alt_m
    if not math.isfinite(alt):
        return None
    return x, y, global_alt_to_local(v, cmd.frame, alt)


def global_alt_to_local(v: SimVehicle, frame: int, alt: float) -> float:
    """Altitude above the EKF origin of an altitude given in a MAVLink global frame."""
    return alt + v.home_alt_m if frame in _RELATIVE_FRAMES else alt - v.origin.alt_m


def distance_xy_m(v: SimVehicle, x_m: float, y_m: float) -> float:
    return math.hypot(v.state.x_m - x_m, v.state.y_m - y_m)


def behaviour_for(vehicle_type: VehicleType) -> Behaviour:
    """A new behaviour (with its own guidance state) for one vehicle of this type."""
    from sitl.copter import CopterBehaviour
    from sitl.plane import PlaneBehaviour
    from sitl.rover import RoverBehaviour

    registry: dict[VehicleType, type[Behaviour]] = {
        VehicleType.COPTER: CopterBehaviour,
        VehicleType.PLANE: PlaneBehaviour,
        VehicleType.ROVER: RoverBehaviour,
    }
    return registry[vehicle_type]()
