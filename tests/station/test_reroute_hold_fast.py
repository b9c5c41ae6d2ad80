"""Safety (F8), on the fast path: a re-route that is not yet on the rover stops the convoy before
its old route leaves the new one; it goes on, from where it stopped, once the rover has it.

The shipped ``figure12``: the persistent threat T2 at (400, 200) blocks the convoy's road north
along x = 400 and the route is re-planned around its 40 m keep-out circle.  The rover refuses
every mission upload for a while after the re-plan (a link too lossy for a whole mission), so
the rover still drives its old route, straight into the circle.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from pathlib import Path

from gcs.errors import CommandRejected
from gcs.geo import EnuPoint
from gcs.station.mission import Mission
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind

from .conftest import shipped

KEEP_OUT = (400.0, 200.0, 40.0)  # T2 and its keep-out radius in the shipped figure12


class RefuseUploadsAfterReplan:
    """Makes ``rover-1`` refuse mission uploads from the first re-plan on for ``refuse_s``
    mission seconds, and its first ``refuse_holds`` holds (a tick hook plus wrappers of the
    simulated rover's methods)."""

    def __init__(self, run, refuse_s: float, refuse_holds: int = 0) -> None:  # type: ignore[no-untyped-def]
        self.refuse_s = refuse_s
        self.refuse_holds = refuse_holds
        self.since_s: float | None = None
        self.now_s = 0.0
        self.refused = 0
        self.holds_refused = 0
        rover = run.vehicles["rover-1"]
        upload, hold = rover.upload_mission, rover.hold

        async def refusing_upload(waypoints: Sequence[EnuPoint], speed_m_s: float) -> None:
            if self.refusing:
                self.refused += 1
                raise CommandRejected("refused the mission upload (DENIED)", vehicle="rover-1")
            await upload(waypoints, speed_m_s)

        async def refusing_hold() -> None:
            if self.since_s is not None and self.holds_refused < self.refuse_holds:
                self.holds_refused += 1
                raise CommandRejected("refused the hold (DENIED)", vehicle="rover-1")
            await hold()

        rover.upload_mission = refusing_upload
        rover.hold = refusing_hold

    @property
    def refusing(self) -> bool:
        return self.since_s is not None and self.now_s < self.since_s + self.refuse_s

    def __call__(self, m: Mission, now_s: float) -> None:
        self.now_s = now_s
        if self.since_s is None and m.replans >= 1:
            self.since_s = now_s


def _clearance_m(x_m: float, y_m: float) -> float:
    return math.hypot(x_m - KEEP_OUT[0], y_m - KEEP_OUT[1]) - KEEP_OUT[2]


def _stages(run) -> list[tuple[float, str]]:  # type: ignore[no-untyped-def]
    replans = run.station.events(EventKind.REPLAN, limit=1000)
    return [(e.time_s, e.data["stage"]) for e in replans if e.data.get("stage")]


async def _fly(tmp_path: Path, refuse_s: float, refuse_holds: int = 0):  # type: ignore[no-untyped-def]
    run = build_fast_station(shipped("figure12"), tmp_path / "m.sqlite")
    fault = RefuseUploadsAfterReplan(run, refuse_s, refuse_holds)
    run.station.hooks.insert(0, fault)
    await start_escort(run.station)
    await run.station.run()
    return run, fault


def _kept_out_stood_still_never_backed_up(run, held_s: float, confirmed_s: float) -> None:  # type: ignore[no-untyped-def]
    track = run.recorder.convoy  # (time_s, x_m, y_m)
    assert min(_clearance_m(c[1], c[2]) for c in track) >= 0.0
    # it stood still while held (after a few metres of braking), and never backed up: north
    # along x = 400 and round the circle, y grows until the corner at (400, 400)
    held = [c for c in track if held_s + 5.0 <= c[0] <= confirmed_s]
    assert held and max(math.dist(held[0][1:3], c[1:3]) for c in held) < 0.5
    north = [c[2] for c in track if c[1] > 390.0 and c[2] < 399.0]
    assert all(b >= a - 0.5 for a, b in itertools.pairwise(north))
    snap = run.station.snapshot()
    assert snap.phase.value == "complete" and not snap.convoy.holding


async def test_a_reroute_refused_by_the_rover_holds_the_convoy_out_of_the_keep_out(
    tmp_path: Path,
) -> None:
    """Refused for 35 s (retried with a back-off of 1, 2, 4, 8 s): driving on along its old road
    for that long would take the convoy into the circle (it did, before F8 was fixed).  It
    stops short of where it could no longer join the detour safely, and goes on when the rover
    takes the route."""
    run, fault = await _fly(tmp_path, refuse_s=35.0)
    assert fault.since_s is not None and fault.refused >= 5  # refused, and retried
    errors = [e for e in run.station.events(EventKind.VEHICLE_ERROR, limit=1000)
              if e.data.get("command") == "UploadMission"]
    assert len(errors) == fault.refused and all(e.data["retry"] for e in errors)
    stages = _stages(run)
    assert [s for _, s in stages] == ["holding", "confirmed"]
    held_s, confirmed_s = stages[0][0], stages[1][0]
    assert fault.since_s < held_s < fault.since_s + fault.refuse_s  # it drove on a while first
    assert confirmed_s >= fault.since_s + fault.refuse_s  # only once the rover took the route
    _kept_out_stood_still_never_backed_up(run, held_s, confirmed_s)


async def test_a_refused_safety_hold_is_retried(tmp_path: Path) -> None:
    run, fault = await _fly(tmp_path, refuse_s=20.0, refuse_holds=2)
    assert fault.holds_refused == 2
    holds = [e for e in run.station.events(EventKind.VEHICLE_ERROR, limit=1000)
             if e.data.get("command") == "Hold"]
    assert [e.data["retry"] for e in holds] == [True, True]
    stages = _stages(run)
    assert [s for _, s in stages] == ["holding", "confirmed"]
    _kept_out_stood_still_never_backed_up(run, stages[0][0] + 1.0, stages[1][0])


async def test_without_a_fault_the_reroute_goes_up_while_the_convoy_drives(
    tmp_path: Path,
) -> None:
    """The fast path's upload is confirmed at once: the convoy never stops for it."""
    run, fault = await _fly(tmp_path, refuse_s=0.0)
    assert fault.since_s is not None and fault.refused == 0
    assert _stages(run) == []
    assert min(_clearance_m(c[1], c[2]) for c in run.recorder.convoy) >= 0.0
    assert run.station.snapshot().phase.value == "complete"


async def test_a_held_convoy_keeps_retrying_its_route_past_the_driving_budget(
    tmp_path: Path,
) -> None:
    """Refused for 90 s: far more failures in a row than a driving convoy's budget (5).  Held
    where it is safe, the station keeps trying (every 8 s at most) instead of leaving the convoy
    parked for good, and it goes on once the rover takes the route."""
    from gcs.station.reroute import MAX_UPLOAD_RETRIES, UPLOAD_BACKOFF_S

    run, fault = await _fly(tmp_path, refuse_s=90.0)
    errors = [e for e in run.station.events(EventKind.VEHICLE_ERROR, limit=1000)
              if e.data.get("command") == "UploadMission"]
    stages = _stages(run)
    assert [s for _, s in stages] == ["holding", "confirmed"]
    held_s, confirmed_s = stages[0][0], stages[1][0]
    while_held = [e for e in errors if e.time_s >= held_s]
    assert len(while_held) > MAX_UPLOAD_RETRIES + 1
    assert all(e.data["retry"] for e in while_held)
    assert all("the convoy holds" in e.message for e in while_held)
    gaps = [b.time_s - a.time_s for a, b in itertools.pairwise(while_held)]
    assert max(gaps) <= UPLOAD_BACKOFF_S[-1] + 0.25
    assert confirmed_s >= fault.since_s + fault.refuse_s
    _kept_out_stood_still_never_backed_up(run, held_s, confirmed_s)


async def test_a_station_restarted_while_it_holds_for_the_route_resumes_the_hold_and_goes_on(
    tmp_path: Path,
) -> None:
    """Stopped ("killed") while the convoy holds for a refused re-route, and restarted on its
    database while the rover still refuses for a while: the new station holds the convoy (it
    cannot know what the rover has), keeps putting the route on it, and the convoy goes on once
    the rover takes it, out of the keep-out circle (before: it stayed held for good)."""
    s = shipped("figure12")
    db = tmp_path / "m.sqlite"
    first = build_fast_station(s, db)
    fault = RefuseUploadsAfterReplan(first, refuse_s=60.0)
    first.station.hooks.insert(0, fault)
    held_at: list[float] = []

    def killed_while_held(m: Mission) -> bool:
        if m.uploads.holding and not held_at:
            held_at.append(m.time_s)
        return bool(held_at) and m.time_s >= held_at[0] + 8.0

    first.station.stop_when = killed_while_held
    await start_escort(first.station)
    await first.station.run()
    assert held_at and first.station.mission.convoy.holding
    first.world.step(2.0)  # no station for a while
    second = build_fast_station(s, db, world=first.world, vehicles=first.vehicles)
    second.station.hooks.insert(0, fault)
    await start_escort(second.station)  # a no-op: the mission already started
    await second.station.run()
    stages = [(e.time_s, e.data["stage"], e.data.get("resumed"))
              for e in second.station.events(EventKind.REPLAN, limit=1000)
              if e.data.get("stage")]
    resumed = [st for st in stages if st[2]]
    assert resumed and resumed[0][1] == "holding"
    assert stages[-1][1] == "confirmed"
    assert fault.since_s is not None and stages[-1][0] >= fault.since_s + fault.refuse_s
    track = [*first.recorder.convoy, *second.recorder.convoy]
    assert min(_clearance_m(c[1], c[2]) for c in track) >= 0.0
    snap = second.station.snapshot()
    assert snap.phase.value == "complete" and not snap.convoy.holding
    assert sorted(t.state.value for t in snap.threats) == ["avoided-by-replan", "cleared"]
