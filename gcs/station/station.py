"""The station: the mission rules driven by asyncio, against any set of ``Vehicle`` objects.

:class:`Station` implements :class:`gcs.station.facade.MissionFacade`.  ``await station.run()``
owns, inside one ``asyncio.TaskGroup``, a telemetry reader and a command worker per vehicle and
the control loop (one ``Mission.tick`` per clock tick: 10 Hz of mission time; it sends the
copters' setpoints of each tick itself, in one pass, see ``_send_setpoints``).  The same class
runs flown (MAVSDK vehicles, :class:`~gcs.station.clock.VehicleClock`) and fast (in-process
simulated vehicles, :class:`~gcs.station.clock.SimulatedClock`): there is one copy of the rules.

Every change of the mission (operator input or tick) is written to the store *before* the call
returns and before any command is sent; events then go to subscribers.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import AsyncIterator, Callable, Mapping, Sequence

from gcs.errors import GcsError, InputError, StoreError, VehicleError
from gcs.geo import EnuPoint, LocalFrame
from gcs.station import takeover
from gcs.station.actions import (
    Follow,
    Hold,
    Launch,
    ResumeMission,
    ReturnToLaunch,
    UploadMission,
    VehicleCommand,
)
from gcs.station.clock import MissionClock
from gcs.station.mission import Mission, Outputs
from gcs.station.resume import restore_mission
from gcs.station.state import (
    CommandKind,
    Decision,
    Event,
    EventKind,
    Geofence,
    MissionPhase,
    MissionSnapshot,
    Threat,
)
from gcs.station.store import MissionStore
from gcs.vehicles.base import Vehicle, VehicleKind

log = logging.getLogger(__name__)

SUBSCRIBER_BACKLOG = 1000
COMMAND_TIMEOUT_S = 60.0  # wall seconds for one long command (take-off, mission upload)
SETPOINT_TIMEOUT_S = 2.0
TickHook = Callable[[Mission, float], None]  # scenario player, recorder: run after each tick


class _Finished(Exception):
    """Raised by the control loop to end ``run`` (caught there)."""


class Station:
    def __init__(
        self,
        mission: Mission,
        vehicles: Mapping[str, Vehicle],
        store: MissionStore,
        clock: MissionClock,
        frame: LocalFrame,
        *,
        hooks: Sequence[TickHook] = (),
        stop_when: Callable[[Mission], bool] | None = None,
        resume: bool = True,
    ) -> None:
        self.mission = mission
        self.vehicles = dict(vehicles)
        self.store = store
        self.clock = clock
        self._frame = frame
        self.hooks = list(hooks)
        self.stop_when = stop_when
        self._lock = asyncio.Lock()
        self._subscribers: list[asyncio.Queue[Event | None]] = []
        self._unsaved: Outputs | None = None  # what a failed store write could not save
        self._store_error: str | None = None  # the control loop's store failure, if it lasts
        self._setpoints: dict[str, Follow] = {}
        self._queues: dict[str, list[VehicleCommand]] = {v: [] for v in self.vehicles}
        self._wake: dict[str, asyncio.Event] = {v: asyncio.Event() for v in self.vehicles}
        self._running: dict[str, VehicleCommand] = {}  # what each busy worker is executing
        self._side_tasks: set[asyncio.Task[None]] = set()  # holds run beside a busy worker
        self.ticks = 0
        self.setpoints_sent: dict[str, int] = dict.fromkeys(self.vehicles, 0)
        takeover.use_clock(mission, getattr(clock, "speedup", None))
        if resume:
            restore_mission(mission, store.load())
            self._commit()

    # ---- the loops -------------------------------------------------------------------------

    async def run(self) -> None:
        """Run until ``stop_when`` says so (or forever); cancel to stop.

        A command still queued, or under way and cut off, when a run ends is sent (again) by
        the next run: the run that waits for the fleet ends in the tick where a resumed mission
        gives its first commands (a hold, a launch, a route upload)."""
        for vid, queue in self._queues.items():
            if queue:
                self._wake[vid].set()
        try:
            async with asyncio.TaskGroup() as tg:
                for vid, vehicle in self.vehicles.items():
                    tg.create_task(self._read_telemetry(vehicle), name=f"telemetry-{vid}")
                    tg.create_task(self._work(vid, vehicle), name=f"commands-{vid}")
                tg.create_task(self._control_loop(), name="control")
        except* _Finished:
            pass
        finally:
            for task in self._side_tasks:
                task.cancel()
            for q in self._subscribers:
                with contextlib.suppress(asyncio.QueueFull):
                    q.put_nowait(None)

    async def _control_loop(self) -> None:
        while True:
            await self.clock.next_tick()
            async with self._lock:
                now = self.clock.now_s()
                self.mission.tick(now)
                for hook in self.hooks:
                    hook(self.mission, now)
                self._commit_or_log()
                self.ticks += 1
            await self._send_setpoints()
            if self.stop_when is not None and self.stop_when(self.mission):
                raise _Finished

    async def _read_telemetry(self, vehicle: Vehicle) -> None:
        async for tel in vehicle.telemetry():
            self.mission.on_telemetry(self.clock.observe(tel))

    async def _send_setpoints(self) -> None:
        """Send this tick's setpoints in one pass: a copter's ``follow()`` does not wait for the
        vehicle, so every copter gets every tick's setpoint, in the tick that made it.  A vehicle
        whose worker has a command queued or running, or whose setpoints wait for an answer
        (planes, rovers), gets its newest setpoint from its worker instead.  A copter still in
        its take-off's final climb is sent setpoints at once: the mission asks for them only
        once it is high enough to escort (the take-off then ends at its setpoint's altitude)."""
        pending, self._setpoints = self._setpoints, {}
        for vid, cmd in pending.items():
            vehicle = self.vehicles[vid]
            running = self._running.get(vid)
            if (vehicle.kind is VehicleKind.COPTER and not self._queues[vid]
                    and (running is None or isinstance(running, Launch))):
                await self._execute(vehicle, cmd)
            else:
                self._setpoints[vid] = cmd
                self._wake[vid].set()

    async def _work(self, vid: str, vehicle: Vehicle) -> None:
        wake = self._wake[vid]
        while True:
            await wake.wait()
            wake.clear()
            while self._queues[vid] or vid in self._setpoints:
                if self._queues[vid]:
                    cmd: VehicleCommand = self._queues[vid].pop(0)
                else:
                    cmd = self._setpoints.pop(vid)
                self._running[vid] = cmd
                try:
                    await self._execute_or_requeue(vehicle, cmd)
                finally:
                    del self._running[vid]

    async def _execute_or_requeue(self, vehicle: Vehicle, cmd: VehicleCommand) -> None:
        """A command cut off by the end of a run goes first in line for the next one (not a
        setpoint: the next tick's supersedes it)."""
        try:
            await self._execute(vehicle, cmd)
        except asyncio.CancelledError:
            if not isinstance(cmd, Follow):
                self._queues[cmd.vehicle_id].insert(0, cmd)
            raise

    async def _execute(self, vehicle: Vehicle, cmd: VehicleCommand) -> None:
        if takeover.blocks(self.mission, cmd):  # somebody else flies it until it is released
            log.debug("%s: taken over; %s not sent", vehicle.vehicle_id, type(cmd).__name__)
            takeover.dropped(self.mission, cmd)
            return
        takeover.command_sent(self.mission, cmd)
        ok = False
        try:
            ok = await self._execute_sent(vehicle, cmd)
        finally:
            takeover.command_ended(self.mission, cmd, ok)

    async def _execute_sent(self, vehicle: Vehicle, cmd: VehicleCommand) -> bool:
        timeout = SETPOINT_TIMEOUT_S if isinstance(cmd, Follow) else COMMAND_TIMEOUT_S
        try:
            async with asyncio.timeout(timeout):
                if isinstance(cmd, Follow):
                    await vehicle.follow(cmd.setpoint)
                    self.setpoints_sent[vehicle.vehicle_id] += 1
                elif isinstance(cmd, Launch):
                    await vehicle.arm()
                    await vehicle.takeoff(cmd.altitude_m)
                elif isinstance(cmd, UploadMission):
                    await vehicle.upload_mission(cmd.waypoints, cmd.speed_m_s)
                    if cmd.start:
                        await vehicle.arm()  # a rover must be armed to drive (no-op if it is)
                        await vehicle.start_mission()
                elif isinstance(cmd, Hold):
                    await vehicle.hold()
                elif isinstance(cmd, ResumeMission):
                    await vehicle.arm()  # a parked rover is armed first (no-op if it is)
                    await vehicle.start_mission()
                elif isinstance(cmd, ReturnToLaunch):
                    await vehicle.return_to_launch()
        except (VehicleError, TimeoutError) as exc:
            if isinstance(cmd, Follow):
                log.debug("%s: setpoint failed: %s", vehicle.vehicle_id, exc)
                return False
            async with self._lock:
                self.mission.on_command_failed(cmd, str(exc) or "timed out")
                self._commit_or_log()
            return False
        else:
            if not isinstance(cmd, Follow):
                async with self._lock:
                    self.mission.on_command_done(cmd)
                    self._commit_or_log()
        return True

    def _commit(self) -> None:
        """Persist what the mission produced, then publish events and queue commands.

        When the database cannot be written, the vehicles are still flown (the commands are
        queued: a hold or a dispatch does not wait for a disk), what was not saved is kept, in
        order, and saved first by the next commit that succeeds, and :class:`StoreError` is
        raised to the caller (an operator's write is then not acknowledged; the control loop
        logs it and flies on)."""
        out = self.mission.drain()
        if self._unsaved is not None:
            old, self._unsaved = self._unsaved, None
            out = Outputs(old.events + out.events, old.threats + out.threats,
                          old.decisions + out.decisions, {**old.meta, **out.meta}, out.commands)
        stored: list[Event] = []
        failed: StoreError | None = None
        if out.events or out.threats or out.decisions or out.meta:
            try:
                stored = self.store.write(out.events, out.threats, out.decisions, out.meta)
            except StoreError as exc:
                failed = exc
                self._unsaved = Outputs(out.events, out.threats, out.decisions, out.meta)
        for ev in stored:
            self._publish(ev)
        self._queue(out.commands)
        if failed is not None:
            raise failed

    def _queue(self, commands: list[VehicleCommand]) -> None:
        for cmd in commands:
            vid = cmd.vehicle_id
            if vid not in self._queues:
                continue
            if isinstance(cmd, Follow):
                self._setpoints[vid] = cmd  # sent by _send_setpoints at the end of the tick
            elif isinstance(cmd, Hold) and vid in self._running:
                # a safety stop does not wait behind a mission upload over a slow link
                task = asyncio.get_running_loop().create_task(
                    self._execute_or_requeue(self.vehicles[vid], cmd), name=f"hold-{vid}")
                self._side_tasks.add(task)
                task.add_done_callback(self._side_tasks.discard)
            else:
                self._queues[vid].append(cmd)
                self._wake[vid].set()

    def _commit_or_log(self) -> None:
        """A commit of the station's own (a tick, a command's outcome): a database that cannot
        be written is logged once per outage, and the station flies on."""
        try:
            self._commit()
        except StoreError as exc:
            self._store_failed(exc)
        else:
            self._store_error = None

    def _store_failed(self, exc: StoreError) -> None:
        if self._store_error is None:
            log.error("%s; the station flies on and keeps what it could not save (%d events) "
                      "until the database can be written again", exc,
                      len(self._unsaved.events) if self._unsaved else 0)
        self._store_error = str(exc)

    def _publish(self, ev: Event) -> None:
        fan_out(self._subscribers, ev)

    # ---- MissionFacade: reads --------------------------------------------------------------

    @property
    def frame(self) -> LocalFrame:
        return self._frame

    @property
    def geofence(self) -> Geofence:
        return self.mission.config.geofence

    def snapshot(self) -> MissionSnapshot:
        return self.mission.snapshot()

    def threat(self, threat_id: str) -> Threat:
        t = self.mission.threats.get(threat_id)
        if t is None:
            raise InputError(f"there is no threat {threat_id!r}")
        return t

    def decisions(self, *, offset: int = 0, limit: int = 100) -> Sequence[Decision]:
        check_page(offset, limit)
        return self.mission.decisions[offset : offset + limit]

    def events(
        self,
        kind: EventKind | None = None,
        since_s: float | None = None,
        until_s: float | None = None,
        offset: int = 0,
        limit: int = 100,
    ) -> Sequence[Event]:
        return query_events(self.store, kind, since_s, until_s, offset, limit)

    async def subscribe(self) -> AsyncIterator[Event]:
        q: asyncio.Queue[Event | None] = asyncio.Queue(maxsize=SUBSCRIBER_BACKLOG)
        self._subscribers.append(q)
        try:
            while True:
                ev = await q.get()
                if ev is None:
                    return
                yield ev
        finally:
            if q in self._subscribers:
                self._subscribers.remove(q)

    # ---- MissionFacade: writes -------------------------------------------------------------

    async def report_threat(
        self, position: EnuPoint, note: str | None = None, idempotency_key: str | None = None
    ) -> Threat:
        return await self.report_threat_from(position, note, idempotency_key, "operator")

    async def report_threat_from(
        self, position: EnuPoint, note: str | None, idempotency_key: str | None, source: str
    ) -> Threat:
        async with self._lock:
            if idempotency_key is not None:
                if len(idempotency_key) > 200:
                    raise InputError("an idempotency key is limited to 200 characters")
                known = self.store.threat_by_idempotency_key(idempotency_key)
                if known is not None:
                    return self.mission.threats.get(known.threat_id, known)
                held = next((t for t in self.mission.threats.values()
                             if t.idempotency_key == idempotency_key), None)
                if held is not None:  # reported before, not saved yet (the store failed)
                    self._commit()  # saved now, or StoreError again: still not acknowledged
                    return self.mission.threats[held.threat_id]
            threat = self.mission.report_threat(position, note, idempotency_key, source)
            self._commit()
            return threat

    async def report_inspection(self, threat_id: str, persistent: bool) -> Threat:
        async with self._lock:
            threat = self.mission.report_inspection(threat_id, persistent)
            self._commit()
            return threat

    async def withdraw_threat(self, threat_id: str) -> Threat:
        async with self._lock:
            threat = self.mission.withdraw_threat(threat_id)
            self._commit()
            return threat

    async def _edit(self, op: str, index: int | None, position: EnuPoint | None
                    ) -> tuple[EnuPoint, ...]:
        async with self._lock:
            route = self.mission.edit_route(op, index, position)
            self._commit()
            return route

    async def append_waypoint(self, position: EnuPoint) -> tuple[EnuPoint, ...]:
        return await self._edit("append", None, position)

    async def insert_waypoint(self, index: int, position: EnuPoint) -> tuple[EnuPoint, ...]:
        return await self._edit("insert", index, position)

    async def replace_waypoint(self, index: int, position: EnuPoint) -> tuple[EnuPoint, ...]:
        return await self._edit("replace", index, position)

    async def remove_waypoint(self, index: int) -> tuple[EnuPoint, ...]:
        return await self._edit("remove", index, None)

    async def command(self, kind: CommandKind) -> MissionSnapshot:
        try:
            kind = CommandKind(kind)
        except ValueError:
            names = ", ".join(k.value for k in CommandKind)
            raise InputError(f"unknown command {kind!r}: use one of {names}") from None
        async with self._lock:
            self.mission.operator_command(kind)
            self._commit()
            return self.mission.snapshot()

    async def release_uav(self, uav_id: str) -> MissionSnapshot:
        async with self._lock:
            self.mission.release_uav(uav_id)
            self._commit()
            return self.mission.snapshot()

    @property
    def finished(self) -> bool:
        return self.mission.phase == MissionPhase.COMPLETE


def check_page(offset: int, limit: int) -> None:
    if offset < 0:
        raise InputError("offset must be 0 or more")
    if not 1 <= limit <= 1000:
        raise InputError("limit must be between 1 and 1000")


def fan_out(subscribers: list[asyncio.Queue[Event | None]], ev: Event | None) -> None:
    """Offer ``ev`` to every subscriber's bounded queue; one that is full (too far behind) is
    dropped and its iterator ends (it can page the event log)."""
    for q in list(subscribers):
        try:
            q.put_nowait(ev)
        except asyncio.QueueFull:
            subscribers.remove(q)
            q.get_nowait()
            q.put_nowait(None)


def query_events(
    store: MissionStore,
    kind: EventKind | None = None,
    since_s: float | None = None,
    until_s: float | None = None,
    offset: int = 0,
    limit: int = 100,
) -> Sequence[Event]:
    """:meth:`Station.events` on ``store`` (any connection to the mission's database)."""
    check_page(offset, limit)
    if kind is not None:
        try:
            kind = EventKind(kind)
        except ValueError:
            names = ", ".join(k.value for k in EventKind)
            raise InputError(f"unknown event kind {kind!r}: use one of {names}") from None
    for name, value in (("since_s", since_s), ("until_s", until_s)):
        if value is not None and not math.isfinite(value):
            raise InputError(f"{name} must be a finite number of seconds")
    return store.events(kind, since_s, until_s, offset, limit)


__all__ = ["GcsError", "Station"]
