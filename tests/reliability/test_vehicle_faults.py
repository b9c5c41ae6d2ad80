"""Vehicles that fail: one whose process crashes mid-mission, one that answers every command
with DENIED.  The station must report each (an event naming the vehicle) and carry on with
the rest of the team: the team forms without it, every threat is handled, the convoy arrives.

Flown through MAVSDK against the built-in simulator (``crash:K``; ``deny:K`` when the simulator
has the switch), and on the fast path (in-process vehicles with ``deny_commands``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from gcs.commands.run import check_flyable
from gcs.station.flown import run_flown
from gcs.station.mission import Mission
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind, MissionPhase, ThreatState, UavRole
from sitl.faults import parse_fault
from tests.station.conftest import scenario_with

THREE = {"uav_count = 2": "uav_count = 3"}  # figure12 with one UAV above the minimum (N = 2)


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def _carried_on(summary: dict[str, Any]) -> None:
    assert summary["phase"] == "complete"
    assert summary["threats_cleared"] == 1 and summary["threats_open"] == 0
    assert summary["threats_persistent"] + summary["threats_not_inspected_in_time"] == 1


class CrashEscort:
    """A tick hook: crashes uav-3 in the simulator 60 s into the mission."""

    def __init__(self, console: list[str]) -> None:
        self.console = console
        self.at_s: float | None = None

    def __call__(self, m: Mission, now_s: float) -> None:
        if self.at_s is None and m.phase == MissionPhase.ESCORTING and m.start_time_s is not None \
                and m.time_s - m.start_time_s > 60.0:
            self.at_s = m.time_s
            self.console.append("crash:3")


@pytest.mark.e2e
@pytest.mark.timeout(150)
async def test_a_crashed_vehicle_is_reported_and_the_others_finish(tmp_path: Path) -> None:
    s = scenario_with("figure12", THREE)
    console: list[str] = []
    crash = CrashEscort(console)
    summary = await run_flown(s, tmp_path, tmp_path / "m.sqlite", check_flyable(s),
                              speedup=10.0, console=console, extra_hooks=(crash,))
    assert crash.at_s is not None
    ev = _events(tmp_path)
    (lost,) = [e for e in ev if e["kind"] == "link-lost"]
    assert lost["data"]["uav_id"] == "uav-3"
    assert lost["data"]["silent_s"] <= 3.0 + 1e-6  # within 3 s of its last message
    assert crash.at_s < lost["time_s"] <= crash.at_s + 3.0 + 0.5
    assert not [e for e in ev if e["kind"] == "link-restored"]  # a crashed vehicle stays gone
    later = [e["data"]["team"] for e in ev
             if e["kind"] == "protection-replanned" and e["time_s"] >= lost["time_s"]]
    assert later and all("uav-3" not in team for team in later)
    decided = {e["data"]["uav_id"] for e in ev
               if e["kind"] == "decision" and e["time_s"] > lost["time_s"]}
    assert "uav-3" not in decided
    _carried_on(summary)


async def test_a_vehicle_that_denies_every_command_is_reported_and_left_out(
    tmp_path: Path,
) -> None:
    """Fast path: uav-2 refuses everything from the start (its arm is DENIED)."""
    s = scenario_with("figure12", THREE)
    run = build_fast_station(s, tmp_path / "m.sqlite")
    run.vehicles["uav-2"].deny_commands = True
    await start_escort(run.station)
    await run.station.run()
    snap = run.station.snapshot()
    errors = [e for e in run.station.events(EventKind.VEHICLE_ERROR)
              if e.data.get("vehicle_id") == "uav-2"]
    assert errors and "DENIED" in errors[0].message
    assert snap.phase == MissionPhase.COMPLETE
    roles = {u.uav_id: u.role for u in snap.uavs}
    assert roles["uav-2"] not in (UavRole.ESCORTING, UavRole.DISPATCHED, UavRole.INSPECTING)
    # every threat resolved (with one UAV fewer, the persistent one may be avoided by a
    # re-plan before a UAV gets there)
    assert len(snap.threats) == 2 and not any(t.state.is_open for t in snap.threats)
    assert {t.state for t in snap.threats} & {ThreatState.CLEARED}
    decided = {d.chosen_uav_id for d in run.station.decisions(limit=1000)}
    assert decided and "uav-2" not in decided


def _simulator_has_deny() -> bool:
    try:
        parse_fault("deny:1")
    except ValueError:
        return False
    return True


@pytest.mark.e2e
@pytest.mark.timeout(150)
@pytest.mark.skipif(not _simulator_has_deny(), reason="the simulator has no deny switch yet")
async def test_a_flown_vehicle_that_denies_every_command_is_reported_and_left_out(
    tmp_path: Path,
) -> None:
    s = scenario_with("figure12", THREE)
    console = ["deny:2"]  # at the first tick: after connecting, before the launch
    summary = await run_flown(s, tmp_path, tmp_path / "m.sqlite", check_flyable(s),
                              speedup=10.0, console=console)
    ev = _events(tmp_path)
    errors = [e for e in ev if e["kind"] == "vehicle-error"
              and e["data"]["vehicle_id"] == "uav-2"]
    assert errors
    teams = [e["data"]["team"] for e in ev if e["kind"] == "team-formed"]
    assert teams and all("uav-2" not in team for team in teams)
    _carried_on(summary)
