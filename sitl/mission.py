"""The mission protocol of a simulated vehicle, both ways; ArduPilot's rule: item 0 is home.

Upload: MISSION_COUNT -> MISSION_REQUEST_INT per item (re-sent when the station goes quiet) ->
MISSION_ITEM_INT -> MISSION_ACK.  As in ArduPilot's ``MissionItemProtocol``, the timers run on
the vehicle's own clock (``AP_HAL::millis()``: simulated time, so they scale with a speed-up): an
unanswered request is re-sent after 1 s, and the upload is cancelled 8 s after the last item
received (not after it began: a slow upload over a lossy link that still makes progress goes
on).  The final MISSION_ACK is sent once; an item that arrives after the upload completed is
ignored, so a station whose copy of that ACK was lost times out although the vehicle has the
new mission (ArduPilot does the same).  Download: MISSION_REQUEST_LIST -> MISSION_COUNT ->
MISSION_REQUEST_INT / MISSION_REQUEST -> MISSION_ITEM_INT.  Item 0 of a mission is always the
vehicle's home: whatever is uploaded there is kept only as a placeholder, and a download returns
home.  A vehicle with no uploaded mission still has one item (home), as ArduPilot reports.
Fence and rally lists are stored (no effect on flight) so that station-side clears and uploads of
those types succeed.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mav

if TYPE_CHECKING:
    from sitl.vehicle import SimVehicle

log = logging.getLogger(__name__)

MAX_ITEMS = 700
REQUEST_RETRY_S = 1.0  # vehicle seconds (ArduPilot: 1000 ms plus the link's stream slowdown)
UPLOAD_TIMEOUT_S = 8.0  # vehicle seconds since the last item received (ArduPilot: 8000 ms)
SUPPORTED_FRAMES = frozenset({
    mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, mav.MAV_FRAME_GLOBAL_INT,
    mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mav.MAV_FRAME_GLOBAL_TERRAIN_ALT,
    mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, mav.MAV_FRAME_MISSION,
})
ABSOLUTE_FRAMES = frozenset({mav.MAV_FRAME_GLOBAL, mav.MAV_FRAME_GLOBAL_INT})


@dataclass(frozen=True)
class MissionItem:
    seq: int
    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int  # lat degE7
    y: int  # lon degE7
    z: float  # alt m (frame decides the datum)

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7


def _validate(item: MissionItem) -> int:
    if item.frame not in SUPPORTED_FRAMES:
        return int(mav.MAV_MISSION_UNSUPPORTED_FRAME)
    for i, p in enumerate(item.params):
        if not math.isfinite(p):
            return int(mav.MAV_MISSION_INVALID_PARAM1 + i)
    if item.frame != mav.MAV_FRAME_MISSION:
        if not -90e7 <= item.x <= 90e7:
            return int(mav.MAV_MISSION_INVALID_PARAM5_X)
        if not -180e7 <= item.y <= 180e7:
            return int(mav.MAV_MISSION_INVALID_PARAM6_Y)
    if not math.isfinite(item.z):
        return int(mav.MAV_MISSION_INVALID_PARAM7)
    return int(mav.MAV_MISSION_ACCEPTED)


_STORED_FRAME = {mav.MAV_FRAME_GLOBAL_INT: mav.MAV_FRAME_GLOBAL,
                 mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: mav.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 mav.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: mav.MAV_FRAME_GLOBAL_TERRAIN_ALT}


class MissionStore:
    """The stored lists and the protocol state of one vehicle."""

    def __init__(self) -> None:
        self.items: list[MissionItem] = []  # the mission, item 0 = home placeholder
        self.other: dict[int, list[MissionItem]] = {mav.MAV_MISSION_TYPE_FENCE: [],
                                                    mav.MAV_MISSION_TYPE_RALLY: []}
        self.current_seq = 0
        self.started = False
        self.complete = False
        self._upload: list[MissionItem | None] | None = None
        self._upload_type = 0
        self._upload_peer = (0, 0)
        self._last_received_s = 0.0
        self._last_request_s = 0.0

    @property
    def count(self) -> int:
        return max(1, len(self.items))

    def state(self, v: SimVehicle) -> int:
        if len(self.items) <= 1:
            return int(mav.MISSION_STATE_NO_MISSION)
        if self.complete:
            return int(mav.MISSION_STATE_COMPLETE)
        return int(mav.MISSION_STATE_ACTIVE if self.started else mav.MISSION_STATE_NOT_STARTED)

    def item(self, seq: int) -> MissionItem | None:
        return self.items[seq] if 0 < seq < len(self.items) else None

    # -- upload -------------------------------------------------------------------------------

    def on_count(self, v: SimVehicle, msg: mav.MAVLink_mission_count_message) -> None:
        mtype = getattr(msg, "mission_type", 0)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype not in (0, *self.other):
            v.mav.mission_ack_send(*peer, mav.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if msg.count > MAX_ITEMS:
            v.mav.mission_ack_send(*peer, mav.MAV_MISSION_NO_SPACE, mtype)
            return
        if msg.count == 0:
            self._replace(v, mtype, [])
            v.mav.mission_ack_send(*peer, mav.MAV_MISSION_ACCEPTED, mtype)
            return
        self._upload = [None] * msg.count
        self._upload_type, self._upload_peer = mtype, peer
        self._last_received_s = v.now_s
        self._request(v, 0)

    def _request(self, v: SimVehicle, seq: int) -> None:
        self._last_request_s = v.now_s
        # ArduPilot asks with MISSION_REQUEST (answered with MISSION_ITEM or MISSION_ITEM_INT)
        v.mav.mission_request_send(*self._upload_peer, seq, self._upload_type)

    def _next_missing(self) -> int | None:
        assert self._upload is not None
        return next((i for i, it in enumerate(self._upload) if it is None), None)

    def on_item(self, v: SimVehicle, msg: mav.MAVLink_message, is_int: bool) -> None:
        mtype = getattr(msg, "mission_type", 0)
        if self._upload is None or mtype != self._upload_type:
            return
        if not 0 <= msg.seq < len(self._upload):
            v.mav.mission_ack_send(*self._upload_peer, mav.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        if not is_int and not (math.isfinite(msg.x) and math.isfinite(msg.y)):
            self._upload = None
            v.mav.mission_ack_send(*self._upload_peer, mav.MAV_MISSION_INVALID_PARAM5_X, mtype)
            return
        x, y = (msg.x, msg.y) if is_int else (round(msg.x * 1e7), round(msg.y * 1e7))
        frame = _STORED_FRAME.get(msg.frame, msg.frame)  # ArduPilot keeps the non-INT frame
        item = MissionItem(msg.seq, frame, msg.command, msg.autocontinue,
                           (msg.param1, msg.param2, msg.param3, msg.param4), x, y, msg.z)
        if mtype == 0 and msg.seq == 0:
            item = replace(item, frame=mav.MAV_FRAME_GLOBAL)  # the home placeholder
        verdict = _validate(item)
        if verdict != mav.MAV_MISSION_ACCEPTED:
            self._upload = None
            v.mav.mission_ack_send(*self._upload_peer, verdict, mtype)
            return
        self._upload[msg.seq] = item
        self._last_received_s = v.now_s
        missing = self._next_missing()
        if missing is not None:
            self._request(v, missing)
            return
        items = [it for it in self._upload if it is not None]
        self._upload = None
        self._replace(v, mtype, items)
        v.mav.mission_ack_send(*self._upload_peer, mav.MAV_MISSION_ACCEPTED, mtype)

    def _replace(self, v: SimVehicle, mtype: int, items: list[MissionItem]) -> None:
        if mtype != 0:
            self.other[mtype] = items
            return
        self.items = items
        was_complete, self.complete = self.complete, False
        if was_complete or not 0 < self.current_seq < len(items):  # ArduPilot: from item 1
            self.current_seq = 1 if len(items) > 1 else 0
        v.behaviour.on_mission_changed(v)

    def tick(self, v: SimVehicle) -> None:
        """Re-request a missing item when the station went quiet; give up after a while."""
        if self._upload is None:
            return
        now = v.now_s
        if now - self._last_received_s > UPLOAD_TIMEOUT_S:
            self._upload = None
            v.mav.mission_ack_send(*self._upload_peer, mav.MAV_MISSION_OPERATION_CANCELLED,
                                   self._upload_type)
        elif now - self._last_request_s > REQUEST_RETRY_S:
            missing = self._next_missing()
            if missing is not None:
                self._request(v, missing)

    # -- download, clear, set current ---------------------------------------------------------

    def _list(self, mtype: int) -> list[MissionItem] | None:
        if mtype == 0:
            return self.items
        return self.other.get(mtype)

    def on_request_list(self, v: SimVehicle, msg: mav.MAVLink_message) -> None:
        mtype = getattr(msg, "mission_type", 0)
        items = self._list(mtype)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if items is None:
            v.mav.mission_ack_send(*peer, mav.MAV_MISSION_UNSUPPORTED, mtype)
            return
        v.mav.mission_count_send(*peer, self.count if mtype == 0 else len(items), mtype)

    def on_request(self, v: SimVehicle, msg: mav.MAVLink_message, as_int: bool) -> None:
        mtype = getattr(msg, "mission_type", 0)
        items = self._list(mtype)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if items is None:
            return
        count = self.count if mtype == 0 else len(items)
        if not 0 <= msg.seq < count:
            v.mav.mission_ack_send(*peer, mav.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        item = self._home_item(v) if mtype == 0 and msg.seq == 0 else items[msg.seq]
        current = int(mtype == 0 and msg.seq == self.current_seq)
        if as_int:
            v.mav.mission_item_int_send(*peer, item.seq, item.frame, item.command, current,
                                        item.autocontinue, *item.params, item.x, item.y, item.z,
                                        mtype)
        else:
            v.mav.mission_item_send(*peer, item.seq, item.frame, item.command, current,
                                    item.autocontinue, *item.params, item.x / 1e7, item.y / 1e7,
                                    item.z, mtype)

    @staticmethod
    def _home_item(v: SimVehicle) -> MissionItem:
        lat, lon = v.origin.to_geo(v.home_x_m, v.home_y_m) if v.home_set else (0.0, 0.0)
        return MissionItem(0, mav.MAV_FRAME_GLOBAL, mav.MAV_CMD_NAV_WAYPOINT, 1,
                           (0.0, 0.0, 0.0, 0.0), round(lat * 1e7), round(lon * 1e7),
                           v.origin.alt_m + v.home_alt_m if v.home_set else 0.0)

    def on_clear_all(self, v: SimVehicle, msg: mav.MAVLink_message) -> None:
        mtype = getattr(msg, "mission_type", 0)
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        if mtype == mav.MAV_MISSION_TYPE_ALL:
            for other in self.other:
                self.other[other] = []
            self._replace(v, 0, [])
        elif mtype == 0 or mtype in self.other:
            self._replace(v, mtype, [])
        else:
            v.mav.mission_ack_send(*peer, mav.MAV_MISSION_UNSUPPORTED, mtype)
            return
        v.mav.mission_ack_send(*peer, mav.MAV_MISSION_ACCEPTED, mtype)

    def set_current(self, v: SimVehicle, seq: int) -> bool:
        if not 0 < seq < len(self.items):
            return False
        self.current_seq = seq
        self.complete = False
        v.behaviour.on_mission_changed(v)
        v.send_now(mav.MAVLINK_MSG_ID_MISSION_CURRENT)
        return True

    def reached(self, v: SimVehicle, seq: int) -> None:
        v.mav.mission_item_reached_send(seq)
        log.debug("sysid %d reached mission item %d", v.sysid, seq)
