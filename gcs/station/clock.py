"""Mission clocks: the station's only source of time.

* :class:`SimulatedClock` (fast path): each tick steps a :class:`~gcs.vehicles.simulated.
  SimulatedWorld` by the control period and yields to the event loop so that telemetry readers
  and command workers run; no wall clock at all.
* :class:`VehicleClock` (flown): mission time comes from the vehicles' own clocks (telemetry
  ``time_s``, aligned per vehicle at first sight), so a run at ``--speedup K`` means the same as a
  real-time one; ticks are paced at ``period / K`` of wall time.

Both keep a :class:`LoopLag`: how many ticks started late on the mission clock (the vehicles'
time moved on by more than two control periods between two ticks: the station's loop fell
behind the vehicles), and by how much.  A flown result depends on the loop keeping up, so the
report carries it (``control_loop`` in ``summary.json``) and the log warns when it does not.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import replace
from typing import Protocol

from gcs.vehicles.base import Telemetry
from gcs.vehicles.simulated import SimulatedWorld

log = logging.getLogger(__name__)

MAX_EXTRAPOLATION_S = 10.0
SILENT_FLEET_WALL_S = 1.0
MAX_CLOCK_STEP_S = 2.0  # mission seconds one snapshot may step beyond wall time x speed-up
# A vehicle that talks but whose clock lags the mission clock by more than this is pulled up to
# it (separate simulators, e.g. real SITL instances, do not hold a speed-up equally under load);
# below the station's link timeout, so only silence looks like a lost link.
MAX_VEHICLE_LAG_S = 1.0
LATE_TICK_PERIODS = 2.0  # a tick is late when the mission clock stepped more than this x period
KEPT_UP_LATE_FRACTION = 0.01  # the loop "kept up" when at most this fraction of ticks was late
LAG_WARNING_WALL_S = 10.0  # at most one lag warning this often
LOOP_STALL_WALL_S = 0.05  # a tick that wakes this much late: the station itself was stalled


class LoopLag:
    """Ticks of the control loop that started late on the mission (vehicles') clock."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.ticks = 0
        self.late_ticks = 0
        self.max_late_s = 0.0
        self.late_total_s = 0.0
        self.vehicle_lag_corrected_s: dict[str, float] = {}
        self._last_tick_s: float | None = None
        self._warned_wall: float | None = None

    def reset(self) -> None:
        """Count from here (the mission's start): connecting and the first sight of each
        vehicle's clock are not the loop falling behind."""
        self.ticks = self.late_ticks = 0
        self.max_late_s = self.late_total_s = 0.0
        self.vehicle_lag_corrected_s.clear()
        self._last_tick_s = None

    def tick(self, now_s: float) -> None:
        last, self._last_tick_s = self._last_tick_s, now_s
        if last is None:
            return
        self.ticks += 1
        late_s = (now_s - last) - self.period_s
        if now_s - last <= LATE_TICK_PERIODS * self.period_s:
            return
        self.late_ticks += 1
        self.late_total_s += late_s
        self.max_late_s = max(self.max_late_s, late_s)
        wall = time.monotonic()
        if self._warned_wall is None or wall - self._warned_wall >= LAG_WARNING_WALL_S:
            self._warned_wall = wall
            log.warning("the control loop fell behind the vehicles' clock: a tick %.2f s late "
                        "in vehicle time (%d of %d ticks late so far); lower --speedup",
                        late_s, self.late_ticks, self.ticks)

    @property
    def late_fraction(self) -> float:
        return self.late_ticks / self.ticks if self.ticks else 0.0

    @property
    def kept_up(self) -> bool:
        return self.late_fraction <= KEPT_UP_LATE_FRACTION

    def summary(self) -> dict[str, object]:
        return {
            "ticks": self.ticks, "late_ticks": self.late_ticks,
            "late_fraction": self.late_fraction, "max_late_s": self.max_late_s,
            "late_total_s": self.late_total_s, "kept_up": self.kept_up,
            "vehicle_lag_corrected_s": dict(sorted(self.vehicle_lag_corrected_s.items())),
        }


class MissionClock(Protocol):
    period_s: float
    lag: LoopLag

    def now_s(self) -> float: ...

    def observe(self, tel: Telemetry) -> Telemetry:
        """The snapshot with ``time_s`` on the mission clock."""
        ...

    async def next_tick(self) -> None: ...


class SimulatedClock:
    def __init__(self, world: SimulatedWorld, period_s: float = 0.1) -> None:
        self.world = world
        self.period_s = period_s
        self.lag = LoopLag(period_s)

    def now_s(self) -> float:
        return self.world.time_s

    def observe(self, tel: Telemetry) -> Telemetry:
        return tel

    async def next_tick(self) -> None:
        self.world.step(self.period_s)
        for _ in range(3):  # readers, then workers woken by readers, then their follow-ups
            await asyncio.sleep(0)
        self.lag.tick(self.now_s())


class VehicleClock:
    """Time from the vehicles' clocks; ticks paced by the wall clock divided by the speed-up.

    Each vehicle's clock is aligned to the mission clock at first sight.  No single vehicle can
    run the mission clock ahead of the wall clock times the speed-up by more than
    ``MAX_CLOCK_STEP_S`` beyond the furthest it was ahead before (so per wall period at most one
    period times the speed-up, plus that bound once): a vehicle clock that goes back (a reboot)
    or jumps ahead further (a corrupt ``time_boot_ms``) is re-anchored, i.e. that vehicle's time
    goes on from where it was at the wall clock's pace, and the mission clock (and so every
    other vehicle's link timeout) is not moved by it.  A vehicle that keeps talking but whose
    clock falls behind the mission clock by more than ``MAX_VEHICLE_LAG_S`` (it runs slower
    than the others: separate simulator processes under load) is pulled up to that bound, so
    it is not taken for a lost link (a real SITL instance starved of CPU, or one stopped and
    continued: what it sends now is news); the total correction per vehicle is in ``lag``.
    The fleet counts as silent only while the station listens: a tick that wakes late by more
    than ``LOOP_STALL_WALL_S`` (the station's process starved, its event loop not running) adds
    that time to a deaf allowance, so a station stall is not taken for every link lost (F12).
    """

    def __init__(self, period_s: float = 0.1, speedup: float = 1.0) -> None:
        if not speedup > 0:
            raise ValueError("speedup must be positive")
        self.period_s = period_s
        self.speedup = speedup
        self._offsets: dict[str, float] = {}
        # vehicle -> (aligned time, best lead, wall time) of its previous snapshot
        self._last: dict[str, tuple[float, float, float]] = {}
        self._now: float | None = None
        self._wall_at_now = time.monotonic()
        self._deaf_wall_s = 0.0  # of the wall time since _wall_at_now, the loop's own stalls
        self._next_wall = time.monotonic()
        self.lag = LoopLag(period_s)

    def now_s(self) -> float:
        if self._now is None:
            return 0.0
        # Between snapshots time moves on at most one period (a busy loop must not run the
        # mission clock ahead of the vehicles: their links would seem to time out).  Only when
        # the whole fleet has been silent for SILENT_FLEET_WALL_S of wall time does it move on
        # with the wall clock (bounded), so the silent vehicles' links do time out.  Wall time
        # the station itself was not running (its tick woke late: the process starved) is not
        # the fleet's silence: its messages wait in the sockets meanwhile (F12).
        silent_wall = time.monotonic() - self._wall_at_now - self._deaf_wall_s
        cap = MAX_EXTRAPOLATION_S if silent_wall >= SILENT_FLEET_WALL_S else self.period_s
        return self._now + min(silent_wall * self.speedup, cap)

    def observe(self, tel: Telemetry) -> Telemetry:
        vid = tel.vehicle_id
        wall = time.monotonic()
        if vid not in self._offsets:
            self._offsets[vid] = 0.0 if self._now is None else tel.time_s - self._now
        aligned = tel.time_s - self._offsets[vid]
        # lead: how far the vehicle's clock is ahead of the wall clock's pace; a late message
        # only lowers it, a clock running at the speed-up keeps it, a jump raises it
        lead = aligned - wall * self.speedup
        last = self._last.get(vid)
        if last is not None:
            last_aligned, best_lead, last_wall = last
            if aligned < last_aligned or lead > best_lead + MAX_CLOCK_STEP_S:
                paced = max(last_aligned, min(last_aligned + (wall - last_wall) * self.speedup,
                                              best_lead + wall * self.speedup))
                log.warning("%s: its clock %s by %.3f s; re-anchored (it does not move the "
                            "mission clock)", vid,
                            "went back" if aligned < last_aligned else "jumped ahead",
                            abs(aligned - paced))
                aligned = paced
                self._offsets[vid] = tel.time_s - aligned
                lead = aligned - wall * self.speedup
            lead = max(lead, best_lead)
        if self._now is not None and aligned < self._now - MAX_VEHICLE_LAG_S:
            # A vehicle that talked all along is pulled up to the bound; one that comes back
            # from a silence (stopped and continued: SIGSTOP / SIGCONT) sends news, stamped now.
            resumed = last is not None and wall - last[2] >= SILENT_FLEET_WALL_S
            behind = self._now - (0.0 if resumed else MAX_VEHICLE_LAG_S) - aligned
            aligned += behind
            self._offsets[vid] = tel.time_s - aligned
            lag = self.lag.vehicle_lag_corrected_s
            lag[vid] = lag.get(vid, 0.0) + behind
            lead = max(lead, aligned - wall * self.speedup)
        self._last[vid] = (aligned, lead, wall)
        if self._now is None or aligned > self._now:
            self._now = aligned
            self._wall_at_now = wall
            self._deaf_wall_s = 0.0
        return tel if aligned == tel.time_s else replace(tel, time_s=aligned)

    async def next_tick(self) -> None:
        self._next_wall += self.period_s / self.speedup
        delay = self._next_wall - time.monotonic()
        if delay < -1.0:  # far behind (a stall): do not try to catch up in a burst
            self._next_wall = time.monotonic()
            delay = 0.0
        wake_at = time.monotonic() + max(delay, 0.0)
        await asyncio.sleep(max(delay, 0.0))
        overslept = time.monotonic() - wake_at
        if overslept > LOOP_STALL_WALL_S:  # the event loop did not run: deaf, not a silence
            self._deaf_wall_s += overslept
        self.lag.tick(self.now_s())
