"""End to end (issue 6, fast vs flown agreement): one random scenario of the bench's kind flown
on the fast path and through MAVSDK + the built-in simulator meets the same scenario on both.

Each threat is reported on the scenario clock (since the team formed) on both backends, with
the convoy at the same place: before the clock started at the team's formation, a flown team
that formed 0.9-8.3 s later met each pop-up with the convoy 4-33 m further back.  What this
does *not* assert: the same assignment sequence.  The policy balances fuel, so its choices are
near ties (0.3-3% apart), and two flown runs of one seed differ from each other as often as
from the fast run (``python3 -m bench.bench_policy --agreement --agreement-repeats 2``)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gcs.commands.run import check_flyable
from gcs.evaluation.scenarios import random_scenario
from gcs.station.flown import run_flown
from gcs.station.mission import Mission
from gcs.station.scenario_run import build_fast_station, start_escort

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]

# the flown rover sets off ~1.2 s after the team formed (mission upload, arm, AUTO over
# MAVLink at 10x) where the fast one starts at once: 4.5-5 m at 4 m/s; 10 m is 2.5 s
CONVOY_SAME_PLACE_M = 10.0
REPORT_LATE_S = 0.3  # the flown ticks follow the vehicles' clocks: not on a 0.1 s grid


class Reports:
    """Where the convoy was when each threat was reported, on the scenario clock."""

    def __init__(self) -> None:
        self.at: dict[str, tuple[float, float, float]] = {}

    def __call__(self, m: Mission, now_s: float) -> None:
        for t in m.threats.values():
            if t.threat_id not in self.at and m.formed_time_s is not None:
                c = m.convoy.position
                self.at[t.threat_id] = (now_s - m.formed_time_s, c.x_m, c.y_m)


async def test_fast_and_flown_runs_meet_each_threat_with_the_convoy_in_the_same_place(
    tmp_path: Path,
) -> None:
    s = random_scenario(0, 3, threats=6, route_length_m=800.0, legs=2)
    fast = build_fast_station(s, tmp_path / "fast.sqlite")
    fast_reports = Reports()
    fast.station.hooks.append(fast_reports)
    await start_escort(fast.station)
    await fast.station.run()
    flown_reports = Reports()
    summary = await run_flown(s, tmp_path / "flown", tmp_path / "flown.sqlite", check_flyable(s),
                              speedup=10.0, extra_hooks=(flown_reports,))
    assert summary["phase"] == "complete"
    assert len(fast_reports.at) == len(flown_reports.at) == len(s.threats) == 6
    for i, threat in enumerate(s.threats):
        # T<i+1> is the (i+1)-th reported: the scenario lists its threats by appear_s
        key = f"T{i + 1}"
        t_fast, *xy_fast = fast_reports.at[key]
        t_flown, *xy_flown = flown_reports.at[key]
        assert -1e-6 <= t_fast - threat.appear_s <= 0.1 + 1e-6, key
        assert -1e-6 <= t_flown - threat.appear_s <= REPORT_LATE_S, key
        assert math.dist(xy_fast, xy_flown) <= CONVOY_SAME_PLACE_M, (key, xy_fast, xy_flown)
