"""ArduPlane 4.x behaviour: a fixed wing that cannot hover (measured against real ArduPlane SITL).

Mode numbers are ArduPlane's (MANUAL 0, CIRCLE 1, FBWA 5, AUTO 10, RTL 11, LOITER 12, TAKEOFF 13,
GUIDED 15, ...).  It takes off only in TAKEOFF mode (climb along its heading to TKOFF_ALT, then
loiter at WP_LOITER_RAD about a point TKOFF_DIST ahead of where the run began) or from a
mission's NAV_TAKEOFF in AUTO; a NAV_TAKEOFF *command* is for quadplanes (FAILED, DENIED as
COMMAND_INT in another frame than LOCAL_OFFSET_NED).  GUIDED loiters about a point, as
ArduPlane's GUIDED does: DO_REPOSITION (COMMAND_INT only) sets it, param3 > 0 its radius (kept
until the mode changes; otherwise WP_LOITER_RAD), param4 != 0 counter-clockwise.  The radius
flown is ArduPlane's, not the one asked for: its L1 loiter settles :func:`l1_loiter_radius_m`
outside (measured).  The command handlers are in :mod:`sitl.plane_commands`.  A NAV_LAND
(after DO_LAND_START, say) flies a glide slope from the previous waypoint to the land point,
flares at LAND_FLARE_ALT, rolls out, stays in AUTO and disarms LAND_DISARMDELAY after stopping.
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
    Behaviour,
    CommandHandler,
    ModeTarget,
    PositionTarget,
    distance_xy_m,
)
from sitl.params import INT8, INT16, INT32, REAL32, ParamDef, ParamTable
from sitl.plane_commands import COMMANDS, PlaneGuided
from sitl.spec import VehicleType

if TYPE_CHECKING:
    from sitl.mission import MissionItem
    from sitl.vehicle import SimVehicle

MANUAL, CIRCLE, STABILIZE, FBWA, FBWB, CRUISE = 0, 1, 2, 5, 6, 7
AUTO, RTL, LOITER, TAKEOFF, GUIDED = 10, 11, 12, 13, 15
# ArduPlane SITL's defaults (its firmware defaults with sim_vehicle.py's plane.parm on top,
# as the project's --backend ardupilot starts it): name -> (value, MAVLink type)
ARDUPLANE_DEFAULTS: dict[str, tuple[float, int]] = {
    "AIRSPEED_CRUISE": (22.0, REAL32), "AIRSPEED_MIN": (10, INT16), "AIRSPEED_MAX": (30, INT16),
    "ROLL_LIMIT_DEG": (65.0, REAL32), "PTCH_LIM_MAX_DEG": (25.0, REAL32),
    "PTCH_LIM_MIN_DEG": (-20.0, REAL32), "WP_LOITER_RAD": (80, INT16),
    "WP_RADIUS": (50, INT16), "RTL_RADIUS": (0, INT16), "RTL_ALTITUDE": (100.0, REAL32),
    "RTL_AUTOLAND": (0, INT8), "TKOFF_ALT": (50, INT16), "TKOFF_DIST": (200, INT16),
    "TKOFF_LVL_ALT": (10, INT16), "TKOFF_ROTATE_SPD": (0.0, REAL32),
    "NAVL1_PERIOD": (15.0, REAL32), "NAVL1_DAMPING": (0.75, REAL32),
    "NAVL1_LIM_BANK": (0.0, REAL32), "TECS_CLMB_MAX": (5.0, REAL32),
    "TECS_SINK_MAX": (5.0, REAL32), "TECS_SINK_MIN": (2.0, REAL32),
    "TECS_TIME_CONST": (5.0, REAL32), "TECS_SPDWEIGHT": (1.0, REAL32),
    "LAND_FLARE_ALT": (3.0, REAL32), "LAND_FLARE_SEC": (3.0, REAL32),
    "LAND_PF_ALT": (10.0, REAL32), "LAND_DISARMDELAY": (20, INT8),
    "SCALING_SPEED": (15.0, REAL32), "TRIM_THROTTLE": (50, INT8), "THR_MAX": (100, INT8),
    "FENCE_ENABLE": (0, INT8),
}
LAND_APPROACH_SPEED_FRACTION = 0.5  # TECS_LAND_ARSPD -1: halfway between min and cruise
LAND_AIM_SHORT_M = 33.0  # measured: the glide slope reaches the ground this far short
LANDED_DETECT_S = 5.0  # measured: from stopping until ArduPlane decides it has landed
# measured: ArduPlane SITL achieves this fraction of the lateral acceleration its L1 loiter asks
# for, so its PD term holds the plane outside the circle (see l1_loiter_radius_m)
L1_ACCEL_FRACTION = 0.72


def eas2tas_squared(amsl_m: float) -> float:
    """(true / equivalent airspeed)^2 = sea-level density / density (ISA troposphere)."""
    ratio = max(1.0 - 0.0065 * amsl_m / 288.15, 0.1)
    return float(ratio ** -4.2559)


def l1_loiter_radius_m(radius_m: float, airspeed_m_s: float, amsl_m: float = 0.0,
                       l1_period_s: float = 15.0) -> float:
    """The radius real ArduPlane SITL settles at when asked to loiter at ``radius_m``.

    Its L1 controller scales the radius by EAS2TAS^2 (r0 = s R) and asks for the centripetal
    acceleration v^2/r plus Kx (r - r0), Kx = (2 pi / NAVL1_PERIOD)^2; the airframe achieves
    only a fraction eta of it, so the circle flown solves r = r0 + c v^2 / r with
    c = (1/eta - 1) / Kx.  Fitted to real ArduPlane at 16, 22 and 28 m/s and radii 30-250 m
    (bench.bench_plane_sim): within 2 m of every measured circle."""
    r0 = eas2tas_squared(amsl_m) * radius_m
    kx = (2.0 * math.pi / max(l1_period_s, 1.0)) ** 2
    c = (1.0 / L1_ACCEL_FRACTION - 1.0) / kx
    return 0.5 * (r0 + math.sqrt(r0 * r0 + 4.0 * c * airspeed_m_s * airspeed_m_s))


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
        self.takeoff_start: tuple[float, float, float] | None = None  # x, y, heading
        self.arrived_s: float | None = None
        self.g = PlaneGuided()
        self.land_start: tuple[float, float, float] | None = None  # glide slope start
        self.flaring = False
        self.flare_sink_m_s = 1.0  # set when the flare begins
        self.stopped_s: float | None = None
        self.leg_start: tuple[float, float] = (0.0, 0.0)  # where the current item began

    def param_defs(self) -> dict[str, ParamDef]:
        defs = {name: ParamDef(value, ptype) for name, (value, ptype)
                in ARDUPLANE_DEFAULTS.items()}
        defs["BATT_CAPACITY"] = ParamDef(self.battery_capacity_mah, INT32)
        return defs

    def physics_from_params(self, phys: physics.VehicleParams,
                            params: ParamTable) -> physics.VehicleParams:
        assert isinstance(phys, physics.PlaneParams)
        low, high = params["AIRSPEED_MIN"], params["AIRSPEED_MAX"]
        return replace(
            phys, airspeed_min_m_s=low, airspeed_max_m_s=high,
            airspeed_cruise_m_s=min(max(params["AIRSPEED_CRUISE"], low), high),
            bank_max_deg=params["ROLL_LIMIT_DEG"],
            loiter_radius_m=max(abs(params["WP_LOITER_RAD"]), 1.0),
            climb_m_s=params["TECS_CLMB_MAX"], sink_m_s=params["TECS_SINK_MAX"],
            alt_gain_1_s=1.0 / max(params["TECS_TIME_CONST"], 0.5),
            rotate_speed_m_s=min(max(phys.rotate_speed_m_s, low), high),
        )

    def max_speed_m_s(self, v: SimVehicle) -> float:
        return float(v.params["AIRSPEED_MAX"])

    def airspeed_m_s(self, v: SimVehicle) -> float:
        """The airspeed demanded now: GUIDED_CHANGE_SPEED, else DO_CHANGE_SPEED, else cruise."""
        return self.g.airspeed_m_s or self.speed_m_s or v.params["AIRSPEED_CRUISE"]

    def loiter(self, v: SimVehicle, x: float, y: float, alt: float, radius_m: float = 0.0,
               ccw: bool | None = None) -> physics.Loiter:
        """ArduPlane's loiter about a point: radius <= 1 means WP_LOITER_RAD (its sign the
        direction unless ``ccw`` says so); flown at the radius its L1 controller settles at."""
        wp_rad = v.params["WP_LOITER_RAD"]
        if abs(radius_m) <= 1.0:
            radius_m = abs(wp_rad) if abs(wp_rad) > 1.0 else 60.0
        if ccw is None:
            ccw = wp_rad < 0
        speed = self.airspeed_m_s(v)
        flown = l1_loiter_radius_m(abs(radius_m), speed, v.origin.alt_m + alt,
                                   v.params["NAVL1_PERIOD"])
        return physics.Loiter(x, y, alt, flown, not ccw, speed)

    # -- modes ---------------------------------------------------------------------------------

    def on_mode_entered(self, v: SimVehicle, mode: int) -> None:
        s = v.state
        self.loiter_center = (s.x_m, s.y_m, s.alt_m)
        self.g = PlaneGuided(center=self.loiter_center, ccw=v.params["WP_LOITER_RAD"] < 0)
        self.speed_m_s = None  # ArduPlane: every mode change forgets DO_CHANGE_SPEED
        self.guided = None
        self.takeoff_start = None
        if mode == TAKEOFF:
            self._setup_takeoff(v)
        if mode == AUTO:  # ArduPlane starts (or resumes) its mission on the ground too
            self.start_mission(v)

    def _setup_takeoff(self, v: SimVehicle) -> None:
        s = v.state
        alt = v.home_alt_m + v.params["TKOFF_ALT"]
        dist = v.params["TKOFF_DIST"]
        if not self.flying:  # a full take-off: the loiter point is fixed once it rolls
            self.takeoff_start = (s.x_m, s.y_m, s.heading_rad)
            return
        if s.alt_m >= alt:
            v.statustext(mav.MAV_SEVERITY_INFO, "Above TKOFF alt - loitering")
            self.guided = self.loiter(v, s.x_m, s.y_m, s.alt_m)
        else:
            v.statustext(mav.MAV_SEVERITY_INFO, "Climbing to TKOFF alt then loitering")
            h = s.heading_rad
            self.guided = self.loiter(v, s.x_m + dist * math.cos(h), s.y_m + dist * math.sin(h),
                                      alt)

    def fallback_target(self, v: SimVehicle) -> physics.Target:
        if not self.flying:
            return physics.Idle()
        return self.loiter(v, *self.loiter_center)

    def _guided_target(self, v: SimVehicle) -> physics.Target:
        if not self.flying:
            return physics.Idle()
        return self.g.target(self, v)

    def _takeoff_target(self, v: SimVehicle) -> physics.Target:
        alt = v.home_alt_m + v.params["TKOFF_ALT"]
        if self.guided is not None:
            return self.guided
        if not self.flying or v.state.alt_m < alt - 2.0:
            return physics.Takeoff(alt)
        x0, y0, h = self.takeoff_start or (v.home_x_m, v.home_y_m, v.state.heading_rad)
        dist = v.params["TKOFF_DIST"]
        self.guided = self.loiter(v, x0 + dist * math.cos(h), y0 + dist * math.sin(h), alt)
        return self.guided

    def _rtl_target(self, v: SimVehicle) -> physics.Target:
        if not self.flying:
            return physics.Idle()
        rtl_alt = v.params["RTL_ALTITUDE"]  # metres above home; -1: the current altitude
        alt = v.home_alt_m + rtl_alt if rtl_alt >= 0 else self.loiter_center[2]
        return self.loiter(v, v.home_x_m, v.home_y_m, alt, v.params["RTL_RADIUS"])

    mode_targets: ClassVar[dict[int, ModeTarget]] = {
        GUIDED: _guided_target, TAKEOFF: _takeoff_target, RTL: _rtl_target,
        AUTO: Behaviour.auto_target,
    }

    def after_step(self, v: SimVehicle) -> None:
        s = v.state
        if not s.on_ground and v.armed:
            self.flying = True
            self.stopped_s = None
        elif self.flying and s.on_ground:
            self.flying = False
            v.statustext(mav.MAV_SEVERITY_INFO, "Landed")
        if v.armed and s.on_ground and v.mode == AUTO and self.land_start is not None:
            # ArduPlane disarms LAND_DISARMDELAY after it has decided it landed (stopped)
            if self.stopped_s is None and s.airspeed_m_s < 1.0:
                self.stopped_s = v.now_s
            delay_s = LANDED_DETECT_S + v.params["LAND_DISARMDELAY"]
            if self.stopped_s is not None and v.now_s - self.stopped_s >= delay_s:
                v.statustext(mav.MAV_SEVERITY_INFO, "Auto disarmed")
                self.disarm(v)
                self.land_start = None
        super().after_step(v)

    def on_armed(self, v: SimVehicle) -> None:
        super().on_armed(v)
        self.land_start, self.flaring, self.stopped_s = None, False, None

    # -- commands (the handlers are in sitl.plane_commands) -------------------------------------

    commands: ClassVar[dict[int, CommandHandler]] = COMMANDS

    def on_position_target(self, v: SimVehicle, t: PositionTarget) -> None:
        """SET_POSITION_TARGET_* in GUIDED: ArduPlane takes only the altitude (never the
        position or the velocity)."""
        if v.mode == GUIDED and t.use_position:
            x, y, _ = self.g.center
            self.g.center = (x, y, t.alt_m)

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
        self.leg_start = (v.state.x_m, v.state.y_m)
        if item.command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self.set_mode(v, RTL)
        elif item.command == mav.MAV_CMD_NAV_LAND:
            s = v.state
            self.land_start = (s.x_m, s.y_m, s.alt_m)
            self.flaring = False
            prev = v.mission.item(item.seq - 1)
            if prev is not None and prev.command == mav.MAV_CMD_NAV_WAYPOINT:
                px, py, palt = self.item_point(v, prev)
                self.land_start = (px, py, palt)

    def item_target(self, v: SimVehicle, item: MissionItem) -> physics.Target:
        x, y, alt = self.item_point(v, item)
        cmd = item.command
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return physics.Takeoff(alt)
        if not self.flying:
            return physics.Idle()
        if cmd == mav.MAV_CMD_NAV_LAND:
            return self._land_target(v, x, y, alt)
        if cmd in (mav.MAV_CMD_NAV_LOITER_UNLIM, mav.MAV_CMD_NAV_LOITER_TIME,
                   mav.MAV_CMD_NAV_LOITER_TURNS):
            radius = item.params[2]
            return self.loiter(v, x, y, alt, radius, ccw=radius < 0 or None)
        return physics.GoTo(x, y, alt, speed_m_s=self.airspeed_m_s(v))

    def _land_target(self, v: SimVehicle, x: float, y: float, alt: float) -> physics.Target:
        """The glide slope from the previous waypoint down to the land point, then the flare
        (LAND_FLARE_ALT above it): wings level, a slow sink to the ground."""
        s = v.state
        low, cruise = v.params["AIRSPEED_MIN"], v.params["AIRSPEED_CRUISE"]
        speed = low + LAND_APPROACH_SPEED_FRACTION * (cruise - low)
        if self.flaring or s.alt_m - alt <= v.params["LAND_FLARE_ALT"]:
            if not self.flaring:
                # ArduPlane's flare sinks on at about the glide's rate (measured: a 400 m /
                # 40 m approach, 1.7 m/s from 3 m to 1 m), never slower than the flare's own
                assert isinstance(v.phys, physics.PlaneParams)
                self.flare_sink_m_s = max(-s.vu_m_s, v.phys.land_sink_m_s)
            self.flaring = True
            return physics.Land(self.flare_sink_m_s)
        x0, y0, alt0 = self.land_start or (s.x_m, s.y_m, s.alt_m)
        span = max(math.hypot(x - x0, y - y0), 1.0)
        total = max(span - LAND_AIM_SHORT_M, 1.0)  # the slope's end, short of the point
        ux, uy = (x - x0) / span, (y - y0) / span
        done_m = max((s.x_m - x0) * ux + (s.y_m - y0) * uy, 0.0)
        # the altitude one TECS time constant ahead on the slope (TECS's feed-forward), so
        # the lagging altitude loop stays on the slope; the slope goes on below the ground
        # ahead of its end, so the plane keeps the slope's sink rate down to the flare (held
        # at the ground's altitude, the lag floated it the last 10 m: with a 400 m / 40 m
        # approach 3 m was reached 25 m short, touchdown 6 m past, the stop 50 m past the
        # point; real ArduPlane: 3 m at 60 m short, stopped within 10 m of the point)
        lead_m = speed * v.params["TECS_TIME_CONST"]
        glide_alt = alt0 + (alt - alt0) * (done_m + lead_m) / total
        # aim at a point ahead on the line, so the track converges onto it
        ahead = min(done_m + 3.0 * speed, span + 200.0)
        return physics.GoTo(x0 + ux * ahead, y0 + uy * ahead, glide_alt, speed_m_s=speed)

    def item_done(self, v: SimVehicle, item: MissionItem) -> bool:
        x, y, alt = self.item_point(v, item)
        cmd = item.command
        if cmd == mav.MAV_CMD_NAV_TAKEOFF:
            return self.flying and v.state.alt_m >= alt - 2.0
        if cmd in (mav.MAV_CMD_NAV_LAND, mav.MAV_CMD_NAV_LOITER_UNLIM,
                   mav.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return False  # ArduPlane stays on its land item after touching down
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
        if distance_xy_m(v, x, y) <= max(v.params["WP_RADIUS"], 5.0):
            return True
        # ArduPlane also passes a waypoint once past its finish line (the perpendicular to
        # the leg through the waypoint), so a plane that cannot turn onto it does not circle
        x0, y0 = self.leg_start
        leg_x, leg_y = x - x0, y - y0
        if math.hypot(leg_x, leg_y) < 1.0:
            return False
        return (v.state.x_m - x) * leg_x + (v.state.y_m - y) * leg_y > 0.0

    def mission_end(self, v: SimVehicle) -> None:
        v.statustext(mav.MAV_SEVERITY_INFO, "Mission complete, changing mode to RTL")
        if self.set_mode(v, RTL) != ACCEPTED:
            return
