"""One vehicle's MAVSDK plugins and the commands the firmware strategies send through them.

:class:`MavsdkLink` implements :class:`gcs.vehicles.ardupilot.FirmwareLink`.  It is created when
the system is discovered (MAVSDK plugins only cache data from their creation on) and subscribes
the vehicle's :class:`~gcs.vehicles.mavsdk_telemetry.TelemetryCache` to MAVLink messages, mission
progress and connection state.  Every blocking MAVSDK call runs on the hub's thread pool through
:meth:`MavsdkLink.call`, which refuses at once while the link is down and translates MAVSDK
errors into :mod:`gcs.errors` (with what the vehicle said in STATUSTEXT since the command).
Commands MAVSDK has no call for (DO_SET_MODE with ArduPilot mode numbers, DO_REPOSITION with a
loiter radius, DO_CHANGE_SPEED, SET_MESSAGE_INTERVAL) go through MavlinkDirect and their
COMMAND_ACK is checked.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

from mavsdk.exceptions import MavsdkError
from mavsdk.plugins.action import Action
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.offboard import AccelerationNed, Offboard, PositionNedYaw, VelocityNedYaw
from mavsdk.plugins.param import Param, ParamError, ParamResult
from mavsdk.plugins.telemetry import Telemetry as TelemetryPlugin

from gcs.errors import CommandRejected, VehicleError, VehicleTimeout
from gcs.geo import GeoPoint, LocalFrame
from gcs.vehicles import mavsdk_errors
from gcs.vehicles.ardupilot import FirmwareStrategy, MissionItemSpec, same_mission
from gcs.vehicles.base import PositionVelocitySetpoint, Telemetry
from gcs.vehicles.mavsdk_hub import MavsdkHub
from gcs.vehicles.mavsdk_telemetry import TelemetryCache

T = TypeVar("T")
logger = logging.getLogger(__name__)

MAV_CMD_DO_SET_MODE = 176
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1.0
MODE_CONFIRM_TIMEOUT_S = 3.0  # heartbeats come at 1 Hz


class MavsdkLink:
    """The plugins of one discovered system, and the FirmwareLink commands over them."""

    def __init__(
        self,
        hub: MavsdkHub,
        raw_system: Any,
        system_id: int,
        vehicle_id: str,
        frame: LocalFrame,
        strategy: FirmwareStrategy,
        cache: TelemetryCache,
        on_link_regained: Callable[[], None],
    ) -> None:
        self._hub = hub
        self._system_id = system_id
        self._vehicle_id = vehicle_id
        self._frame = frame
        self._strategy = strategy
        self._cache = cache
        self.ned_origin = LocalFrame(frame.origin)  # the vehicle's LOCAL_NED origin (see connect)
        self.offboard_started = False
        self._guided_shown = False  # the heartbeat showed GUIDED since offboard was started
        self._offboard_start: asyncio.Task[None] | None = None
        self._offboard_error: VehicleError | None = None
        self._closed = False
        self.action = Action(raw_system)
        self.offboard = Offboard(raw_system)
        self.telemetry = TelemetryPlugin(raw_system)
        self.mission = MissionRaw(raw_system)
        self.param = Param(raw_system)
        self.direct = MavlinkDirect(raw_system)
        self._unsubscribe: list[Callable[[], None]] = []
        for name in cache.message_names:
            handle = self.direct.subscribe_message(name, cache.on_message)
            self._unsubscribe.append(functools.partial(self.direct.unsubscribe_message, handle))
        handle = self.mission.subscribe_mission_progress(cache.on_mission_progress)
        self._unsubscribe.append(
            functools.partial(self.mission.unsubscribe_mission_progress, handle))
        loop = asyncio.get_running_loop()

        def on_connected(connected: bool, user_data: Any = None) -> None:  # MAVSDK's thread
            cache.on_connected(connected, user_data)
            if connected:
                with contextlib.suppress(RuntimeError):  # the loop closed during shutdown
                    loop.call_soon_threadsafe(on_link_regained)

        handle = raw_system.subscribe_is_connected(on_connected)
        self._unsubscribe.append(functools.partial(raw_system.unsubscribe_is_connected, handle))

    @property
    def vehicle_id(self) -> str:
        return self._vehicle_id

    @property
    def frame(self) -> LocalFrame:
        return self._frame

    @property
    def latest(self) -> Telemetry | None:
        return self._cache.latest

    @property
    def home(self) -> GeoPoint | None:
        return self._cache.home

    def close(self) -> None:
        """Unsubscribe and destroy the plugins (idempotent)."""
        if self._offboard_start is not None:
            self._offboard_start.cancel()
        for unsubscribe in self._unsubscribe:
            with contextlib.suppress(Exception):
                unsubscribe()
        self._unsubscribe.clear()
        if self._closed:
            return
        self._closed = True
        for plugin in (self.action, self.offboard, self.telemetry, self.mission, self.param,
                       self.direct):
            with contextlib.suppress(Exception):
                plugin.destroy()

    async def set_mode(self, custom_mode: int, what: str) -> None:
        """DO_SET_MODE, then wait until the heartbeat shows the mode (so ``latest`` agrees)."""
        await self.command_long(MAV_CMD_DO_SET_MODE,
                                (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(custom_mode)), what)
        name = self._strategy.mode_name(custom_mode)
        await self.wait_until(lambda s: s.mode == name, MODE_CONFIRM_TIMEOUT_S,
                              f"{what} (waiting for the heartbeat to show {name})")

    async def command_long(self, command: int, params: Sequence[float], what: str) -> None:
        fields: dict[str, Any] = {"target_system": self._system_id, "target_component": 1,
                                  "command": command, "confirmation": 0}
        for i in range(7):
            fields[f"param{i + 1}"] = _finite(params[i]) if i < len(params) else 0.0
        await self._send_command("COMMAND_LONG", fields, what)

    async def command_int(
        self, command: int, params: Sequence[float], point: GeoPoint, what: str
    ) -> None:
        fields: dict[str, Any] = {
            "target_system": self._system_id, "target_component": 1, "frame": 0,
            "command": command, "current": 0, "autocontinue": 0,
            "x": round(point.lat_deg * 1e7), "y": round(point.lon_deg * 1e7), "z": point.alt_m,
        }
        for i in range(4):
            fields[f"param{i + 1}"] = _finite(params[i]) if i < len(params) else 0.0
        await self._send_command("COMMAND_INT", fields, what)

    async def _send_command(self, name: str, fields: dict[str, Any], what: str) -> None:
        message = MavlinkMessage(name, 0, 0, self._system_id, 1, json.dumps(fields))
        started = time.monotonic()
        ack = await self.call(what, self.direct.send_command, message)
        result = int(json.loads(ack.fields_json).get("result", 0))
        error = mavsdk_errors.ack_error(result, what, self.vehicle_id, self._said(started))
        if error is not None:
            raise error

    async def set_param_float(self, name: str, value: float) -> None:
        param = self.param
        what = f"setting {name} to {value:g}"
        try:
            await self.call(what, param.set_param_float, name, float(value), raw=True)
        except ParamError as exc:
            if exc.result != ParamResult.WRONG_TYPE:
                raise mavsdk_errors.translate(exc, what, self.vehicle_id) from exc
            await self.call(what, param.set_param_int, name, round(value))

    async def set_param_int(self, name: str, value: int) -> None:
        """An integer parameter (ArduPlane's TKOFF_ALT, say), set with its own type."""
        await self.call(f"setting {name} to {value}", self.param.set_param_int, name, int(value))

    async def get_param(self, name: str) -> float | None:
        """A parameter's value whatever its type, or None if the vehicle has no such one."""
        try:
            return float(await self.call(f"reading {name}", self.param.get_param_float, name,
                                         raw=True))
        except ParamError as exc:
            if exc.result != ParamResult.WRONG_TYPE:
                return None
        try:
            return float(await self.call(f"reading {name}", self.param.get_param_int, name,
                                         raw=True))
        except ParamError:
            return None

    async def arm_once(self) -> None:
        await self.call("arming", self.action.arm)

    async def offboard_follow(self, setpoint: PositionVelocitySetpoint, yaw_deg: float) -> None:
        """Store and send one setpoint (never waits for the vehicle); start offboard beside it
        when it is not active.  A failed start is raised by the next call."""
        origin = self.ned_origin
        enu = origin.to_enu(self._frame.to_geo(setpoint.position))
        ve, vn, vu = setpoint.velocity_enu_m_s
        offboard = self.offboard
        strategy = self._strategy
        in_guided = self.latest is not None and self.latest.mode == strategy.mode_name(
            strategy.guided_mode)
        failed, self._offboard_error = self._offboard_error, None
        if failed is not None:
            raise failed
        if in_guided:
            self._guided_shown = self.offboard_started
        elif self.offboard_started and self._guided_shown and self.latest is not None:
            # It left GUIDED, and not by a command of ours (hold, return and mission start
            # clear offboard_started first): somebody else took it over.  Not taken back in
            # this setpoint: the station sees the mode in the same telemetry and stops sending
            # (gcs.station.takeover); a later setpoint (the station's own) starts offboard again.
            self.offboard_started = self._guided_shown = False
            raise CommandRejected(f"not taking it back into GUIDED from {self.latest.mode}: its "
                                  "mode was changed from outside", vehicle=self._vehicle_id)
        # Storing and sending a setpoint does not wait for the vehicle: call it in place (a hop
        # through the pool costs more than the call and adds jitter at 10 Hz x many UAVs).
        ae, an, au = setpoint.accel_enu_m_s2
        if ae or an or au:
            self.call_now("sending a setpoint", offboard.set_position_velocity_acceleration_ned,
                          PositionNedYaw(enu.y_m, enu.x_m, -enu.z_m, yaw_deg),
                          VelocityNedYaw(vn, ve, -vu, yaw_deg), AccelerationNed(an, ae, -au))
        else:
            self.call_now("sending a setpoint", offboard.set_position_velocity_ned,
                          PositionNedYaw(enu.y_m, enu.x_m, -enu.z_m, yaw_deg),
                          VelocityNedYaw(vn, ve, -vu, yaw_deg))
        if not (self.offboard_started and in_guided) and self._offboard_start is None:
            # Starting offboard waits for the vehicle's answer: do it beside the setpoints (one
            # start at a time) so that a setpoint never waits, and a station can send every
            # UAV's setpoint of a tick in one pass.
            task = asyncio.get_running_loop().create_task(self._start_offboard())
            self._offboard_start = task

    async def _start_offboard(self) -> None:
        try:
            await self.call("starting offboard (GUIDED)", self.offboard.start)
            self.offboard_started, self._guided_shown = True, False
        except VehicleError as exc:
            self._offboard_error = exc  # raised by the next setpoint
        except Exception:  # not MAVSDK's: say so, the next setpoint tries again
            logger.exception("%s: starting offboard failed", self._vehicle_id)
        finally:
            self._offboard_start = None

    async def upload_mission_items(self, items: Sequence[MissionItemSpec]) -> None:
        raw_items = [MissionItem(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1,
                                 i.param2, i.param3, i.param4, i.x, i.y, i.z, 0) for i in items]
        try:
            await self.call(f"uploading a mission of {len(items)} items",
                             self.mission.upload_mission, raw_items)
        except VehicleTimeout:
            # ArduPilot sends the upload's final MISSION_ACK once and ignores items that arrive
            # after the upload is over: when that ACK is lost, MAVSDK resends the last item
            # until it gives up, although the vehicle has the new mission.  Read it back: if it
            # is the mission sent, the upload worked (else the timeout stands).
            if not await self._vehicle_has_mission(items):
                raise
            logger.info("%s: the mission upload's final answer was lost; read back, the "
                        "vehicle has the new mission (%d items)", self.vehicle_id, len(items))

    async def _vehicle_has_mission(self, items: Sequence[MissionItemSpec]) -> bool:
        try:
            got = await self.call("reading the mission back", self.mission.download_mission)
        except VehicleError as exc:
            logger.debug("%s: reading the mission back failed: %s", self.vehicle_id, exc)
            return False
        return same_mission(items, [MissionItemSpec(
            int(i.seq), int(i.frame), int(i.command), float(i.param1), float(i.param2),
            float(i.param3), float(i.param4), int(i.x), int(i.y), float(i.z), int(i.current),
            int(i.autocontinue)) for i in got])

    async def set_current_mission_item(self, seq: int) -> None:
        await self.call(f"setting the current mission item to {seq}",
                         self.mission.set_current_mission_item, seq)

    async def start_uploaded_mission(self) -> None:
        await self.call("starting the mission", self.mission.start_mission)

    async def wait_until(
        self, done: Callable[[Telemetry], bool], timeout_s: float, what: str
    ) -> Telemetry:
        latest = self.latest
        if latest is not None and latest.link_ok and done(latest):
            return latest
        try:
            async with asyncio.timeout(timeout_s):
                async for snap in self._cache.snapshots():
                    if not snap.link_ok:
                        raise mavsdk_errors.link_down(what, self.vehicle_id)
                    if done(snap):
                        return snap
        except TimeoutError:
            pass
        raise VehicleTimeout(f"{what} did not finish within {timeout_s:g} s; check the vehicle's "
                             "mode and messages", vehicle=self.vehicle_id)

    def _said(self, since: float) -> list[str]:
        """What the vehicle said (STATUSTEXT) since a command was sent: explains refusals."""
        return self._cache.recent_status_texts(since)

    async def call(self, what: str, fn: Callable[..., T], *args: Any, raw: bool = False) -> T:
        """Run one blocking MAVSDK call on the hub's pool, translating its errors."""
        if not self._cache.link_ok:
            raise mavsdk_errors.link_down(what, self.vehicle_id)
        started = time.monotonic()
        try:
            return await self._hub.call(fn, *args)
        except MavsdkError as exc:
            if raw:
                raise
            said = self._said(started)
            raise mavsdk_errors.translate(exc, what, self.vehicle_id, said) from exc

    def call_now(self, what: str, fn: Callable[..., T], *args: Any) -> T:
        """Run a MAVSDK call that does not wait for the vehicle, on the event loop's thread."""
        if not self._cache.link_ok:
            raise mavsdk_errors.link_down(what, self.vehicle_id)
        try:
            return fn(*args)
        except MavsdkError as exc:
            raise mavsdk_errors.translate(exc, what, self.vehicle_id) from exc


def _finite(value: float) -> float:
    return float(value) if math.isfinite(value) else 0.0
