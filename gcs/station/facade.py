"""What the operators' API may ask of the station: :class:`MissionFacade`.

The API (issue 5) implements its routes against this protocol only; the station
(:class:`gcs.station.station.Station`, flown or fast) implements it.  Rules every implementation
keeps:

* Positions are :class:`gcs.geo.EnuPoint` in the mission's local frame; use :attr:`frame`
  (:class:`gcs.geo.LocalFrame`) to convert WGS84 at the API's edge.  ``z_m`` of an input
  position is ignored (threats and waypoints are on the ground).
* Every write is validated first (nothing is half-applied) and **persisted to the store before
  it returns**; the returned value is what was stored.
* Errors are :mod:`gcs.errors` types with a sentence an operator can act on:
  :class:`~gcs.errors.InputError` for bad input (unknown id, non-finite number, a point outside
  the geofence, an index out of range, a threat already resolved),
  :class:`~gcs.errors.PlanningError` when the request is well formed but cannot be met
  (e.g. a route edit that leaves no route),
  :class:`~gcs.errors.StoreError` when the database cannot be written: the write is then
  not acknowledged, but not forgotten either (a reported threat is safety input): the station
  keeps it, acts on it, and saves it, in order, with the next write that succeeds; a retry with
  the same idempotency key returns it once it is saved (it is never reported twice).
* Reads (:meth:`snapshot`, :meth:`events`, :meth:`threat`, :meth:`decisions`) never block and
  never raise except :class:`~gcs.errors.InputError` for bad arguments.
* Threads: a :class:`~gcs.station.station.Station` belongs to the thread and event loop that run
  it.  ``gcs serve`` runs it in a thread of its own; the API reaches it only through
  :class:`gcs.api.bridge.StationBridge`, which implements this protocol for the API's thread
  (writes handed to the station's loop, reads from the snapshot it publishes every tick and
  write, events forwarded with ``call_soon_threadsafe``).
"""

from __future__ import annotations

from collections.abc import AsyncIterator, Sequence
from typing import Protocol, runtime_checkable

from gcs.geo import EnuPoint, LocalFrame
from gcs.station.state import (
    CommandKind,
    Decision,
    Event,
    EventKind,
    Geofence,
    MissionSnapshot,
    Threat,
)


@runtime_checkable
class MissionFacade(Protocol):
    """The operator-facing surface of a running station."""

    # ---- reads -------------------------------------------------------------------------------

    @property
    def frame(self) -> LocalFrame:
        """The mission origin; ``frame.to_geo`` / ``frame.to_enu`` convert at the API's edge."""
        ...

    @property
    def geofence(self) -> Geofence:
        """The operating area every route and setpoint stays inside."""
        ...

    def snapshot(self) -> MissionSnapshot:
        """The fleet, convoy, threats, protection plan and last decision now (cheap; call at
        >= 5 Hz for the live stream)."""
        ...

    def threat(self, threat_id: str) -> Threat:
        """One threat.  Raises ``InputError`` for an unknown id."""
        ...

    def decisions(self, *, offset: int = 0, limit: int = 100) -> Sequence[Decision]:
        """Dispatch decisions, oldest first, each with every UAV's projected cost."""
        ...

    def events(
        self,
        kind: EventKind | None = None,
        since_s: float | None = None,
        until_s: float | None = None,
        offset: int = 0,
        limit: int = 100,
    ) -> Sequence[Event]:
        """The stored event log, oldest first, filtered by kind and mission-clock time
        (``since_s <= time_s <= until_s``) and paged.  ``limit`` is 1..1000; ``offset >= 0``;
        otherwise ``InputError``."""
        ...

    def subscribe(self) -> AsyncIterator[Event]:
        """Events as they are stored, from now on, until the subscriber stops iterating or the
        station stops.  A subscriber that falls more than 1,000 events behind is dropped (its
        iterator ends); it can catch up with :meth:`events` by ``seq``."""
        ...

    # ---- writes (each persisted before it returns) ------------------------------------------

    async def report_threat(
        self,
        position: EnuPoint,
        note: str | None = None,
        idempotency_key: str | None = None,
    ) -> Threat:
        """Report a threat at ``position``.  Idempotent: a second call with the same
        ``idempotency_key`` returns the threat the first call created and changes nothing.
        Raises ``InputError`` if the position is not finite or outside the geofence, or the
        note is longer than 500 characters."""
        ...

    async def report_inspection(self, threat_id: str, persistent: bool) -> Threat:
        """The operator's verdict on a threat a UAV inspected (or any open threat): not
        persistent -> ``cleared``; persistent -> ``persistent`` and the convoy's route is
        re-planned around it (the new route is uploaded to the rovers).  Raises ``InputError``
        for an unknown id or a threat already resolved."""
        ...

    async def withdraw_threat(self, threat_id: str) -> Threat:
        """Withdraw a report: the threat becomes ``withdrawn``; a UAV flying to it returns to
        the convoy.  Raises ``InputError`` for an unknown id or a threat already resolved."""
        ...

    async def append_waypoint(self, position: EnuPoint) -> tuple[EnuPoint, ...]:
        """Add a waypoint at the end of the convoy's route; returns the new route.
        Raises ``InputError`` outside the geofence or if not finite."""
        ...

    async def insert_waypoint(self, index: int, position: EnuPoint) -> tuple[EnuPoint, ...]:
        """Insert before ``index`` (0..len(route)); returns the new route.  ``InputError`` for
        an index out of range or a point outside the geofence."""
        ...

    async def replace_waypoint(self, index: int, position: EnuPoint) -> tuple[EnuPoint, ...]:
        """Move waypoint ``index``; returns the new route.  ``InputError`` as above."""
        ...

    async def remove_waypoint(self, index: int) -> tuple[EnuPoint, ...]:
        """Remove waypoint ``index``; returns the new route.  ``InputError`` for an index out of
        range; ``PlanningError`` if fewer than two waypoints would remain."""
        ...

    async def command(self, kind: CommandKind) -> MissionSnapshot:
        """A mission command: start the escort, hold / resume the convoy, return all UAVs to
        launch.  Returns the snapshot after it was applied.  ``InputError`` if the command
        does not apply in the current phase (e.g. start-escort twice)."""
        ...

    async def release_uav(self, uav_id: str) -> MissionSnapshot:
        """Give a UAV taken over from outside (``taken-over``, see :mod:`gcs.station.takeover`)
        back to the station: it flies back to the convoy and rejoins; or a rover of the convoy
        taken over: it is held or started on the rest of the route, as the convoy does.
        ``InputError`` for an unknown vehicle or one that is not taken over."""
        ...
