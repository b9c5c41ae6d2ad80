"""A flown takeover: a second ground station (pymavlink) switches a copter to LOITER mid-escort.

``python -m tests.station.takeover_flown BACKEND SPEEDUP OUT`` flies three copters and a rover
(``builtin`` simulator or real ``ardupilot`` SITL, which must run inside ``unshare -rn``), has a
second ground station on the copter's own MAVLink port switch one escort to LOITER, releases it
through the station once it was left alone for a while; then a second station on the rover's
port switches the convoy's rover to HOLD (its driver stopping it) and the station releases it
too.  It prints one JSON line of what was seen (the test asserts on it).  The second stations
watch the vehicles' heartbeats throughout: a mode the station took back by itself would show
there.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from gcs.scenario import Scenario, parse_scenario
from gcs.station.flown import flown_station, simulator, wait_for_fleet
from gcs.station.scenario_run import start_escort
from gcs.station.state import EventKind, UavRole

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
LOITER = 5  # ArduCopter's mode number
GUIDED = 4
ROVER_HOLD, ROVER_AUTO = 4, 10  # ArduRover's
ROVER_LEFT_ALONE_S = 10.0  # mission seconds the held rover must be left alone
FORMED_BEFORE_TAKEOVER_S = 15.0  # mission seconds of escort before the pilot takes over
LEFT_ALONE_S = 20.0  # mission seconds the station must leave it alone before it is released
REJOIN_TIMEOUT_S = 120.0  # mission seconds for the released copter to rejoin


def scenario() -> Scenario:
    """Figure 12's convoy and route with three copters and no threats."""
    text = (SCENARIOS / "figure12.toml").read_text().split("[[threats]]")[0]
    text = text.replace("uav_count = 2", "uav_count = 3").replace("duration_s = 400.0",
                                                                  "duration_s = 300.0")
    return parse_scenario(text, source="figure12, three copters, no threats")


@dataclass
class SecondStation:
    """A pymavlink ground station on one vehicle's own port, in a thread: system id 255, as
    QGroundControl's and MAVProxy's (ArduPilot takes RC overrides from SYSID_MYGCS = 255 only)."""

    url: str
    sysid: int
    mode: int = LOITER  # what it switches the vehicle to
    sticks: bool = True  # and then holds the RC sticks centred (a copter's pilot)
    modes: list[tuple[float, int]] = field(default_factory=list)  # (wall time, custom_mode)
    ack: tuple[float, int] | None = None  # (wall time, result) of its DO_SET_MODE
    _sticks: bool = False
    _stop: threading.Event = field(default_factory=threading.Event)
    _send: threading.Event = field(default_factory=threading.Event)

    def run(self) -> None:
        conn = mavutil.mavlink_connection(self.url, source_system=255, source_component=190)
        try:
            last_hb = 0.0
            while not self._stop.is_set():
                now = time.monotonic()
                if now - last_hb > 0.2:
                    conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                            mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                    if self._sticks:  # a pilot holding the sticks centred (ArduCopter's LOITER
                        # takes its climb rate from the throttle: SITL's is low, it would land)
                        conn.mav.rc_channels_override_send(self.sysid, 1, 1500, 1500, 1500,
                                                           1500, 0, 0, 0, 0)
                    last_hb = now
                if self._send.is_set():
                    self._send.clear()
                    self._sticks = self.sticks
                    conn.mav.command_long_send(self.sysid, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                                               0, 1, self.mode, 0, 0, 0, 0, 0)
                msg = conn.recv_match(type=["HEARTBEAT", "COMMAND_ACK"], blocking=True,
                                      timeout=0.05)
                if msg is None or msg.get_srcSystem() != self.sysid or msg.get_srcComponent() != 1:
                    continue
                if msg.get_type() == "HEARTBEAT":
                    self.modes.append((time.monotonic(), int(msg.custom_mode)))
                elif (msg.command == mavutil.mavlink.MAV_CMD_DO_SET_MODE
                      and msg.target_system == 255):
                    self.ack = (time.monotonic(), int(msg.result))
        finally:
            conn.close()

    def switch_to_loiter(self) -> None:
        self._send.set()

    def stop(self) -> None:
        self._stop.set()


