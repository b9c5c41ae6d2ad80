"""``gcs serve --connect``: attach to vehicles that already run (here ``python -m sitl``)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.station.flown import free_port_base
from tests.api.server import running_server, stop

pytestmark = pytest.mark.e2e


def test_serve_attaches_to_running_vehicles_and_flies_them(tmp_path: Path) -> None:
    base = free_port_base(5)
    sim = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--vehicles", "copter:4,rover:1", "--speedup", "3",
         "--tcp-base-port", str(base), "--udp-base-port", str(base + 5)],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        addresses = []
        assert sim.stdout is not None
        while len(addresses) < 5:
            line = sim.stdout.readline()
            assert line, "the simulator stopped before printing its addresses"
            addresses += [w.replace("tcp://", "tcpout://") for w in line.split()
                          if w.startswith("tcp://")]
        with running_server(tmp_path, args=("--connect", *addresses, "--speedup", "3")) as srv:
            assert srv.get("/api/mission")["station"] == "attached: 5 vehicles"
            srv.wait_for("the team to form", lambda: srv.get("/api/snapshot")["phase"]
                         == "escorting", timeout_s=60)
            # the mission clock is the vehicles' (3x the wall clock), and the control loop
            # ticks at 10 Hz of it: 30 ticks per wall second
            h0, wall0 = srv.get("/api/health"), time.monotonic()
            time.sleep(3.0)
            h1, wall1 = srv.get("/api/health"), time.monotonic()
            mission_s = h1["mission_time_s"] - h0["mission_time_s"]
            ticks = h1["control_loop"]["ticks"] - h0["control_loop"]["ticks"]
            assert 2.4 <= mission_s / (wall1 - wall0) <= 3.3
            assert 8.0 <= ticks / mission_s <= 11.0, (ticks, mission_s)
            fleet = srv.get("/api/fleet")
            assert [u["id"] for u in fleet] == ["uav-1", "uav-2", "uav-3", "uav-4"]
            assert all(u["in_air"] and u["link_ok"] for u in fleet)
            assert srv.get("/api/convoy")["rover_ids"] == ["rover-1"]
            code = stop(srv.process)
            out = srv.process.stdout.read() if srv.process.stdout else ""
        assert code == 0 and "Traceback" not in out, out
    finally:
        stop(sim)
