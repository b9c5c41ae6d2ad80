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

A GLOBAL_POSITION_INT can pass MAVLink's checks and still be impossible; :class:`PositionGate`
drops it (the previous snapshot stays; the first drop of each kind is logged at warning):
latitude and longitude both 0 (ArduPilot before a fix), coordinates out of range or more than
``MAX_RANGE_M`` from the mission origin, an altitude more than ``MAX_RANGE_M`` from home, and a
``time_boot_ms`` that goes back or jumps ahead by more than the wall time since the previous
message allows (at up to ``MAX_SPEEDUP`` times real time, plus ``MAX_CLOCK_STEP_S``).  A clock
that really restarted (a reboot) is accepted from its second consistent message on.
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
MAX_RANGE_M = 100_000.0  # horizontally from the mission origin, vertically from home
MAX_SPEEDUP = 1000.0  # the fastest a simulated vehicle's clock may run against the wall clock
MAX_CLOCK_STEP_S = 10.0  # vehicle seconds a clock may move ahead beyond that
M_PER_DEG = 111_320.0
NO_FIX = "no position fix (latitude and longitude 0)"


class PositionGate:
    """Decides whether a GLOBAL_POSITION_INT is possible (see the module docstring)."""

    def __init__(self, vehicle_id: str, origin: GeoPoint) -> None:
        self._vehicle_id = vehicle_id
        self._origin = origin
        self._cos_lat0 = math.cos(math.radians(origin.lat_deg))
        self._last: tuple[int, float] | None = None  # accepted time_boot_ms, wall time
        self._restart: tuple[int, float] | None = None  # a clock discontinuity to confirm
        self._warned: set[str] = set()

    def accept(self, f: dict[str, Any], home_alt_m: float | None) -> bool:
        why = self._impossible_position(f, home_alt_m) or self._clock_step(int(f["time_boot_ms"]))
        if why is None:
            return True
        # No fix yet is what every vehicle reports right after boot: said (once) at INFO; the
        # impossible values are warnings
        first = logging.INFO if why == NO_FIX else logging.WARNING
        level = logging.DEBUG if why in self._warned else first
        self._warned.add(why)
        logger.log(level, "%s: dropping an impossible GLOBAL_POSITION_INT (%s): %s",
                   self._vehicle_id, why, {k: f.get(k) for k in ("time_boot_ms", "lat", "lon",
                                                                  "alt")})
        return False

    def _impossible_position(self, f: dict[str, Any], home_alt_m: float | None) -> str | None:
        lat_e7, lon_e7 = int(f["lat"]), int(f["lon"])
        if lat_e7 == 0 and lon_e7 == 0:
            return NO_FIX
        if abs(lat_e7) > 900_000_000 or abs(lon_e7) > 1_800_000_000:
            return "coordinates out of range"
        d_lon = (lon_e7 / 1e7 - self._origin.lon_deg + 180.0) % 360.0 - 180.0
        north_m = (lat_e7 / 1e7 - self._origin.lat_deg) * M_PER_DEG
        east_m = d_lon * M_PER_DEG * self._cos_lat0
        if math.hypot(north_m, east_m) > MAX_RANGE_M:
            return f"more than {MAX_RANGE_M / 1000:.0f} km from the mission origin"
        ref_alt_m = self._origin.alt_m if home_alt_m is None else home_alt_m
        if abs(int(f["alt"]) / 1000.0 - ref_alt_m) > MAX_RANGE_M:
            return f"altitude more than {MAX_RANGE_M / 1000:.0f} km from home"
        return None

    def _clock_step(self, t_ms: int) -> str | None:
        wall = time.monotonic()
        if self._last is None or self._consistent(t_ms, wall, self._last):
            self._last, self._restart = (t_ms, wall), None
            return None
        if self._restart is not None and self._consistent(t_ms, wall, self._restart):
            logger.warning("%s: its clock restarted (time_boot_ms %d after %d): a reboot?",
                           self._vehicle_id, t_ms, self._last[0])
            self._last, self._restart = (t_ms, wall), None
            return None
        self._restart = (t_ms, wall)
        return "time_boot_ms went back or jumped ahead"

    @staticmethod
    def _consistent(t_ms: int, wall: float, last: tuple[int, float]) -> bool:
        step_s = (t_ms - last[0]) / 1000.0
        return 0.0 <= step_s <= (wall - last[1]) * MAX_SPEEDUP + MAX_CLOCK_STEP_S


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
        self._gate = PositionGate(vehicle_id, frame.origin)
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
        self.received: dict[str, int] = {}  # messages of the vehicle received, by name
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
        name = message.message_name
        self.received[name] = self.received.get(name, 0) + 1
        handler = self._handlers.get(name)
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
        if not self._gate.accept(f, self.home.alt_m if self.home is not None else None):
            return  # the previous snapshot stays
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
