"""A link is declared lost within ``link_timeout_s`` of the last message, in mission time.

Links are checked once a tick; the mission clock (the vehicles') moves on from tick to tick in
steps that are not always one control period (under load messages arrive in bursts).  Checked
against a brute-force replay: for every seeded sequence of clock steps, the tick that declares
the loss is the last one at which the silence is still within the timeout whenever the step
into the next tick is no larger than the largest of the last ticks (``ClockSteps``); a healthy
link (ArduPilot's 4 Hz heartbeats, arriving late and in bursts) is never declared lost.
"""

from __future__ import annotations

import itertools
import random

import pytest

from gcs.geo import EnuPoint
from gcs.station.config import config_from_scenario
from gcs.station.mission import Mission
from gcs.station.safety import CLOCK_STEP_WINDOW, MAX_LINK_LOOKAHEAD_S, ClockSteps
from gcs.station.state import CommandKind, EventKind
from gcs.vehicles.base import Telemetry, VehicleKind

from .conftest import shipped

PERIOD_S = 0.1
LAST_HEARD = [0.0]


def tel(vid: str, t: float, kind: VehicleKind = VehicleKind.COPTER) -> Telemetry:
    return Telemetry(vehicle_id=vid, kind=kind, time_s=t, position=EnuPoint(0, 0, 0),
                     velocity_enu_m_s=(0, 0, 0), heading_rad=0.0, armed=False, in_air=False,
                     mode="GUIDED", link_ok=True)


def started() -> Mission:
    m = Mission(config_from_scenario(shipped("figure12")))
    m.operator_command(CommandKind.START_ESCORT)
    m.drain()
    return m


def fly(m: Mission, ticks: list[float], silent_from_s: float, heartbeat_s: float = 0.25
        ) -> list[tuple[float, float]]:
    """Tick ``m`` at ``ticks``: uav-1 and the rover send at every tick; uav-2 sends a message
    every ``heartbeat_s`` of its clock until ``silent_from_s``, then nothing.  Returns uav-2's
    (time, silent_s) of each link-lost event; ``LAST_HEARD`` has when its last message arrived
    (the mission time of the tick before it: a message between ticks is news at that time)."""
    lost: list[tuple[float, float]] = []
    next_beat = 0.0
    prev = 0.0
    for t in ticks:
        m.on_telemetry(tel("uav-1", t))
        m.on_telemetry(tel("rover-1", t, VehicleKind.ROVER))
        while next_beat <= t and next_beat < silent_from_s:  # its messages of this step
            m.on_telemetry(tel("uav-2", next_beat))
            LAST_HEARD[0] = max(next_beat, prev)
            next_beat += heartbeat_s
        m.tick(t)
        prev = t
        lost += [(e.time_s, e.data["silent_s"]) for e in m.drain().events
                 if e.kind == EventKind.LINK_LOST and e.data["uav_id"] == "uav-2"]
    return lost


def test_regular_ticks_lose_a_silent_link_within_the_timeout() -> None:
    for phase in (0.0, 0.03, 0.05, 0.099):  # the last message anywhere between two ticks
        m = started()
        timeout = m.config.link_timeout_s
        ticks = [PERIOD_S * k + phase for k in range(1, 200)]
        ((at, silent),) = fly(m, ticks, silent_from_s=5.0, heartbeat_s=0.1)
        # the last tick before the silence passes the timeout: within it, and one period short
        assert timeout - PERIOD_S < silent <= timeout + 1e-9, (phase, silent)
        assert at - LAST_HEARD[0] == pytest.approx(silent)  # silent_s is since its last message


