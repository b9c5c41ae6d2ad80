"""Playing a scenario against a station: its threats, faults and ground truth, and a recorder.

* :class:`ScenarioPlayer` (a tick hook): reports each scenario threat when it appears, switches
  faults on and off, and answers inspections with the threat's true nature (the mission's
  inspection oracle).  Threats carry the idempotency key ``scenario-<i>``, so a resumed station
  never reports one twice.

  The scenario clock (``appear_s``, ``at_s``) starts when the first team formed
  (:attr:`Mission.formed_time_s`): the moment the convoy sets off (``start = "when-formed"``).
  Not at start-escort: how long the take-off and the join take depends on the backend (a flown
  team formed 0.9-8.3 s later than the fast path's), and a threat timed from start-escort met the
  convoy at a different place on each backend, so the two disagreed on near-tie dispatches.
  Faults share that clock: they are scripted against the dispatches they are to disturb.  The
  formation time is in the mission's meta, so a resumed station keeps its clock.
  ``duration_s`` still counts from start-escort: it bounds the whole run, also a team that
  never forms.
* :class:`Recorder` (a tick hook): the trajectory of every vehicle and the convoy, fuel used per
  UAV and roles, sampled at every tick, for the report.
* :func:`build_fast_station`: the fast path: the scenario's fleet as in-process simulated
  vehicles on a :class:`~gcs.station.clock.SimulatedClock` (homes laid out as the built-in
  simulator does: instance ``I`` is ``5 I`` m east of home; UAVs first, then rovers).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from gcs.geo import EnuPoint
from gcs.scenario import FaultKind, Scenario
from gcs.station import homecoming
from gcs.station.clock import SimulatedClock
from gcs.station.config import MissionConfig, config_from_scenario
from gcs.station.mission import Mission
from gcs.station.state import CommandKind, MissionPhase, Threat
from gcs.station.station import Station
from gcs.station.store import MissionStore
from gcs.vehicles.base import Vehicle, VehicleKind
from gcs.vehicles.simulated import SimulatedVehicle, SimulatedWorld
from sitl.spec import HOME_SPACING_M

FaultSwitch = Callable[[str, FaultKind, bool], None]
TIME_EPS_S = 1e-6  # a tick's clock sums 0.1 s steps: 35 s may read 34.99999999999


class ScenarioPlayer:
    def __init__(self, scenario: Scenario, set_fault: FaultSwitch | None = None) -> None:
        self.scenario = scenario
        self.set_fault = set_fault
        self.start_s: float | None = None
        self._truth = {f"scenario-{i}": t.persistent for i, t in enumerate(scenario.threats)}
        self._fault_on: set[int] = set()
        self._fault_done: set[int] = set()

    def oracle(self, threat: Threat) -> bool | None:
        return self._truth.get(threat.idempotency_key or "")

    def elapsed_s(self, m: Mission, now_s: float) -> float | None:
        """Seconds on the scenario clock (since the first team formed); None before that."""
        return None if m.formed_time_s is None else now_s - m.formed_time_s

    def __call__(self, m: Mission, now_s: float) -> None:
        if m.phase == MissionPhase.IDLE:
            return
        if self.start_s is None:
            self.start_s = _start_time(m, now_s)
        t = self.elapsed_s(m, now_s)
        if t is None:
            return  # the team is still forming: the convoy has not set off
        known = {th.idempotency_key for th in m.threats.values()}
        for i, threat in enumerate(self.scenario.threats):
            key = f"scenario-{i}"
            if threat.appear_s <= t + TIME_EPS_S and key not in known:
                x, y = threat.position
                m.report_threat(EnuPoint(x, y), None, key, source="scenario")
        if self.set_fault is None:
            return
        for i, fault in enumerate(self.scenario.faults):
            if i not in self._fault_on and i not in self._fault_done \
                    and t + TIME_EPS_S >= fault.at_s:
                self._fault_on.add(i)
                self.set_fault(fault.vehicle, fault.kind, True)
            elif i in self._fault_on and t + TIME_EPS_S >= fault.at_s + fault.duration_s:
                self._fault_on.discard(i)
                self._fault_done.add(i)
                self.set_fault(fault.vehicle, fault.kind, False)


def _start_time(m: Mission, now_s: float) -> float:
    """Mission time of the start-escort command (also after a resume: from the store)."""
    return float(m.start_time_s) if m.start_time_s is not None else now_s


@dataclass
class Recorder:
    """Samples of the whole fleet at every tick (mission clock)."""

    every_s: float = 0.1
    t_s: list[float] = field(default_factory=list)
    rows: list[tuple[float, str, float, float, float, str, float, bool]] = field(
        default_factory=list
    )
    convoy: list[tuple[float, float, float]] = field(default_factory=list)
    _last: float = -math.inf

    def __call__(self, m: Mission, now_s: float) -> None:
        if now_s - self._last < self.every_s - 1e-9 or m.phase == MissionPhase.IDLE:
            return
        self._last = now_s
        self.t_s.append(now_s)
        c = m.convoy.position
        self.convoy.append((now_s, c.x_m, c.y_m))
        for uav in m.uavs.values():
            tel = uav.tel
            if tel is None:
                continue
            p = tel.position
            self.rows.append((now_s, uav.uav_id, p.x_m, p.y_m, p.z_m, uav.role.value,
                              uav.fuel_used_kg, tel.in_air))


def vehicle_homes(scenario: Scenario) -> dict[str, tuple[VehicleKind, EnuPoint]]:
    """Where each vehicle starts, in the mission frame (the built-in simulator's layout)."""
    homes: dict[str, tuple[VehicleKind, EnuPoint]] = {}
    kind = VehicleKind(scenario.fleet.uav_kind)
    for i, uid in enumerate(scenario.uav_ids()):
        homes[uid] = (kind, EnuPoint(HOME_SPACING_M * i, 0.0))
    n = len(homes)
    for j, rid in enumerate(scenario.rover_ids()):
        homes[rid] = (VehicleKind.ROVER, EnuPoint(HOME_SPACING_M * (n + j), 0.0))
    return homes


@dataclass
class FastRun:
    station: Station
    world: SimulatedWorld
    vehicles: dict[str, SimulatedVehicle]
    player: ScenarioPlayer
    recorder: Recorder
    config: MissionConfig


def stop_condition(scenario: Scenario, player: ScenarioPlayer) -> Callable[[Mission], bool]:
    def stop(m: Mission) -> bool:
        if player.start_s is None:
            return False
        if scenario.end_when_route_done and m.phase == MissionPhase.COMPLETE:
            return homecoming.returns_settled(m)  # planes: once they are home (bounded)
        return m.time_s - player.start_s >= scenario.duration_s

    return stop


def build_fast_station(
    scenario: Scenario, db_path: str | Path, *, world: SimulatedWorld | None = None,
    vehicles: dict[str, SimulatedVehicle] | None = None, period_s: float = 0.1,
) -> FastRun:
    """The scenario on in-process simulated vehicles (pass ``world``/``vehicles`` to resume)."""
    config = config_from_scenario(scenario)
    if world is None or vehicles is None:
        world = SimulatedWorld()
        vehicles = {}
        for vid, (kind, home) in vehicle_homes(scenario).items():
            vehicles[vid] = SimulatedVehicle(world, vid, kind, home, land_on_return=(
                scenario.fleet.plane_return == "land"))

    def set_fault(vid: str, kind: FaultKind, on: bool) -> None:
        v = vehicles[vid]
        if kind == FaultKind.LINK_LOSS:
            v.link_lost = on
        elif kind == FaultKind.STALL:
            v.stalled = on
        else:
            v.deny_commands = on

    player = ScenarioPlayer(scenario, set_fault)
    recorder = Recorder()
    mission = Mission(config, oracle=player.oracle)
    store = MissionStore(db_path)
    as_vehicles: dict[str, Vehicle] = dict(vehicles)
    station = Station(mission, as_vehicles, store, SimulatedClock(world, period_s),
                      scenario.frame(), hooks=[player, recorder],
                      stop_when=stop_condition(scenario, player))
    return FastRun(station, world, vehicles, player, recorder, config)


async def start_escort(station: Station) -> None:
    """Start the escort unless a resumed mission already did."""
    if station.mission.phase == MissionPhase.IDLE:
        from gcs.station.plane_limits import apply_flight_limits

        await apply_flight_limits(station)  # planes: R >= R_min etc., before any take-off
        await station.command(CommandKind.START_ESCORT)
