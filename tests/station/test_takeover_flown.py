"""Takeover flown through MAVSDK: a second ground station switches an escort to LOITER.

On the built-in simulator (in this process) and on real ArduPilot SITL (in a loopback-only
network namespace): the station notices within a second, sends the copter nothing until it is
released (its heartbeats, watched by the second station, stay LOITER), re-phases the team
without it, and takes it back (GUIDED, rejoining the team of three) once released.  Then the
convoy's rover is switched to HOLD from a second station (its driver): noticed within a second,
left in HOLD until released, driving its route (AUTO) again once released.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from sitl.ardupilot import can_isolate

from .takeover_flown import LEFT_ALONE_S, fly

pytestmark = [pytest.mark.e2e]
LOITER = 5
ROVER_HOLD, ROVER_AUTO = 4, 10
REAL_BIN = os.environ.get("ARDUPILOT_SITL_BIN")
ROOT = Path(__file__).resolve().parents[2]


def _check(r: dict[str, Any]) -> None:
    victim = r["victim"]
    assert r["ack_result"] == 0  # the vehicle accepted the second station's mode change
    assert r["takeover_mission_s"] <= 1.0, r  # noticed within a second of the mode change
    # the second station's link keeps its own 1 Hz heartbeat (the station's 4 Hz request, which
    # makes the one-second bound above possible, is per channel, as ArduPilot's streams are)
    assert r["second_station_heartbeats"] >= 10, r
    assert 0.8 <= r["second_station_heartbeat_period_mission_s"] <= 1.25, r
    assert r["setpoints_while_taken_over"] == 0  # never commanded until released
    assert r["modes_while_taken_over"] == [LOITER]  # and never switched back by the station
    assert r["fleet_role_while_taken_over"] == "taken-over"
    ev = r["events"]
    (taken,) = [e for e in ev if e["kind"] == "takeover" and "uav_id" in e["data"]]
    assert taken["data"]["uav_id"] == victim and taken["data"]["mode"] == "LOITER"
    (released,) = [e for e in ev if e["kind"] == "released" and "uav_id" in e["data"]]
    assert released["time_s"] - taken["time_s"] >= LEFT_ALONE_S
    teams = [e["data"]["team"] for e in ev if e["kind"] == "protection-replanned"]
    before = [e["data"]["team"] for e in ev
              if e["kind"] == "protection-replanned" and e["time_s"] < taken["time_s"]]
    during = [e["data"]["team"] for e in ev if e["kind"] == "protection-replanned"
              and taken["time_s"] <= e["time_s"] < released["time_s"]]
    after = [e["data"]["team"] for e in ev
             if e["kind"] == "protection-replanned" and e["time_s"] >= released["time_s"]]
    assert teams and victim in before[-1]
    assert during and all(victim not in t and len(t) == 2 for t in during)  # re-phased
    assert after and victim in after[-1] and len(after[-1]) == 3  # rejoined
    assert r["guided_again"] and r["setpoints_after_release"] > 0
    rv = r["rover"]
    assert rv["driving_before"] and rv["mode_before"] == ROVER_AUTO, rv
    assert rv["ack_result"] == 0 and rv["takeover_mission_s"] <= 1.0, rv
    assert rv["takeover_data"] == {"vehicle_id": rv["rover"], "mode": "HOLD", "role": "convoy"}
    assert rv["snapshot_taken_over"] == [rv["rover"]]
    assert rv["modes_while_taken_over"] == [ROVER_HOLD], rv  # the station did not restart it
    assert rv["auto_again_wall_s"] < 10.0 and rv["taken_over_after_release"] == [], rv
    assert [e["data"]["vehicle_id"] for e in ev
            if e["kind"] == "released" and "vehicle_id" in e["data"]] == [rv["rover"]]


@pytest.mark.timeout(120)
async def test_takeover_on_the_builtin_simulator(tmp_path: Path) -> None:
    _check(await fly("builtin", 4.0, tmp_path))



@pytest.mark.timeout(240)
@pytest.mark.skipif(not REAL_BIN or not Path(REAL_BIN).is_dir(),
                    reason="ARDUPILOT_SITL_BIN is not set or absent (no real SITL binaries)")
def test_takeover_on_real_arducopter_sitl(tmp_path: Path) -> None:
    if not can_isolate():
        pytest.skip("cannot create a user + network namespace (unshare -rn failed); real SITL "
                    "binds all interfaces, so it is only run isolated")
    cmd = ["unshare", "-rn", "sh", "-c",
           'ip link set lo up && exec "$0" -m tests.station.takeover_flown ardupilot 4 "$1"',
           sys.executable, str(tmp_path)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=230, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    line = next(x for x in done.stdout.splitlines() if x.startswith("RESULT "))
    _check(json.loads(line[len("RESULT "):]))
