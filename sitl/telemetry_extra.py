"""The rest of what ArduPilot streams in its REQUEST_DATA_STREAM groups (seen from the real
SITL binaries with the conformance probe, ``tests/sitl/conformance_probe.py``): built from the
simulated state, constant where the simulation has no such sensor (a second IMU, vibration).

``EXTRA_SENDERS`` / ``EXTRA_GROUPS`` are merged into :data:`sitl.telemetry.SENDERS` and
:data:`sitl.telemetry.STREAM_GROUPS`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import physics

if TYPE_CHECKING:
    from sitl.vehicle import SimVehicle

M = mav


def _yaw_rad(v: SimVehicle) -> float:
    yaw = math.radians((90.0 - math.degrees(v.state.heading_rad)) % 360.0)
    return yaw - 2 * math.pi if yaw > math.pi else yaw


def _target_xy_alt(v: SimVehicle) -> tuple[float, float, float] | None:
    target = v.behaviour.target(v)
    if isinstance(target, physics.GoTo):
        return target.x_m, target.y_m, target.alt_m
    if isinstance(target, physics.Hold):
        return target.center_x_m, target.center_y_m, target.alt_m
    return None


def _rover(v: SimVehicle) -> bool:
    return bool(v.behaviour.mav_type == mav.MAV_TYPE_GROUND_ROVER)


def send_nav_controller_output(v: SimVehicle) -> None:
    if _rover(v) and v.mode not in (5, 6, 9, 10, 11, 12, 15):
        return  # ArduRover: only in its autopilot modes
    s = v.state
    goal = _target_xy_alt(v)
    dist_m, bearing_deg, alt_err_m = 0.0, math.degrees(_yaw_rad(v)), 0.0
    if goal is not None:
        dx, dy = goal[0] - s.x_m, goal[1] - s.y_m
        dist_m = math.hypot(dx, dy)
        bearing_deg = math.degrees(math.atan2(dx, dy))
        alt_err_m = goal[2] - s.alt_m
    v.mav.nav_controller_output_send(math.degrees(s.roll_rad), math.degrees(s.pitch_rad),
                                     round(bearing_deg), round(bearing_deg),
                                     min(round(dist_m), 65535), alt_err_m, 0.0, 0.0)


def send_position_target_global_int(v: SimVehicle) -> None:
    goal = _target_xy_alt(v) if v.armed else None
    if goal is None:
        return  # ArduPilot sends it only while it has a position target
    lat, lon = v.origin.to_geo(goal[0], goal[1])
    v.mav.position_target_global_int_send(
        v.time_boot_ms, mav.MAV_FRAME_GLOBAL, 0xFF8, round(lat * 1e7), round(lon * 1e7),
        v.origin.alt_m + goal[2], 0, 0, 0, 0, 0, 0, 0, 0)


def send_servo_output_raw(v: SimVehicle) -> None:
    pwm = 1500 if v.armed else 1000
    v.mav.servo_output_raw_send(v.time_boot_ms * 1000, 0, *([pwm] * 4), *([0] * 4),
                                *([0] * 8))


def send_rc_channels_scaled(v: SimVehicle) -> None:
    if _rover(v):  # ArduRover streams it with RC_CHANNELS; ArduCopter does not
        v.mav.rc_channels_scaled_send(v.time_boot_ms, 0, *([0] * 8), 255)


def send_vibration(v: SimVehicle) -> None:
    v.mav.vibration_send(v.time_boot_ms * 1000, 0.01, 0.01, 0.01, 0, 0, 0)


def send_ahrs(v: SimVehicle) -> None:
    v.mav.ahrs_send(0.0, 0.0, 0.0, 0.0, 0.0, 0.01, 0.01)


def send_ahrs2(v: SimVehicle) -> None:
    lat, lon = v.position_deg if v.has_origin else (0.0, 0.0)
    s = v.state
    v.mav.ahrs2_send(s.roll_rad, s.pitch_rad, _yaw_rad(v), v.altitude_amsl_m,
                     round(lat * 1e7), round(lon * 1e7))


def send_simstate(v: SimVehicle) -> None:
    lat, lon = v.position_deg
    s = v.state
    v.mav.simstate_send(s.roll_rad, s.pitch_rad, _yaw_rad(v), 0.0, 0.0, -9.81, 0.0, 0.0, 0.0,
                        round(lat * 1e7), round(lon * 1e7))


def send_power_status(v: SimVehicle) -> None:
    v.mav.power_status_send(5000, 0, mav.MAV_POWER_STATUS_BRICK_VALID)


def send_meminfo(v: SimVehicle) -> None:
    v.mav.meminfo_send(0, 65535, 131072)


def send_scaled_imu2(v: SimVehicle) -> None:
    v.mav.scaled_imu2_send(v.time_boot_ms, 0, 0, -1000, 0, 0, 0, 200, 0, 400)


def send_scaled_imu3(v: SimVehicle) -> None:
    v.mav.scaled_imu3_send(v.time_boot_ms, 0, 0, -1000, 0, 0, 0, 200, 0, 400)


def standard_pressure_hpa(altitude_amsl_m: float) -> float:
    """The ISA standard atmosphere's static pressure at an altitude (what the barometers read)."""
    return float(1013.25 * (1.0 - 2.25577e-5 * altitude_amsl_m) ** 5.25588)


def send_scaled_pressure2(v: SimVehicle) -> None:
    v.mav.scaled_pressure2_send(v.time_boot_ms, standard_pressure_hpa(v.altitude_amsl_m), 0.0,
                                2000)


EXTRA_SENDERS: dict[int, Callable[[SimVehicle], None]] = {
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: send_nav_controller_output,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: send_position_target_global_int,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: send_servo_output_raw,
    M.MAVLINK_MSG_ID_RC_CHANNELS_SCALED: send_rc_channels_scaled,
    M.MAVLINK_MSG_ID_VIBRATION: send_vibration,
    M.MAVLINK_MSG_ID_AHRS: send_ahrs,
    M.MAVLINK_MSG_ID_AHRS2: send_ahrs2,
    M.MAVLINK_MSG_ID_SIMSTATE: send_simstate,
    M.MAVLINK_MSG_ID_POWER_STATUS: send_power_status,
    M.MAVLINK_MSG_ID_MEMINFO: send_meminfo,
    M.MAVLINK_MSG_ID_SCALED_IMU2: send_scaled_imu2,
    M.MAVLINK_MSG_ID_SCALED_IMU3: send_scaled_imu3,
    M.MAVLINK_MSG_ID_SCALED_PRESSURE2: send_scaled_pressure2,
}

# ArduPilot's groups (GCS_MAVLink ``STREAM_*`` tables), the messages added to each
EXTRA_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_SCALED_IMU2, M.MAVLINK_MSG_ID_SCALED_IMU3,
                                    M.MAVLINK_MSG_ID_SCALED_PRESSURE2),
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_POWER_STATUS, M.MAVLINK_MSG_ID_MEMINFO,
                                        M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
                                        M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
                                    M.MAVLINK_MSG_ID_RC_CHANNELS_SCALED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_SIMSTATE, M.MAVLINK_MSG_ID_AHRS2),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_AHRS, M.MAVLINK_MSG_ID_VIBRATION),
}
