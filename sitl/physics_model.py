"""The data of the pure vehicle physics: parameters, state and targets.

Everything here is a frozen dataclass; :mod:`sitl.physics` is the entry point that re-exports it
together with ``step`` and ``energy_rate_w``.  Frame: metres east (``x_m``) / north (``y_m``) of
the vehicle's own home, ``alt_m`` up above home, ``heading_rad`` counter-clockwise from east,
velocities east/north/up in m/s.

Energy parameters (all powers in W, electrical, drawn from the battery):

* copter: ``base_power_w + hover_power_w + speed2_power_w_s2_m2 * v_h**2
  + max(0, mass_kg * g * v_up) / propulsive_efficiency`` while flying, ``base_power_w`` on the
  ground.
* plane: ``base_power_w + max(0, P_aero + mass_kg * g * v_up) / propulsive_efficiency`` with the
  drag polar ``P_aero = 0.5 rho S CD0 v**3 + 2 (n m g)**2 / (rho S pi e AR v)`` (``n`` the load
  factor ``1 / cos(roll)``); it is smallest at ``min_power_airspeed_m_s()``.  On the ground only
  ``base_power_w`` (plus the rolling term of the take-off run, neglected).
* rover: ``base_power_w + rolling_resistance * mass_kg * g * v / drivetrain_efficiency``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

GRAVITY_M_S2 = 9.80665
AIR_DENSITY_KG_M3 = 1.225  # ISA sea level


def _require_positive(obj: object, *, allow_zero: tuple[str, ...] = ()) -> None:
    """Raise ValueError naming the first float field that is not finite and > 0 (or >= 0)."""
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            continue
        low_ok = value >= 0.0 if f.name in allow_zero else value > 0.0
        if not (math.isfinite(value) and low_ok):
            bound = ">= 0" if f.name in allow_zero else "> 0"
            raise ValueError(
                f"{type(obj).__name__}.{f.name} is {value!r}; it must be a finite number {bound}"
            )


@dataclass(frozen=True, slots=True)
class CopterParams:
    """An ArduCopter 4.x-like multirotor (defaults are ArduCopter's parameter defaults)."""

    max_speed_m_s: float = 10.0  # WPNAV_SPEED 1000 cm/s
    max_accel_m_s2: float = 2.5  # WPNAV_ACCEL 250 cm/s/s
    climb_m_s: float = 2.5  # WPNAV_SPEED_UP 250 cm/s
    descent_m_s: float = 1.5  # WPNAV_SPEED_DN 150 cm/s
    land_speed_m_s: float = 0.5  # LAND_SPEED 50 cm/s (below land_alt_low_m)
    yaw_rate_rad_s: float = 1.5
    accel_z_m_s2: float = 2.5  # PILOT_ACCEL_Z 250 cm/s/s
    land_alt_low_m: float = 10.0  # LAND_ALT_LOW 1000 cm: above it LAND descends at descent_m_s
    pos_gain_1_s: float = 1.0  # PSC_POSXY_P
    pos_z_gain_1_s: float = 1.0  # PSC_POSZ_P
    # How fast the horizontal acceleration (the lean) may change while it tracks a position +
    # velocity target: fitted to real ArduCopter 4.7 SITL by bench.bench_copter_tracking (it
    # also sets the shaping's gains, jerk / accel, as ArduPilot's position controller does).
    jerk_xy_m_s3: float = 2.5
    # The share of a target's acceleration feed-forward the copter realises: real ArduCopter 4.7
    # SITL settles 0.43 m outside a 30 m circle flown at 6 m/s with the centripetal acceleration
    # fed forward and 1.11 m outside without it (bench.bench_copter_tracking); the linear model's
    # offset scales with the part not fed forward, so 1 - 0.43 / 1.11.
    accel_ff_share: float = 0.6
    # energy (see the module docstring)
    mass_kg: float = 1.5
    base_power_w: float = 5.0  # avionics, always on
    hover_power_w: float = 180.0
    speed2_power_w_s2_m2: float = 1.0  # W per (m/s)^2 of horizontal speed
    propulsive_efficiency: float = 0.5  # for the climb power m g v_up
    battery_capacity_wh: float = 74.0  # 4S 5000 mAh
    battery_nominal_v: float = 14.8

    def __post_init__(self) -> None:
        _require_positive(self)
        if self.propulsive_efficiency > 1.0:
            raise ValueError("CopterParams.propulsive_efficiency must be in (0, 1]")


@dataclass(frozen=True, slots=True)
class PlaneParams:
    """An ArduPlane 4.x-like fixed wing: the chapter's Dubins vehicle (it cannot hover)."""

    airspeed_min_m_s: float = 10.0  # AIRSPEED_MIN
    airspeed_max_m_s: float = 22.0  # AIRSPEED_MAX
    airspeed_cruise_m_s: float = 16.0  # AIRSPEED_CRUISE
    bank_max_deg: float = 45.0  # ROLL_LIMIT_DEG
    climb_m_s: float = 5.0  # TECS_CLMB_MAX
    sink_m_s: float = 5.0  # TECS_SINK_MAX
    accel_m_s2: float = 0.7  # most airspeed change per second in the air (TECS, measured)
    airspeed_tau_s: float = 3.0  # airspeed lag: closes 1/e of a small error in this time
    roll_rate_deg_s: float = 90.0
    loiter_radius_m: float = 60.0  # WP_LOITER_RAD (Hold loiters clockwise at this radius)
    vert_accel_m_s2: float = 2.0  # how fast the climb rate changes
    alt_gain_1_s: float = 0.5  # climb rate per metre of altitude error
    course_gain_1_s: float = 1.0  # turn rate per radian of course error
    loiter_field_gain: float = 2.0  # steepness of the loiter vector field (dimensionless)
    takeoff_accel_m_s2: float = 5.0  # ground-roll acceleration (TAKEOFF mode, full throttle)
    # the full-throttle take-off climb (measured on ArduPlane SITL's default plane)
    takeoff_climb_m_s: float = 10.0  # its climb rate
    takeoff_speed_margin: float = 1.25  # its airspeed / cruise
    takeoff_vert_accel_m_s2: float = 5.0  # how sharply it levels off at the take-off altitude
    rotate_speed_m_s: float = 16.5  # lift off at this ground speed (measured)
    land_sink_m_s: float = 1.0  # LAND: the flare's descent rate (measured)
    ground_brake_m_s2: float = 3.0  # deceleration on the ground (measured roll-out)
    # energy (see the module docstring)
    mass_kg: float = 5.0
    wing_area_m2: float = 0.5
    cd0: float = 0.03
    aspect_ratio: float = 6.0
    oswald: float = 0.8
    propulsive_efficiency: float = 0.6
    base_power_w: float = 5.0
    battery_capacity_wh: float = 150.0  # 6S 6750 mAh
    battery_nominal_v: float = 22.2

    def __post_init__(self) -> None:
        _require_positive(self)
        if not self.airspeed_min_m_s <= self.airspeed_cruise_m_s <= self.airspeed_max_m_s:
            raise ValueError(
                "PlaneParams airspeeds must satisfy min <= cruise <= max (airspeed_*_m_s)"
            )
        if not self.airspeed_min_m_s <= self.rotate_speed_m_s <= self.airspeed_max_m_s:
            raise ValueError("PlaneParams.rotate_speed_m_s must lie in the airspeed range")
        if not self.bank_max_deg < 89.0:
            raise ValueError("PlaneParams.bank_max_deg must be below 89 degrees")
        if self.propulsive_efficiency > 1.0 or self.oswald > 1.0:
            raise ValueError("PlaneParams.propulsive_efficiency and oswald must be in (0, 1]")

    def min_turn_radius_m(self, airspeed_m_s: float) -> float:
        """v^2 / (g tan(bank_max)): the tightest circle the plane can fly at this airspeed."""
        return airspeed_m_s * airspeed_m_s / (
            GRAVITY_M_S2 * math.tan(math.radians(self.bank_max_deg))
        )

    def takeoff_airspeed_m_s(self, cruise_m_s: float) -> float:
        """The airspeed of the full-throttle take-off climb (within the airspeed range)."""
        return min(max(self.takeoff_speed_margin * cruise_m_s, self.airspeed_min_m_s),
                   self.airspeed_max_m_s)

    def parasitic_coeff(self) -> float:
        """a in P_aero = a v^3 + b n^2 / v  (W s^3 / m^3)."""
        return 0.5 * AIR_DENSITY_KG_M3 * self.wing_area_m2 * self.cd0

    def induced_coeff(self) -> float:
        """b in P_aero = a v^3 + b n^2 / v  (W m / s), level flight (n = 1)."""
        weight_n = self.mass_kg * GRAVITY_M_S2
        span_term = (AIR_DENSITY_KG_M3 * self.wing_area_m2 * math.pi * self.oswald
                     * self.aspect_ratio)
        return 2.0 * weight_n * weight_n / span_term

    def min_power_airspeed_m_s(self) -> float:
        """The airspeed of least aerodynamic power in level flight, (b / 3a)^(1/4)."""
        return float((self.induced_coeff() / (3.0 * self.parasitic_coeff())) ** 0.25)

    def best_glide_airspeed_m_s(self) -> float:
        """The airspeed of least drag (best glide ratio), (b / a)^(1/4)."""
        return float((self.induced_coeff() / self.parasitic_coeff()) ** 0.25)


@dataclass(frozen=True, slots=True)
class RoverParams:
    """An ArduRover 4.x-like ground vehicle (skid steering unless min_turn_radius_m > 0)."""

    # real ArduRover SITL (4.7, rover.parm, `--model rover`): any DO_CHANGE_SPEED is taken and
    # driven, up to 20.0 m/s at full throttle (30 and 50 m/s asked: 20.0 m/s); docs/fixed-wing.md
    max_speed_m_s: float = 20.0
    cruise_speed_m_s: float = 5.0  # WP_SPEED / CRUISE_SPEED (rover.parm: 5)
    accel_m_s2: float = 1.0  # ATC_ACCEL_MAX (also the braking rate)
    turn_rate_max_rad_s: float = 1.0
    min_turn_radius_m: float = 0.0  # 0: may pivot in place; > 0: Ackermann-like, turn <= v / R
    heading_gain_1_s: float = 2.0
    # energy (see the module docstring)
    mass_kg: float = 10.0
    base_power_w: float = 5.0
    rolling_resistance: float = 0.05
    drivetrain_efficiency: float = 0.7
    battery_capacity_wh: float = 100.0
    battery_nominal_v: float = 14.8

    def __post_init__(self) -> None:
        _require_positive(self, allow_zero=("min_turn_radius_m",))
        if self.cruise_speed_m_s > self.max_speed_m_s:
            raise ValueError("RoverParams.cruise_speed_m_s must not exceed max_speed_m_s")
        if self.drivetrain_efficiency > 1.0:
            raise ValueError("RoverParams.drivetrain_efficiency must be in (0, 1]")


VehicleParams = CopterParams | PlaneParams | RoverParams


@dataclass(frozen=True, slots=True)
class State:
    """A vehicle's kinematic state and its integrated energy use.

    ``heading_rad`` is counter-clockwise from east (not a compass yaw); ``roll_rad`` and
    ``pitch_rad`` use ArduPilot's ATTITUDE signs: roll > 0 right wing down (a plane turns
    clockwise), pitch > 0 nose up.
    """

    x_m: float
    y_m: float
    alt_m: float
    ve_m_s: float
    vn_m_s: float
    vu_m_s: float
    heading_rad: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    airspeed_m_s: float = 0.0  # planes: airspeed; copters and rovers: horizontal speed
    on_ground: bool = True
    energy_used_j: float = 0.0  # integrated by step()

    @property
    def ground_speed_m_s(self) -> float:
        return math.hypot(self.ve_m_s, self.vn_m_s)


def parked_state(x_m: float = 0.0, y_m: float = 0.0, heading_rad: float = 0.0) -> State:
    """A vehicle at rest on the ground at home (or at a given local point)."""
    return State(x_m, y_m, 0.0, 0.0, 0.0, 0.0, heading_rad)


# --- targets: what the mode layer asks the physics to do --------------------------------------


def _require_finite(obj: object, *values: float) -> None:
    """Raise ValueError naming the first non-finite number field of ``obj``; ``values`` are
    those fields, summed first as a fast path (a finite sum means all are finite)."""
    if math.isfinite(sum(values)):
        return
    for f in fields(obj):  # type: ignore[arg-type]
        value = getattr(obj, f.name)
        if isinstance(value, float | int) and not isinstance(value, bool) and not math.isfinite(
            value
        ):
            raise ValueError(f"{type(obj).__name__}.{f.name} is {value!r}; it must be finite")


def _require_speed(obj: object, speed_m_s: float | None) -> None:
    if speed_m_s is not None and not speed_m_s > 0.0:
        raise ValueError(f"{type(obj).__name__}.speed_m_s must be > 0 or None, not {speed_m_s}")


@dataclass(frozen=True, slots=True)
class Idle:
    """Motors off: on the ground nothing moves; a copter in the air falls, a plane glides."""


@dataclass(frozen=True, slots=True)
class Hold:
    """Copter: brake to a hover; rover: brake to a stop (both ignore the centre); plane: loiter
    clockwise at ``loiter_radius_m`` about the centre (the point where Hold began)."""

    center_x_m: float
    center_y_m: float
    alt_m: float

    def __post_init__(self) -> None:
        _require_finite(self, self.center_x_m, self.center_y_m, self.alt_m)


@dataclass(frozen=True, slots=True)
class Takeoff:
    """Copter: vertical climb to alt_m; plane: ground roll, rotate, climb out along the heading."""

    alt_m: float

    def __post_init__(self) -> None:
        _require_finite(self, self.alt_m)


@dataclass(frozen=True, slots=True)
class GoTo:
    """Fly or drive to a point (speed None: the vehicle's default speed)."""

    x_m: float
    y_m: float
    alt_m: float
    speed_m_s: float | None = None
    yaw_rad: float | None = None  # copter only; None: face the direction of travel

    def __post_init__(self) -> None:
        _require_finite(self, self.x_m, self.y_m, self.alt_m, self.speed_m_s or 0.0,
                        self.yaw_rad or 0.0)
        _require_speed(self, self.speed_m_s)


@dataclass(frozen=True, slots=True)
class VelocityTarget:
    """Copter: fly this ENU velocity; rover: drive at |v| along its direction; plane: course
    and airspeed from (ve, vn), climb rate vu."""

    ve_m_s: float
    vn_m_s: float
    vu_m_s: float
    yaw_rad: float | None = None  # copter only

    def __post_init__(self) -> None:
        _require_finite(self, self.ve_m_s, self.vn_m_s, self.vu_m_s, self.yaw_rad or 0.0)


@dataclass(frozen=True, slots=True)
class PosVelTarget:
    """Copter: track the position with the velocity as feed-forward; plane and rover: GoTo."""

    x_m: float
    y_m: float
    alt_m: float
    ve_m_s: float
    vn_m_s: float
    vu_m_s: float
    yaw_rad: float | None = None  # copter only
    ae_m_s2: float = 0.0  # copter only: horizontal acceleration feed-forward
    an_m_s2: float = 0.0

    def __post_init__(self) -> None:
        _require_finite(self, self.x_m, self.y_m, self.alt_m, self.ve_m_s, self.vn_m_s,
                        self.vu_m_s, self.yaw_rad or 0.0, self.ae_m_s2, self.an_m_s2)


@dataclass(frozen=True, slots=True)
class Loiter:
    """Circle about (cx, cy); a plane flies max(radius, its minimum turn radius).  A rover
    drives to the centre and stops."""

    cx_m: float
    cy_m: float
    alt_m: float
    radius_m: float
    clockwise: bool = True
    speed_m_s: float | None = None

    def __post_init__(self) -> None:
        _require_finite(self, self.cx_m, self.cy_m, self.alt_m, self.radius_m,
                        self.speed_m_s or 0.0)
        _require_speed(self, self.speed_m_s)
        if self.radius_m < 0.0:
            raise ValueError(f"Loiter.radius_m is {self.radius_m}; it must be >= 0")


@dataclass(frozen=True, slots=True)
class Land:
    """Copter: descend (descent_m_s above land_alt_low_m, then land_speed_m_s) and touch down;
    plane: straight-in descent at ``sink_m_s`` (None: land_sink_m_s) and a ground roll to a
    stop; rover: stop."""

    sink_m_s: float | None = None

    def __post_init__(self) -> None:
        _require_finite(self, self.sink_m_s or 0.0)
        _require_speed(self, self.sink_m_s)


Target = Idle | Hold | Takeoff | GoTo | VelocityTarget | PosVelTarget | Loiter | Land
