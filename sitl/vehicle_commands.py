"""Commands every simulated ArduPilot vehicle handles the same way, and position-target decoding.

``COMMON_COMMANDS`` maps a MAV_CMD to a handler that returns the MAV_RESULT for the ack; the
vehicle type's behaviour handles the rest (take-off, reposition, speed, ...); anything else is
MAV_RESULT_UNSUPPORTED.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.modes import Command, PositionTarget, global_alt_to_local
from sitl.telemetry import ALL_STREAMED, SENDERS

if TYPE_CHECKING:
    from sitl.vehicle import SimVehicle

ACCEPTED: int = mav.MAV_RESULT_ACCEPTED
DENIED: int = mav.MAV_RESULT_DENIED
FAILED: int = mav.MAV_RESULT_FAILED
FORCE_ARM_MAGIC = 21196
_MAX_INTERVAL_US = 60_000_000


def _message_id(value: float) -> int | None:
    if not math.isfinite(value) or value != int(value) or int(value) not in SENDERS:
        return None
    return int(value)


def _request_message(v: SimVehicle, cmd: Command) -> int:
    msg_id = _message_id(cmd.params[0])
    if msg_id is None:
        return FAILED
    v.after_ack.append(lambda: v.send_now(msg_id))
    return ACCEPTED


def _set_message_interval(v: SimVehicle, cmd: Command) -> int:
    msg_id = _message_id(cmd.params[0])
    interval_us = cmd.params[1]
    if msg_id is None or not math.isfinite(interval_us) or interval_us > _MAX_INTERVAL_US:
        return FAILED
    if interval_us == 0:  # back to this vehicle type's default
        rate_hz = v.behaviour.default_stream_hz if msg_id in ALL_STREAMED else 0.0
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            rate_hz = 1.0
        v.set_interval(msg_id, 1.0 / rate_hz if rate_hz > 0 else None)
    elif interval_us < 0:
        v.set_interval(msg_id, None)
    else:
        v.set_interval(msg_id, interval_us / 1e6)
    return ACCEPTED


def _get_message_interval(v: SimVehicle, cmd: Command) -> int:
    msg_id = _message_id(cmd.params[0])
    if msg_id is None:
        return FAILED
    interval_s = v.intervals.get(msg_id)
    interval_us = -1 if interval_s is None else round(interval_s * 1e6)
    v.after_ack.append(lambda: v.mav.message_interval_send(msg_id, interval_us))
    return ACCEPTED


def _autopilot_capabilities(v: SimVehicle, cmd: Command) -> int:
    v.after_ack.append(lambda: v.send_now(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION))
    return ACCEPTED


def _get_home(v: SimVehicle, cmd: Command) -> int:
    v.after_ack.append(lambda: v.send_now(mav.MAVLINK_MSG_ID_HOME_POSITION))
    return ACCEPTED


def _arm_disarm(v: SimVehicle, cmd: Command) -> int:
    arm, force = cmd.params[0], cmd.params[1] == FORCE_ARM_MAGIC
    if arm == 1.0:
        if v.armed:
            return ACCEPTED
        reason = None if force else v.behaviour.arm_failure(v)
        if reason is not None:
            v.statustext(mav.MAV_SEVERITY_CRITICAL, f"PreArm: {reason}")
            return FAILED
        v.armed = True
        if v.position_ok and not v.home_locked:  # ArduPilot: home is where it arms
            v.set_home_here()
        v.behaviour.on_armed(v)
        return ACCEPTED
    if arm == 0.0:
        if not v.armed:
            return ACCEPTED
        if not force and not v.behaviour.may_disarm(v):
            v.statustext(mav.MAV_SEVERITY_CRITICAL, "Arm: Rejected, vehicle is flying")
            return FAILED
        v.behaviour.disarm(v)
        return ACCEPTED
    return DENIED


def _do_set_mode(v: SimVehicle, cmd: Command) -> int:
    base, custom = cmd.params[0], cmd.params[1]
    if not (math.isfinite(base) and math.isfinite(custom)) or custom != int(custom):
        return DENIED
    if not int(base) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        return DENIED
    return v.behaviour.set_mode(v, int(custom))


def _do_set_home(v: SimVehicle, cmd: Command) -> int:
    if not v.position_ok:
        return FAILED
    if cmd.params[0] == 1.0:
        v.set_home_here()
        return ACCEPTED
    lat, lon, alt = cmd.params[4], cmd.params[5], cmd.params[6]
    if not (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)):
        return DENIED
    if not (-90 <= lat <= 90 and -180 <= lon <= 180) or (lat == 0 and lon == 0):
        return DENIED
    v.home_x_m, v.home_y_m = v.origin.to_local(lat, lon)
    v.home_alt_m = alt - v.origin.alt_m
    v.home_locked = True  # a home given by the operator stays where it is at arming
    v.send_now(mav.MAVLINK_MSG_ID_HOME_POSITION)
    return ACCEPTED


def _set_mission_current(v: SimVehicle, cmd: Command) -> int:
    seq = cmd.params[0]
    if not math.isfinite(seq) or not v.mission.set_current(v, int(seq)):
        return DENIED
    return ACCEPTED


COMMON_COMMANDS: dict[int, Callable[[SimVehicle, Command], int]] = {
    mav.MAV_CMD_REQUEST_MESSAGE: _request_message,
    mav.MAV_CMD_SET_MESSAGE_INTERVAL: _set_message_interval,
    mav.MAV_CMD_GET_MESSAGE_INTERVAL: _get_message_interval,
    mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: _autopilot_capabilities,
    mav.MAV_CMD_GET_HOME_POSITION: _get_home,
    mav.MAV_CMD_COMPONENT_ARM_DISARM: _arm_disarm,
    mav.MAV_CMD_DO_SET_MODE: _do_set_mode,
    mav.MAV_CMD_DO_SET_HOME: _do_set_home,
    mav.MAV_CMD_DO_SET_MISSION_CURRENT: _set_mission_current,
}

_IGNORE_POS = 0x7
_IGNORE_VEL = 0x38
_IGNORE_ACCEL = 0x1C0
_ACCEL_IS_FORCE = 0x200
_LOCAL_FRAMES = {mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_OFFSET_NED,
                 mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED}
_RELATIVE_GLOBAL = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT}
_GLOBAL_FRAMES = _RELATIVE_GLOBAL | {mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT}


def position_target(v: SimVehicle, msg: mav.MAVLink_message) -> PositionTarget | None:
    """Decode SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT into the local ENU frame, or None."""
    if not v.position_ok:
        return None
    mask = msg.type_mask
    use_pos, use_vel = (mask & _IGNORE_POS) != _IGNORE_POS, (mask & _IGNORE_VEL) != _IGNORE_VEL
    is_global = msg.get_type() == "SET_POSITION_TARGET_GLOBAL_INT"
    position = (msg.lat_int, msg.lon_int, msg.alt) if is_global else (msg.x, msg.y, msg.z)
    use_accel = (mask & _IGNORE_ACCEL) != _IGNORE_ACCEL and not mask & _ACCEL_IS_FORCE
    values = (*position, msg.vx, msg.vy, msg.vz, msg.afx, msg.afy, msg.afz)
    if not all(math.isfinite(float(x)) for x in values) or not (use_pos or use_vel):
        return None
    s = v.state
    ve, vn, vu = msg.vy, msg.vx, -msg.vz
    ae, an = (msg.afy, msg.afx) if use_accel else (0.0, 0.0)
    if is_global:
        if msg.coordinate_frame not in _GLOBAL_FRAMES:
            return None
        lat, lon = msg.lat_int / 1e7, msg.lon_int / 1e7
        if use_pos and not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return None
        x, y = v.origin.to_local(lat, lon)
        alt = global_alt_to_local(v, msg.coordinate_frame, msg.alt)
    else:
        frame = msg.coordinate_frame
        if frame not in _LOCAL_FRAMES:
            return None
        x, y, alt = msg.y, msg.x, -msg.z
        if frame in (mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED):
            # forward/right/down relative to the vehicle's heading
            c, sn = math.cos(s.heading_rad), math.sin(s.heading_rad)
            fwd, right = msg.x, msg.y
            x, y = fwd * c + right * sn, fwd * sn - right * c
            fwd_v, right_v = msg.vx, msg.vy
            ve, vn = fwd_v * c + right_v * sn, fwd_v * sn - right_v * c
            if use_accel:
                ae, an = msg.afx * c + msg.afy * sn, msg.afx * sn - msg.afy * c
        if frame != mav.MAV_FRAME_LOCAL_NED:
            x, y, alt = x + s.x_m, y + s.y_m, alt + s.alt_m
    if (mask & 0x4) and use_pos:
        alt = s.alt_m  # altitude ignored: keep the current one
    if abs(x) > 1e6 or abs(y) > 1e6 or abs(alt) > 1e5 or max(abs(ve), abs(vn), abs(vu),
                                                             abs(ae), abs(an)) > 1e3:
        return None
    return PositionTarget(x, y, alt, ve, vn, vu, use_pos, use_vel, ae, an)
