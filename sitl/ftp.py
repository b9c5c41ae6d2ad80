"""MAVFTP (FILE_TRANSFER_PROTOCOL), as little as a ground station needs to move on at once.

Real ArduPilot serves files (``@PARAM/param.pck``: every parameter in one transfer).  The
built-in simulator has no file system: it answers every file request with a NAK
``FileNotFound`` and every session reset with an ACK, so MAVProxy / pymavlink fall back to
PARAM_REQUEST_LIST at the first answer instead of timing out twelve requests.  A difference
from ArduPilot written down in docs/simulator.md.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pymavlink.dialects.v20 import ardupilotmega as mav

    from sitl.vehicle import SimVehicle

HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, offset
PAYLOAD_LEN = 251
ACK, NAK = 128, 129
TERMINATE_SESSION, RESET_SESSIONS = 1, 2
ERR_FILE_NOT_FOUND = 10


def answer(request: bytes) -> bytes | None:
    """The reply payload to one FTP request payload (None for a reply or a short payload)."""
    if len(request) < HEADER.size:
        return None
    seq, session, opcode, _size, _req, _burst, _pad, offset = HEADER.unpack_from(request)
    if opcode in (ACK, NAK):
        return None
    if opcode in (TERMINATE_SESSION, RESET_SESSIONS):
        reply = HEADER.pack((seq + 1) & 0xFFFF, session, ACK, 0, opcode, 0, 0, offset)
    else:
        reply = HEADER.pack((seq + 1) & 0xFFFF, session, NAK, 1, opcode, 0, 0, offset)
        reply += bytes([ERR_FILE_NOT_FOUND])
    return reply + bytes(PAYLOAD_LEN - len(reply))


def on_file_transfer_protocol(v: SimVehicle,
                              msg: mav.MAVLink_file_transfer_protocol_message) -> None:
    if msg.target_system not in (0, v.sysid):
        return
    reply = answer(bytes(msg.payload))
    if reply is not None:
        v.mav.file_transfer_protocol_send(0, msg.get_srcSystem(), msg.get_srcComponent(),
                                          list(reply))
