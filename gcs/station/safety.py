"""Safety layers of the mission rules: lost links and the fuel reserve.

* A UAV whose telemetry stops for ``link_timeout_s`` (mission clock), or that reports its link
  down, is ``lost``: out of the protection schedule (the others are re-phased) and out of
  dispatch; its threat goes back to the queue.  When its link comes back it flies back to the
  convoy (``returning``) and rejoins.  Links are checked once a tick, and the mission clock
  (the vehicles') moves on from tick to tick in steps that are not always one control period
  (messages arrive in bursts under load): a link is declared lost in the last tick before its
  silence would pass the timeout, judged by the largest step of the last ticks
  (:class:`ClockSteps`), so it is lost within ``link_timeout_s`` of the last message as long
  as the clock does not step further than that (at most ``MAX_LINK_LOOKAHEAD_S``: a longer
  step is the station itself starved, see docs/reliability.md).
* A UAV whose simulator process is known to have exited (:func:`process_exited`: the real-SITL
  launcher said so) is lost at the next tick, without waiting out the timeout, and for good.
* A UAV whose launch fails (arm or take-off refused, or timed out) is launched again after a
  back-off in mission time, at most ``MAX_LAUNCH_RETRIES`` times; then it is left out of the team
  (``standby`` on the ground, or sent home if it is in the air) so the others form without it.
* A UAV whose integrated fuel reaches ``(1 - fuel_reserve_frac)`` of its capacity returns to
  launch; its threat goes back to the queue.

The geofence and the altitude layers are applied by :mod:`gcs.station.guidance` (every
setpoint) and the route checks (every waypoint and re-plan).
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

from gcs.station.actions import Launch
from gcs.station.state import EventKind, UavRole

if TYPE_CHECKING:
    from gcs.station.mission import Mission, UavRecord

_NOT_FLYING = (UavRole.STANDBY, UavRole.RETURNING_TO_LAUNCH)
MAX_LAUNCH_RETRIES = 3
LAUNCH_BACKOFF_S = 2.0  # mission seconds before the first retry; doubled for each further one
CLOCK_STEP_WINDOW = 50  # ticks (5 s at 10 Hz) over which the clock's largest step is kept
MAX_LINK_LOOKAHEAD_S = 0.5  # never declare a link lost more than this before its timeout
_LINK_EPS_S = 1e-6  # float rounding of the clock's sums


class ClockSteps:
    """How far the mission clock moves from one tick to the next: the largest step of the
    last ``CLOCK_STEP_WINDOW`` ticks, at least the control period, at most
    ``MAX_LINK_LOOKAHEAD_S`` (what the next tick is expected to add, at worst)."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._steps: deque[float] = deque(maxlen=CLOCK_STEP_WINDOW)
        self._last_s: float | None = None

    def tick(self, now_s: float) -> None:
        if self._last_s is not None:
            self._steps.append(now_s - self._last_s)
        self._last_s = now_s

    @property
    def next_step_s(self) -> float:
        return min(max(self.period_s, max(self._steps, default=0.0)), MAX_LINK_LOOKAHEAD_S)


def check_links(m: Mission) -> None:
    timeout = m.config.link_timeout_s
    ahead_s = m.clock_steps.next_step_s
    for uav in m.uavs.values():
        if uav.role in _NOT_FLYING or uav.last_seen_s is None:
            continue
        silent = m.time_s - uav.last_seen_s
        # lost now if by the next tick it would have been silent for longer than the timeout;
        # back only once it was heard from (not when the lookahead shrinks)
        stale = silent + ahead_s > timeout + _LINK_EPS_S
        fresh = silent + MAX_LINK_LOOKAHEAD_S <= timeout
        said_down = uav.exited or (uav.tel is not None and not uav.tel.link_ok)
        if (stale or said_down) and uav.link_ok:
            uav.link_ok = False
            m.emit(EventKind.LINK_LOST,
                   f"{uav.uav_id}: link lost (no telemetry for {silent:.1f} s); it leaves the "
                   "protection and dispatch", uav_id=uav.uav_id, silent_s=silent)
            m.requeue_threat_of(uav)
            uav.lost_from = uav.role
            m._set_role(uav, UavRole.LOST, "link lost")
        elif fresh and not said_down and not uav.link_ok:
            uav.link_ok = True
            m.emit(EventKind.LINK_RESTORED, f"{uav.uav_id}: link restored", uav_id=uav.uav_id)
            _rejoin(m, uav)


