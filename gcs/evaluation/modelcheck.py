"""How well the chapter's decision model predicts the station (issue 13).

:func:`compare_row` flies one scenario on the fast path (the real station code on the simulated
clock, :mod:`gcs.evaluation.fastrun`) with the chapter's policy, reads each UAV's fuel when the
team first formed (the scenario clock's zero, when the convoy sets off), and plays the model
from that start: per-UAV fuel and the (threat, UAV) sequence against the station's.  It then
solves the model exactly from the same start and replays the optimum's assignment on the fast
path (each threat to the UAV the optimum sent there, when the station offers that UAV as a
candidate; otherwise the station's own choice, counted), so the chapter's fuel can be compared
with the model optimum's *as flown by the station*.

The model is played three ways from the same start (:data:`VARIANTS`):

* ``chapter``: the chapter's fuel, ``Q(Vg)`` escorting and ``Q(Va)`` whenever away;
* ``closed``: the station's fuel in closed form: an escort at ``Q(cruise)`` (the speed of the
  protection references it flies), a hover at the station's charging floor ``Q(v_mp)``
  (:meth:`gcs.station.config.MissionConfig.fuel_rates_kg_s` at zero speed);
* ``flown``: the hover as in ``closed``, an escort at the fuel rate the station's escorts
  actually burned in this run (their fuel over their time escorting, after the team formed),
  and the end delayed by the convoy's measured late arrival.  Its optimum is the one replayed.

The (threat, UAV) sequences are also compared *up to a relabelling of the UAVs*: escorts in
the model sit together on the convoy and are interchangeable, so which of them a decision names
is a tie the model breaks by fuel and the station by where each escort is on its weave.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gcs.evaluation.exact import solve
from gcs.evaluation.fastrun import RunOutcome, fly, outcome_of, prepare
from gcs.evaluation.model import ModelScenario, ModelState, play
from gcs.evaluation.scenarios import random_scenario
from gcs.planner.dispatch import DispatchDecision
from gcs.scenario import Scenario
from gcs.station.config import config_from_scenario
from gcs.station.state import UavRole

VARIANTS = ("chapter", "closed", "flown")


@dataclass
class Flown:
    """What the station flew after the team formed, read from its fuel integration."""

    formed_fuel_kg: dict[str, float] = field(default_factory=dict)
    formed_s: float | None = None
    arrived_s: float | None = None  # the convoy's arrival, on the mission clock
    escort_fuel_kg: float = 0.0
    escort_time_s: float = 0.0
    first_times_s: dict[str, float] = field(default_factory=dict)  # T_i of the first decision
    first_uav: str = ""  # the UAV the first decision sent

    @property
    def escort_rate_kg_s(self) -> float:
        return self.escort_fuel_kg / self.escort_time_s


def fast_run(scenario: Scenario, by_threat: dict[int, str] | None = None
             ) -> tuple[RunOutcome, Flown, int]:
    """(outcome, what was flown after the team formed, decisions where ``by_threat``'s UAV was
    not a candidate).  ``by_threat`` maps a threat index to the UAV to send there."""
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
    flown = Flown()
    tick, integrate = mission.tick, mission._integrate_fuel

    def observed_tick(now_s: float) -> None:  # the fuel when the team first forms; the arrival
        tick(now_s)
        if flown.formed_s is None and mission.formed_time_s is not None:
            flown.formed_s = mission.formed_time_s
            flown.formed_fuel_kg.update({u.uav_id: u.fuel_used_kg for u in mission.uavs.values()})
        if flown.arrived_s is None and mission.convoy.arrived:
            flown.arrived_s = mission.time_s
        if not flown.first_uav and mission.decisions:
            first = mission.decisions[0]
            flown.first_uav = first.chosen_uav_id or "-"
            flown.first_times_s.update({c.uav_id: c.time_to_clear_s for c in first.costs})

    def observed_integration() -> None:  # each escort's fuel and time, once the team formed
        samples = [(s[0], s[0].fuel_used_kg, s[3]) for s in mission._fuel_samples
                   if s[0].role == UavRole.ESCORTING]
        integrate()
        if flown.formed_s is not None:
            for uav, before, _dt in {id(s[0]): s for s in samples}.values():
                flown.escort_fuel_kg += uav.fuel_used_kg - before
            flown.escort_time_s += sum(s[2] for s in samples)

    mission.tick = observed_tick  # type: ignore[method-assign]
    mission._integrate_fuel = observed_integration  # type: ignore[method-assign]
    asyncio.run(fly(run))
    out = outcome_of(mission, scenario, run.player.start_s)
    run.station.store.close()
    return out, flown, misses[0]


def model_scenario(sc: Scenario, flown: Flown, variant: str) -> ModelScenario:
    """The model of ``sc`` from the station's formation, with the fuel of ``variant``."""
    ids = list(flown.formed_fuel_kg)
    start = [flown.formed_fuel_kg[i] for i in ids]
    if variant == "chapter":
        return ModelScenario.from_scenario(sc, start_fuel_kg=start)
    if variant not in VARIANTS:
        raise ValueError(f"unknown model variant {variant!r}; use one of {', '.join(VARIANTS)}.")
    cfg = config_from_scenario(sc)
    cruise, hover = cfg.fuel_rates_kg_s(np.array([cfg.cruise_speed_m_s, 0.0]),
                                        np.array([cfg.escort_altitude_m] * 2)).tolist()
    if variant == "closed":
        return ModelScenario.from_scenario(sc, start_fuel_kg=start, escort_rate_kg_s=cruise,
                                           hover_rate_kg_s=hover)
    assert flown.formed_s is not None and flown.arrived_s is not None
    lag = (flown.arrived_s - flown.formed_s) - _arrival_s(sc)
    return ModelScenario.from_scenario(sc, start_fuel_kg=start, hover_rate_kg_s=hover,
                                       escort_rate_kg_s=flown.escort_rate_kg_s,
                                       end_lag_s=max(0.0, lag))


