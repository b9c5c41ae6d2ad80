"""Forwarding and telemetry logs on a flown run (built-in simulator through MAVSDK).

A second ground station (pymavlink, system id 255 as QGroundControl's) listens on the station's
forward endpoint for the whole run: it gets every vehicle's heartbeats and positions as often as
the station gets them, and the mode change it sends (LOITER to an escort) reaches the vehicle
(its answer comes back, the heartbeat shows LOITER, and the station reports a takeover).  The
run's ``.tlog`` files, read back by pymavlink, hold every vehicle's heartbeats, positions and
command traffic (the station's commands and setpoints, the vehicles' answers) with monotonic
timestamps, and as many GLOBAL_POSITION_INT as the station received.
"""

from __future__ import annotations

import asyncio
import itertools
import socket
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from gcs.station.flown import flown_station, simulator, wait_for_fleet
from gcs.station.scenario_run import start_escort
from gcs.station.state import EventKind, UavRole
from gcs.vehicles.mavsdk_tlog import TlogRecorder

from .takeover_flown import LOITER, scenario

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]
SPEEDUP = 5.0
ESCORT_S = 20.0  # mission seconds of escort before the mode change


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class ForwardedClient:
    """A ground station on the forward endpoint (it listens: the station sends to it)."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190)
        self.counts: Counter[tuple[int, str]] = Counter()
        self.modes: dict[int, list[int]] = {}
        self.acks: list[tuple[int, int, int]] = []  # (from system, command, result)
        self.sent_mode = False
        self.send_mode: tuple[int, int] | None = None
        self.stop = threading.Event()

    def peer_known(self) -> bool:
        """A udpin connection can answer once the station's first datagram came in."""
        return bool(getattr(self.conn, "clients", None))

    def run(self) -> None:
        last_hb = 0.0
        while not self.stop.is_set():
            if self.send_mode is not None and self.peer_known():
                sysid, mode = self.send_mode
                self.send_mode = None
                self.conn.mav.command_long_send(sysid, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                                                0, 1, mode, 0, 0, 0, 0, 0)
                self.sent_mode = True
            if time.monotonic() - last_hb > 0.5 and self.peer_known():
                self.conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS,
                                             mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                last_hb = time.monotonic()
            msg = self.conn.recv_match(blocking=True, timeout=0.05)
            if msg is None or msg.get_srcComponent() != 1:
                continue
            src, kind = msg.get_srcSystem(), msg.get_type()
            self.counts[(src, kind)] += 1
            if kind == "HEARTBEAT":
                self.modes.setdefault(src, []).append(int(msg.custom_mode))
            elif kind == "COMMAND_ACK":  # to the station: the command went out with its id
                self.acks.append((src, int(msg.command), int(msg.result)))
        self.conn.close()


def _read_tlog(path: Path) -> tuple[Counter[tuple[int, str]], list[float]]:
    log = mavutil.mavlink_connection(str(path))
    counts: Counter[tuple[int, str]] = Counter()
    stamps: list[float] = []
    while (msg := log.recv_match()) is not None:
        if msg.get_type() == "BAD_DATA":
            raise AssertionError(f"{path.name}: bad data in the log")
        counts[(msg.get_srcSystem(), msg.get_type())] += 1
        stamps.append(msg._timestamp)
    return counts, stamps


async def test_forwarded_client_sees_every_vehicle_and_commands_them_and_tlogs_are_whole(
    tmp_path: Path,
) -> None:
    s = scenario()
    port = _free_udp_port()
    client = ForwardedClient(port)
    thread = threading.Thread(target=client.run, name="forwarded-gcs", daemon=True)
    thread.start()
    tlogs = TlogRecorder(tmp_path / "tlogs")
    victim, victim_sysid = "uav-1", 1
    try:
        async with simulator(s, "builtin", SPEEDUP) as sim, \
                flown_station(s, sim, tmp_path / "m.sqlite", SPEEDUP,
                              forward=[f"udpout://127.0.0.1:{port}"], tlog=tlogs) as run:
            station, _m = run.station, run.station.mission
            await wait_for_fleet(station)
            await start_escort(station)
            formed: list[float] = []

            def pilot_at_qgc(mission: Any, now: float) -> None:
                if mission.formed_time_s is not None and not formed:
                    formed.append(now)
                if formed and now - formed[0] >= ESCORT_S and client.send_mode is None and (
                        not client.sent_mode and mission.uavs[victim].role == UavRole.ESCORTING):
                    client.send_mode = (victim_sysid, LOITER)

            station.hooks.append(pilot_at_qgc)
            station.stop_when = lambda mission: (
                mission.uavs[victim].role == UavRole.TAKEN_OVER
                and mission.time_s - formed[0] >= ESCORT_S + 10.0)
            async with asyncio.timeout(100):
                await station.run()
            received = {v.system_id: dict(v._cache.received)  # type: ignore[attr-defined]
                        for v in station.vehicles.values()}
            takeovers = station.events(kind=EventKind.TAKEOVER)
            hub = next(iter(station.vehicles.values()))._hub  # type: ignore[attr-defined]
            not_packed = hub.tap_dropped
    finally:
        client.stop.set()
        thread.join(timeout=5)
    n = s.fleet.uav_count + s.convoy.rover_count
    sysids = range(1, n + 1)
    paths = tlogs.paths()
    assert len(paths) == n and not_packed == 0
    logged = {sysid: _read_tlog(next(p for p in paths if p.name.startswith(f"sysid-{sysid}-")))
              for sysid in sysids}
    # --- forwarding: every vehicle, as often as the station got it (its .tlog: every message
    # MAVSDK received, from the first on; the vehicle's cache counts from its discovery on) ---
    for sysid in sysids:
        for kind in ("HEARTBEAT", "GLOBAL_POSITION_INT"):
            got, station_got = client.counts[(sysid, kind)], logged[sysid][0][(sysid, kind)]
            assert station_got > 50
            assert abs(got - station_got) <= 0.01 * station_got + 2, (sysid, kind, got,
                                                                     station_got)
    # --- and what the client sent reached the vehicle -------------------------------------------
    # the vehicle's answer (to the station, whose id the command carried) was forwarded too
    assert (victim_sysid, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0) in client.acks
    assert client.modes[victim_sysid][-1] == LOITER
    assert [e.data["uav_id"] for e in takeovers] == [victim]
    # --- telemetry logs -------------------------------------------------------------------------
    for sysid in sysids:
        counts, stamps = logged[sysid]
        assert all(b >= a for a, b in itertools.pairwise(stamps))  # monotonic
        assert counts[(sysid, "HEARTBEAT")] > 0
        gpi, station_gpi = counts[(sysid, "GLOBAL_POSITION_INT")], received[sysid][
            "GLOBAL_POSITION_INT"]
        assert abs(gpi - station_gpi) <= 0.01 * station_gpi, (sysid, gpi, station_gpi)
        station_sent = {kind for (src, kind), c in counts.items() if src == 245 and c}
        assert "COMMAND_LONG" in station_sent and counts[(sysid, "COMMAND_ACK")] > 0
        if sysid <= s.fleet.uav_count:  # copters: the setpoints
            assert "SET_POSITION_TARGET_LOCAL_NED" in station_sent
        else:  # the rover: its mission upload
            assert "MISSION_COUNT" in station_sent and counts[(sysid, "MISSION_ACK")] > 0
