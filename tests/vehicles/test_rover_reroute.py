"""A rover re-routed while it drives (F8): the driver points it at the first waypoint still
ahead of it when the upload is done, never at a stale one behind it."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from gcs.geo import EnuPoint
from gcs.vehicles import ardupilot
from gcs.vehicles.ardupilot import ArduRover, MissionItemSpec, waypoint_ahead
from gcs.vehicles.base import VehicleKind
from tests.vehicles.test_ardupilot_strategies import RecordingLink, snapshot

# the shipped figure12's re-route: from (400, 35) on the road north to the detour round T2
DETOUR = [EnuPoint(443.0, 187.0), EnuPoint(445.0, 200.0), EnuPoint(443.0, 213.0),
          EnuPoint(400.0, 400.0)]


def test_the_first_waypoint_while_the_vehicle_is_still_short_of_it() -> None:
    start = EnuPoint(400.0, 35.0)
    assert waypoint_ahead(start, DETOUR, start) == 0
    assert waypoint_ahead(start, DETOUR, EnuPoint(420.0, 110.0)) == 0


def test_a_waypoint_passed_during_the_upload_is_skipped() -> None:
    route = [EnuPoint(400.0, 20.0), EnuPoint(400.0, 100.0), EnuPoint(443.0, 187.0)]
    start = EnuPoint(400.0, 10.0)
    assert waypoint_ahead(start, route, EnuPoint(400.0, 60.0)) == 1  # (400, 20) is behind
    assert waypoint_ahead(start, route, EnuPoint(400.0, 100.0)) == 2  # at (400, 100): next
    assert waypoint_ahead(start, route, EnuPoint(430.0, 170.0)) == 2
    assert waypoint_ahead(start, route, EnuPoint(443.0, 187.0)) == 2  # the last stays last


class MovingLink(RecordingLink):
    """The rover drives on while its mission uploads: it is at ``arrive`` when that is done."""

    def __init__(self, mode: str, at: EnuPoint, arrive: EnuPoint) -> None:
        super().__init__(snapshot(VehicleKind.ROVER, mode, position=at))
        self.arrive = arrive

    async def upload_mission_items(self, items: Sequence[MissionItemSpec]) -> None:
        await super().upload_mission_items(items)
        assert self.latest is not None
        self.latest = dataclasses.replace(self.latest, position=self.arrive)


async def test_a_rover_that_drove_past_the_first_waypoint_is_not_sent_back() -> None:
    """The upload started at (400, 10) and took long enough for the rover to pass (400, 20)
    (the route's first waypoint, made when it was at (400, 10)): it goes on to (400, 100)."""
    route = [EnuPoint(400.0, 20.0), EnuPoint(400.0, 100.0), EnuPoint(443.0, 187.0)]
    link = MovingLink("AUTO", at=EnuPoint(400.0, 10.0), arrive=EnuPoint(400.0, 60.0))
    await ArduRover().upload_mission(link, route, 4.0)
    assert [c[0] for c in link.calls] == ["upload", "current", "long"]  # re-pointed first
    assert link.calls[1][1] == ardupilot.FIRST_WAYPOINT_SEQ + 1


async def test_a_held_rover_is_pointed_ahead_for_its_restart() -> None:
    """Held mid-route, a rover would resume at its old current index in the new mission: the
    driver points it at the new route's first waypoint ahead (no speed command in HOLD)."""
    route = [EnuPoint(400.0, 100.0), EnuPoint(443.0, 187.0)]
    link = MovingLink("HOLD", at=EnuPoint(400.0, 80.0), arrive=EnuPoint(400.0, 80.0))
    await ArduRover().upload_mission(link, route, 4.0)
    assert [c[0] for c in link.calls] == ["upload", "current"]
    assert link.calls[1][1] == ardupilot.FIRST_WAYPOINT_SEQ


async def test_a_disarmed_rover_starts_its_mission_from_the_beginning() -> None:
    link = RecordingLink(snapshot(VehicleKind.ROVER, "HOLD", armed=False))
    await ArduRover().upload_mission(link, [EnuPoint(0.0, 10.0)], 2.0)
    assert [c[0] for c in link.calls] == ["upload"]
