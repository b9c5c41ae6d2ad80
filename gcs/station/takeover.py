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
``standby`` if it is on the ground.  Rovers are not watched (the convoy has its own holds).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gcs.errors import InputError
from gcs.station.actions import Follow, Hold, Launch, ReturnToLaunch, VehicleCommand
from gcs.station.state import EventKind, UavRole
from gcs.vehicles.ardupilot import ArduPlane, strategy_for
from gcs.vehicles.base import VehicleKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission, UavRecord

TRANSITION_S = 3.0  # mission seconds a commanded mode change may take to show in a heartbeat
# ... and wall seconds: the command's round trip through MAVSDK runs on the wall clock, so with
# vehicles sped up K times the window is at least K times this many mission seconds.
TRANSITION_WALL_S = 2.0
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
    before: str | None  # the mode the UAV showed when it was sent (None: no telemetry yet)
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
        modes = modes_of(self.kind, type(cmd))
        last = self._last.get(uav_id)
        if isinstance(cmd, Follow) and last is not None and last.modes == modes:
            return  # one more setpoint of the same guidance: nothing new was asked
        under_way = last.under_way if last is not None else 0
        self._last[uav_id] = _Commanded(modes, mode, now_s, under_way + (not isinstance(
            cmd, Follow)))

    def ended(self, uav_id: str, cmd: VehicleCommand, now_s: float, ok: bool = True) -> None:
        """``cmd`` finished (``ok``) or failed: then the mode the UAV had stays the station's
        (a refused launch or return changes no mode)."""
        last = self._last.get(uav_id)
        if last is None or isinstance(cmd, Follow):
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
        if last.shown:
            return True
        if last.before is None:
            last.before = mode  # sent before any telemetry: the first mode seen is the old one
        if mode != last.before:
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


def command_sent(m: Mission, cmd: VehicleCommand) -> None:
    """The station is sending ``cmd`` (called before the vehicle is asked)."""
    uav = m.uavs.get(cmd.vehicle_id)
    if uav is not None:
        m.takeovers.sent(uav.uav_id, cmd, m.time_s, uav.tel.mode if uav.tel else None)


def command_ended(m: Mission, cmd: VehicleCommand, ok: bool) -> None:
    if cmd.vehicle_id in m.uavs:
        m.takeovers.ended(cmd.vehicle_id, cmd, m.time_s, ok)


def blocks(m: Mission, cmd: VehicleCommand) -> bool:
    """Whether ``cmd`` must not be sent: its UAV is taken over."""
    uav = m.uavs.get(cmd.vehicle_id)
    return uav is not None and uav.role == UavRole.TAKEN_OVER


def check(m: Mission) -> None:
    """Every tick: a UAV flying for the mission in a mode the station did not ask for."""
    for uav in m.uavs.values():
        if uav.role in _UNWATCHED or uav.tel is None or not uav.link_ok:
            continue
        if m.takeovers.is_outside(uav.uav_id, uav.tel.mode, m.time_s):
            _take_over(m, uav, uav.tel.mode)


def _take_over(m: Mission, uav: UavRecord, mode: str) -> None:
    m.takeovers.taken_mode[uav.uav_id] = mode
    m.emit(EventKind.TAKEOVER,
           f"{uav.uav_id} was switched to {mode} from outside the station (a pilot, another "
           "ground station or its own failsafe); the station no longer commands it and the "
           "team flies without it until the operator releases it",
           uav_id=uav.uav_id, mode=mode, role=uav.role.value)
    m.requeue_threat_of(uav)
    m._set_role(uav, UavRole.TAKEN_OVER, f"taken over ({mode})")


def release(m: Mission, uav_id: str) -> None:
    """The operator gives a taken-over UAV back to the station."""
    uav = m.uavs.get(uav_id)
    if uav is None:
        raise InputError(f"there is no UAV {uav_id!r}; GET /api/fleet lists them")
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