def _arrival_s(sc: Scenario) -> float:
    return ModelScenario.from_scenario(sc).arrival_s


def relabelled_difference(fast: Sequence[tuple[str, str]], model: Sequence[tuple[str, str]]
                          ) -> int | None:
    """The first decision where the sequences differ under the best consistent relabelling of
    the UAVs (a bijection fixed by each UAV's first appearance); ``None``: they agree."""
    ab: dict[str, str] = {}
    ba: dict[str, str] = {}
    for i, ((tf, uf), (tm, um)) in enumerate(zip(fast, model, strict=False)):
        if tf != tm or ab.setdefault(uf, um) != um or ba.setdefault(um, uf) != uf:
            return i
    return None if len(fast) == len(model) else min(len(fast), len(model))


def compare_row(task: tuple[int, int]) -> dict[str, Any]:
    seed, uavs = task
    t0 = time.perf_counter()
    sc = random_scenario(seed, uavs)
    fast, flown, _ = fast_run(sc)
    ids = list(flown.formed_fuel_kg)
    fast_seq = list(zip(fast.assigned_threats, fast.assignments, strict=True))
    row: dict[str, Any] = {
        "seed": seed, "uavs": uavs, "uav_ids": ids,
        "formed_fuel_kg": [flown.formed_fuel_kg[i] for i in ids],
        "fast": {"max_fuel_kg": fast.max_fuel_kg, "uninspected": fast.uninspected,
                 "fuel_used_kg": [fast.fuel_used_kg[i] for i in ids], "sequence": fast_seq,
                 "end_time_s": fast.end_time_s, "replans": fast.replans,
                 "escort_rate_kg_s": flown.escort_rate_kg_s,
                 "convoy_arrival_after_formed_s": (flown.arrived_s or math.nan)
                 - (flown.formed_s or 0.0)},
    }
    for variant in VARIANTS:
        ms = model_scenario(sc, flown, variant)
        model = play(ms, "chapter")
        model_seq = [(f"T{k + 1}", ids[u]) for k, u in zip(model.assigned_threats,
                                                           model.assignments, strict=True)]
        first = next((i for i, (a, b) in enumerate(zip(fast_seq, model_seq, strict=False))
                      if a != b),
                     None if len(fast_seq) == len(model_seq) else min(len(fast_seq),
                                                                      len(model_seq)))
        row[variant] = {
            "max_fuel_kg": model.max_fuel_kg, "uninspected": model.uninspected,
            "fuel_used_kg": list(model.fuel_used_kg), "sequence": model_seq,
            "end_time_s": model.end_time_s, "first_difference": first,
            "first_difference_relabelled": relabelled_difference(fast_seq, model_seq),
            "q_escort_kg_s": ms.q_escort_kg_s, "q_hover_kg_s": ms.q_hover_kg_s,
            "end_lag_s": ms.end_lag_s,
        }
    row["model"] = row["flown"]  # the model the optimum is solved on
    opt = solve(model_scenario(sc, flown, "flown"))
    by_threat = {k: ids[u] for k, u in zip(opt.outcome.assigned_threats, opt.outcome.assignments,
                                           strict=True)}
    replay, _, misses = fast_run(sc, by_threat)
    row["first_difference"] = row["flown"]["first_difference"]
    row["model_optimum"] = {"max_fuel_kg": opt.outcome.max_fuel_kg,
                            "uninspected": opt.outcome.uninspected}
    row["optimum_on_fast"] = {"max_fuel_kg": replay.max_fuel_kg,
                              "uninspected": replay.uninspected,
                              "not_candidate": misses, "decisions": len(replay.assignments)}
    row["wall_s"] = time.perf_counter() - t0
    return row