def _rejoin(m: Mission, uav: UavRecord) -> None:
    """A UAV whose link came back: in the air it flies back to the convoy; one lost while it
    launched and still on the ground (a plane on its take-off run, a copter still spinning up)
    goes on launching: armed, its take-off is under way; disarmed, it is launched again."""
    if uav.role != UavRole.LOST or uav.tel is None:
        return
    if uav.tel.in_air:
        m._set_role(uav, UavRole.RETURNING, "link restored, rejoining the convoy")
    elif uav.lost_from == UavRole.LAUNCHING:
        m._set_role(uav, UavRole.LAUNCHING, "link restored on the ground, during its launch")
        if not uav.tel.armed:
            uav.launch_retry_at_s = m.time_s  # (retry_launches sends it this tick)


def process_exited(m: Mission, uav_id: str) -> None:
    """The UAV's own process is gone (SIGKILL, a crash): its link is lost at the next tick."""
    if uav_id in m.uavs:
        m.uavs[uav_id].exited = True


def check_fuel(m: Mission) -> None:
    cfg = m.config
    limit = (1.0 - cfg.fuel_reserve_frac) * cfg.fuel_capacity_kg
    for uav in m.uavs.values():
        if uav.role in (*_NOT_FLYING, UavRole.LOST, UavRole.TAKEN_OVER) or uav.fuel_used_kg < limit:
            continue
        m.emit(EventKind.FUEL_RESERVE,
               f"{uav.uav_id} reached its fuel reserve ({uav.fuel_used_kg * 1000:.3g} of "
               f"{cfg.fuel_capacity_kg * 1000:.3g} g used) and returns to launch",
               uav_id=uav.uav_id, fuel_used_kg=uav.fuel_used_kg)
        m._send_home(uav, "fuel reserve")


def launch_failed(m: Mission, uav: UavRecord, why: str) -> None:
    """A Launch was refused or timed out: retry it later, or leave the UAV out of the team."""
    uav.launch_failures += 1
    attempts = uav.launch_failures
    if uav.role != UavRole.LAUNCHING:  # it got up anyway, or something else took it over
        m.emit(EventKind.VEHICLE_ERROR, f"{uav.uav_id}: Launch failed: {why}",
               vehicle_id=uav.uav_id, command="Launch", retry=False, attempts=attempts)
        return
    if attempts <= MAX_LAUNCH_RETRIES:
        delay_s = LAUNCH_BACKOFF_S * 2 ** (attempts - 1)
        uav.launch_retry_at_s = m.time_s + delay_s
        m.emit(EventKind.VEHICLE_ERROR,
               f"{uav.uav_id}: Launch failed: {why}; retrying in {delay_s:.0f} s "
               f"(attempt {attempts + 1} of {MAX_LAUNCH_RETRIES + 1})",
               vehicle_id=uav.uav_id, command="Launch", retry=True, attempts=attempts)
        return
    uav.launch_retry_at_s = None
    m.emit(EventKind.VEHICLE_ERROR,
           f"{uav.uav_id}: Launch failed: {why}; giving up after {attempts} attempts, it is "
           "left out of the team and the others form without it",
           vehicle_id=uav.uav_id, command="Launch", retry=False, attempts=attempts)
    if uav.tel is not None and uav.tel.in_air:
        m._send_home(uav, "launch failed")
    else:
        m._set_role(uav, UavRole.STANDBY, f"launch failed {attempts} times; out of the team")


def retry_launches(m: Mission) -> None:
    for uav in m.uavs.values():
        due = uav.launch_retry_at_s
        if due is None or m.time_s < due:
            continue
        uav.launch_retry_at_s = None
        if uav.role == UavRole.LAUNCHING:  # a failure again comes back to launch_failed
            m.command(Launch(uav.uav_id, uav.layer_alt_m))