async def fly(backend: str, speedup: float, out: Path) -> dict[str, Any]:
    s = scenario()
    result: dict[str, Any] = {"backend": backend, "speedup": speedup}
    async with simulator(s, backend, speedup) as sim, \
            flown_station(s, sim, out / "m.sqlite", speedup) as run:
        station, m, clock = run.station, run.station.mission, run.clock
        await wait_for_fleet(station)
        await start_escort(station)
        async with asyncio.TaskGroup() as tg:
            flying = tg.create_task(station.run())
            try:
                result.update(await _pilot(station, sim.tcp_ports, backend, clock))
            finally:
                flying.cancel()
        events = station.events(limit=1000)
        result["events"] = [{"kind": e.kind.value, "time_s": e.time_s, "data": e.data}
                            for e in events if e.kind in (
                                EventKind.TAKEOVER, EventKind.RELEASED, EventKind.VEHICLE_ERROR,
                                EventKind.PROTECTION_REPLANNED, EventKind.ROLE_CHANGED)]
        del m
    return result


async def _until(what: str, done: Any, timeout_s: float) -> None:
    async with asyncio.timeout(timeout_s):
        while not done():
            await asyncio.sleep(0.01)


async def _pilot(station: Any, ports: list[int], backend: str, clock: Any) -> dict[str, Any]:
    m = station.mission
    wall_per_s = 1.0 / clock.speedup
    await _until("formed", lambda: m.formed_time_s is not None and all(
        u.role == UavRole.ESCORTING for u in m.uavs.values()), 300.0)
    formed = m.time_s
    await _until("escorting", lambda: m.time_s - formed >= FORMED_BEFORE_TAKEOVER_S, 120.0)
    victim = "uav-2"  # system id 2: its own port is the second address
    port = ports[1] + 2  # SERIAL1 (SERIAL0 takes one client at a time, on both simulators)
    gcs2 = SecondStation(f"tcp:127.0.0.1:{port}", 2)
    thread = threading.Thread(target=gcs2.run, name="second-gcs", daemon=True)
    thread.start()
    out: dict[str, Any] = {"victim": victim}
    try:
        await _until("heartbeat", lambda: bool(gcs2.modes), 30.0)
        sent_before = station.setpoints_sent[victim]
        gcs2.switch_to_loiter()
        await _until("ack", lambda: gcs2.ack is not None, 10.0)
        assert gcs2.ack is not None
        ack_wall, out["ack_result"] = gcs2.ack
        # the mission time of the answer (the vehicle changed its mode just before it)
        ack_mission_s = clock.now_s() - (time.monotonic() - ack_wall) * clock.speedup
        await _until("takeover", lambda: m.uavs[victim].role == UavRole.TAKEN_OVER,
                     max(5.0, 30 * wall_per_s))
        out["takeover_wall_s"] = time.monotonic() - ack_wall
        taken = next(e for e in station.events(kind=EventKind.TAKEOVER, limit=10))
        out["takeover_mission_s"] = taken.time_s - ack_mission_s
        sent_at_takeover = station.setpoints_sent[victim]
        out["setpoints_between_ack_and_takeover"] = sent_at_takeover - sent_before
        taken_at = m.time_s
        await _until("left alone", lambda: m.time_s - taken_at >= LEFT_ALONE_S, 120.0)
        out["setpoints_while_taken_over"] = station.setpoints_sent[victim] - sent_at_takeover
        out["modes_while_taken_over"] = sorted({mode for t, mode in gcs2.modes
                                                if t > ack_wall + 2 * wall_per_s})
        # The second station's own link (SERIAL1) keeps ArduPilot's default 1 Hz heartbeat: the
        # station's 4 Hz request (SET_MESSAGE_INTERVAL) is per channel and must not touch it.
        beats = [t for t, _ in gcs2.modes]
        gaps = sorted(b - a for a, b in itertools.pairwise(beats))
        out["second_station_heartbeats"] = len(beats)
        out["second_station_heartbeat_period_mission_s"] = (
            gaps[len(gaps) // 2] * clock.speedup if gaps else None)
        out["fleet_role_while_taken_over"] = m.uavs[victim].role.value
        tel = m.uavs[victim].tel
        out["at_release"] = {"alt_m": tel.position.z_m, "in_air": tel.in_air, "mode": tel.mode}
        release_wall = time.monotonic()
        await station.release_uav(victim)
        released_at = m.time_s
        print("RELEASED " + json.dumps(out), flush=True)
        await _until("rejoined", lambda: m.uavs[victim].role == UavRole.ESCORTING,
                     REJOIN_TIMEOUT_S * wall_per_s + 60.0)
        out["rejoin_mission_s"] = m.time_s - released_at
        out["released_at_s"], out["taken_at_s"] = released_at, taken_at
        await _until("guided", lambda: any(t > release_wall and mode == GUIDED
                                           for t, mode in gcs2.modes), 10.0)
        out["guided_again"] = True
        out["setpoints_after_release"] = station.setpoints_sent[victim] - sent_at_takeover
        await _until("team of three", lambda: sorted(m.protection.ids) == sorted(m.uavs), 60.0)
    finally:
        gcs2.stop()
        thread.join(timeout=5.0)
    out["rover"] = await _rover_takeover(station, ports, clock)
    return out


async def _rover_takeover(station: Any, ports: list[int], clock: Any) -> dict[str, Any]:
    """The convoy's driver (a second station on the rover's SERIAL1) switches it to HOLD."""
    m = station.mission
    (rover,) = m.config.rover_ids
    sysid = len(m.uavs) + 1  # the rover's system id follows the UAVs'
    gcs2 = SecondStation(f"tcp:127.0.0.1:{ports[sysid - 1] + 2}", sysid, mode=ROVER_HOLD,
                         sticks=False)
    thread = threading.Thread(target=gcs2.run, name="second-gcs-rover", daemon=True)
    thread.start()
    out: dict[str, Any] = {"rover": rover, "driving_before": m.convoy.driving}
    try:
        await _until("rover heartbeat", lambda: bool(gcs2.modes), 30.0)
        out["mode_before"] = gcs2.modes[-1][1]
        gcs2.switch_to_loiter()
        await _until("rover ack", lambda: gcs2.ack is not None, 10.0)
        assert gcs2.ack is not None
        ack_wall, out["ack_result"] = gcs2.ack
        ack_mission_s = clock.now_s() - (time.monotonic() - ack_wall) * clock.speedup
        await _until("rover takeover", lambda: rover in m.convoy.taken_over,
                     max(5.0, 30.0 / clock.speedup))
        taken = next(e for e in station.events(kind=EventKind.TAKEOVER, limit=10)
                     if e.data.get("vehicle_id") == rover)
        out["takeover_mission_s"] = taken.time_s - ack_mission_s
        out["takeover_data"] = taken.data
        out["snapshot_taken_over"] = list(station.mission.snapshot().convoy.taken_over)
        taken_at = m.time_s
        await _until("rover left alone", lambda: m.time_s - taken_at >= ROVER_LEFT_ALONE_S, 60.0)
        out["modes_while_taken_over"] = sorted({mode for t, mode in gcs2.modes
                                                if t > ack_wall + 2.0 / clock.speedup})
        release_wall = time.monotonic()
        await station.release_uav(rover)
        await _until("rover driving", lambda: any(t > release_wall and mode == ROVER_AUTO
                                                  for t, mode in gcs2.modes), 30.0)
        out["auto_again_wall_s"] = next(t for t, mode in gcs2.modes
                                        if t > release_wall and mode == ROVER_AUTO) - release_wall
        out["taken_over_after_release"] = list(m.convoy.taken_over)
    finally:
        gcs2.stop()
        thread.join(timeout=5.0)
    return out


def main() -> None:
    backend, speedup, out = sys.argv[1], float(sys.argv[2]), Path(sys.argv[3])
    if len(sys.argv) > 4:  # a log file, for a look at what went wrong
        logging.basicConfig(filename=sys.argv[4], level=logging.DEBUG,
                            format="%(relativeCreated)8.0f %(name)s %(levelname)s %(message)s")
    result = asyncio.run(fly(backend, speedup, out))
    print("RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()
