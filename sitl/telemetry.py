"""The telemetry messages a simulated vehicle sends, and ArduPilot's stream groups.

Each sender takes the vehicle and sends one message built from its current state.  ``SENDERS``
maps a MAVLink message id to its sender; a message id without one is unknown to this simulator
(REQUEST_MESSAGE / SET_MESSAGE_INTERVAL answer FAILED, as ArduPilot does for ids it cannot send).
``STREAM_GROUPS`` are ArduPilot's REQUEST_DATA_STREAM groups (``SRx_*`` parameters), restricted
to the messages simulated here.  EXTENDED_SYS_STATE is in no group: it is sent only on request.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.telemetry_extra import EXTRA_GROUPS, EXTRA_SENDERS, standard_pressure_hpa

if TYPE_CHECKING:
    from sitl.vehicle import SimVehicle

FIRMWARE_VERSION = (4, 7, 0)  # the real SITL binaries' "V4.7.0-dev"
_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mav.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_BATTERY
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)
_NEEDS_POSITION = mav.MAV_SYS_STATUS_SENSOR_GPS | mav.MAV_SYS_STATUS_PREARM_CHECK
_PRESENT = _SENSORS | mav.MAV_SYS_STATUS_GEOFENCE  # present and healthy; enabled with the fence
CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
    # and the rest real ArduPilot SITL announces (0xFBEF in all): MAVFTP is answered (with a
    # NAK for files, so a client falls back to PARAM_REQUEST_LIST at once; sitl.ftp)
    | mav.MAV_PROTOCOL_CAPABILITY_FTP
    | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | mav.MAV_PROTOCOL_CAPABILITY_TERRAIN
    | mav.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
    | mav.MAV_PROTOCOL_CAPABILITY_COMPASS_CALIBRATION
)


def _deg_e7(value_deg: float) -> int:
    return round(value_deg * 1e7)


def _cdeg_heading(v: SimVehicle) -> int:
    """Compass heading in centidegrees [0, 36000)."""
    return round((90.0 - math.degrees(v.state.heading_rad)) % 360.0 * 100) % 36000


# HEARTBEAT base_mode as the real SITL binaries send it (measured with the conformance probe):
# ArduCopter the same in every mode (custom mode, stabilize, guided and manual input enabled);
# ArduRover manual input in its manual modes, guided in its autopilot modes; planes as before.
F = mav
COPTER_BASE_MODE = (F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_STABILIZE_ENABLED
                    | F.MAV_MODE_FLAG_GUIDED_ENABLED | F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED)
OTHER_BASE_MODE = (F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | F.MAV_MODE_FLAG_STABILIZE_ENABLED
                   | F.MAV_MODE_FLAG_GUIDED_ENABLED | F.MAV_MODE_FLAG_AUTO_ENABLED)
ROVER_MANUAL_MODES = frozenset({0, 1, 3, 16})  # MANUAL, ACRO, STEERING, INITIALISING
ROVER_AUTOPILOT_MODES = frozenset({5, 6, 9, 10, 11, 12, 15})  # LOITER ... GUIDED
# AUTOPILOT_VERSION capabilities: ArduRover announces neither terrain nor flight termination
ROVER_CAPABILITIES_REMOVED = (F.MAV_PROTOCOL_CAPABILITY_TERRAIN
                              | F.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION)


def base_mode(v: SimVehicle) -> int:
    mav_type = v.behaviour.mav_type
    if mav_type == mav.MAV_TYPE_GROUND_ROVER:
        base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if v.mode in ROVER_MANUAL_MODES:
            base |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if v.mode in ROVER_AUTOPILOT_MODES:
            base |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
    elif mav_type == mav.MAV_TYPE_QUADROTOR:
        base = COPTER_BASE_MODE
    else:
        base = OTHER_BASE_MODE
    return int(base | (mav.MAV_MODE_FLAG_SAFETY_ARMED if v.armed else 0))


def send_heartbeat(v: SimVehicle) -> None:
    base = base_mode(v)
    # ArduCopter armed on the ground is still STANDBY; ArduRover armed is ACTIVE
    on_ground = (v.behaviour.landed_state(v) == mav.MAV_LANDED_STATE_ON_GROUND
                 and v.behaviour.mav_type != mav.MAV_TYPE_GROUND_ROVER)
    status = mav.MAV_STATE_ACTIVE if v.armed and not on_ground else mav.MAV_STATE_STANDBY
    if v.battery.critical:
        status = mav.MAV_STATE_CRITICAL
    v.mav.heartbeat_send(v.behaviour.mav_type, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, base, v.mode,
                         status)


def send_sys_status(v: SimVehicle) -> None:
    health = _PRESENT if v.position_ok else _PRESENT & ~_NEEDS_POSITION
    if v.battery.critical:
        health &= ~mav.MAV_SYS_STATUS_SENSOR_BATTERY
    b = v.battery
    v.mav.sys_status_send(
        _PRESENT, _SENSORS, health, 200, round(b.voltage_v * 1000), round(b.current_a * 100),
        round(b.remaining_pct), 0, 0, 0, 0, 0, 0,
    )


def send_gps_raw_int(v: SimVehicle) -> None:
    lat, lon = v.position_deg
    s = v.state
    speed = math.hypot(s.ve_m_s, s.vn_m_s)
    if not v.position_ok or not v.failsafes.gps_ok:
        v.mav.gps_raw_int_send(v.time_boot_ms * 1000, mav.GPS_FIX_TYPE_NO_FIX, 0, 0, 0,
                               9999, 9999, 0, 0, 0)
        return
    v.mav.gps_raw_int_send(
        v.time_boot_ms * 1000, mav.GPS_FIX_TYPE_3D_FIX, _deg_e7(lat), _deg_e7(lon),
        round(v.altitude_amsl_m * 1000), 121, 200, round(speed * 100), _cdeg_heading(v), 10,
    )


def send_global_position_int(v: SimVehicle) -> None:
    s = v.state
    lat, lon = v.position_deg if v.has_origin else (0.0, 0.0)
    v.mav.global_position_int_send(
        v.time_boot_ms, _deg_e7(lat), _deg_e7(lon), round(v.altitude_amsl_m * 1000),
        round(v.relative_alt_m * 1000), round(s.vn_m_s * 100), round(s.ve_m_s * 100),
        round(-s.vu_m_s * 100), _cdeg_heading(v),
    )


def send_local_position_ned(v: SimVehicle) -> None:
    s = v.state
    v.mav.local_position_ned_send(v.time_boot_ms, s.y_m, s.x_m, -s.alt_m, s.vn_m_s, s.ve_m_s,
                                  -s.vu_m_s)


def send_attitude(v: SimVehicle) -> None:
    s = v.state
    yaw = math.radians((90.0 - math.degrees(s.heading_rad)) % 360.0)
    if yaw > math.pi:
        yaw -= 2 * math.pi
    v.mav.attitude_send(v.time_boot_ms, s.roll_rad, s.pitch_rad, yaw, 0.0, 0.0, 0.0)


def send_vfr_hud(v: SimVehicle) -> None:
    s = v.state
    ground_m_s = math.hypot(s.ve_m_s, s.vn_m_s)
    throttle = 0 if not v.armed else 50
    v.mav.vfr_hud_send(s.airspeed_m_s, ground_m_s, _cdeg_heading(v) // 100, throttle,
                       v.altitude_amsl_m, s.vu_m_s)


def send_battery_status(v: SimVehicle) -> None:
    b = v.battery
    cell_mv = round(b.voltage_v / b.cells * 1000)
    voltages = [cell_mv] * b.cells + [65535] * (10 - b.cells)
    faults = mav.MAV_BATTERY_FAULT_DEEP_DISCHARGE if b.failed else 0
    charge = (mav.MAV_BATTERY_CHARGE_STATE_CRITICAL if b.critical
              else mav.MAV_BATTERY_CHARGE_STATE_OK)
    v.mav.battery_status_send(
        0, mav.MAV_BATTERY_FUNCTION_ALL, mav.MAV_BATTERY_TYPE_LIPO, 32767, voltages,
        round(b.current_a * 100), round(b.consumed_mah), round(b.energy_used_j / 100),
        round(b.remaining_pct), 0, charge, (0, 0, 0, 0), 0, faults,
    )


def send_home_position(v: SimVehicle) -> None:
    if not v.home_set:
        return  # ArduPilot sends nothing until it has a home
    lat, lon = v.origin.to_geo(v.home_x_m, v.home_y_m)
    v.mav.home_position_send(
        _deg_e7(lat), _deg_e7(lon), round((v.origin.alt_m + v.home_alt_m) * 1000),
        v.home_y_m, v.home_x_m, -v.home_alt_m, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
        v.time_boot_ms * 1000,
    )


def send_gps_global_origin(v: SimVehicle) -> None:
    if v.home_set:
        v.mav.gps_global_origin_send(_deg_e7(v.origin.lat_deg), _deg_e7(v.origin.lon_deg),
                                     round(v.origin.alt_m * 1000), v.time_boot_ms * 1000)


def send_extended_sys_state(v: SimVehicle) -> None:
    v.mav.extended_sys_state_send(mav.MAV_VTOL_STATE_UNDEFINED, v.behaviour.landed_state(v))


def send_mission_current(v: SimVehicle) -> None:
    # as ArduPilot: total leaves out home (item 0); mission_mode 1 while in the AUTO mode
    in_auto = int(v.mode == v.behaviour.auto_mode)
    v.mav.mission_current_send(v.mission.current_seq, max(v.mission.count - 1, 0),
                               v.mission.state(v), in_auto)


def send_system_time(v: SimVehicle) -> None:
    v.mav.system_time_send(int(time.time() * 1e6), v.time_boot_ms)


def send_autopilot_version(v: SimVehicle) -> None:
    major, minor, patch = FIRMWARE_VERSION
    sw = (major << 24) | (minor << 16) | (patch << 8) | mav.FIRMWARE_VERSION_TYPE_DEV
    capabilities = CAPABILITIES
    if v.behaviour.mav_type == mav.MAV_TYPE_GROUND_ROVER:
        capabilities &= ~ROVER_CAPABILITIES_REMOVED
    v.mav.autopilot_version_send(capabilities, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209,
                                 0x5740, 0x5EED0000 + v.sysid)


_EKF_WITH_POSITION = (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT
                      | mav.EKF_POS_HORIZ_REL | mav.EKF_POS_HORIZ_ABS | mav.EKF_POS_VERT_ABS
                      | mav.EKF_PRED_POS_HORIZ_REL | mav.EKF_PRED_POS_HORIZ_ABS)
_EKF_NO_POSITION = (mav.EKF_ATTITUDE | mav.EKF_VELOCITY_HORIZ | mav.EKF_VELOCITY_VERT
                    | mav.EKF_CONST_POS_MODE)


def send_ekf_status_report(v: SimVehicle) -> None:
    # with a position: attitude, velocities, relative/absolute horizontal and absolute
    # vertical position, predicted horizontal positions (ArduPilot's 0x33F); before one:
    # attitude and velocities in constant-position mode
    good = _EKF_WITH_POSITION if v.position_ok else _EKF_NO_POSITION
    v.mav.ekf_status_report_send(good, 0.01, 0.01, 0.01, 0.01, 0.0)


def send_rc_channels(v: SimVehicle) -> None:
    v.mav.rc_channels_send(v.time_boot_ms, 16, *([1500] * 18), 255)


def send_attitude_quaternion(v: SimVehicle) -> None:
    s = v.state
    yaw = math.radians(90.0 - math.degrees(s.heading_rad))
    cr, sr = math.cos(s.roll_rad / 2), math.sin(s.roll_rad / 2)
    cp, sp = math.cos(s.pitch_rad / 2), math.sin(s.pitch_rad / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    q = (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
         cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
    v.mav.attitude_quaternion_send(v.time_boot_ms, *q, 0.0, 0.0, 0.0)


def send_raw_imu(v: SimVehicle) -> None:
    v.mav.raw_imu_send(v.time_boot_ms * 1000, 0, 0, -1000, 0, 0, 0, 200, 0, 400)


def send_scaled_imu(v: SimVehicle) -> None:
    v.mav.scaled_imu_send(v.time_boot_ms, 0, 0, -1000, 0, 0, 0, 200, 0, 400)


def send_scaled_pressure(v: SimVehicle) -> None:
    v.mav.scaled_pressure_send(v.time_boot_ms, standard_pressure_hpa(v.altitude_amsl_m), 0.0,
                               2000)


SENDERS: dict[int, Callable[[SimVehicle], None]] = {
    mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: send_attitude_quaternion,
    mav.MAVLINK_MSG_ID_RAW_IMU: send_raw_imu,
    mav.MAVLINK_MSG_ID_SCALED_IMU: send_scaled_imu,
    mav.MAVLINK_MSG_ID_SCALED_PRESSURE: send_scaled_pressure,
    mav.MAVLINK_MSG_ID_HEARTBEAT: send_heartbeat,
    mav.MAVLINK_MSG_ID_SYS_STATUS: send_sys_status,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: send_system_time,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: send_gps_raw_int,
    mav.MAVLINK_MSG_ID_ATTITUDE: send_attitude,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: send_local_position_ned,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: send_global_position_int,
    mav.MAVLINK_MSG_ID_MISSION_CURRENT: send_mission_current,
    mav.MAVLINK_MSG_ID_RC_CHANNELS: send_rc_channels,
    mav.MAVLINK_MSG_ID_VFR_HUD: send_vfr_hud,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: send_battery_status,
    mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: send_autopilot_version,
    mav.MAVLINK_MSG_ID_HOME_POSITION: send_home_position,
    mav.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: send_gps_global_origin,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: send_extended_sys_state,
    mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: send_ekf_status_report,
}

STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mav.MAV_DATA_STREAM_RAW_SENSORS: (
        mav.MAVLINK_MSG_ID_RAW_IMU, mav.MAVLINK_MSG_ID_SCALED_PRESSURE,
    ),
    mav.MAV_DATA_STREAM_EXTENDED_STATUS: (
        mav.MAVLINK_MSG_ID_SYS_STATUS, mav.MAVLINK_MSG_ID_MISSION_CURRENT,
        mav.MAVLINK_MSG_ID_GPS_RAW_INT,
    ),
    mav.MAV_DATA_STREAM_POSITION: (
        mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    ),
    mav.MAV_DATA_STREAM_RC_CHANNELS: (mav.MAVLINK_MSG_ID_RC_CHANNELS,),
    mav.MAV_DATA_STREAM_EXTRA1: (mav.MAVLINK_MSG_ID_ATTITUDE,),
    mav.MAV_DATA_STREAM_EXTRA2: (mav.MAVLINK_MSG_ID_VFR_HUD,),
    mav.MAV_DATA_STREAM_EXTRA3: (
        mav.MAVLINK_MSG_ID_SYSTEM_TIME, mav.MAVLINK_MSG_ID_BATTERY_STATUS,
        mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
    ),
}
SENDERS |= EXTRA_SENDERS
for _group, _ids in EXTRA_GROUPS.items():
    STREAM_GROUPS[_group] = (*STREAM_GROUPS[_group], *_ids)
ALL_STREAMED = tuple(m for group in STREAM_GROUPS.values() for m in group)