def cause_ladder(task: tuple[int, int]) -> dict[str, Any]:
    """One fast run and the model from its formation with the station's quantities added one
    at a time (each step keeps the ones before): how much each cause weighs in the max fuel.
    Also the first decision's ``T_i`` per UAV on both sides (the start state's difference)."""
    seed, uavs = task
    sc = random_scenario(seed, uavs)
    fast, flown, _ = fast_run(sc)
    ids = list(flown.formed_fuel_kg)
    base = model_scenario(sc, flown, "chapter")
    cfg = config_from_scenario(sc)
    cruise, hover = cfg.fuel_rates_kg_s(np.array([cfg.cruise_speed_m_s, 0.0]),
                                        np.array([cfg.escort_altitude_m] * 2)).tolist()
    lag = model_scenario(sc, flown, "flown").end_lag_s
    steps: list[tuple[str, dict[str, Any]]] = [
        ("chapter: Q(Vg) escorting, Q(Va) away", {}),
        ("+ hover at the station's floor Q(v_mp)", {"hover_rate_kg_s": hover}),
        ("+ escort at Q(cruise)", {"hover_rate_kg_s": hover, "escort_rate_kg_s": cruise}),
        ("+ escort at the flown rate", {"hover_rate_kg_s": hover,
                                        "escort_rate_kg_s": flown.escort_rate_kg_s}),
        ("+ the convoy's late arrival", {"hover_rate_kg_s": hover, "end_lag_s": lag,
                                         "escort_rate_kg_s": flown.escort_rate_kg_s}),
    ]
    ladder = []
    for name, kw in steps:
        ms = ModelScenario.from_scenario(sc, start_fuel_kg=base.start_fuel_kg, **kw)
        out = play(ms, "chapter")
        ladder.append({"step": name, "ratio": out.max_fuel_kg / fast.max_fuel_kg})
    st = ModelState(base)
    dec = st.advance()
    return {
        "seed": seed, "uavs": uavs, "ladder": ladder,
        "formed_fuel_kg": [flown.formed_fuel_kg[i] for i in ids],
        "model_first_t_s": [] if dec is None else [float(x) for x in dec.round_trip_times_s],
        "fast_first_t_s": [flown.first_times_s.get(i, math.nan) for i in ids],
        "fast_first_uav": flown.first_uav,
        "model_first_uav": "" if dec is None or dec.chosen_uav is None else ids[dec.chosen_uav],
    }
