"""Every escorting copter gets every tick's setpoint, in the tick that made it (fast path)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from gcs.station.actions import Follow
from gcs.station.mission import Mission
from gcs.station.scenario_run import build_fast_station, start_escort
from gcs.station.state import EventKind
from gcs.vehicles.base import Setpoint

from .conftest import scenario_with

N_UAVS = 20


async def test_with_twenty_copters_each_gets_one_setpoint_per_tick_within_the_tick(
    tmp_path: Path,
) -> None:
    s = scenario_with("static", {
        "uav_count = 4": f"uav_count = {N_UAVS}", "escort_altitude_m = 30.0":
        "escort_altitude_m = 10.0", "altitude_layer_m = 5.0": "altitude_layer_m = 3.0",
        "duration_s = 150.0": "duration_s = 70.0"})
    run = build_fast_station(s, tmp_path / "m.sqlite")
    made: dict[int, tuple[str, float]] = {}  # id(setpoint) -> (UAV, world time of its tick)
    sent: dict[str, list[tuple[float, float]]] = defaultdict(list)  # (made at, sent at)
    for vid, vehicle in run.vehicles.items():
        follow = vehicle.follow

        async def counted(sp: Setpoint, _vid: str = vid, _follow=follow) -> None:  # type: ignore[no-untyped-def]
            owner, at = made[id(sp)]
            assert owner == _vid
            sent[_vid].append((at, round(run.world.time_s, 6)))
            await _follow(sp)

        vehicle.follow = counted  # type: ignore[method-assign]
    tick_times: list[float] = []

    def record(m: Mission, now_s: float) -> None:  # after the tick, before its commands go
        tick_times.append(round(run.world.time_s, 6))
        for cmd in m._out.commands:
            if isinstance(cmd, Follow):
                made[id(cmd.setpoint)] = (cmd.vehicle_id, tick_times[-1])

    run.station.hooks.append(record)
    await start_escort(run.station)
    await run.station.run()
    (formed,) = [e.time_s for e in run.station.events(EventKind.TEAM_FORMED)]
    joined = {e.data["uav_id"]: e.time_s for e in run.station.events(EventKind.ROLE_CHANGED)
              if e.data["new"] == "escorting"}
    assert len(joined) == N_UAVS and max(joined.values()) <= formed
    end = tick_times[-1] - 1.0
    for vid in (f"uav-{i}" for i in range(1, N_UAVS + 1)):
        # from the tick after the team formed (the last ones' take-offs may still climb then)
        window = [t for t in tick_times if formed + 0.05 < t <= end]
        assert len(window) > 200
        got = [(at, when) for at, when in sent[vid] if window[0] <= at <= window[-1]]
        assert [at for at, _ in got] == window, (vid, len(got), len(window))  # once per tick
        late = [(at, when) for at, when in got if when != at]
        assert not late, (vid, late[:3])  # sent in the tick that made it
