"""The Vehicle Protocol over MAVSDK 4.1 (``mavsdk.asyncio``): one shared hub, one vehicle each.

:class:`~gcs.vehicles.mavsdk_hub.MavsdkHub` owns the fleet's single ``mavsdk.asyncio.Mavsdk``
(it handles many systems, one connection per vehicle) and a thread pool sized for the fleet:
MAVSDK's calls block in C until the vehicle answers, and the default pool would queue commands to
many vehicles behind each other.

:class:`MavsdkVehicle` is one system id on that hub.  ``connect()`` finds the system, checks it
is an ArduPilot copter, plane or rover, creates its plugins (:class:`MavsdkLink`; MAVSDK plugins
only cache data from their creation on), asks for the telemetry rates it needs (an ArduCopter
streams nothing until asked), and waits for MAVSDK's health (global position, home, armable)
with a bounded wait.  Positions are converted between the mission's local frame and WGS84 at this
edge; firmware differences are delegated to :mod:`gcs.vehicles.ardupilot`; MAVSDK errors become
:mod:`gcs.errors` (:mod:`gcs.vehicles.mavsdk_errors`).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import AsyncIterator, Callable, Sequence
from typing import Any

from mavsdk.autopilot import Autopilot
from mavsdk.vehicle import Vehicle as MavsdkVehicleType

from gcs.errors import ConnectionFailed, InputError, VehicleError, VehicleTimeout
from gcs.geo import EnuPoint, GeoPoint, LocalFrame
from gcs.vehicles.ardupilot import ArduPlane, FirmwareStrategy, strategy_for
from gcs.vehicles.base import FlightLimits, Setpoint, Telemetry, VehicleKind
from gcs.vehicles.mavsdk_hub import MavsdkHub
from gcs.vehicles.mavsdk_link import MavsdkLink
from gcs.vehicles.mavsdk_telemetry import UNKNOWN_MODE, TelemetryCache

logger = logging.getLogger(__name__)

KIND_OF_MAVSDK_VEHICLE = {
    MavsdkVehicleType.MULTICOPTER: VehicleKind.COPTER,
    MavsdkVehicleType.FIXED_WING: VehicleKind.PLANE,
    MavsdkVehicleType.ROVER: VehicleKind.ROVER,
}
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAVLINK_MSG_ID_MISSION_CURRENT = 42
MAVLINK_MSG_ID_HEARTBEAT = 0
# The mode is in the heartbeat: at ArduPilot's 1 Hz a mode changed from outside (a pilot, another
# ground station) could take a second to show; the station must notice it within one
# (gcs.station.takeover).
HEARTBEAT_RATE_HZ = 4.0
SLOW_RATE_HZ = 1.0
HEALTH_POLL_S = 0.25
IDENTIFY_TIMEOUT_S = 3.0  # heartbeats come at 1 Hz
IDENTIFY_POLL_S = 0.05
UNIDENTIFIED_AUTOPILOTS = frozenset({Autopilot.UNKNOWN, Autopilot.GENERIC})
UPLOAD_FINISH_TIMEOUT_S = 10.0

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
        land_on_return: bool = False,
    ) -> None:
        if not 1 <= system_id <= 255:
            raise InputError(f"system id {system_id} is not in 1..255")
        self._hub = hub
        self._system_id = system_id
        self._frame = frame
        self._vehicle_id = vehicle_id
        self._expected_kind = kind
        self._kind = kind
        self._rate_hz = telemetry_rate_hz
        self._takeoff_timeout_s = takeoff_timeout_s
        self._land_on_return = land_on_return  # planes: land (not RTL) on return_to_launch
        self._strategy: FirmwareStrategy | None = None
        self._cache: TelemetryCache | None = None
        self._link: MavsdkLink | None = None
        self._tasks: set[asyncio.Task[None]] = set()
        self._uploads: set[asyncio.Task[None]] = set()  # mission uploads (shielded, see there)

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
        """Find the system, set up plugins and telemetry, and wait until it can arm (or take
        it over if it is already armed).  On failure nothing is left subscribed."""
        try:
            await self._connect(timeout_s)
        except BaseException:
            await self.aclose()
            raise

    async def _connect(self, timeout_s: float) -> None:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        system = await self._hub.wait_for_system(self._system_id, timeout_s)
        raw = MavsdkHub.raw_system(system)
        await self._wait_identified(raw, min(IDENTIFY_TIMEOUT_S, max(0.0, deadline - loop.time())))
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
        if isinstance(self._strategy, ArduPlane):
            self._strategy.land_on_return = self._land_on_return
        self._cache = TelemetryCache(loop, self.vehicle_id, kind, self._frame,
                                     self._strategy.mode_name, self._system_id)
        self._link = link = MavsdkLink(self._hub, raw, self._system_id, self.vehicle_id,
                                       self._frame, self._strategy, self._cache,
                                       self._on_link_regained)
        await self._request_rates(link)
        await self._wait_healthy(link, max(0.0, deadline - loop.time()))
        # Connected means `latest` is whole: a position and a heartbeat (mode, armed) in it.
        await link.wait_until(lambda s: s.mode != UNKNOWN_MODE, max(1.0, deadline - loop.time()),
                              "waiting for the first position and heartbeat")
        link.ned_origin = await self._local_ned_origin(link)
        logger.info("%s: connected and healthy (%s)", self.vehicle_id, kind.value)

    @staticmethod
    async def _wait_identified(raw: Any, timeout_s: float) -> None:
        """A vehicle that is already streaming can be discovered from a message other than its
        heartbeat; MAVSDK knows its autopilot and type only after the first heartbeat."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while raw.autopilot_type() in UNIDENTIFIED_AUTOPILOTS and loop.time() < deadline:
            await asyncio.sleep(IDENTIFY_POLL_S)

    def _on_link_regained(self) -> None:
        """A vehicle that comes back may have rebooted (rates reset): ask for them again."""
        if self._link is None:
            return
        task = asyncio.get_running_loop().create_task(self._request_rates(self._link))
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _request_rates(self, link: MavsdkLink) -> None:
        tel = link.telemetry
        requests: list[tuple[str, Callable[..., Any], float]] = [
            ("position", tel.set_rate_position, self._rate_hz),
            ("health", tel.set_rate_health, SLOW_RATE_HZ),
            ("GPS info", tel.set_rate_gps_info, SLOW_RATE_HZ),
            ("battery", tel.set_rate_battery, SLOW_RATE_HZ),
            ("landed state", tel.set_rate_landed_state, SLOW_RATE_HZ),
            ("home", tel.set_rate_home, SLOW_RATE_HZ),
        ]
        calls = [link.call(f"setting the {name} rate", fn, hz) for name, fn, hz in requests]
        calls.append(link.command_long(
            MAV_CMD_SET_MESSAGE_INTERVAL, (MAVLINK_MSG_ID_MISSION_CURRENT, 1e6 / SLOW_RATE_HZ),
            "setting the mission progress rate"))
        calls.append(link.command_long(
            MAV_CMD_SET_MESSAGE_INTERVAL, (MAVLINK_MSG_ID_HEARTBEAT, 1e6 / HEARTBEAT_RATE_HZ),
            "setting the heartbeat rate"))
        for outcome in await asyncio.gather(*calls, return_exceptions=True):
            if isinstance(outcome, Exception):  # a vehicle may refuse one; health tells later
                logger.warning("%s: %s", self.vehicle_id, outcome)
            elif isinstance(outcome, BaseException):
                raise outcome

    async def _wait_healthy(self, link: MavsdkLink, timeout_s: float) -> None:
        tel = link.telemetry
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        missing = ["global position", "home position", "armable"]
        while True:
            if self._cache is not None and self._cache.armed:
                # Taken over armed (a station restarted mid-mission): pre-arm health no longer
                # applies, and MAVSDK may not report it for an armed vehicle.
                logger.info("%s: already armed; taking it over", self.vehicle_id)
                return
            health = await link.call("reading health", tel.health)
            missing = [name for name, ok in (
                ("global position", health.is_global_position_ok),
                ("home position", health.is_home_position_ok),
                ("armable", health.is_armable)) if not ok]
            if not missing:
                return
            if loop.time() >= deadline:
                break
            await asyncio.sleep(HEALTH_POLL_S)
        said = self._cache.recent_status_texts() if self._cache else []
        raise VehicleTimeout(
            f"not ready to arm after {timeout_s:.0f} s (missing: {', '.join(missing)})"
            f"{' - it said: ' + '; '.join(said) if said else ''}; a vehicle needs a GPS fix and "
            "passing pre-arm checks (real SITL takes 10-30 s after boot), so wait or check it",
            vehicle=self.vehicle_id)

    async def _local_ned_origin(self, link: MavsdkLink) -> LocalFrame:
        """The origin of the vehicle's LOCAL_NED frame (EKF origin; home if not reported)."""
        try:
            origin = await link.call("reading the EKF origin",
                                     link.telemetry.get_gps_global_origin)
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
        """Arm; retried with a bounded back-off where the firmware needs it (planes)."""
        strategy, link = self._require_connected()
        await strategy.arm(link)

    async def takeoff(self, altitude_m: float) -> None:
        if not (math.isfinite(altitude_m) and altitude_m > 0):
            raise InputError(f"take-off altitude {altitude_m} m must be a positive number; "
                             "nothing was sent")
        strategy, link = self._require_connected()
        await strategy.takeoff(link, altitude_m, self._takeoff_timeout_s)

    async def flight_limits(self) -> FlightLimits | None:
        """A plane's airspeed and bank limits from its parameters (None for copters, rovers)."""
        strategy, link = self._require_connected()
        return await strategy.flight_limits(link)

    async def follow(self, setpoint: Setpoint) -> None:
        strategy, link = self._require_connected()
        await strategy.follow(link, setpoint)

    async def upload_mission(self, waypoints: Sequence[EnuPoint], speed_m_s: float) -> None:
        """Replace the mission; on a vehicle driving in AUTO, also point it at the new first
        waypoint.  The two go together: a caller cancelled in between (a station stopping)
        does not stop the second (the upload itself goes on in MAVSDK's thread anyway, and a
        new mission with the old current item would skip waypoints)."""
        strategy, link = self._require_connected()
        task = asyncio.get_running_loop().create_task(
            strategy.upload_mission(link, waypoints, speed_m_s))
        self._uploads.add(task)
        task.add_done_callback(self._uploads.discard)
        task.add_done_callback(_retrieve)
        await asyncio.shield(task)

    async def start_mission(self) -> None:
        strategy, link = self._require_connected()
        link.offboard_started = False
        await strategy.start_mission(link)

    async def hold(self) -> None:
        strategy, link = self._require_connected()
        link.offboard_started = False
        await strategy.hold(link)

    async def return_to_launch(self) -> None:
        strategy, link = self._require_connected()
        link.offboard_started = False
        await strategy.return_to_launch(link)

    def telemetry(self) -> AsyncIterator[Telemetry]:
        if self._cache is None:
            raise RuntimeError(f"{self.vehicle_id}: call connect() before telemetry()")
        return self._cache.snapshots()

    async def aclose(self) -> None:
        if self._uploads:  # let a mission upload that was started finish (bounded)
            await asyncio.wait(list(self._uploads), timeout=UPLOAD_FINISH_TIMEOUT_S)
        for task in [*self._tasks, *self._uploads]:
            task.cancel()
        await asyncio.gather(*self._tasks, *self._uploads, return_exceptions=True)
        if self._link is not None:
            self._link.close()
        if self._cache is not None:
            self._cache.close()

    def _require_connected(self) -> tuple[FirmwareStrategy, MavsdkLink]:
        if self._strategy is None or self._link is None:
            raise RuntimeError(f"{self.vehicle_id}: call connect() first")
        return self._strategy, self._link


def _retrieve(task: asyncio.Task[None]) -> None:
    """A shielded upload whose caller was cancelled: its error is logged, not lost."""
    if not task.cancelled() and (exc := task.exception()) is not None:
        logger.debug("a mission upload finished with %s", exc)
