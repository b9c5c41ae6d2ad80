"""Resuming a mission from its database after the station was stopped or killed.

The store holds every threat, decision and the mission's meta values (phase, route, fuel used
per UAV, ...).  :func:`restore_mission` puts them back into a fresh :class:`Mission`; threats a
UAV was flying to or inspecting go back to the queue (the dispatch is re-decided), and each UAV
is taken back from what its telemetry says: in the air -> it rejoins the protection, on the
ground during a mission -> it is launched again.  Nothing reported is lost.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcs.geo import EnuPoint
from gcs.station.state import EventKind, MissionPhase, ThreatState, UavRole
from gcs.station.store import StoredMission

if TYPE_CHECKING:
    from gcs.station.mission import Mission


def restore_mission(m: Mission, stored: StoredMission) -> None:
    if not stored.threats and not stored.meta:
        return  # a new database
    meta = stored.meta
    m.time_s = max(m.time_s, stored.last_time_s)
    for t in stored.threats:
        m.threats[t.threat_id] = t
    m.decisions = list(stored.decisions)
    m.replans = int(meta.get("replans", 0))
    m._threat_counter = int(meta.get("threat_counter", len(stored.threats)))
    if "original_route" in meta:
        m.convoy.original_route = tuple(EnuPoint(x, y) for x, y in meta["original_route"])
    if "route" in meta:
        m.convoy.set_route(tuple(EnuPoint(x, y) for x, y in meta["route"]))
    start = meta.get("start_time_s")
    m.start_time_s = None if start is None else float(start)
    m.convoy.started = bool(meta.get("convoy_started", False))
    m.convoy.holding = bool(meta.get("holding", False))
    m.uploads.resume_hold = m.convoy.holding and bool(meta.get("route_hold", False))
    for rid, mode in dict(meta.get("rovers_taken_over", {})).items():
        if rid in m.convoy.rover_ids:  # still somebody else's until the operator releases it
            m.convoy.taken_over[rid] = str(mode)
            m.rover_takeovers.taken_mode[rid] = str(mode)
    for uid, fuel in dict(meta.get("fuel_used_kg", {})).items():
        if uid in m.uavs:
            m.uavs[uid].fuel_used_kg = float(fuel)
    m.phase = MissionPhase(meta.get("phase", MissionPhase.IDLE.value))
    formed = meta.get("formed_time_s")
    if "formed_time_s" not in meta and m.phase not in (MissionPhase.IDLE, MissionPhase.LAUNCHING):
        formed = start  # a database written before the key existed: its scenario clock
    m.formed_time_s = None if formed is None else float(formed)
    requeued = []
    for t in list(m.threats.values()):
        if t.state in (ThreatState.ASSIGNED, ThreatState.INSPECTING):
            m._set_threat(t, state=ThreatState.DETECTED, assigned_uav_id=None)
            requeued.append(t.threat_id)
    if m.phase not in (MissionPhase.IDLE, MissionPhase.COMPLETE):
        for uav in m.uavs.values():
            uav.role = UavRole.LAUNCHING  # resolved by telemetry: airborne ones join at once
        for uid, mode in dict(meta.get("uavs_taken_over", {})).items():
            if uid in m.uavs:  # a pilot's until the operator releases it: not taken back
                m.uavs[uid].role = UavRole.TAKEN_OVER
                m.takeovers.taken_mode[uid] = str(mode)
    m.resuming = True
    m._dispatch_pending = True
    open_threats = sum(t.state.is_open for t in m.threats.values())
    m.emit(EventKind.STATION_RESUMED,
           f"station resumed the mission from its database: {len(m.threats)} threats "
           f"({open_threats} open), phase {m.phase.value}",
           threats=len(m.threats), open_threats=open_threats, requeued=requeued,
           phase=m.phase.value)
