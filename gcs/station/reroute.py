"""The convoy's route on its rovers: uploads, their retries, and the re-route safety hold (F8).

A re-planned route reaches a rover only when its mission upload is confirmed; over a lossy link
that takes a while (and may fail and be retried), and meanwhile the rover drives its old route,
which may lead into the keep-out circle the new route avoids.  The rule:

* while a rover's route is not confirmed, the convoy may drive on along the old route only as far
  as a rover could still join the new route (straight to its next waypoint) without entering a
  keep-out circle, less a lead (:data:`HOLD_LEAD_S` at the convoy's speed, plus
  :data:`HOLD_MARGIN_M`) for the stop to get through; there the station holds every rover
  (retried if refused);
* a held rover that has the route by then (its upload was under way) is started on it again
  (the driver points it at the first waypoint ahead of it); one that does not gets the route
  uploaded from where it stands, with a start; only after its hold was confirmed, so that no hold
  still under way can stop a rover that was started;
* the convoy goes on once every rover drives the new route;
* a station stopped (or killed) while it holds resumes the hold from its database: it does not
  know whether a route upload under way got through, so it holds the rovers again and puts the
  route on them from where they stand (an operator's hold stays for the operator to resume).

The first route goes up while the UAVs launch (a parked rover, no start): when the team has formed
the convoy is started without an upload on the critical path (a lost final MISSION_ACK alone
costs MAVSDK's whole retry budget and a read-back of the mission before the upload is known to
have worked).

:class:`RouteUploads` is the state; :class:`gcs.station.mission.Mission` owns one and calls it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from gcs.geo import EnuPoint
from gcs.station.actions import Hold, ResumeMission, UploadMission, VehicleCommand
from gcs.station.convoy import ConvoyTracker
from gcs.station.state import EventKind, MissionPhase, ThreatState

if TYPE_CHECKING:
    from gcs.station.mission import Mission

MAX_UPLOAD_RETRIES = 5  # failed uploads in a row before a driving convoy's station gives up
UPLOAD_BACKOFF_S = (1.0, 2.0, 4.0, 8.0)  # mission seconds before retry n (then the last again)
MAX_HOLD_RETRIES = 10  # failed safety holds (or restarts) in a row before the station gives up
# A Hold over a lossy link takes a few resends (each a fraction of a wall second, several mission
# seconds at a speed-up), and the rover brakes: it is sent this long (at the convoy's speed) plus
# this far before the last safe point.
HOLD_LEAD_S = 15.0
HOLD_MARGIN_M = 10.0
_KEEP_OUT = (ThreatState.PERSISTENT, ThreatState.AVOIDED_BY_REPLAN,
             ThreatState.NOT_INSPECTED_IN_TIME)


class RouteUploads:
    def __init__(self) -> None:
        # per rover: the upload not yet confirmed (the command, the route it carries)
        self.pending: dict[str, tuple[UploadMission, tuple[EnuPoint, ...]]] = {}
        self.failures = 0
        self.retry_at_s: float | None = None  # mission time of the next upload after a failure
        self.holding = False  # the station (not the operator) holds the convoy for its route
        self.held: set[str] = set()  # rovers that confirmed the hold
        self.has_route: set[str] = set()  # held rovers that have the new route, to be started
        self.started: set[str] = set()  # rovers started on the new route again
        self.hold_failures = 0
        self.preloaded: dict[str, tuple[EnuPoint, ...]] = {}  # parked rovers with the route on
        self.resume_hold = False  # restored: the station was stopped while it held (see hold)

    # ---- uploads ---------------------------------------------------------------------------

    def upload(self, m: Mission, rovers: tuple[str, ...] | None = None) -> None:
        """Upload the rest of the convoy's route to ``rovers`` (default: all of them)."""
        c = m.convoy
        if not c.started or (c.holding and not self.holding):
            return
        waypoints = c.remaining_route()
        if not waypoints:
            return
        if must_hold(m):
            self.hold(m)  # the route goes up, with a start, once the convoy holds
            return
        for rid in rovers if rovers is not None else m.config.rover_ids:
            tel = c.latest(rid)
            driving = tel is not None and tel.armed and tel.mode == "AUTO"
            if not driving and not self.holding and self.preloaded.pop(rid, None) == c.route:
                m.command(ResumeMission(rid))  # it has the whole route already: start it
                continue
            # a rover on its way (driving, or held by the station for this route) goes on from
            # where it is: its first item is the next waypoint, not the point it was at when
            # the route was made (which it would "reach" at once, or lies behind it by now)
            mid_route = (driving or self.holding) and len(waypoints) > 1
            items = waypoints[1:] if mid_route else waypoints
            cmd = UploadMission(rid, items, m.config.convoy_speed_m_s,
                                start=self.holding or not driving)
            self.pending[rid] = (cmd, c.route)
            m.command(cmd)

    def tick(self, m: Mission) -> None:
        self._preload(m)
        if self.retry_at_s is not None and m.time_s >= self.retry_at_s and m.convoy.started:
            self.retry_at_s = None
            self.upload(m, self._to_upload(m) if self.holding else None)
        if not self.holding and must_hold(m):
            self.hold(m)

    def _preload(self, m: Mission) -> None:
        """While the UAVs launch, put the route on the parked rovers (no start)."""
        c = m.convoy
        if m.phase != MissionPhase.LAUNCHING or c.started or len(c.route) < 2:
            return
        if self.retry_at_s is not None and m.time_s < self.retry_at_s:
            return
        for rid in m.config.rover_ids:
            tel = c.latest(rid)
            if tel is None or tel.armed or rid in self.pending:
                continue
            if self.preloaded.get(rid) == c.route:
                continue
            cmd = UploadMission(rid, c.route, m.config.convoy_speed_m_s, start=False)
            self.pending[rid] = (cmd, c.route)
            m.command(cmd)

    def _to_upload(self, m: Mission) -> tuple[str, ...]:
        """Held rovers with neither the route nor an upload of it under way."""
        return tuple(r for r in m.config.rover_ids if r in self.held and r not in self.pending
                     and r not in self.has_route and r not in self.started)

    # ---- the safety hold -------------------------------------------------------------------

    def hold(self, m: Mission, *, resumed: bool = False) -> None:
        """Hold every rover until it drives the new route (``resumed``: again, by a station
        restarted while it held the convoy: it cannot know whether the route got there)."""
        c = m.convoy
        safe_m = c.safe_arc_m(avoided_circles(m))
        self.holding = True
        c.holding = True
        self.held.clear()
        self.has_route.clear()
        self.started.clear()
        self.hold_failures = 0
        self.failures = 0  # from a standstill the uploads get a fresh budget of retries
        ahead_m = 0.0 if safe_m is None else max(0.0, safe_m - c.driven_progress_m())
        rovers = ", ".join(m.config.rover_ids)
        m.emit(EventKind.REPLAN,
               f"the station restarted while the convoy held for its new route: it holds until "
               f"the route is on {rovers} again" if resumed else
               f"the new route is not yet on {rovers}: the convoy holds "
               f"({ahead_m:.0f} m short of where it could no longer join it safely) until it is",
               ok=True, stage="holding", safe_ahead_m=ahead_m, resumed=resumed)
        for rid in m.config.rover_ids:
            m.command(Hold(rid))
        m._save_meta()

    def operator_hold(self) -> None:
        """The operator holds the convoy: only the operator resumes it."""
        self.holding = False

    def _restart(self, m: Mission, rid: str) -> None:
        if rid not in self.held:
            return
        if rid in self.has_route:
            self.has_route.discard(rid)
            m.command(ResumeMission(rid))
        elif rid not in self.pending and rid not in self.started:
            self.upload(m, (rid,))

    def _started(self, m: Mission, rid: str) -> None:
        self.started.add(rid)
        if not self.started.issuperset(m.config.rover_ids):
            return
        self.holding = False
        m.convoy.holding = False
        m.convoy.driven_route = m.convoy.route
        m.emit(EventKind.REPLAN, "the new route is on the rovers: the convoy goes on",
               ok=True, stage="confirmed")
        m._save_meta()

    # ---- outcomes --------------------------------------------------------------------------

    def done(self, m: Mission, cmd: VehicleCommand) -> None:
        rid = cmd.vehicle_id
        if isinstance(cmd, Hold) and self.holding:
            self.hold_failures = 0
            self.held.add(rid)
            self._restart(m, rid)
        elif isinstance(cmd, ResumeMission):
            if self.holding:
                self.hold_failures = 0
                self._started(m, rid)
            else:
                self.failures = 0
        elif isinstance(cmd, UploadMission):
            pending = self.pending.get(rid)
            if pending is None or pending[0] is not cmd:
                return  # an older upload, since replaced by a newer one
            del self.pending[rid]
            self.failures = 0
            if not self.holding:
                if not m.convoy.started:
                    self.preloaded[rid] = pending[1]
                if not self.pending:
                    m.convoy.driven_route = pending[1]
            elif cmd.start:
                self._started(m, rid)
            else:
                self.has_route.add(rid)  # it has the route but holds: start it once it does
                self._restart(m, rid)

    def failed(self, m: Mission, cmd: VehicleCommand, why: str) -> bool:
        """Handle a failed Hold / ResumeMission / UploadMission; False for other commands."""
        rid = cmd.vehicle_id
        if isinstance(cmd, ResumeMission) and not self.holding:  # the first start
            self.failures += 1
            again = self.failures <= MAX_UPLOAD_RETRIES
            m.emit(EventKind.VEHICLE_ERROR,
                   f"{rid}: starting its mission failed: {why}; "
                   + ("retrying" if again else "uploading it again, with a start"),
                   vehicle_id=rid, command="ResumeMission", retry=True)
            if again:
                m.command(ResumeMission(rid))
            else:
                self.upload(m, (rid,))
            return True
        if isinstance(cmd, Hold | ResumeMission):
            if not self.holding:
                return False
            self.hold_failures += 1
            again = self.hold_failures <= MAX_HOLD_RETRIES
            what = type(cmd).__name__
            m.emit(EventKind.VEHICLE_ERROR,
                   f"{rid}: {what} failed: {why}" + ("; retrying" if again else ""),
                   vehicle_id=rid, command=what, retry=again)
            if again:
                m.command(Hold(rid) if isinstance(cmd, Hold) else ResumeMission(rid))
            return True
        if not isinstance(cmd, UploadMission):
            return False
        pending = self.pending.get(rid)
        if pending is None or pending[0] is not cmd:
            m.emit(EventKind.VEHICLE_ERROR,
                   f"{rid}: UploadMission failed: {why}; a newer one replaces it",
                   vehicle_id=rid, command="UploadMission", retry=False)
            return True
        # A driving convoy gives up after MAX_UPLOAD_RETRIES in a row; a convoy the station holds
        # for its route is safe where it stands and keeps trying (every 8 s at most), saying so.
        retry = self.holding or self.failures < MAX_UPLOAD_RETRIES
        held = "; the convoy holds until it is" if self.holding else ""
        m.emit(EventKind.VEHICLE_ERROR,
               f"{rid}: UploadMission failed: {why}" + (f"; retrying{held}" if retry else ""),
               vehicle_id=rid, command="UploadMission", retry=retry)
        del self.pending[rid]
        # (a rover still stopping gets the route, with a start, once it holds)
        if retry and (not self.holding or rid in self.held):
            self.failures += 1
            self.retry_at_s = m.time_s + UPLOAD_BACKOFF_S[
                min(self.failures, len(UPLOAD_BACKOFF_S)) - 1]
        return True


def avoided_circles(m: Mission) -> tuple[tuple[float, float, float], ...]:
    """The keep-out circles ``(x_m, y_m, radius_m)`` the convoy's planned route keeps out of
    (one it cannot avoid, because the convoy or its destination is already inside, is left
    out)."""
    route = m.convoy.planner
    circles = []
    for t in m.threats.values():
        if t.state not in _KEEP_OUT:
            continue
        radius_m = t.keep_out_radius_m or m.config.keep_out_radius_m
        if route is not None:
            _, dist = route.project([[t.position.x_m, t.position.y_m]])
            if float(dist[0]) < radius_m - 1e-6:
                continue
        circles.append((t.position.x_m, t.position.y_m, radius_m))
    return tuple(circles)


def must_hold(m: Mission) -> bool:
    """Whether a driving convoy whose route is not on its rovers must stop now."""
    c: ConvoyTracker = m.convoy
    if not c.driving:
        return False
    safe_m = c.safe_arc_m(avoided_circles(m))
    lead_m = m.config.convoy_speed_m_s * HOLD_LEAD_S + HOLD_MARGIN_M
    return safe_m is not None and c.driven_progress_m() >= safe_m - lead_m
