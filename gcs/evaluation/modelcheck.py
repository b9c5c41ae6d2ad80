"""How well the chapter's decision model predicts the station (issue 13).

:func:`compare_row` flies one scenario on the fast path (the real station code on the simulated
clock, :mod:`gcs.evaluation.fastrun`) with the chapter's policy, reads each UAV's fuel when the
team first formed (the scenario clock's zero, when the convoy sets off), and plays the model
from that start: per-UAV fuel and the (threat, UAV) sequence against the station's.  It then
solves the model exactly from the same start and replays the optimum's assignment on the fast
path (each threat to the UAV the optimum sent there, when the station offers that UAV as a
candidate; otherwise the station's own choice, counted), so the chapter's fuel can be compared
with the model optimum's *as flown by the station*.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from gcs.evaluation.exact import solve
from gcs.evaluation.fastrun import RunOutcome, fly, outcome_of, prepare
from gcs.evaluation.model import ModelScenario, play
from gcs.evaluation.scenarios import random_scenario
from gcs.planner.dispatch import DispatchDecision
from gcs.scenario import Scenario


def fast_run(scenario: Scenario, by_threat: dict[int, str] | None = None
             ) -> tuple[RunOutcome, dict[str, float], int]:
    """(outcome, fuel per UAV when the team formed, decisions where ``by_threat``'s UAV was not a
    candidate).  ``by_threat`` maps a threat index to the UAV to send there."""
    xy = np.array([t.position for t in scenario.threats], dtype=float).reshape(-1, 2)
    misses = [0]

    def chooser(ids: Sequence[str], dec: DispatchDecision) -> int:
        assert dec.threat is not None and by_threat is not None
        k = int(np.argmin(np.hypot(xy[:, 0] - dec.threat.x_m, xy[:, 1] - dec.threat.y_m)))
        want = by_threat.get(k, "")
        members = list(ids)
        if want in members and math.isfinite(dec.p_costs_kg[members.index(want)]):
            return members.index(want)
        misses[0] += 1
        assert dec.chosen_uav is not None
        return dec.chosen_uav

    run = prepare(scenario, chooser if by_threat is not None else None)
    mission = run.station.mission
    formed: dict[str, float] = {}
    tick = mission.tick

    def observed_tick(now_s: float) -> None:  # reads the fuel once, when the team first forms
        tick(now_s)
        if not formed and mission.formed_time_s is not None:
            formed.update({u.uav_id: u.fuel_used_kg for u in mission.uavs.values()})

    mission.tick = observed_tick  # type: ignore[method-assign]
    asyncio.run(fly(run))
    out = outcome_of(mission, scenario, run.player.start_s)
    run.station.store.close()
    return out, formed, misses[0]


def compare_row(task: tuple[int, int]) -> dict[str, Any]:
    seed, uavs = task
    t0 = time.perf_counter()
    sc = random_scenario(seed, uavs)
    fast, formed, _ = fast_run(sc)
    ids = list(formed)
    ms = ModelScenario.from_scenario(sc, start_fuel_kg=[formed[i] for i in ids])
    model = play(ms, "chapter")
    opt = solve(ms)
    by_threat = {k: ids[u] for k, u in zip(opt.outcome.assigned_threats, opt.outcome.assignments,
                                           strict=True)}
    replay, _, misses = fast_run(sc, by_threat)
    fast_seq = list(zip(fast.assigned_threats, fast.assignments, strict=True))
    model_seq = [(f"T{k + 1}", ids[u]) for k, u in zip(model.assigned_threats,
                                                       model.assignments, strict=True)]
    first = next((i for i, (a, b) in enumerate(zip(fast_seq, model_seq, strict=False))
                  if a != b),
                 None if len(fast_seq) == len(model_seq) else min(len(fast_seq), len(model_seq)))
    return {
        "seed": seed, "uavs": uavs, "uav_ids": ids,
        "formed_fuel_kg": [formed[i] for i in ids],
        "fast": {"max_fuel_kg": fast.max_fuel_kg, "uninspected": fast.uninspected,
                 "fuel_used_kg": [fast.fuel_used_kg[i] for i in ids], "sequence": fast_seq,
                 "end_time_s": fast.end_time_s, "replans": fast.replans},
        "model": {"max_fuel_kg": model.max_fuel_kg, "uninspected": model.uninspected,
                  "fuel_used_kg": list(model.fuel_used_kg), "sequence": model_seq,
                  "end_time_s": model.end_time_s},
        "first_difference": first,
        "model_optimum": {"max_fuel_kg": opt.outcome.max_fuel_kg,
                          "uninspected": opt.outcome.uninspected},
        "optimum_on_fast": {"max_fuel_kg": replay.max_fuel_kg, "uninspected": replay.uninspected,
                            "not_candidate": misses, "decisions": len(replay.assignments)},
        "wall_s": time.perf_counter() - t0,
    }
