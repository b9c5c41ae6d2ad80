"""The flown mission clock: one vehicle's clock that restarts or jumps does not move it."""

from __future__ import annotations

import pytest

from gcs.geo import EnuPoint
from gcs.station import clock as clock_module
from gcs.station.clock import MAX_CLOCK_STEP_S, VehicleClock
from gcs.vehicles.base import Telemetry, VehicleKind


def tel(vid: str, t: float) -> Telemetry:
    return Telemetry(vehicle_id=vid, kind=VehicleKind.COPTER, time_s=t,
                     position=EnuPoint(0, 0, 10), velocity_enu_m_s=(0, 0, 0), heading_rad=0.0,
                     armed=True, in_air=True, mode="GUIDED", link_ok=True)


class FakeWall:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def wall(monkeypatch: pytest.MonkeyPatch) -> FakeWall:
    fake = FakeWall()
    monkeypatch.setattr(clock_module.time, "monotonic", fake)
    return fake


def test_a_rebooted_vehicle_is_re_anchored_and_goes_on_at_the_wall_pace(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=10.0)
    for i in range(20):  # both at 10 Hz of mission time, 10x the wall clock
        clock.observe(tel("uav-1", 100.0 + 0.1 * i))
        clock.observe(tel("uav-2", 500.0 + 0.1 * i))
        wall.t += 0.01
    assert clock.now_s() == pytest.approx(101.9, abs=0.11)
    times = []
    for i in range(5):  # uav-2 reboots: its clock starts again at 0.5 s
        times.append(clock.observe(tel("uav-2", 0.5 + 0.1 * i)).time_s)
        clock.observe(tel("uav-1", 102.0 + 0.1 * i))
        wall.t += 0.01
    assert times[0] == pytest.approx(102.0, abs=0.11)  # re-anchored where it was
    assert times == pytest.approx([times[0] + 0.1 * i for i in range(5)])  # then its own pace
    assert clock.now_s() == pytest.approx(102.5, abs=0.11)


def test_a_clock_jump_ahead_does_not_move_the_mission_clock(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=1.0)
    for i in range(10):
        clock.observe(tel("uav-1", 10.0 + 0.1 * i))
        clock.observe(tel("uav-2", 10.0 + 0.1 * i))
        wall.t += 0.1
    jumped = clock.observe(tel("uav-2", 10.9 + MAX_CLOCK_STEP_S + 5.0)).time_s
    assert jumped <= 11.0 + 0.1 and clock.now_s() <= 11.0 + 0.2
    # and it stays re-anchored: its next snapshot follows on
    wall.t += 0.1
    assert clock.observe(tel("uav-2", 11.0 + MAX_CLOCK_STEP_S + 5.0)).time_s == \
        pytest.approx(jumped + 0.1)


def test_late_messages_and_a_long_silence_are_not_taken_for_jumps(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=10.0)
    t = 50.0
    for _ in range(10):
        assert clock.observe(tel("uav-1", t)).time_s == pytest.approx(t)
        t += 0.1
        wall.t += 0.01
    wall.t += 0.5  # one message delivered 0.5 s of wall (5 s of mission) late ...
    assert clock.observe(tel("uav-1", t)).time_s == pytest.approx(t)
    t += 0.1  # ... and the next one on time
    assert clock.observe(tel("uav-1", t)).time_s == pytest.approx(t)
    wall.t += 30.0  # silent for 30 s of wall: its clock moved on 300 s
    t += 300.0
    assert clock.observe(tel("uav-1", t)).time_s == pytest.approx(t)


def test_a_vehicle_whose_clock_falls_behind_is_re_anchored_so_its_messages_count(
    wall: FakeWall,
) -> None:
    """Real SITL instances each keep their own clock: one starved of CPU runs slower, one that
    was stopped (SIGSTOP) goes on from where it stopped.  Its messages arrive now, so they are
    stamped within MAX_VEHICLE_LAG_S of the mission clock (else its link would seem lost for
    good)."""
    clock = VehicleClock(0.1, speedup=4.0)
    t1 = t2 = 20.0
    for _ in range(200):  # uav-2 runs at 0.8 of uav-1's pace
        clock.observe(tel("uav-1", t1))
        got = clock.observe(tel("uav-2", t2)).time_s
        assert clock.now_s() - got <= clock_module.MAX_VEHICLE_LAG_S + 1e-9
        t1 += 0.1
        t2 += 0.08
        wall.t += 0.025
    assert t1 - t2 > 3.0  # without the re-anchor it would lag 4 s: past the link timeout
    # uav-2 stopped for 20 s of mission time (uav-1 goes on), then continues where it stopped
    for _ in range(200):
        clock.observe(tel("uav-1", t1))
        t1 += 0.1
        wall.t += 0.025
    back = clock.observe(tel("uav-2", t2 + 0.08)).time_s
    assert clock.now_s() - clock.period_s - 1e-9 <= back <= clock.now_s()
    nxt = clock.observe(tel("uav-2", t2 + 0.16)).time_s
    assert nxt == pytest.approx(back + 0.08)  # and on at its own pace from there


def test_vehicles_on_one_clock_are_never_re_anchored(wall: FakeWall) -> None:
    clock = VehicleClock(0.1, speedup=10.0)
    for i in range(300):
        for vid in ("uav-1", "uav-2", "rover-1"):
            t = 5.0 + 0.1 * i
            assert clock.observe(tel(vid, t)).time_s == pytest.approx(t)
        wall.t += 0.01


class StarvedSleep:
    """``asyncio.sleep`` for the clock: the wall clock moves on by the delay, plus ``starve_s``
    once (the station's process not scheduled while it slept)."""

    def __init__(self, wall: FakeWall) -> None:
        self.wall = wall
        self.starve_s = 0.0

    async def __call__(self, delay: float) -> None:
        self.wall.t += delay + self.starve_s
        self.starve_s = 0.0


async def test_a_station_starved_in_its_sleep_is_not_a_silent_fleet(
    wall: FakeWall, monkeypatch: pytest.MonkeyPatch,
) -> None:
    """F12: the station's process not scheduled for 1.5 s of wall time (15 s of mission at 10x)
    while the vehicles' messages wait in its sockets: the mission clock does not jump (every
    link would be lost); a fleet that is silent while the station listens still moves it on."""
    sleep = StarvedSleep(wall)
    monkeypatch.setattr(clock_module.asyncio, "sleep", sleep)
    clock = VehicleClock(0.1, speedup=10.0)
    for i in range(10):
        clock.observe(tel("uav-1", 5.0 + 0.1 * i))
        clock.observe(tel("uav-2", 5.0 + 0.1 * i))
        await clock.next_tick()
    before = clock.now_s()
    sleep.starve_s = 1.5
    await clock.next_tick()
    assert clock.now_s() <= before + 0.1 + 1e-9  # at most one period: no silent-fleet jump
    for _ in range(3):  # its messages, read now, move it on as usual
        clock.observe(tel("uav-1", 6.0 + 0.1 * _))
        await clock.next_tick()
    assert clock.now_s() == pytest.approx(6.2, abs=0.11)
    # the whole fleet silent for 1.5 s of wall time while the station ticks: time moves on
    for _ in range(150):
        await clock.next_tick()
    assert clock.now_s() >= 6.2 + 5.0
