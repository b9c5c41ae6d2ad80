"""Takeover: a UAV whose flight mode somebody else changed is left to them until released.

A safety pilot's RC mode switch, QGroundControl or MAVProxy (on the vehicle's own link or on the
station's forwarded one) or the autopilot's own failsafe can change a UAV's mode at any moment.
The station tells such a change from its own by what it *commanded* and *when*:
:class:`TakeoverWatch` is told by the station of every command it sends to a UAV
(:func:`command_sent`, :func:`command_ended`) and knows which modes each command leads to on the
UAV's firmware (:data:`modes_of`: a setpoint -> GUIDED, a launch -> GUIDED, or TAKEOFF then
GUIDED for a plane, a return -> RTL, or AUTO for a plane's landing).  A reported mode is the
station's when

* it is one of the modes of the last command sent, or
* the UAV still shows the mode it had when that command was sent, while the command is under
  way or for a transition window after (``TRANSITION_S`` of mission time, at least
  ``TRANSITION_WALL_S`` of wall time on vehicles sped up: the new mode shows in a heartbeat a
  little after the command's answer, and a setpoint's switch to GUIDED is started beside it).

Any other mode, reported while the UAV flies for the mission, is a takeover (checked every tick,
:func:`check`): the UAV gets the role ``taken-over`` (out of protection and dispatch, like a lost
link: the others are re-phased and its threat goes back to the queue), a ``takeover`` event is
emitted and the station sends it nothing more (its commands are dropped, :func:`blocks`).  It
stays so until the operator releases it (:func:`release`, ``POST /api/fleet/{id}/release``, a
``released`` event): then it flies back to the convoy (``returning``) and rejoins, or stays
``standby`` if it is on the ground.

The convoy's rovers are watched the same way while the convoy is under way (its driver may take
the wheel, another ground station may hold it, its own failsafe may stop it): a rover in a mode
the station did not ask for is taken over (a ``takeover`` event with its ``vehicle_id``; the
snapshot's ``convoy.taken_over`` lists it), the station sends it nothing more and says so for
each route upload or hold it could not send; the UAVs go on protecting the convoy where its
rovers are.  Released (``POST /api/convoy/rovers/{id}/release``), it is put back to what the
convoy does: held if the convoy holds, else given the rest of the route from where it stands,
with a start.

A station restarted on its database keeps the vehicles it had found taken over so (they are in
its meta values) until the operator releases them.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gcs.errors import InputError
from gcs.geo import EnuPoint
from gcs.station.actions import Follow, Hold, Launch, ReturnToLaunch, UploadMission, VehicleCommand
from gcs.station.state import EventKind, UavRole
from gcs.vehicles.ardupilot import ArduPlane, strategy_for
from gcs.vehicles.base import VehicleKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission, UavRecord

TRANSITION_S = 3.0  # mission seconds a commanded mode change may take to show in a heartbeat
# ... and wall seconds: the command's round trip through MAVSDK runs on the wall clock, so with
# vehicles sped up K times the window is at least K times this many mission seconds.
TRANSITION_WALL_S = 2.0
# ArduRover ends a mission in HOLD (MIS_DONE_BEHAVE 0): a rover that holds within this far of
# the route's last point has finished it (its own WP_RADIUS, default 2 m, plus its stopping)
ROVER_DONE_M = 15.0
_ROVER_DONE_MODE = "HOLD"
_UNWATCHED = frozenset({UavRole.STANDBY, UavRole.LOST, UavRole.TAKEN_OVER})


def modes_of(kind: VehicleKind, command: type[VehicleCommand]) -> frozenset[str]:
    """The flight modes a ``command`` leads to on a UAV of ``kind`` (ArduPilot's names)."""
    return _modes_of(kind, command.__name__)


@functools.cache
def _modes_of(kind: VehicleKind, command: str) -> frozenset[str]:
    s = strategy_for(kind)
    guided = s.mode_name(s.guided_mode)
    if command == Follow.__name__:
        return frozenset({guided})
    if command == Launch.__name__:
        if kind is VehicleKind.PLANE:
            return frozenset({guided, s.mode_name(ArduPlane.takeoff_mode)})
        return frozenset({guided})
    if command == ReturnToLaunch.__name__:
        if kind is VehicleKind.PLANE:  # RTL, or AUTO for its landing sequence (plane_return)
            return frozenset({s.mode_name(s.rtl_mode), s.mode_name(ArduPlane.auto_mode)})
        return frozenset({s.mode_name(s.rtl_mode)})
    if command == Hold.__name__:
        return frozenset({s.mode_name(s.hold_mode)})
    return frozenset({s.mode_name(s.auto_mode)})  # a mission started


@dataclass
class _Commanded:
    modes: frozenset[str]  # what the last command leads to
    # the modes the UAV may still show from before it: the one it reported when it was sent
    # (empty: no telemetry yet) and those of the command before (which the report, a little
    # older than the command, may not show yet)
    before: frozenset[str]
    sent_s: float  # mission time it was sent
    under_way: int = 0  # commands started and not ended
    ended_s: float | None = None
    shown: bool = False  # one of ``modes`` showed since
    refused: bool = False  # it failed: the mode it found stays the station's


class TakeoverWatch:
    """What the station commanded each UAV, and whether a reported mode is the station's."""

    def __init__(self, kind: VehicleKind, transition_s: float = TRANSITION_S) -> None:
        self.kind = kind
        self.transition_s = transition_s
        self._last: dict[str, _Commanded] = {}
        self.taken_mode: dict[str, str] = {}  # uav id -> the mode it was taken over in

    def sent(self, uav_id: str, cmd: VehicleCommand, now_s: float, mode: str | None) -> None:
        if isinstance(cmd, UploadMission) and not cmd.start:
            return  # a route put on a parked rover: no mode was asked for
        modes = modes_of(self.kind, type(cmd))
        last = self._last.get(uav_id)
        if isinstance(cmd, Follow) and last is not None and last.modes == modes:
            return  # one more setpoint of the same guidance: nothing new was asked
        under_way = last.under_way if last is not None else 0
        before = frozenset(() if mode is None else (mode,)) | (
            last.modes if last is not None else frozenset())
        self._last[uav_id] = _Commanded(modes, before, now_s, under_way + (not isinstance(
            cmd, Follow)))

    def ended(self, uav_id: str, cmd: VehicleCommand, now_s: float, ok: bool = True) -> None:
        """``cmd`` finished (``ok``) or failed: then the mode the UAV had stays the station's
        (a refused launch or return changes no mode)."""
        last = self._last.get(uav_id)
        if last is None or isinstance(cmd, Follow) or (
                isinstance(cmd, UploadMission) and not cmd.start):
            return  # a setpoint that failed is sent again next tick: the window covers it
        last.refused = last.refused or not ok
        last.under_way = max(0, last.under_way - 1)
        last.ended_s = now_s

    def is_outside(self, uav_id: str, mode: str, now_s: float) -> bool:
        """True if ``mode`` is none the station asked for (nor a transition to one)."""
        last = self._last.get(uav_id)
        if last is None:
            return False  # never commanded (or released): nothing to judge
        if mode in last.modes:
            last.shown = True
            return False
        if last.shown and not last.refused:
            return True  # (a refused command's mode "showed" only from before it was sent)
        if not last.before:
            last.before = frozenset((mode,))  # sent before any telemetry: the first mode seen
        if mode not in last.before:
            return True
        since_s = last.ended_s if last.ended_s is not None else last.sent_s
        return not (last.refused or last.under_way or now_s - since_s <= self.transition_s)

    def forget(self, uav_id: str) -> None:
        self._last.pop(uav_id, None)
        self.taken_mode.pop(uav_id, None)


def use_clock(m: Mission, speedup: float | None) -> None:
    """Widen the transition window for vehicles whose clock runs ``speedup`` x the wall clock
    (None: an in-process simulation, no wall-clock round trips)."""
    if speedup is not None:
        m.takeovers.transition_s = max(TRANSITION_S, TRANSITION_WALL_S * speedup)


def _watch_of(m: Mission, vehicle_id: str) -> TakeoverWatch | None:
    if vehicle_id in m.uavs:
        return m.takeovers
    if vehicle_id in m.convoy.rover_ids:
        return m.rover_takeovers
    return None


def command_sent(m: Mission, cmd: VehicleCommand) -> None:
    """The station is sending ``cmd`` (called before the vehicle is asked)."""
    watch = _watch_of(m, cmd.vehicle_id)
    if watch is None:
        return
    uav = m.uavs.get(cmd.vehicle_id)
    tel = uav.tel if uav is not None else m.convoy.latest(cmd.vehicle_id)
    watch.sent(cmd.vehicle_id, cmd, m.time_s, tel.mode if tel else None)


def command_ended(m: Mission, cmd: VehicleCommand, ok: bool) -> None:
    watch = _watch_of(m, cmd.vehicle_id)
    if watch is not None:
        watch.ended(cmd.vehicle_id, cmd, m.time_s, ok)


def blocks(m: Mission, cmd: VehicleCommand) -> bool:
    """Whether ``cmd`` must not be sent: its vehicle is taken over."""
    uav = m.uavs.get(cmd.vehicle_id)
    if uav is not None:
        return uav.role == UavRole.TAKEN_OVER
    return cmd.vehicle_id in m.convoy.taken_over


def dropped(m: Mission, cmd: VehicleCommand) -> None:
    """``cmd`` was not sent because its vehicle is taken over: for a rover (its route uploads
    and holds are few and each matters) the operator is told."""
    rid = cmd.vehicle_id
    if rid not in m.convoy.taken_over or isinstance(cmd, Follow):
        return
    what = {"UploadMission": "its new route", "Hold": "a hold",
            "ResumeMission": "a start"}.get(type(cmd).__name__, type(cmd).__name__)
    m.emit(EventKind.VEHICLE_ERROR,
           f"{rid} is taken over ({m.convoy.taken_over[rid]}): {what} was not sent to it; the "
           "station sends it what the convoy does when the operator releases it",
           vehicle_id=rid, command=type(cmd).__name__, retry=False)


def check(m: Mission) -> None:
    """Every tick: a UAV flying for the mission, or a rover of the convoy under way, in a mode
    the station did not ask for."""
    for uav in m.uavs.values():
        if uav.role in _UNWATCHED or uav.tel is None or not uav.link_ok:
            continue
        if m.takeovers.is_outside(uav.uav_id, uav.tel.mode, m.time_s):
            _take_over(m, uav, uav.tel.mode)
    c = m.convoy
    if not c.started or c.arrived:
        return  # parked, or at the end of its route (where a rover may stop by itself)
    for rid in c.rover_ids:
        tel = c.latest(rid)
        if rid in c.taken_over or tel is None or not tel.link_ok:
            continue
        if tel.mode == _ROVER_DONE_MODE and _at_route_end(m, tel.position):
            continue  # its mission is complete: ArduRover holds there by itself
        if m.rover_takeovers.is_outside(rid, tel.mode, m.time_s):
            _take_over_rover(m, rid, tel.mode)


def _at_route_end(m: Mission, position: EnuPoint) -> bool:
    end = m.convoy.route[-1]
    return position.distance_xy_m(end) <= max(ROVER_DONE_M, m.config.arrival_tolerance_m)


def _take_over(m: Mission, uav: UavRecord, mode: str) -> None:
    m.takeovers.taken_mode[uav.uav_id] = mode
    m.emit(EventKind.TAKEOVER,
           f"{uav.uav_id} was switched to {mode} from outside the station (a pilot, another "
           "ground station or its own failsafe); the station no longer commands it and the "
           "team flies without it until the operator releases it",
           uav_id=uav.uav_id, mode=mode, role=uav.role.value)
    m.requeue_threat_of(uav)
    m._set_role(uav, UavRole.TAKEN_OVER, f"taken over ({mode})")
    m._save_meta()  # a restarted station must not take it back


def _take_over_rover(m: Mission, rid: str, mode: str) -> None:
    m.convoy.taken_over[rid] = mode
    m.rover_takeovers.taken_mode[rid] = mode
    m.emit(EventKind.TAKEOVER,
           f"the convoy's rover {rid} was switched to {mode} from outside the station (its "
           "driver, another ground station or its own failsafe); the station no longer commands "
           "it (no route upload, hold or start) until the operator releases it; the UAVs go on "
           "protecting the convoy where it is",
           vehicle_id=rid, mode=mode, role="convoy")
    m._save_meta()


def release(m: Mission, vehicle_id: str) -> None:
    """The operator gives a taken-over UAV or rover back to the station."""
    if vehicle_id in m.convoy.rover_ids:
        _release_rover(m, vehicle_id)
        return
    uav = m.uavs.get(vehicle_id)
    if uav is None:
        raise InputError(f"there is no UAV {vehicle_id!r}; GET /api/fleet lists them")
    uav_id = vehicle_id
    if uav.role != UavRole.TAKEN_OVER:
        raise InputError(f"{uav_id} is not taken over (it is {uav.role.value}); only a UAV "
                         "taken over from outside can be released to the station")
    mode = m.takeovers.taken_mode.get(uav_id)
    m.takeovers.forget(uav_id)
    in_air = uav.tel is not None and uav.tel.in_air
    then = "it flies back to the convoy and rejoins" if in_air else "it stands by on the ground"
    m.emit(EventKind.RELEASED, f"{uav_id} released to the station by the operator; {then}",
           uav_id=uav_id, mode=mode)
    m._set_role(uav, UavRole.RETURNING if in_air else UavRole.STANDBY, "released by the operator")
    m._save_meta()


def _release_rover(m: Mission, rid: str) -> None:
    c = m.convoy
    mode = c.taken_over.pop(rid, None)
    if mode is None:
        raise InputError(f"the rover {rid} is not taken over; only a vehicle whose mode was "
                         "changed from outside can be released to the station")
    m.rover_takeovers.forget(rid)
    if c.holding:
        then = "the convoy holds, so it is held"
        m.command(Hold(rid))
    elif c.driving:
        then = "it is given the rest of the route from where it stands, with a start"
        m.uploads.upload(m, (rid,))
    else:
        then = "the convoy is not under way: nothing is sent"
    m.emit(EventKind.RELEASED, f"the convoy's rover {rid} released to the station by the "
           f"operator; {then}", vehicle_id=rid, mode=mode)
    m._save_meta()
