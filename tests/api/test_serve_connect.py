"""``gcs serve --connect``: attach to vehicles that already run (here ``python -m sitl``)."""

from __future__ import annotations

import subprocess
import sys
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
        with running_server(tmp_path, args=("--connect", *addresses)) as srv:
            assert srv.get("/api/mission")["station"] == "attached: 5 vehicles"
            srv.wait_for("the team to form", lambda: srv.get("/api/snapshot")["phase"]
                         == "escorting", timeout_s=60)
            fleet = srv.get("/api/fleet")
            assert [u["id"] for u in fleet] == ["uav-1", "uav-2", "uav-3", "uav-4"]
            assert all(u["in_air"] and u["link_ok"] for u in fleet)
            assert srv.get("/api/convoy")["rover_ids"] == ["rover-1"]
            code = stop(srv.process)
            out = srv.process.stdout.read() if srv.process.stdout else ""
        assert code == 0 and "Traceback" not in out, out
    finally:
        stop(sim)
