"""Operator inputs to the mission rules: threats, verdicts, withdrawals, route edits, commands.

Each function validates everything first and raises :class:`gcs.errors.InputError` (or
``PlanningError``) before it changes anything; then it updates the mission and emits the
events the owner persists before it acknowledges.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from gcs.errors import InputError, PlanningError
from gcs.geo import EnuPoint
from gcs.station.actions import Launch
from gcs.station.state import CommandKind, EventKind, MissionPhase, Threat, ThreatState, UavRole

if TYPE_CHECKING:
    from gcs.station.mission import Mission

MAX_NOTE_CHARS = 500

def report_threat(
    m: Mission,
    position: EnuPoint,
    note: str | None = None,
    idempotency_key: str | None = None,
    source: str = "operator",
) -> Threat:
    if not (math.isfinite(position.x_m) and math.isfinite(position.y_m)):
        raise InputError("a threat's position must be finite numbers of metres")
    ground = EnuPoint(position.x_m, position.y_m, 0.0)
    if not m.config.geofence.contains(ground):
        raise InputError(
            f"the threat at ({position.x_m:.0f} m, {position.y_m:.0f} m) is outside the "
            "geofence; report threats inside the operating area"
        )
    if note is not None and len(note) > MAX_NOTE_CHARS:
        raise InputError(f"a threat's note is limited to {MAX_NOTE_CHARS} characters")
    m._threat_counter += 1
    tid = f"T{m._threat_counter}"
    threat = Threat(tid, ground, ThreatState.REPORTED, source, m.time_s, m.time_s,
                    note=note, idempotency_key=idempotency_key)
    m.threats[tid] = threat
    m._out.threats.append(threat)
    m.emit(EventKind.THREAT_REPORTED,
              f"threat {tid} reported by {source} at ({ground.x_m:.0f}, {ground.y_m:.0f}) m",
              threat_id=tid, x_m=ground.x_m, y_m=ground.y_m, source=source)
    m._dispatch_pending = True
    m._save_meta()
    return threat

def open_threat(m: Mission, threat_id: str) -> Threat:
    threat = m.threats.get(threat_id)
    if threat is None:
        raise InputError(f"there is no threat {threat_id!r}")
    if not threat.state.is_open:
        raise InputError(f"threat {threat_id} is already {threat.state.value}")
    return threat

def report_inspection(m: Mission, threat_id: str, persistent: bool) -> Threat:
    threat = open_threat(m, threat_id)
    m.emit(EventKind.OPERATOR_INPUT,
              f"operator: threat {threat_id} is {'persistent' if persistent else 'clear'}",
              threat_id=threat_id, persistent=persistent)
    return m._apply_verdict(threat, persistent)

def withdraw_threat(m: Mission, threat_id: str) -> Threat:
    threat = open_threat(m, threat_id)
    m._release_uav_of(threat, UavRole.RETURNING, "its threat was withdrawn")
    threat = m._set_threat(threat, state=ThreatState.WITHDRAWN, assigned_uav_id=None)
    m.emit(EventKind.THREAT_WITHDRAWN, f"threat {threat_id} withdrawn by the operator",
              threat_id=threat_id)
    m._dispatch_pending = True
    return threat

def edit_route(
    m: Mission, op: str, index: int | None, position: EnuPoint | None
) -> tuple[EnuPoint, ...]:
    route = list(m.convoy.original_route)
    if position is not None:
        if not (math.isfinite(position.x_m) and math.isfinite(position.y_m)):
            raise InputError("a waypoint must be finite numbers of metres")
        position = EnuPoint(position.x_m, position.y_m, 0.0)
        if not m.config.geofence.contains(position):
            raise InputError(
                f"waypoint ({position.x_m:.0f} m, {position.y_m:.0f} m) is outside the "
                "geofence"
            )
    n = len(route)
    if op == "append":
        assert position is not None
        route.append(position)
    elif op in ("insert", "replace", "remove"):
        hi = n if op == "insert" else n - 1
        if index is None or not 0 <= index <= hi:
            raise InputError(f"waypoint index {index} is not in 0..{hi}")
        if op == "insert":
            assert position is not None
            route.insert(index, position)
        elif op == "replace":
            assert position is not None
            route[index] = position
        else:
            if n <= 2:
                raise PlanningError("a route needs at least two waypoints; add one first")
            route.pop(index)
    else:
        raise InputError(f"unknown route edit {op!r}")
    new_route = m.convoy.set_operator_route(tuple(route), m.time_s)
    m.emit(EventKind.ROUTE_EDITED, f"route edited ({op}); {len(route)} waypoints",
              op=op, index=index, route=[[p.x_m, p.y_m] for p in route])
    m._replan(reason=f"operator route edit ({op})")
    m._save_meta()
    return new_route

def operator_command(m: Mission, kind: CommandKind) -> None:
    if kind == CommandKind.START_ESCORT and m.phase != MissionPhase.IDLE:
        raise InputError(f"the escort has already started (phase {m.phase.value})")
    if kind == CommandKind.HOLD_CONVOY and m.convoy.holding:
        raise InputError("the convoy is already holding")
    if kind == CommandKind.RESUME_CONVOY and not m.convoy.holding:
        raise InputError("the convoy is not holding")
    m.emit(EventKind.OPERATOR_INPUT, f"operator: {kind.value}", command=kind.value)
    if kind == CommandKind.START_ESCORT:
        m.start_time_s = m.time_s
        m._set_phase(MissionPhase.LAUNCHING)
        for uav in m.uavs.values():
            if uav.role == UavRole.STANDBY:
                m._set_role(uav, UavRole.LAUNCHING, "start-escort")
                m.command(Launch(uav.uav_id, uav.layer_alt_m))
    elif kind == CommandKind.HOLD_CONVOY:
        m.hold_convoy()
    elif kind == CommandKind.RESUME_CONVOY:
        m.convoy.holding = False
        m._upload_route()
        m._set_phase(MissionPhase.ESCORTING)
    elif kind == CommandKind.RETURN_ALL:
        for uav in m.uavs.values():
            if uav.role not in (UavRole.STANDBY, UavRole.LOST, UavRole.TAKEN_OVER):
                m._send_home(uav, "operator's return-all")
        m._set_phase(MissionPhase.RETURNING)
    m._save_meta()
