"""The Vehicle Protocol over MAVSDK 4.1 (``mavsdk.asyncio``): one shared hub, one vehicle each.

:class:`MavsdkHub` owns the fleet's single ``mavsdk.asyncio.Mavsdk`` instance (it handles many
systems and one connection per vehicle) and a thread pool sized for the fleet: MAVSDK's calls
block in C until the vehicle answers, and the default pool of ``cpu_count + 4`` threads would
queue commands to many vehicles behind each other.

:class:`MavsdkVehicle` is one system id on that hub.  It creates its plugins when the system is
discovered (MAVSDK plugins only cache data from their creation on), asks for the telemetry rates
it needs (an ArduCopter streams nothing until asked), waits for MAVSDK's health (global
position, home, armable) with a bounded wait, and converts between the mission's local frame and
WGS84 at this edge.  Firmware differences are delegated to :mod:`gcs.vehicles.ardupilot`;
MAVSDK errors become :mod:`gcs.errors` through :mod:`gcs.vehicles.mavsdk_errors`.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
import math
import time
from collections.abc import AsyncIterator, Callable, Sequence
from typing import Any, TypeVar

from mavsdk.autopilot import Autopilot
from mavsdk.exceptions import MavsdkError
from mavsdk.plugins.action import Action
from mavsdk.plugins.mavlink_direct import MavlinkDirect, MavlinkMessage
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.offboard import Offboard, PositionNedYaw, VelocityNedYaw
from mavsdk.plugins.param import Param, ParamError, ParamResult
from mavsdk.plugins.telemetry import Telemetry as TelemetryPlugin
from mavsdk.vehicle import Vehicle as MavsdkVehicleType

from gcs.errors import CommandRejected, ConnectionFailed, VehicleError, VehicleTimeout
from gcs.geo import EnuPoint, GeoPoint, LocalFrame
from gcs.vehicles import mavsdk_errors
from gcs.vehicles.ardupilot import FirmwareStrategy, MissionItemSpec, strategy_for
from gcs.vehicles.base import PositionVelocitySetpoint, Setpoint, Telemetry, VehicleKind
from gcs.vehicles.mavsdk_hub import MavsdkHub
from gcs.vehicles.mavsdk_telemetry import TelemetryCache

logger = logging.getLogger(__name__)
T = TypeVar("T")

KIND_OF_MAVSDK_VEHICLE = {
    MavsdkVehicleType.MULTICOPTER: VehicleKind.COPTER,
    MavsdkVehicleType.FIXED_WING: VehicleKind.PLANE,
    MavsdkVehicleType.ROVER: VehicleKind.ROVER,
}
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAVLINK_MSG_ID_MISSION_CURRENT = 42
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1.0
SLOW_RATE_HZ = 1.0
MODE_CONFIRM_TIMEOUT_S = 3.0  # heartbeats come at 1 Hz

__all__ = ["MavsdkHub", "MavsdkVehicle"]


class MavsdkVehicle:
    """One ArduPilot vehicle (copter, plane or rover) on a :class:`MavsdkHub`."""

    def __init__(
        self,
        hub: MavsdkHub,
        system_id: int,
        frame: LocalFrame,
        *,
        vehicle_id: str | None = None,
        kind: VehicleKind | None = None,
        telemetry_rate_hz: float = 10.0,
        takeoff_timeout_s: float = 90.0,
    ) -> None:
        if not 1 <= system_id <= 255:
            raise ValueError(f"system id {system_id} is not in 1..255")
        self._hub = hub
        self._system_id = system_id
        self._frame = frame
        self._vehicle_id = vehicle_id
        self._expected_kind = kind
        self._kind = kind
        self._rate_hz = telemetry_rate_hz
        self._takeoff_timeout_s = takeoff_timeout_s
        self._strategy: FirmwareStrategy | None = None
        self._cache: TelemetryCache | None = None
        self._plugins: dict[str, Any] = {}
        self._unsubscribe: list[Callable[[], None]] = []
        self._tasks: set[asyncio.Task[None]] = set()
        self._ned_origin: LocalFrame | None = None
        self._offboard_started = False

    # --- identity ----------------------------------------------------------------------------

    @property
    def vehicle_id(self) -> str:
        if self._vehicle_id is not None:
            return self._vehicle_id
        kind = self._kind.value if self._kind is not None else "vehicle"
        return f"{kind}-{self._system_id}"

    @property
    def kind(self) -> VehicleKind:
        if self._kind is None:
            raise RuntimeError(f"{self.vehicle_id}: kind is known only after connect()")
        return self._kind

    @property
    def system_id(self) -> int:
        return self._system_id

    @property
    def frame(self) -> LocalFrame:
        return self._frame

    @property
    def latest(self) -> Telemetry | None:
        """The newest telemetry snapshot (None before the first position arrives)."""
        return self._cache.latest if self._cache is not None else None

    @property
    def home(self) -> GeoPoint | None:
        return self._cache.home if self._cache is not None else None

    # --- connect -----------------------------------------------------------------------------

    async def connect(self, timeout_s: float) -> None:
        """Find the system, set up plugins and telemetry, and wait until it can arm."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        system = await self._hub.wait_for_system(self._system_id, timeout_s)
        raw = MavsdkHub.raw_system(system)
        if raw.autopilot_type() != Autopilot.ARDUPILOT:
            raise ConnectionFailed(
                f"system {self._system_id} runs {raw.autopilot_type().name}, not ArduPilot; "
                "this station flies ArduPilot copters, planes and rovers only",
                vehicle=self.vehicle_id)
        kind = KIND_OF_MAVSDK_VEHICLE.get(raw.vehicle_type())
        if kind is None or (self._expected_kind is not None and kind != self._expected_kind):
            raise ConnectionFailed(
                f"system {self._system_id} is a {raw.vehicle_type().name.lower()}, expected "
                f"{(self._expected_kind or 'a copter, plane or rover')}; check the address "
                "and system id", vehicle=self.vehicle_id)
        self._kind = kind
        self._strategy = strategy_for(kind)
        self._cache = TelemetryCache(loop, self.vehicle_id, kind, self._frame,
                                     self._strategy.mode_name, self._system_id)
        self._create_plugins(raw)
        await self._request_rates()
        await self._wait_healthy(max(0.0, deadline - loop.time()))
        await self._wait_first_position(max(1.0, deadline - loop.time()))
        self._ned_origin = await self._local_ned_origin()
        logger.info("%s: connected and healthy (%s)", self.vehicle_id, kind.value)

    def _create_plugins(self, raw: Any) -> None:
        assert self._cache is not None
        cache = self._cache
        direct = MavlinkDirect(raw)
        mission = MissionRaw(raw)
        self._plugins = {
            "action": Action(raw), "offboard": Offboard(raw), "telemetry": TelemetryPlugin(raw),
            "mission": mission, "param": Param(raw), "direct": direct,
        }
        for name in cache.message_names:
            handle = direct.subscribe_message(name, cache.on_message)
            self._unsubscribe.append(functools.partial(direct.unsubscribe_message, handle))
        handle = mission.subscribe_mission_progress(cache.on_mission_progress)
        self._unsubscribe.append(functools.partial(mission.unsubscribe_mission_progress, handle))

        def on_connected(connected: bool, user_data: Any = None) -> None:
            cache.on_connected(connected, user_data)
            if connected:
                with contextlib.suppress(RuntimeError):  # loop closed during shutdown
                    cache_loop.call_soon_threadsafe(self._on_link_regained)

        cache_loop = asyncio.get_running_loop()
        handle = raw.subscribe_is_connected(on_connected)
        self._unsubscribe.append(functools.partial(raw.unsubscribe_is_connected, handle))

    def _on_link_regained(self) -> None:
        """A vehicle that comes back may have rebooted (rates reset): ask for them again."""
        if self._cache is None:
            return
        task = asyncio.get_running_loop().create_task(self._request_rates())
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _request_rates(self) -> None:
        tel = self._plugins["telemetry"]
        requests: list[tuple[str, Callable[..., Any], float]] = [
            ("position", tel.set_rate_position, self._rate_hz),
            ("health", tel.set_rate_health, SLOW_RATE_HZ),
            ("GPS info", tel.set_rate_gps_info, SLOW_RATE_HZ),
            ("battery", tel.set_rate_battery, SLOW_RATE_HZ),
            ("landed state", tel.set_rate_landed_state, SLOW_RATE_HZ),
            ("home", tel.set_rate_home, SLOW_RATE_HZ),
        ]
        calls = [self._call(f"setting the {name} rate", fn, hz) for name, fn, hz in requests]
        calls.append(self.command_long(
            MAV_CMD_SET_MESSAGE_INTERVAL, (MAVLINK_MSG_ID_MISSION_CURRENT, 1e6 / SLOW_RATE_HZ),
            "setting the mission progress rate"))
        for outcome in await asyncio.gather(*calls, return_exceptions=True):
            if isinstance(outcome, Exception):  # a vehicle may refuse one; health tells later
                logger.warning("%s: %s", self.vehicle_id, outcome)
            elif isinstance(outcome, BaseException):
                raise outcome

    async def _wait_healthy(self, timeout_s: float) -> None:
        tel = self._plugins["telemetry"]
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        missing = ["global position", "home position", "armable"]
        while True:
            health = await self._call("reading health", tel.health)
            missing = [name for name, ok in (
                ("global position", health.is_global_position_ok),
                ("home position", health.is_home_position_ok),
                ("armable", health.is_armable)) if not ok]
            if not missing:
                return
            if loop.time() >= deadline:
                break
            await asyncio.sleep(0.25)
        said = self._cache.recent_status_texts() if self._cache else []
        raise VehicleTimeout(
            f"not ready to arm after {timeout_s:.0f} s (missing: {', '.join(missing)})"
            f"{' - it said: ' + '; '.join(said) if said else ''}; a vehicle needs a GPS fix and "
            "passing pre-arm checks (real SITL takes 10-30 s after boot), so wait or check it",
            vehicle=self.vehicle_id)

    async def _wait_first_position(self, timeout_s: float) -> None:
        if self.latest is None:
            await self.wait_until(lambda _s: True, timeout_s, "waiting for the first position")

    async def _local_ned_origin(self) -> LocalFrame:
        """The origin of the vehicle's LOCAL_NED frame (EKF origin; home if not reported)."""
        try:
            origin = await self._call("reading the EKF origin",
                                      self._plugins["telemetry"].get_gps_global_origin)
            geo = GeoPoint(origin.latitude_deg, origin.longitude_deg, origin.altitude_m)
        except (VehicleError, ValueError) as exc:
            logger.info("%s: no GPS_GLOBAL_ORIGIN (%s); using home as the NED origin",
                        self.vehicle_id, exc)
            if self.home is None:
                raise ConnectionFailed("the vehicle reported neither its EKF origin nor its home "
                                       "position; check its GPS", vehicle=self.vehicle_id) from exc
            geo = self.home
        return LocalFrame(geo)

    # --- the Vehicle Protocol ----------------------------------------------------------------

    async def arm(self) -> None:
        strategy = self._require_strategy()
        if self.latest is not None and self.latest.armed:
            return
        for attempt in range(strategy.arm_attempts):
            try:
                await self._call("arming", self._plugins["action"].arm)
                break
            except CommandRejected:
                if attempt + 1 == strategy.arm_attempts:
                    raise
                delay_s = min(4.0, strategy.arm_backoff_s * 2**attempt)
                logger.info("%s: arming refused, retrying in %.1f s", self.vehicle_id, delay_s)
                await asyncio.sleep(delay_s)
        await self.wait_until(lambda s: s.armed, 5.0, "waiting for the armed state")

    async def takeoff(self, altitude_m: float) -> None:
        if not (math.isfinite(altitude_m) and altitude_m > 0):
            raise ValueError(f"take-off altitude {altitude_m} m must be a positive number")
        await self._require_strategy().takeoff(self, altitude_m, self._takeoff_timeout_s)

    async def follow(self, setpoint: Setpoint) -> None:
        await self._require_strategy().follow(self, setpoint)

    async def upload_mission(self, waypoints: Sequence[EnuPoint], speed_m_s: float) -> None:
        await self._require_strategy().upload_mission(self, waypoints, speed_m_s)

    async def start_mission(self) -> None:
        self._offboard_started = False
        await self._require_strategy().start_mission(self)

    async def hold(self) -> None:
        self._offboard_started = False
        await self._require_strategy().hold(self)

    async def return_to_launch(self) -> None:
        self._offboard_started = False
        await self._require_strategy().return_to_launch(self)

    def telemetry(self) -> AsyncIterator[Telemetry]:
        if self._cache is None:
            raise RuntimeError(f"{self.vehicle_id}: call connect() before telemetry()")
        return self._cache.snapshots()

    async def aclose(self) -> None:
        for task in list(self._tasks):
            task.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        for unsubscribe in self._unsubscribe:
            with contextlib.suppress(Exception):
                unsubscribe()
        self._unsubscribe.clear()
        if self._cache is not None:
            self._cache.close()
        for plugin in self._plugins.values():
            with contextlib.suppress(Exception):
                plugin.destroy()
        self._plugins.clear()

    # --- FirmwareLink: what the strategies use -----------------------------------------------

    async def set_mode(self, custom_mode: int, what: str) -> None:
        """DO_SET_MODE, then wait until the heartbeat shows the mode (so ``latest`` agrees)."""
        await self.command_long(MAV_CMD_DO_SET_MODE,
                                (MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, float(custom_mode)), what)
        name = self._require_strategy().mode_name(custom_mode)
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
        ack = await self._call(what, self._plugins["direct"].send_command, message)
        result = int(json.loads(ack.fields_json).get("result", 0))
        error = mavsdk_errors.ack_error(result, what, self.vehicle_id, self._said(started))
        if error is not None:
            raise error

    async def set_param_float(self, name: str, value: float) -> None:
        param = self._plugins["param"]
        what = f"setting {name} to {value:g}"
        try:
            await self._call(what, param.set_param_float, name, float(value), raw=True)
        except ParamError as exc:
            if exc.result != ParamResult.WRONG_TYPE:
                raise mavsdk_errors.translate(exc, what, self.vehicle_id) from exc
            await self._call(what, param.set_param_int, name, round(value))

    async def action_takeoff(self, altitude_m: float) -> None:
        action = self._plugins["action"]
        await self._call("setting the take-off altitude", action.set_takeoff_altitude,
                         float(altitude_m))
        await self._call("taking off", action.takeoff)

    async def offboard_follow(self, setpoint: PositionVelocitySetpoint, yaw_deg: float) -> None:
        origin = self._ned_origin or LocalFrame(self._frame.origin)
        enu = origin.to_enu(self._frame.to_geo(setpoint.position))
        ve, vn, vu = setpoint.velocity_enu_m_s
        offboard = self._plugins["offboard"]
        await self._call("sending a setpoint", offboard.set_position_velocity_ned,
                         PositionNedYaw(enu.y_m, enu.x_m, -enu.z_m, yaw_deg),
                         VelocityNedYaw(vn, ve, -vu, yaw_deg))
        strategy = self._require_strategy()
        in_guided = self.latest is not None and self.latest.mode == strategy.mode_name(
            strategy.guided_mode)
        if not (self._offboard_started and in_guided):
            await self._call("starting offboard (GUIDED)", offboard.start)
            self._offboard_started = True

    async def upload_mission_items(self, items: Sequence[MissionItemSpec]) -> None:
        raw_items = [MissionItem(i.seq, i.frame, i.command, i.current, i.autocontinue, i.param1,
                                 i.param2, i.param3, i.param4, i.x, i.y, i.z, 0) for i in items]
        await self._call(f"uploading a mission of {len(items)} items",
                         self._plugins["mission"].upload_mission, raw_items)

    async def set_current_mission_item(self, seq: int) -> None:
        await self._call(f"setting the current mission item to {seq}",
                         self._plugins["mission"].set_current_mission_item, seq)

    async def start_uploaded_mission(self) -> None:
        await self._call("starting the mission", self._plugins["mission"].start_mission)

    async def wait_until(
        self, done: Callable[[Telemetry], bool], timeout_s: float, what: str
    ) -> Telemetry:
        latest = self.latest
        if latest is not None and latest.link_ok and done(latest):
            return latest
        if self._cache is None:
            raise RuntimeError(f"{self.vehicle_id}: call connect() first")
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

    # --- plumbing ----------------------------------------------------------------------------

    def _require_strategy(self) -> FirmwareStrategy:
        if self._strategy is None:
            raise RuntimeError(f"{self.vehicle_id}: call connect() first")
        return self._strategy

    def _said(self, since: float) -> list[str]:
        """What the vehicle said (STATUSTEXT) since a command was sent: explains refusals."""
        if self._cache is None:
            return []
        return self._cache.recent_status_texts(since)

    async def _call(self, what: str, fn: Callable[..., T], *args: Any, raw: bool = False) -> T:
        """Run one blocking MAVSDK call on the hub's pool, translating its errors."""
        if self._cache is not None and not self._cache.link_ok:
            raise mavsdk_errors.link_down(what, self.vehicle_id)
        started = time.monotonic()
        try:
            return await self._hub.call(fn, *args)
        except MavsdkError as exc:
            if raw:
                raise
            said = self._said(started)
            raise mavsdk_errors.translate(exc, what, self.vehicle_id, said) from exc


def _finite(value: float) -> float:
    return float(value) if math.isfinite(value) else 0.0
