"""The policy switch in a fast run: the same station code, each baseline's rule at every
decision (checked against the mission's own state when the decision was taken)."""

from __future__ import annotations

import asyncio
import logging
import math

import pytest

from gcs.evaluation.fastrun import fly, outcome_of, prepare
from gcs.evaluation.scenarios import random_scenario, with_policy
from gcs.station.mission import Mission

SCENARIO = random_scenario(5, 3, threats=6, route_length_m=800.0, legs=2)


def _run(policy: str) -> tuple[list[tuple[object, dict[str, tuple[float, float]]]], object]:
    logging.disable(logging.INFO)
    sc = with_policy(SCENARIO, policy)
    run = prepare(sc)
    seen: list[tuple[object, dict[str, tuple[float, float]]]] = []

    def hook(m: Mission, now_s: float) -> None:
        while len(seen) < len(m.decisions):  # taken in this tick, from this telemetry
            pos = {u.uav_id: (u.tel.position.x_m, u.tel.position.y_m)
                   for u in m.uavs.values() if u.tel}
            seen.append((m.decisions[len(seen)], pos))

    run.station.hooks.insert(0, hook)
    asyncio.run(fly(run))
    threats = {t.threat_id: t for t in run.station.mission.threats.values()}
    out = outcome_of(run.station.mission, sc, run.player.start_s)
    return [(d, p) for d, p in seen], (out, threats)


@pytest.mark.parametrize("policy", ["nearest", "round-robin", "least-fuel"])
def test_each_baseline_follows_its_rule(policy: str) -> None:
    seen, (_out, threats) = _run(policy)
    assert len(seen) >= 4
    last: str | None = None
    order = SCENARIO.uav_ids()
    for d, pos in seen:
        assert d.policy == policy
        cands = [c for c in d.costs if c.can_reach_in_time]
        ids = [c.uav_id for c in cands]
        assert d.chosen_uav_id in ids
        if policy == "least-fuel":
            assert d.chosen_uav_id == min(cands, key=lambda c: c.fuel_now).uav_id
        elif policy == "nearest":
            t = threats[d.threat_id].position
            dist = {i: math.hypot(pos[i][0] - t.x_m, pos[i][1] - t.y_m) for i in ids}
            assert d.chosen_uav_id == min(ids, key=lambda i: dist[i])
        else:
            start = -1 if last is None else order.index(last)
            expect = min(ids, key=lambda i: (order.index(i) - start - 1) % len(order))
            assert d.chosen_uav_id == expect
        last = d.chosen_uav_id


def test_chapter_is_the_default_and_differs_from_a_baseline() -> None:
    chapter, _ = _run("chapter")
    assert {d.policy for d, _ in chapter} <= {"P", "P1"}
    robin, _ = _run("round-robin")
    assert [d.chosen_uav_id for d, _ in chapter] != [d.chosen_uav_id for d, _ in robin]
