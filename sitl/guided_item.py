"""MISSION_ITEM(_INT) with ``current = 2``: the classic guided "fly here" (3: change altitude).

As ArduPilot: flown only in GUIDED mode while armed (as a DO_REPOSITION to that point) and
answered with a MISSION_ACK (ACCEPTED, or ERROR when it is not flown); the stored mission is
not touched.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl.modes import Command

if TYPE_CHECKING:
    from sitl.vehicle import SimVehicle

_NON_INT_FRAME = {mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                  mav.MAV_FRAME_GLOBAL_INT: mav.MAV_FRAME_GLOBAL}


def fly_here(v: SimVehicle, msg: Any, is_int: bool) -> None:
    lat, lon = (msg.x / 1e7, msg.y / 1e7) if is_int else (msg.x, msg.y)
    if msg.current == 3:  # altitude only: here, at the new height
        lat, lon = v.position_deg
    ok = v.mode == v.behaviour.guided_mode and v.armed
    if ok:
        cmd = Command(mav.MAV_CMD_DO_REPOSITION, (-1.0, 0.0, 0.0, math.nan, lat, lon, msg.z),
                      _NON_INT_FRAME.get(msg.frame, msg.frame), False)
        try:
            ok = v.behaviour.handle_command(v, cmd) == mav.MAV_RESULT_ACCEPTED
        except ValueError:
            ok = False
    result = mav.MAV_MISSION_ACCEPTED if ok else mav.MAV_MISSION_ERROR
    v.mav.mission_ack_send(msg.get_srcSystem(), msg.get_srcComponent(), result, 0)
