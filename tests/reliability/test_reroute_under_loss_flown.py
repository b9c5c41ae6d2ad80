"""F8, flown: the re-routed convoy keeps out of the keep-out circle under a lossy rover link.

The shipped ``figure12`` through MAVSDK against the built-in simulator at a 10x speed-up, with
20 % packet loss both ways on the rover's link only (the UAVs' links are clean, so the launch and
the protection do not vary; this test is about the route).  Under loss the re-route's mission
upload takes seconds of mission time and can fail (a lost final MISSION_ACK costs MAVSDK's whole
retry budget, ~2.5 s of wall time = 25 s of mission time) and be retried, while the rover drives
its old road north into the circle.  Before F8 was fixed the rover once backed up ~120 m and
crossed the circle (clearance -21 m).  Now: the convoy keeps out of the circle, never backs up,
and the run completes with every threat handled (the run gets 600 s instead of 400 s: each
failed upload costs mission time, and this test asks for safety, not for speed).
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

import pytest

from gcs.commands.run import check_flyable
from gcs.station.flown import run_flown
from gcs.station.mission import Mission
from tests.reliability.test_link_faults_flown import TelemetryTimes
from tests.station.conftest import scenario_with

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]

ROVER_SYSID = 3  # uav-1, uav-2, then rover-1
KEEP_OUT = (400.0, 200.0, 40.0)  # T2 and its keep-out radius


class Track:
    """A tick hook: feeds the loss line once, records the convoy's position every tick."""

    def __init__(self, console: list[str]) -> None:
        self.console = console
        self.points: list[tuple[float, float, float]] = []

    def __call__(self, m: Mission, now_s: float) -> None:
        if not self.points:
            self.console.append(f"loss:{ROVER_SYSID}:20:20")
        p = m.convoy.position
        self.points.append((m.time_s, p.x_m, p.y_m))


async def test_twenty_percent_loss_on_the_rover_link_the_rerouted_convoy_keeps_out(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
) -> None:
    times = TelemetryTimes(monkeypatch)
    s = scenario_with("figure12", {"duration_s = 400.0": "duration_s = 600.0"})
    console: list[str] = []
    track = Track(console)
    summary = await run_flown(s, tmp_path, tmp_path / "m.sqlite", check_flyable(s),
                              speedup=10.0, console=console, extra_hooks=(track,))
    events: list[dict[str, Any]] = [
        json.loads(line) for line in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert summary["phase"] == "complete"
    assert summary["threats_cleared"] == 1 and summary["threats_persistent"] == 1
    assert summary["threats_open"] == 0 and summary["replans"] >= 1
    assert summary["min_keep_out_clearance_m"] >= 0.0
    # never backed up: north along x = 400 and round the circle, y grows to the corner (400, 400)
    north = [y for _t, x, y in track.points if x > 390.0 and y < 399.0]
    assert north and all(b >= a - 1.0 for a, b in itertools.pairwise(north))
    # held for the route at most once, and then went on
    stages = [e["data"]["stage"] for e in events
              if e["kind"] == "replan" and e["data"].get("stage")]
    assert stages in ([], ["holding", "confirmed"])
    assert times.missing_share("rover-1") >= 0.10  # the loss was applied to the rover's link
