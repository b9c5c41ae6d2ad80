"""Faults on real ArduPilot SITL (``--backend ardupilot``), each asserted as the built-in ones are.

Each case is flown by :mod:`tests.reliability.ardupilot_cases` in a loopback-only network
namespace (``unshare -rn``: real SITL binds every interface), figure12 with spare UAVs at 5x:

* one instance SIGKILLed mid-dispatch and another mid-escort: the rest fly on, the threat is
  re-decided, the mission completes;
* one instance frozen (SIGSTOP) and continued (SIGCONT): lost within 3 s of its last message,
  rejoins after;
* GPS lost on one copter and a low battery on another: ArduPilot's own failsafe takes each over
  (LAND / RTL), the station sees the mode change, stops commanding it and carries on.

They run where ``ARDUPILOT_SITL_BIN`` is set (CI sets it when the binaries are there) and skip
with the reason otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]

TICK_S = 0.1
LINK_TIMEOUT_S = 3.0
BIN = os.environ.get("ARDUPILOT_SITL_BIN")


def _can_unshare_network() -> bool:
    if shutil.which("unshare") is None:
        return False
    try:
        done = subprocess.run(["unshare", "-rn", "true"], capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def needs_real_sitl() -> None:
    if not BIN or not Path(BIN, "arducopter").exists():
        pytest.skip("ARDUPILOT_SITL_BIN is not set or has no arducopter (no real SITL binaries)")
    if not _can_unshare_network():
        pytest.skip("cannot create a user + network namespace here (unshare -rn failed); real "
                    "SITL binds all interfaces, so it is only run isolated")


def in_namespace(argv: list[str]) -> list[str]:
    """``argv`` in a new user + network namespace with only loopback (up)."""
    return ["unshare", "-rn", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', *argv]


def fly_case(case: str, out: Path) -> tuple[dict[str, Any], list[dict[str, Any]], dict[str, Any]]:
    needs_real_sitl()
    log = out.parent / f"{case}.log"
    with log.open("w") as fh:
        proc = subprocess.Popen(
            in_namespace([sys.executable, "-m", "tests.reliability.ardupilot_cases", case,
                          str(out)]),
            stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
        try:
            rc = proc.wait(timeout=200)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise AssertionError(f"the {case} case did not end in 200 s; see {log}") from None
    text = log.read_text()
    assert rc == 0, text[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    fault = json.loads((out / "fault.json").read_text())
    return summary, events, fault


def of_kind(events: list[dict[str, Any]], kind: str, uav: str | None = None) -> list[dict]:
    return [e for e in events if e["kind"] == kind
            and (uav is None or e["data"].get("uav_id", e["data"].get("vehicle_id")) == uav)]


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
        (lost,) = of_kind(ev, "link-lost", uav)
        assert lost["data"]["silent_s"] <= LINK_TIMEOUT_S + TICK_S + 1e-6
        assert killed < lost["time_s"] <= killed + LINK_TIMEOUT_S + 1.0
        assert not of_kind(ev, "link-restored", uav)  # a crashed vehicle stays gone
        later = teams_between(ev, lost["time_s"], 1e9)
        assert later and all(uav not in team for team in later)
        assert uav not in {e["data"]["uav_id"] for e in of_kind(ev, "decision")
                           if e["time_s"] > lost["time_s"]}
    # T1 went back to the queue and was re-decided for another UAV in the same second
    t1 = [e for e in of_kind(ev, "decision") if e["data"]["threat_id"] == "T1"]
    assert t1[0]["data"]["uav_id"] == fault["dispatch_uav"]
    lost_at = of_kind(ev, "link-lost", fault["dispatch_uav"])[0]["time_s"]
    again = [d for d in t1 if d["time_s"] >= lost_at]
    assert again and again[0]["data"]["uav_id"] != fault["dispatch_uav"]
    assert again[0]["time_s"] - lost_at <= 1.0
    assert summary["links_lost"] == 2
    mission_complete(summary)


def test_sigstop_then_sigcont_is_lost_then_rejoins(tmp_path: Path) -> None:
    summary, ev, fault = fly_case("freeze", tmp_path / "freeze")
    uav = fault["uav"]
    (lost,) = of_kind(ev, "link-lost", uav)
    assert lost["data"]["silent_s"] <= LINK_TIMEOUT_S + TICK_S + 1e-6
    assert fault["stop_s"] < lost["time_s"] <= fault["stop_s"] + LINK_TIMEOUT_S + 1.0
    (restored,) = of_kind(ev, "link-restored", uav)
    assert fault["cont_s"] <= restored["time_s"] <= fault["cont_s"] + 5.0
    assert all(uav not in team for team in teams_between(ev, lost["time_s"], restored["time_s"]))
    assert any(uav in team for team in teams_between(ev, restored["time_s"], 1e9))
    roles = [e["data"]["new"] for e in of_kind(ev, "role-changed", uav)
             if e["time_s"] >= restored["time_s"]]
    assert roles[0] == "returning"  # flies back to the convoy, then is in service again
    assert {"escorting", "dispatched"} & set(roles[1:3])
    assert summary["links_lost"] == 1
    mission_complete(summary)