@pytest.mark.parametrize("seed", range(40))
def test_irregular_clock_steps_against_a_brute_force_replay(seed: int) -> None:
    """Steps of 0.02-0.45 s in random bursts (a loaded machine); the loss is declared at the
    tick the brute force expects, and then within the timeout unless the step that follows
    was larger than any of the last ticks (the guarantee's condition, checked here too)."""
    rng = random.Random(seed)
    t, ticks = 0.0, []
    while t < 40.0:
        burst = rng.random() < 0.2
        t += rng.uniform(0.15, 0.45) if burst else rng.uniform(0.02, 0.12)
        ticks.append(t)
    m = started()
    timeout = m.config.link_timeout_s
    silent_from = rng.uniform(10.0, 25.0)
    lost = fly(m, ticks, silent_from_s=silent_from)
    ((at, silent),) = lost
    # brute force: replay the ticks, the largest recent step, the last message uav-2 was seen at
    steps = [b - a for a, b in itertools.pairwise(ticks)]
    k = ticks.index(at)
    window = steps[max(0, k - CLOCK_STEP_WINDOW):k]  # the steps up to tick k
    ahead = min(max(PERIOD_S, *window, 0.0), MAX_LINK_LOOKAHEAD_S)
    assert silent + ahead > timeout  # declared because the next tick would be too late
    if k > 0:  # and not a tick earlier: then the next tick was still within the timeout
        prev_window = steps[max(0, k - 1 - CLOCK_STEP_WINDOW):k - 1]
        prev_ahead = min(max(PERIOD_S, *prev_window, 0.0), MAX_LINK_LOOKAHEAD_S)
        assert silent - steps[k - 1] + prev_ahead <= timeout + 1e-6
        if steps[k - 1] <= prev_ahead:
            assert silent <= timeout + 1e-6, (seed, silent, steps[k - 1], prev_ahead)
    assert silent > timeout - MAX_LINK_LOOKAHEAD_S - 1e-9  # never much before the timeout


@pytest.mark.parametrize("seed", range(20))
def test_a_talking_link_is_never_lost_however_the_clock_steps(seed: int) -> None:
    """4 Hz heartbeats that arrive late, in bursts of up to 0.5 s of mission time (10x at 50 ms
    of wall time), with clock steps up to the lookahead's bound: never declared lost."""
    rng = random.Random(1000 + seed)
    t, ticks = 0.0, []
    while t < 120.0:
        t += rng.choice((0.1, 0.1, 0.1, 0.05, 0.2, 0.3, MAX_LINK_LOOKAHEAD_S))
        ticks.append(t)
    assert fly(started(), ticks, silent_from_s=1e9) == []


def test_clock_steps_bounds() -> None:
    steps = ClockSteps(PERIOD_S)
    assert steps.next_step_s == PERIOD_S  # nothing seen yet: one period
    for t in (0.0, 0.05, 0.1):
        steps.tick(t)
    assert steps.next_step_s == PERIOD_S  # at least one period
    steps.tick(0.35)
    assert steps.next_step_s == pytest.approx(0.25)
    steps.tick(10.35)  # a stall: the lookahead stays bounded
    assert steps.next_step_s == MAX_LINK_LOOKAHEAD_S
    for k in range(CLOCK_STEP_WINDOW):
        steps.tick(10.35 + PERIOD_S * (k + 1))
    assert steps.next_step_s == pytest.approx(PERIOD_S)  # forgotten after the window


def test_a_vehicle_whose_process_exited_is_lost_at_once_and_for_good() -> None:
    """The real-SITL launcher says ``copter sysid 2: exited (killed by SIGKILL)``: uav-2 is lost
    in the next tick (not 3 s after its last message), and a late message does not bring it
    back (its process is gone)."""
    from types import SimpleNamespace

    from gcs.station.sim_process import SimulatorReport, VehicleExit

    m = started()
    sim = SimpleNamespace(exits=[], gone=None)
    report = SimulatorReport(sim, {1: "uav-1", 2: "uav-2"})  # type: ignore[arg-type]
    lost: list[tuple[float, float]] = []
    t = 0.0
    for k in range(60):
        t += PERIOD_S
        m.on_telemetry(tel("uav-1", t))
        m.on_telemetry(tel("rover-1", t, VehicleKind.ROVER))
        if k < 50 or k == 55:  # its last message at 5.0 s; one more, late, at 5.6 s
            m.on_telemetry(tel("uav-2", t))
        if k == 51:
            sim.exits.append(VehicleExit(2, "killed by SIGKILL", "copter sysid 2: exited"))
        m.tick(t)
        report(m, t)
        lost += [(e.time_s, e.data["silent_s"]) for e in m.drain().events
                 if e.kind in (EventKind.LINK_LOST, EventKind.LINK_RESTORED)
                 and e.data["uav_id"] == "uav-2"]
    ((at, silent),) = lost  # lost once, never restored
    assert at == pytest.approx(5.3) and silent == pytest.approx(0.3)
    assert m.uavs["uav-2"].role.value == "lost"
