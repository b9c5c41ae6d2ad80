"""One scenario on the station's fast path, reduced to what the policy evaluation compares.

:func:`run_fast` builds the station exactly as ``gcs run --backend fast`` does
(:func:`gcs.station.scenario_run.build_fast_station`: the same ``Mission`` rules, the same
in-process vehicles and simulated clock), with an in-memory store, optionally a scripted
chooser installed in the dispatcher, and returns a :class:`RunOutcome`.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from gcs.planner.dispatch import DispatchDecision
from gcs.scenario import Scenario
from gcs.station.mission import Mission
from gcs.station.scenario_run import FastRun, build_fast_station, start_escort
from gcs.station.state import EventKind, ThreatState

log = logging.getLogger(__name__)

INSPECTED = (ThreatState.CLEARED, ThreatState.PERSISTENT, ThreatState.AVOIDED_BY_REPLAN)
Chooser = Callable[[Sequence[str], DispatchDecision], int]


@dataclass(frozen=True)
class RunOutcome:
    fuel_used_kg: dict[str, float]
    max_fuel_kg: float
    uninspected: int  # scenario threats not inspected by the end (late, never seen, open)
    assignments: tuple[str, ...]  # the UAV sent at each decision, in order
    assigned_threats: tuple[str, ...]  # the threat of each decision
    end_time_s: float  # mission time since start-escort
    replans: int
    complete: bool

    @property
    def key(self) -> tuple[int, float]:
        """Lexicographic objective: fewer uninspected threats first, then less max fuel."""
        return (self.uninspected, self.max_fuel_kg)


def outcome_of(m: Mission, scenario: Scenario, start_s: float | None) -> RunOutcome:
    fuel = {u.uav_id: u.fuel_used_kg for u in m.uavs.values()}
    inspected = sum(t.state in INSPECTED for t in m.threats.values())
    return RunOutcome(
        fuel_used_kg=fuel, max_fuel_kg=max(fuel.values()),
        uninspected=len(scenario.threats) - inspected,
        assignments=tuple(d.chosen_uav_id or "" for d in m.decisions),
        assigned_threats=tuple(d.threat_id for d in m.decisions),
        end_time_s=m.time_s - (start_s or 0.0), replans=m.replans,
        complete=m.phase.value == "complete",
    )


def prepare(scenario: Scenario, chooser: Chooser | None = None) -> FastRun:
    run = build_fast_station(scenario, ":memory:")
    run.station.mission.dispatcher.chooser = chooser
    return run


async def fly(run: FastRun) -> None:
    await start_escort(run.station)
    await run.station.run()


def run_fast(scenario: Scenario, chooser: Chooser | None = None) -> RunOutcome:
    """Fly the scenario on the fast path (its ``dispatch.dispatch_policy`` unless ``chooser``)."""
    run = prepare(scenario, chooser)
    asyncio.run(fly(run))
    out = outcome_of(run.station.mission, scenario, run.player.start_s)
    run.station.store.close()
    return out


def decision_events(events: Sequence[dict[str, object]]) -> list[tuple[str, str]]:
    """(threat id, UAV id) of each DECISION event of a report's ``events.jsonl``."""
    return [(str(e["data"]["threat_id"]), str(e["data"]["uav_id"]))  # type: ignore[index]
            for e in events if e.get("kind") == EventKind.DECISION.value]
