"""Faults on real ArduPilot SITL (``--backend ardupilot``), each asserted as the built-in ones are.

Each case is flown by :mod:`tests.reliability.ardupilot_cases` in a loopback-only network
namespace (``unshare -rn``: real SITL binds every interface), figure12 with spare UAVs at 5x:

* one instance SIGKILLed mid-dispatch and another mid-escort: the rest fly on, the threat is
  re-decided, the mission completes;
* one instance frozen (SIGSTOP) and continued (SIGCONT): lost within 3 s of its last message,
  rejoins after;
* GPS lost on one copter and a low battery on another: ArduPilot's own failsafe takes each over
  (LAND / RTL), the station sees the mode change, stops commanding it and carries on;
* the station (``gcs serve --connect``) SIGKILLed and restarted against vehicles that kept
  flying.

They run where ``ARDUPILOT_SITL_BIN`` is set (CI sets it when the binaries are there) and skip
with the reason otherwise.  The freeze and the failsafes have built-in twins (``builtin``: the
same case on the built-in simulator at 10x, its ``freeze:K`` / ``thaw:K`` switches and its own
ArduPilot failsafes, asserted exactly the same way), which run everywhere.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from sitl.ardupilot import can_isolate

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

LINK_TIMEOUT_S = 3.0
# a link is checked once a tick, at the tick's mission time: the vehicles' clock, which moves on
# as their messages arrive (in steps that are not always one tick: 3.14 s of silence was once
# measured at detection on real SITL at 5x); the station declares it lost in the last tick
# before its silence would pass the timeout (gcs.station.safety.ClockSteps), so within 3 s
DETECTED_WITHIN_S = LINK_TIMEOUT_S + 1e-6
BIN = os.environ.get("ARDUPILOT_SITL_BIN")



def needs_real_sitl() -> None:
    if not BIN or not Path(BIN, "arducopter").exists():
        pytest.skip("ARDUPILOT_SITL_BIN is not set or has no arducopter (no real SITL binaries)")
    if not can_isolate():
        pytest.skip("cannot create a user + network namespace here (unshare -rn failed); real "
                    "SITL binds all interfaces, so it is only run isolated")


def in_namespace(argv: list[str]) -> list[str]:
    """``argv`` in a new user + network namespace with only loopback (up)."""
    return ["unshare", "-rn", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', *argv]


def fly_case(case: str, out: Path, report: bool = True, backend: str = "ardupilot"
             ) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    argv = [sys.executable, "-m", "tests.reliability.ardupilot_cases", case, str(out), backend]
    if backend == "ardupilot":
        needs_real_sitl()
        argv = in_namespace(argv)
    log = out.parent / f"{case}.log"
    with log.open("w") as fh:
        proc = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT,
                                start_new_session=True)
        try:
            rc = proc.wait(timeout=200)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise AssertionError(f"the {case} case did not end in 200 s; see {log}") from None
    text = log.read_text()
    assert rc == 0, text[-3000:]
    fault = json.loads((out / "fault.json").read_text())
    if not report:
        return {}, [], fault
    summary = json.loads((out / "summary.json").read_text())
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    return summary, events, fault


def of_kind(events: list[dict[str, Any]], kind: str, uav: str | None = None) -> list[dict]:
    return [e for e in events if e["kind"] == kind
            and (uav is None or e["data"].get("uav_id", e["data"].get("vehicle_id")) == uav)]


def first_after(events: list[dict[str, Any]], t_s: float) -> dict[str, Any]:
    """The first of ``events`` after ``t_s`` (the fault's; a whole-fleet link loss of the
    station's own making on a loaded machine may come before it: docs/reliability.md, F12)."""
    later = [e for e in events if e["time_s"] > t_s]
    assert later, f"none after {t_s:.1f} s: {events}"
    return later[0]


def teams_between(events: list[dict[str, Any]], t0: float, t1: float) -> list[list[str]]:
    return [e["data"]["team"] for e in of_kind(events, "protection-replanned")
            if t0 <= e["time_s"] < t1]


def mission_complete(summary: dict[str, Any]) -> None:
    assert summary["phase"] == "complete", summary["end_reason"]
    assert summary["threats_cleared"] == 1 and summary["threats_persistent"] == 1
    assert summary["threats_open"] == 0 and summary["threats_not_inspected_in_time"] == 0


def test_sigkill_mid_dispatch_and_mid_escort(tmp_path: Path) -> None:
    summary, ev, fault = fly_case("kill", tmp_path / "kill")
    for which in ("dispatch", "escort"):
        uav, killed = fault[f"{which}_uav"], fault[f"{which}_kill_s"]
        (exited,) = [e for e in of_kind(ev, "vehicle-error", uav) if e["data"].get("exited")]
        assert exited["data"]["exited"] == "killed by SIGKILL"
        assert exited["time_s"] >= killed
        lost = first_after(of_kind(ev, "link-lost", uav), killed)
        assert lost["data"]["silent_s"] <= DETECTED_WITHIN_S
        assert lost["time_s"] <= killed + LINK_TIMEOUT_S + 1.0
        # a crashed vehicle stays gone
        assert not [e for e in of_kind(ev, "link-restored", uav) if e["time_s"] > killed]
        later = teams_between(ev, lost["time_s"], 1e9)
        assert later and all(uav not in team for team in later)
        assert uav not in {e["data"]["uav_id"] for e in of_kind(ev, "decision")
                           if e["time_s"] > lost["time_s"]}
    # T1 went back to the queue and was re-decided for another UAV in the same second
    t1 = [e for e in of_kind(ev, "decision") if e["data"]["threat_id"] == "T1"]
    assert t1[0]["data"]["uav_id"] == fault["dispatch_uav"]
    lost_at = first_after(of_kind(ev, "link-lost", fault["dispatch_uav"]),
                          fault["dispatch_kill_s"])["time_s"]
    again = [d for d in t1 if d["time_s"] >= lost_at]
    assert again and again[0]["data"]["uav_id"] != fault["dispatch_uav"]
    assert again[0]["time_s"] - lost_at <= 1.0
    mission_complete(summary)


@pytest.mark.parametrize("backend", ["builtin", "ardupilot"])
def test_sigstop_then_sigcont_is_lost_then_rejoins(tmp_path: Path, backend: str) -> None:
    summary, ev, fault = fly_case("freeze", tmp_path / "freeze", backend=backend)
    uav = fault["uav"]
    lost = first_after(of_kind(ev, "link-lost", uav), fault["stop_s"])
    assert lost["data"]["silent_s"] <= DETECTED_WITHIN_S
    assert lost["time_s"] <= fault["stop_s"] + LINK_TIMEOUT_S + 1.0
    restored = first_after(of_kind(ev, "link-restored", uav), lost["time_s"])
    assert fault["cont_s"] <= restored["time_s"] <= fault["cont_s"] + 5.0  # not while frozen
    assert all(uav not in team for team in teams_between(ev, lost["time_s"], restored["time_s"]))
    assert any(uav in team for team in teams_between(ev, restored["time_s"], 1e9))
    roles = [e["data"]["new"] for e in of_kind(ev, "role-changed", uav)
             if e["time_s"] >= restored["time_s"]]
    assert roles[0] == "returning"  # flies back to the convoy, then is in service again
    assert {"escorting", "dispatched"} & set(roles[1:3])
    mission_complete(summary)


@pytest.mark.parametrize("backend", ["builtin", "ardupilot"])
def test_ardupilot_failsafes_take_a_copter_over_and_the_station_carries_on(
    tmp_path: Path, backend: str,
) -> None:
    """GPS off on one escort (ArduCopter's EKF failsafe: LAND), a low battery on another (its
    battery failsafe: RTL): the station sees each mode change as a takeover, stops commanding
    the copter (it stays in the failsafe's mode: nothing switches it back to GUIDED) and flies
    the mission with the others."""
    summary, ev, fault = fly_case("failsafe", tmp_path / "failsafe", backend=backend)
    assert f"{fault['gps_uav']}:SIM_GPS1_ENABLE" in fault["params_confirmed"]
    assert f"{fault['battery_uav']}:SIM_BATT_VOLTAGE" in fault["params_confirmed"]
    for uav, at, modes_expected in ((fault["gps_uav"], fault["gps_s"], {"LAND"}),
                                    (fault["battery_uav"], fault["battery_s"], {"RTL", "LAND"})):
        modes = [(t, mode) for t, mode in fault["modes"][uav] if t >= at]
        assert modes and modes[0][1] in modes_expected, modes  # ArduPilot's failsafe took it
        changed_at = modes[0][0]
        assert all(mode != "GUIDED" for _, mode in modes), modes  # never taken back
        (taken,) = of_kind(ev, "takeover", uav)
        assert taken["data"]["mode"] == modes[0][1]
        assert changed_at <= taken["time_s"] <= changed_at + 1.0  # noticed within a second
        later = teams_between(ev, taken["time_s"], 1e9)
        assert later and all(uav not in team for team in later)
        assert uav not in {e["data"]["uav_id"] for e in of_kind(ev, "decision")
                           if e["time_s"] > taken["time_s"]}
    mission_complete(summary)


def test_station_sigkilled_and_restarted_against_vehicles_that_kept_flying(
    tmp_path: Path,
) -> None:
    """``gcs serve --connect`` to real SITL, SIGKILLed (its process group) while the team
    escorts and started again on its database 3 s later: the copters kept flying (in the air
    at the restart, not launched again), the mission resumes once and completes with every
    threat resolved."""
    _, _, r = fly_case("restart", tmp_path / "restart", report=False)
    assert r["killed_phase"] == "escorting"
    assert all(r["in_air_at_kill"].values()) and all(r["in_air_after_restart"].values())
    ev = r["events"]
    resumed = of_kind(ev, "station-resumed")
    assert len(resumed) == 1
    after = [e for e in ev if e["seq"] > resumed[0]["seq"]]
    assert not [e for e in after if e["kind"] == "role-changed"
                and e["data"]["new"] == "launching"]  # nobody was launched again
    assert [e for e in after if e["kind"] == "team-formed"]
    assert r["end_phase"] == "complete"
    assert r["end_time_s"] > r["killed_at_s"]
    assert r["threats"] and not [t for t in r["threats"]
                                 if t["state"] in ("detected", "reported", "assigned",
                                                   "inspecting")]
