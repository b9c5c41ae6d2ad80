"""One vehicle's telemetry: MAVLink messages in, :class:`Telemetry` snapshots out, cheaply.

MAVSDK calls :meth:`TelemetryCache.on_message` (and the other ``on_*`` callbacks) on its own
threads.  They only store a few numbers; a GLOBAL_POSITION_INT (or a change of link state)
schedules one snapshot on the event loop, converted once to the mission's local frame and
shared by every consumer.  A consumer holds only the newest snapshot (a slow one never builds up
a backlog), so many vehicles' streams cost one small object per position message each.

Sources: GLOBAL_POSITION_INT (position, velocity, heading, and ``time_boot_ms``: the vehicle's
clock), HEARTBEAT (mode, armed), BATTERY_STATUS (remaining, energy consumed), EXTENDED_SYS_STATE
(in air), HOME_POSITION, STATUSTEXT (kept to explain refusals), MissionRaw progress, and MAVSDK's
connection state (link lost 3 s after the last heartbeat).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import time
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import replace
from typing import Any

from gcs.geo import GeoPoint, LocalFrame, compass_deg_to_heading_rad
from gcs.vehicles.base import Telemetry, VehicleKind

logger = logging.getLogger(__name__)

MAV_MODE_FLAG_SAFETY_ARMED = 128
LANDED_IN_AIR_STATES = frozenset({2, 3, 4})  # IN_AIR, TAKEOFF, LANDING
STATUS_TEXT_KEEP_S = 5.0
UNKNOWN_MODE = "UNKNOWN"  # before the first heartbeat
WH_PER_HJ = 100.0 / 3600.0  # BATTERY_STATUS.energy_consumed is in hectojoules


class LatestSlot:
    """Holds the newest value for one consumer; ``None`` marks the end of the stream."""

    __slots__ = ("_event", "_value")

    def __init__(self) -> None:
        self._event = asyncio.Event()
        self._value: Telemetry | None = None

    def put(self, value: Telemetry | None) -> None:
        self._value = value
        self._event.set()

    async def get(self) -> Telemetry | None:
        await self._event.wait()
        self._event.clear()
        return self._value


class TelemetryCache:
    def __init__(
        self,
        loop: asyncio.AbstractEventLoop,
        vehicle_id: str,
        kind: VehicleKind,
        frame: LocalFrame,
        mode_name: Callable[[int], str],
        system_id: int,
    ) -> None:
        self._loop = loop
        self._vehicle_id = vehicle_id
        self._kind = kind
        self._frame = frame
        self._mode_name = mode_name
        self._system_id = system_id
        self._slots: set[LatestSlot] = set()
        self._publish_pending = False
        self._closed = False
        self._gpi: dict[str, Any] | None = None
        self.custom_mode: int | None = None
        self.armed = False
        self.link_ok = True
        self.landed_state = 0
        self.battery_remaining_frac: float | None = None
        self.energy_used_wh: float | None = None
        self.mission_item: int | None = None
        self.mission_total: int | None = None
        self.home: GeoPoint | None = None
        self.latest: Telemetry | None = None
        self._status_texts: deque[tuple[float, str]] = deque(maxlen=8)
        self._handlers: dict[str, Callable[[dict[str, Any]], None]] = {
            "GLOBAL_POSITION_INT": self._on_position,
            "HEARTBEAT": self._on_heartbeat,
            "BATTERY_STATUS": self._on_battery,
            "EXTENDED_SYS_STATE": self._on_extended_state,
            "HOME_POSITION": self._on_home,
            "STATUSTEXT": self._on_status_text,
        }

    @property
    def message_names(self) -> tuple[str, ...]:
        return tuple(self._handlers)

    # --- MAVSDK callbacks (any thread) -------------------------------------------------------

    def on_message(self, message: Any, _user_data: Any = None) -> None:
        if message.system_id != self._system_id or message.component_id != 1:
            return
        handler = self._handlers.get(message.message_name)
        if handler is None:
            return
        try:
            handler(json.loads(message.fields_json))
        except (ValueError, KeyError, TypeError) as exc:
            logger.debug("%s: ignoring a malformed %s: %s", self._vehicle_id,
                         message.message_name, exc)

    def on_connected(self, connected: bool, _user_data: Any = None) -> None:
        self.link_ok = bool(connected)
        logger.info("%s: link %s", self._vehicle_id, "regained" if connected else "lost")
        self._schedule_publish()

    def on_mission_progress(self, progress: Any, _user_data: Any = None) -> None:
        self.mission_item = int(progress.current)
        self.mission_total = int(progress.total)

    def _on_position(self, f: dict[str, Any]) -> None:
        self._gpi = f
        self._schedule_publish()

    def _on_heartbeat(self, f: dict[str, Any]) -> None:
        self.custom_mode = int(f["custom_mode"])
        self.armed = bool(int(f["base_mode"]) & MAV_MODE_FLAG_SAFETY_ARMED)

    def _on_battery(self, f: dict[str, Any]) -> None:
        remaining = int(f.get("battery_remaining", -1))
        self.battery_remaining_frac = remaining / 100.0 if remaining >= 0 else None
        energy_hj = int(f.get("energy_consumed", -1))
        self.energy_used_wh = energy_hj * WH_PER_HJ if energy_hj >= 0 else None

    def _on_extended_state(self, f: dict[str, Any]) -> None:
        self.landed_state = int(f.get("landed_state", 0))

    def _on_home(self, f: dict[str, Any]) -> None:
        self.home = GeoPoint(f["latitude"] / 1e7, f["longitude"] / 1e7, f["altitude"] / 1000.0)

    def _on_status_text(self, f: dict[str, Any]) -> None:
        text = f.get("text", "")
        if isinstance(text, list):  # char arrays may arrive as lists of codes
            text = "".join(chr(c) for c in text if c)
        self._status_texts.append((time.monotonic(), str(text).strip("\x00 ")))

    def _schedule_publish(self) -> None:
        if self._publish_pending or self._closed:
            return
        self._publish_pending = True
        try:
            self._loop.call_soon_threadsafe(self._publish)
        except RuntimeError:  # the loop is closed: nobody is listening any more
            self._publish_pending = False

    # --- event loop side ---------------------------------------------------------------------

    def recent_status_texts(self, since: float | None = None) -> list[str]:
        """STATUSTEXTs of the last few seconds, or those after ``since`` (time.monotonic())."""
        oldest = time.monotonic() - STATUS_TEXT_KEEP_S if since is None else since
        return [text for t, text in self._status_texts if t >= oldest and text]

    def _publish(self) -> None:
        self._publish_pending = False
        if self._closed:
            return
        snap = self._snapshot()
        if snap is None:
            return
        self.latest = snap
        for slot in self._slots:
            slot.put(snap)

    def _snapshot(self) -> Telemetry | None:
        f = self._gpi
        if f is None:
            if self.latest is None:
                return None
            return replace(self.latest, link_ok=self.link_ok)
        position = self._frame.to_enu(
            GeoPoint(f["lat"] / 1e7, f["lon"] / 1e7, f["alt"] / 1000.0))
        velocity = (f["vy"] / 100.0, f["vx"] / 100.0, -f["vz"] / 100.0)
        hdg_cdeg = int(f.get("hdg", 65535))
        if hdg_cdeg != 65535:
            heading_rad = compass_deg_to_heading_rad(hdg_cdeg / 100.0)
        elif math.hypot(velocity[0], velocity[1]) > 0.5:
            heading_rad = math.atan2(velocity[1], velocity[0])
        else:
            heading_rad = self.latest.heading_rad if self.latest is not None else 0.0
        mode = self._mode_name(self.custom_mode) if self.custom_mode is not None else UNKNOWN_MODE
        return Telemetry(
            vehicle_id=self._vehicle_id,
            kind=self._kind,
            time_s=f["time_boot_ms"] / 1000.0,
            position=position,
            velocity_enu_m_s=velocity,
            heading_rad=heading_rad,
            armed=self.armed,
            in_air=self._in_air(f),
            mode=mode,
            link_ok=self.link_ok,
            battery_remaining_frac=self.battery_remaining_frac,
            energy_used_wh=self.energy_used_wh,
            mission_item=self.mission_item,
        )

    def _in_air(self, f: dict[str, Any]) -> bool:
        if self._kind is VehicleKind.ROVER:
            return False
        if self.landed_state:
            return self.landed_state in LANDED_IN_AIR_STATES
        return bool(self.armed and f["relative_alt"] > 1000)

    async def snapshots(self) -> AsyncIterator[Telemetry]:
        """Each new snapshot (waits for the next one; never replays an old one)."""
        slot = LatestSlot()
        self._slots.add(slot)
        try:
            while not self._closed:
                snap = await slot.get()
                if snap is None:
                    return
                yield snap
        finally:
            self._slots.discard(slot)

    def close(self) -> None:
        self._closed = True
        for slot in self._slots:
            slot.put(None)
