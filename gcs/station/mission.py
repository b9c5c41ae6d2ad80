"""The mission rules, sans I/O: time, telemetry and operator inputs in; commands and events out.

:class:`Mission` has no asyncio, no clock and no sockets.  Its owner (the asyncio station for
flown runs and for the fast in-process path alike) feeds it

* ``on_telemetry(t)`` for every vehicle snapshot (times on the mission clock),
* operator inputs (``report_threat``, ``report_inspection``, route edits, ``command``),
* ``tick(now_s)`` at the guidance rate,

and after each call takes ``drain()``: the events, changed threats/decisions and the meta values
to persist, and the vehicle commands to send.  The owner persists *before* it acknowledges.

The rules: protection (:mod:`gcs.station.protection`), dispatch and re-planning
(:mod:`gcs.station.dispatching`), guidance (:mod:`gcs.station.guidance`) and the safety layers
(:mod:`gcs.station.safety`) live in their own modules; this one holds the state and the
transitions between roles.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.geo import EnuPoint
from gcs.station import guidance, homecoming, operator, safety, takeover
from gcs.station.actions import Hold, Launch, ReturnToLaunch, VehicleCommand
from gcs.station.config import MissionConfig
from gcs.station.convoy import ConvoyTracker
from gcs.station.dispatching import Dispatcher
from gcs.station.plane_guidance import PlaneState
from gcs.station.protection import ProtectionController
from gcs.station.reroute import RouteUploads
from gcs.station.state import (
    CommandKind,
    Decision,
    Event,
    EventKind,
    MissionPhase,
    MissionSnapshot,
    ProtectionMode,
    Threat,
    ThreatState,
    UavRole,
    UavState,
)
from gcs.vehicles.base import Telemetry, VehicleKind

log = logging.getLogger(__name__)

InspectionOracle = Callable[[Threat], bool | None]  # the threat's true nature, or None (live)


@dataclass
class Outputs:
    """What one call produced; the owner persists the first four before sending ``commands``."""

    events: list[Event] = field(default_factory=list)
    threats: list[Threat] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    commands: list[VehicleCommand] = field(default_factory=list)


@dataclass
class UavRecord:
    """Mutable per-UAV bookkeeping (the snapshot turns it into a frozen ``UavState``)."""

    uav_id: str
    layer_alt_m: float
    role: UavRole = UavRole.STANDBY
    tel: Telemetry | None = None
    fuel_used_kg: float = 0.0
    threat_id: str | None = None
    inspect_until_s: float | None = None
    link_ok: bool = True
    last_seen_s: float | None = None
    exited: bool = False  # its simulator process exited (the launcher said so): lost for good
    lost_from: UavRole | None = None  # the role it had when its link was lost
    launch_failures: int = 0
    launch_retry_at_s: float | None = None  # mission time of the next Launch after a failure
    dash_carrot: tuple[float, float, float] | None = None  # guidance: x, y, time
    home: EnuPoint | None = None  # where it was first seen on the ground (its take-off point)
    landed_s: float | None = None  # mission time it was seen landed after a return home
    home_loiter_s: float | None = None  # ... seen loitering over home (plane_return "loiter")


class Mission:
    def __init__(self, config: MissionConfig, oracle: InspectionOracle | None = None) -> None:
        self.config = config
        self.oracle = oracle
        self.time_s = 0.0
        self.phase = MissionPhase.IDLE
        self.uavs = {
            uid: UavRecord(uid, config.layer_altitude_m(i)) for i, uid in enumerate(config.uav_ids)
        }
        self.convoy = ConvoyTracker(config)
        self.threats: dict[str, Threat] = {}
        self.decisions: list[Decision] = []
        self.replans = 0
        self.protection = ProtectionController(config)
        self.dispatcher = Dispatcher(config)
        self._threat_counter = 0
        self._out = Outputs()
        self._dispatch_pending = False
        self._formed_epoch: int | None = None
        self._clamp_warned: dict[str, float] = {}
        self.start_time_s: float | None = None  # mission clock at start-escort
        self.formed_time_s: float | None = None  # mission clock when the first team formed
        self.completed_s: float | None = None  # mission clock when the phase became complete
        self._fuel_samples: list[tuple[UavRecord, float, float, float]] = []
        self.uploads = RouteUploads()  # the route on the rovers (gcs.station.reroute)
        self.resuming = False  # set by gcs.station.resume until the fleet has reported
        self.takeovers = takeover.TakeoverWatch(config.uav_kind)  # modes changed from outside
        self.rover_takeovers = takeover.TakeoverWatch(VehicleKind.ROVER)
        self.plane = PlaneState()  # planes: limits, radius trims (gcs.station.plane_guidance)
        self.clock_steps = safety.ClockSteps(1.0 / config.guidance_rate_hz)  # for link checks

    # ---- plumbing ----------------------------------------------------------------------------

    def drain(self) -> Outputs:
        out, self._out = self._out, Outputs()
        return out

    def emit(self, kind: EventKind, message: str, **data: Any) -> None:
        self._out.events.append(Event(0, self.time_s, kind, message, data))
        log.info("%s: %s", kind.value, message)

    def command(self, cmd: VehicleCommand) -> None:
        self._out.commands.append(cmd)

    def _set_threat(self, threat: Threat, **changes: Any) -> Threat:
        new = dataclasses.replace(threat, updated_at_s=self.time_s, **changes)
        self.threats[new.threat_id] = new
        self._out.threats.append(new)
        return new

    def _save_meta(self) -> None:
        self._out.meta.update(
            phase=self.phase.value,
            replans=self.replans,
            route=[[p.x_m, p.y_m] for p in self.convoy.route],
            original_route=[[p.x_m, p.y_m] for p in self.convoy.original_route],
            convoy_started=self.convoy.started,
            holding=self.convoy.holding,
            route_hold=self.uploads.holding,  # the station's own hold (F8), not the operator's
            # vehicles taken over from outside stay so until the operator releases them
            uavs_taken_over={u: self.takeovers.taken_mode[u] for u in self.takeovers.taken_mode
                             if self.uavs[u].role == UavRole.TAKEN_OVER},
            rovers_taken_over=dict(self.convoy.taken_over),
            fuel_used_kg={u.uav_id: u.fuel_used_kg for u in self.uavs.values()},
            threat_counter=self._threat_counter,
            start_time_s=self.start_time_s,
            formed_time_s=self.formed_time_s,
        )

    def _set_role(self, uav: UavRecord, role: UavRole, why: str) -> None:
        if uav.role == role:
            return
        old, uav.role = uav.role, role
        self.emit(EventKind.ROLE_CHANGED, f"{uav.uav_id} is now {role.value}: {why}",
                  uav_id=uav.uav_id, old=old.value, new=role.value)

    # ---- inputs: telemetry ----------------------------------------------------------------

    def on_telemetry(self, tel: Telemetry) -> None:
        if tel.vehicle_id in self.uavs:
            uav = self.uavs[tel.vehicle_id]
            if uav.tel is not None and tel.in_air:
                dt = tel.time_s - uav.tel.time_s
                if 0.0 < dt < 5.0:  # integrated in one vectorised call per tick
                    speed = math.hypot(tel.velocity_enu_m_s[0], tel.velocity_enu_m_s[1])
                    self._fuel_samples.append((uav, speed, tel.position.z_m, dt))
            uav.tel = tel
            if uav.home is None and not tel.in_air:
                uav.home = tel.position
            # when it was last heard from: its own clock, or the mission's when that is later
            # (real SITL instances each keep their own clock: one starved of CPU falls behind,
            # one stopped and continued goes on from where it stopped; what arrives now is
            # news, else its link would seem lost, or never come back, while it sends)
            uav.last_seen_s = max(tel.time_s, self.time_s)
        elif tel.vehicle_id in self.convoy.rover_ids:
            self.convoy.on_telemetry(tel)

    # ---- inputs: operator (gcs.station.operator) -------------------------------------------

    def report_threat(self, position: EnuPoint, note: str | None = None,
                      idempotency_key: str | None = None, source: str = "operator") -> Threat:
        return operator.report_threat(self, position, note, idempotency_key, source)

    def report_inspection(self, threat_id: str, persistent: bool) -> Threat:
        return operator.report_inspection(self, threat_id, persistent)

    def withdraw_threat(self, threat_id: str) -> Threat:
        return operator.withdraw_threat(self, threat_id)

    def edit_route(self, op: str, index: int | None, position: EnuPoint | None
                   ) -> tuple[EnuPoint, ...]:
        return operator.edit_route(self, op, index, position)

    def operator_command(self, kind: CommandKind) -> None:
        operator.operator_command(self, kind)

    def release_uav(self, uav_id: str) -> None:
        takeover.release(self, uav_id)

    # ---- the clock -------------------------------------------------------------------------

    def tick(self, now_s: float) -> None:
        self.time_s = max(self.time_s, now_s)
        self.clock_steps.tick(self.time_s)
        self._integrate_fuel()
        safety.check_links(self)
        takeover.check(self)
        self.convoy.update(self.time_s)
        if self.resuming:
            self._resume_progress()
        self.uploads.tick(self)
        safety.retry_launches(self)
        self._launch_progress()
        self._promote_detections()
        self._task_progress()
        safety.check_fuel(self)
        self._protection_update()
        if self._dispatch_pending:
            self._dispatch_pending = False
            self.dispatcher.evaluate(self)
        self.dispatcher.check_overrun(self)
        self._completion()  # before guidance: a plane sent home gets no setpoint after it
        guidance.send_setpoints(self)
        homecoming.check_returns(self)

    def _integrate_fuel(self) -> None:
        samples, self._fuel_samples = self._fuel_samples, []
        if not samples:
            return
        rates = self.config.fuel_rates_kg_s(np.array([s[1] for s in samples]),
                                            np.array([s[2] for s in samples]))
        for (uav, _speed, _alt, dt), rate in zip(samples, rates, strict=True):
            uav.fuel_used_kg += float(rate) * dt

    def _set_phase(self, phase: MissionPhase) -> None:
        if phase != self.phase:
            self.phase = phase
            self.emit(EventKind.MISSION_PHASE, f"mission phase: {phase.value}", phase=phase.value)
            self._save_meta()

    def _resume_progress(self) -> None:
        if any(u.tel is None for u in self.uavs.values()) or not self.convoy.has_telemetry:
            return  # wait until every vehicle reported once: the convoy's progress comes from it
        self.resuming = False
        for uav in self.uavs.values():
            if uav.role == UavRole.LAUNCHING and uav.tel is not None and not uav.tel.in_air:
                self.command(Launch(uav.uav_id, uav.layer_alt_m))
        if self.convoy.started and not self.convoy.holding and not self.convoy.arrived:
            self._upload_route()
        elif self.convoy.started and self.uploads.resume_hold and not self.convoy.arrived:
            # stopped while it held the convoy for a re-route: whether the rovers got the route
            # is not known, so hold them again and put the route on them from where they stand
            self.uploads.hold(self, resumed=True)
        self.uploads.resume_hold = False

    def _launch_progress(self) -> None:
        for uav in self.uavs.values():
            if uav.role == UavRole.LAUNCHING and uav.tel is not None and uav.tel.in_air and (
                uav.tel.position.z_m >= 0.8 * uav.layer_alt_m
            ):
                self._set_role(uav, UavRole.ESCORTING, "airborne, joining the protection")

    def _promote_detections(self) -> None:
        for threat in list(self.threats.values()):
            if threat.state == ThreatState.REPORTED and self.convoy.is_within_detection(threat):
                self._set_threat(threat, state=ThreatState.DETECTED)
                self.emit(EventKind.THREAT_DETECTED,
                          f"threat {threat.threat_id} is within D ahead of the convoy",
                          threat_id=threat.threat_id)
                self._dispatch_pending = True

    def _task_progress(self) -> None:
        cfg = self.config
        for uav in self.uavs.values():
            if uav.tel is None:
                continue
            pos = uav.tel.position
            threat = self.threats.get(uav.threat_id) if uav.threat_id else None
            if uav.role == UavRole.DISPATCHED and threat is not None:
                if pos.distance_xy_m(threat.position) <= cfg.inspection_radius_m:
                    self._set_role(uav, UavRole.INSPECTING, f"over threat {threat.threat_id}")
                    uav.inspect_until_s = self.time_s + cfg.inspection_time_s
                    self._set_threat(threat, state=ThreatState.INSPECTING)
                    self.emit(EventKind.INSPECTION_STARTED,
                              f"{uav.uav_id} inspects threat {threat.threat_id}",
                              threat_id=threat.threat_id, uav_id=uav.uav_id)
            elif uav.role == UavRole.INSPECTING and threat is not None:
                if uav.inspect_until_s is not None and self.time_s >= uav.inspect_until_s:
                    verdict = self.oracle(threat) if self.oracle is not None else None
                    uav.inspect_until_s = None
                    if verdict is not None:
                        self._apply_verdict(threat, verdict)
                    else:  # live: the operator reports the result; the UAV goes back
                        uav.threat_id = None
                        self._set_role(uav, UavRole.RETURNING, "inspected; awaiting verdict")
            elif uav.role == UavRole.RETURNING and (
                pos.distance_xy_m(self.convoy.position) <= cfg.camera_radius_m
            ):
                self._set_role(uav, UavRole.ESCORTING, "back over the convoy")
                self._dispatch_pending = True

    def _apply_verdict(self, threat: Threat, persistent: bool) -> Threat:
        self._release_uav_of(threat, UavRole.RETURNING, "inspection done")
        if persistent:
            threat = self._set_threat(threat, state=ThreatState.PERSISTENT, persistent=True,
                                      assigned_uav_id=None,
                                      keep_out_radius_m=self.config.keep_out_radius_m)
        else:
            threat = self._set_threat(threat, state=ThreatState.CLEARED, persistent=False,
                                      assigned_uav_id=None)
        self.emit(EventKind.INSPECTION_RESULT,
                  f"threat {threat.threat_id} is {'persistent' if persistent else 'cleared'}",
                  threat_id=threat.threat_id, persistent=persistent)
        if persistent:
            self._replan(reason=f"persistent threat {threat.threat_id}")
        self._dispatch_pending = True
        return self.threats[threat.threat_id]

    def _release_uav_of(self, threat: Threat, role: UavRole, why: str) -> None:
        for uav in self.uavs.values():
            if uav.threat_id == threat.threat_id:
                uav.threat_id = None
                uav.inspect_until_s = None
                if uav.role in (UavRole.DISPATCHED, UavRole.INSPECTING):
                    self._set_role(uav, role, why)

    def requeue_threat_of(self, uav: UavRecord) -> None:
        """Safety: a UAV leaves the mission; its threat goes back to the queue."""
        threat = self.threats.get(uav.threat_id) if uav.threat_id else None
        uav.threat_id = None
        uav.inspect_until_s = None
        if threat is not None and threat.state.is_open:
            self._set_threat(threat, state=ThreatState.DETECTED, assigned_uav_id=None)
            self.emit(EventKind.THREAT_DETECTED,
                      f"threat {threat.threat_id} is back in the queue ({uav.uav_id} left)",
                      threat_id=threat.threat_id, requeued_from=uav.uav_id)
        self._dispatch_pending = True

    def _send_home(self, uav: UavRecord, why: str) -> None:
        self.requeue_threat_of(uav)
        self._set_role(uav, UavRole.RETURNING_TO_LAUNCH, why)
        self.command(ReturnToLaunch(uav.uav_id))

    def _replan(self, reason: str) -> None:
        self.dispatcher.replan(self, reason)  # counts it in self.replans when a route is set
        self._upload_route()
        self._save_meta()

    def _upload_route(self) -> None:
        self.uploads.upload(self)

    def on_command_done(self, cmd: VehicleCommand) -> None:
        """A vehicle carried out a command (the route's uploads and holds care)."""
        self.uploads.done(self, cmd)

    def on_command_failed(self, cmd: VehicleCommand, why: str) -> None:
        """A vehicle refused or did not finish a command; a failed route upload is retried
        (see :mod:`gcs.station.reroute`), a failed safety hold too, and a failed launch (bounded,
        see :func:`gcs.station.safety.launch_failed`)."""
        if isinstance(cmd, Launch) and cmd.vehicle_id in self.uavs:
            safety.launch_failed(self, self.uavs[cmd.vehicle_id], why)
            return
        if self.uploads.failed(self, cmd, why):
            return
        self.emit(EventKind.VEHICLE_ERROR, f"{cmd.vehicle_id}: {type(cmd).__name__} failed: {why}",
                  vehicle_id=cmd.vehicle_id, command=type(cmd).__name__, retry=False)

    def hold_convoy(self) -> None:
        self.convoy.holding = True
        self.uploads.operator_hold()
        for rid in self.config.rover_ids:
            self.command(Hold(rid))
        self._set_phase(MissionPhase.HOLDING)

    def start_convoy(self) -> None:
        if self.convoy.started or len(self.convoy.route) < 2:
            return
        self.convoy.started = True
        self._upload_route()
        self._set_phase(MissionPhase.ESCORTING)

    # ---- protection ------------------------------------------------------------------------

    @property
    def team_formed(self) -> bool:
        """Whether the team of the current protection schedule has formed (all on slot)."""
        return self._formed_epoch is not None and self._formed_epoch == self.protection.epoch

    def escorts(self) -> list[UavRecord]:
        return [u for u in self.uavs.values() if u.role == UavRole.ESCORTING and u.tel]

    def _protection_update(self) -> None:
        mode = ProtectionMode.MOVING if self.convoy.driving else ProtectionMode.STATIC
        escorts = [u.uav_id for u in self.escorts()]
        if not escorts or self._waiting_for_launches(len(escorts)):
            return  # the first team forms once every UAV is up (one schedule, no reshuffles)
        changed = self.protection.ensure(self, mode, escorts)
        if changed:
            self._formed_epoch = None
        if self._formed_epoch != self.protection.epoch and guidance.team_tracking(self):
            self._formed_epoch = self.protection.epoch
            self.emit(EventKind.TEAM_FORMED,
                      f"team of {len(escorts)} formed in {mode.value} protection",
                      mode=mode.value, team=escorts)
            self._dispatch_pending = True  # threats seen while launching can be sent now
            if self.formed_time_s is None:  # the scenario clock's zero (the convoy sets off)
                self.formed_time_s = self.time_s
                self._save_meta()
            if self.phase == MissionPhase.LAUNCHING:
                if self.config.start_convoy_when_formed:
                    self.start_convoy()
                self._set_phase(MissionPhase.ESCORTING)

    def _waiting_for_launches(self, n_escorts: int) -> bool:
        """Whether protection waits for UAVs still launching.  A UAV on its first launch is
        waited for; one whose launch failed and is being retried (``launch_failures > 0``, with
        a back-off of seconds to a minute) is not, once the UAVs already up are the chapter's
        minimum team for the mode the convoy is to drive in (or a team flies already): it joins
        the team when it is up, as a UAV back from an inspection does."""
        launching = [u for u in self.uavs.values() if u.role == UavRole.LAUNCHING]
        if any(u.launch_failures == 0 for u in launching):
            return True
        if not launching or self.protection.schedule is not None:
            return False  # a team flies already: the retried UAV joins it when it is up
        driving = self.convoy.driving or (self.config.start_convoy_when_formed
                                          and not self.convoy.started)
        mode = ProtectionMode.MOVING if driving else ProtectionMode.STATIC
        return n_escorts < self.protection.minimum_team(mode)

    def _completion(self) -> None:
        if self.phase in (MissionPhase.COMPLETE, MissionPhase.IDLE):
            return
        busy = any(t.state in (ThreatState.DETECTED, ThreatState.ASSIGNED, ThreatState.INSPECTING)
                   for t in self.threats.values())
        if self.convoy.arrived and not busy:
            self.completed_s = self.time_s
            self._set_phase(MissionPhase.COMPLETE)
            homecoming.send_planes_home(self)  # planes cannot stay over the convoy for ever

    # ---- reads -----------------------------------------------------------------------------

    def uav_state(self, uav: UavRecord) -> UavState:
        tel = uav.tel
        return UavState(
            uav_id=uav.uav_id,
            kind=self.config.uav_kind,
            role=uav.role,
            position=tel.position if tel else EnuPoint(0.0, 0.0, 0.0),
            velocity_enu_m_s=tel.velocity_enu_m_s if tel else (0.0, 0.0, 0.0),
            heading_rad=tel.heading_rad if tel else 0.0,
            mode=tel.mode if tel else "unknown",
            link_ok=uav.link_ok,
            in_air=bool(tel and tel.in_air),
            altitude_layer_m=uav.layer_alt_m,
            fuel_used=uav.fuel_used_kg,
            fuel_capacity=self.config.fuel_capacity_kg,
            energy_used_wh=tel.energy_used_wh if tel else None,
            battery_remaining_frac=tel.battery_remaining_frac if tel else None,
            assigned_threat_id=uav.threat_id,
            last_telemetry_s=uav.last_seen_s,
            armed=tel.armed if tel else None,
        )

    def snapshot(self) -> MissionSnapshot:
        return MissionSnapshot(
            time_s=self.time_s,
            phase=self.phase,
            uavs=tuple(self.uav_state(u) for u in self.uavs.values()),
            convoy=self.convoy.state(),
            threats=tuple(self.threats.values()),
            protection=self.protection.status(self),
            last_decision=self.decisions[-1] if self.decisions else None,
            geofence=self.config.geofence,
            replans=self.replans,
        )
