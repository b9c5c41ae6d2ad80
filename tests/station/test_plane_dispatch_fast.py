"""Issue 10's dispatch timing on the fast path: the planner's T_i for planes (with their turns,
gcs.planner.plane_times) against the time the in-process planes (the built-in simulator's
physics, the same station code as flown runs) really take, and the dashboard's ETA against
the flown time to the threat."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from gcs.api.mission_facts import StationFacts, uav_task
from gcs.station.mission import Mission
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import UavRole

from .conftest import shipped


@dataclass
class OutboundEta:
    """The dashboard's ETA of each dispatched plane at its first tick, and the flown time
    until its inspection started."""

    facts: StationFacts | None = None
    open: dict[str, tuple[float, float]] = field(default_factory=dict)
    done: list[tuple[float, float]] = field(default_factory=list)  # (eta, flown)

    def __call__(self, m: Mission, now_s: float) -> None:
        if self.facts is None:
            self.facts = StationFacts.of_mission(m)
        snap = m.snapshot()
        for u in snap.uavs:
            if u.role == UavRole.DISPATCHED and u.uav_id not in self.open:
                _task, _target, eta = uav_task(u, snap, self.facts)
                assert eta is not None
                self.open[u.uav_id] = (m.time_s, eta)
            elif u.role == UavRole.INSPECTING and u.uav_id in self.open:
                t0, eta = self.open.pop(u.uav_id)
                self.done.append((eta, m.time_s - t0))


async def test_fast_figure12_plane_flies_its_predicted_t_i_within_10_percent(
        tmp_path: Path) -> None:
    from bench.bench_plane import PlaneSampler

    run = build_fast_station(shipped("figure12-plane"), tmp_path / "m.sqlite")
    sampler, eta = PlaneSampler(), OutboundEta()
    run.station.hooks += [sampler, eta]
    await start_escort(run.station)
    await run.station.run()
    sampler.finish()
    timed = [(p, f) for _t, _t0, p, f in sampler.dispatches if f is not None]
    assert len(timed) >= 2  # T1 (cleared) and T2 (persistent)
    for predicted, flown in timed:
        assert 0.9 <= flown / predicted <= 1.1, (predicted, flown)
    assert len(eta.done) >= 2
    for shown, flown in eta.done:
        assert abs(flown - shown) <= max(0.1 * flown, 1.0), (shown, flown)
    run.station.store.close()
