"""The mission clock notices when the control loop falls behind the vehicles' clock, and a
vehicle whose clock runs slower than the others (while it talks) is not taken for a lost link."""

from __future__ import annotations

import pytest

from gcs.station import clock as clock_module
from gcs.station.clock import MAX_VEHICLE_LAG_S, LoopLag, VehicleClock

from .test_vehicle_clock import FakeWall, tel


@pytest.fixture
def wall(monkeypatch: pytest.MonkeyPatch) -> FakeWall:
    fake = FakeWall()
    monkeypatch.setattr(clock_module.time, "monotonic", fake)
    return fake


def test_late_ticks_are_counted_in_vehicle_time() -> None:
    lag = LoopLag(0.1)
    t = 0.0
    for step in [0.1] * 50 + [0.35] + [0.1] * 48 + [1.1]:  # two ticks late: by 0.25 and 1.0 s
        lag.tick(t)
        t += step
    lag.tick(t)
    assert lag.ticks == 100 and lag.late_ticks == 2
    assert lag.max_late_s == pytest.approx(1.0)
    assert lag.late_total_s == pytest.approx(1.25)
    assert lag.late_fraction == pytest.approx(0.02) and not lag.kept_up
    # a tick 0.19 s after the last (less than two periods) is on time
    lag2 = LoopLag(0.1)
    for i in range(10):
        lag2.tick(0.19 * i)
    assert lag2.late_ticks == 0 and lag2.kept_up


async def test_a_loop_that_sleeps_too_long_is_reported_late(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=10.0)
    vt = 100.0
    for i in range(30):
        # the vehicle's clock runs at 10x the wall clock; every 10th tick the loop stalls 0.1 s
        # of wall (1 s of vehicle time) before it gets to the next tick
        stall = 0.1 if i % 10 == 9 else 0.0
        wall.t += 0.01 + stall
        vt += 0.1 + 10.0 * stall
        clock.observe(tel("uav-1", vt))
        await clock.next_tick()
    assert clock.lag.ticks == 29
    assert clock.lag.late_ticks == 3
    assert clock.lag.max_late_s == pytest.approx(1.0, abs=0.02)
    assert clock.lag.summary()["kept_up"] is False


async def test_a_loop_that_keeps_up_is_reported_so(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=10.0)
    for i in range(30):
        wall.t += 0.01
        clock.observe(tel("uav-1", 100.0 + 0.1 * i))
        await clock.next_tick()
    assert clock.lag.late_ticks == 0 and clock.lag.summary()["kept_up"] is True


def test_a_slower_vehicle_clock_is_pulled_up_to_the_lag_bound(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=10.0)
    seen = []
    for i in range(100):  # uav-2's simulator holds only 8x of the 10x: it falls behind
        wall.t += 0.01
        clock.observe(tel("uav-1", 10.0 + 0.1 * i))
        seen.append(clock.observe(tel("uav-2", 10.0 + 0.08 * i)).time_s)
    now = clock.now_s()
    assert now == pytest.approx(19.9, abs=0.11)
    assert now - seen[-1] <= MAX_VEHICLE_LAG_S + 1e-9  # never further behind than the bound
    assert seen == sorted(seen)  # and its time still only goes forward
    corrected = clock.lag.vehicle_lag_corrected_s
    assert set(corrected) == {"uav-2"}
    assert corrected["uav-2"] == pytest.approx(0.02 * 99 - MAX_VEHICLE_LAG_S, abs=0.05)


def test_a_vehicle_within_the_bound_is_left_alone(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=10.0)
    for i in range(50):  # at 9x of the 10x: 0.49 s behind at the end, inside the bound
        wall.t += 0.01
        clock.observe(tel("uav-1", 10.0 + 0.1 * i))
        got = clock.observe(tel("uav-2", 500.0 + 0.09 * i)).time_s
        assert got == pytest.approx(10.0 + 0.09 * i)  # its own clock, aligned at first sight
    assert clock.lag.vehicle_lag_corrected_s == {}


def test_reset_counts_from_the_mission_start() -> None:
    lag = LoopLag(0.1)
    for t in (0.0, 5.0, 5.1):  # the first sight of a vehicle's clock: a jump
        lag.tick(t)
    assert lag.late_ticks == 1
    lag.reset()
    for i in range(10):
        lag.tick(5.2 + 0.1 * i)
    assert lag.ticks == 9 and lag.late_ticks == 0 and lag.kept_up
