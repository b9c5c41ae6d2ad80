"""A run whose simulator dies, and SIGINT / SIGTERM, against the real commands (child processes).

* ``gcs run`` whose built-in simulator is SIGKILLed mid-escort ends within seconds with one
  error sentence and exit code 1, and writes its report (``phase``, ``end_reason``, events with
  every link lost, trajectory, plots);
* ``gcs run`` stopped by SIGTERM mid-flight or SIGINT during its start-up stops within a few
  seconds (exit 143 / 130), writes its report when it had one to write, leaves no simulator
  behind, and prints no "Sending message failed" burst;
* ``gcs serve`` stopped by SIGTERM while it runs or during its start-up: the same;
* ``gcs serve`` whose simulator is SIGKILLed keeps serving and shows it: every UAV lost, the
  simulator's exit as an event.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from tests.reliability.procs import TOKEN, free_port, kill_group

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(150)]

ROOT = Path(__file__).resolve().parents[2]
FIGURE12 = ROOT / "scenarios" / "figure12.toml"


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # as in a terminal (a shell's `&` ignores it)


def start(argv: list[str], log: Path, env: dict[str, str] | None = None
          ) -> subprocess.Popen[bytes]:
    return subprocess.Popen([sys.executable, "-m", "gcs", *argv], stdout=log.open("wb"),
                            stderr=subprocess.STDOUT, start_new_session=True,
                            preexec_fn=_default_sigint, env=env, cwd=ROOT)


def children(pid: int) -> list[int]:
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                stat = Path(f"/proc/{entry}/stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(entry))
    return out


def simulator_of(pid: int) -> int | None:
    for child in children(pid):
        try:
            cmd = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"run_module('sitl'" in cmd:
            return child
    return None


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_for(what: str, check, timeout_s: float):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        got = check()
        if got:
            return got
        time.sleep(0.1)
    raise AssertionError(f"{what} within {timeout_s:g} s")


# After a signal: the vehicles, MAVSDK and the simulator are closed within SIM_STOPPED_S, the
# report is written after that (its plots take a few seconds on a loaded machine: importing
# matplotlib alone took 2.5 s at load 18 on this 2-core machine), the process ends within
# EXITED_S.
SIM_STOPPED_S = 6.0
EXITED_S = 15.0


def stopped_within(proc: subprocess.Popen[bytes], timeout_s: float,
                   sim: int | None = None) -> tuple[int, float, float | None]:
    """(exit code, seconds until the process ended, seconds until ``sim`` was gone)."""
    t0 = time.monotonic()
    sim_gone: float | None = None
    while time.monotonic() - t0 < timeout_s:
        if sim is not None and sim_gone is None and not alive(sim):
            sim_gone = time.monotonic() - t0
        rc = proc.poll()
        if rc is not None:
            return rc, time.monotonic() - t0, sim_gone
        time.sleep(0.05)
    kill_group(proc)  # type: ignore[arg-type]
    raise AssertionError(f"still running {timeout_s:g} s after the signal")


def no_send_failure_burst(log: Path) -> None:
    text = log.read_text(errors="replace")
    assert text.count("Sending message failed") <= 2, text[-2000:]


def report(out: Path) -> tuple[dict, list[dict]]:
    for name in ("summary.json", "events.jsonl", "trajectory.csv", "trajectories.png",
                 "fuel.png", "coverage.png"):
        assert (out / name).exists(), name
    summary = json.loads((out / "summary.json").read_text())
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    return summary, events


def escorting(out: Path, log: Path, proc: subprocess.Popen[bytes]) -> None:
    """Wait until the run's database says the team formed (the mission is flying)."""
    import sqlite3

    def formed() -> bool:
        assert proc.poll() is None, log.read_text()[-2000:]
        try:
            with sqlite3.connect(f"file:{out / 'mission.sqlite'}?mode=ro", uri=True) as db:
                return bool(db.execute(
                    "SELECT 1 FROM events WHERE kind = 'team-formed'").fetchone())
        except sqlite3.Error:
            return False

    wait_for("the team formed", formed, 90.0)


def test_gcs_run_whose_simulator_is_killed_ends_with_its_report(tmp_path: Path) -> None:
    out, log = tmp_path / "out", tmp_path / "run.log"
    proc = start(["run", str(FIGURE12), "--out", str(out), "--speedup", "5", "--quiet"], log)
    escorting(out, log, proc)
    sim = simulator_of(proc.pid)
    assert sim is not None
    os.kill(sim, signal.SIGKILL)
    rc, took, _ = stopped_within(proc, 20.0)
    text = log.read_text()
    assert rc == 1, text[-2000:]
    assert took <= EXITED_S
    errors = [line for line in text.splitlines() if line.startswith("gcs: error: ")]
    assert errors == [f"gcs: error: the simulator (the built-in simulator, pid {sim}) exited "
                      f"(killed by SIGKILL); the run ended early, its report (so far) is in "
                      f"{out}"]
    summary, events = report(out)
    assert summary["phase"] == "escorting"
    assert summary["end_reason"] == f"the simulator (the built-in simulator, pid {sim}) exited " \
                                    "(killed by SIGKILL)"
    lost = {e["data"]["uav_id"] for e in events if e["kind"] == "link-lost"}
    assert lost == {"uav-1", "uav-2"}
    assert [e for e in events if e["data"].get("simulator_gone")]
    no_send_failure_burst(log)


def test_gcs_run_stops_on_sigterm_mid_flight_with_its_report(tmp_path: Path) -> None:
    out, log = tmp_path / "out", tmp_path / "run.log"
    proc = start(["run", str(FIGURE12), "--out", str(out), "--speedup", "5", "--quiet"], log)
    escorting(out, log, proc)
    sim = simulator_of(proc.pid)
    assert sim is not None
    proc.send_signal(signal.SIGTERM)
    rc, took, sim_gone = stopped_within(proc, 20.0, sim)
    text = log.read_text()
    assert rc == 128 + signal.SIGTERM, text[-2000:]
    assert sim_gone is not None and sim_gone <= SIM_STOPPED_S and took <= EXITED_S
    assert f"gcs: stopped by SIGTERM; the run was stopped and its report (so far) is in {out}" \
        in text
    summary, _ = report(out)
    assert summary["end_reason"] == "stopped by SIGTERM" and summary["phase"] == "escorting"
    assert not alive(sim)
    no_send_failure_burst(log)


def test_gcs_run_stops_on_sigint_during_its_start_up(tmp_path: Path) -> None:
    out, log = tmp_path / "out", tmp_path / "run.log"
    proc = start(["run", str(FIGURE12), "--out", str(out), "--speedup", "5", "--quiet"], log)
    sim = wait_for("the simulator started", lambda: simulator_of(proc.pid), 30.0)
    proc.send_signal(signal.SIGINT)
    rc, took, sim_gone = stopped_within(proc, 20.0, sim)
    text = log.read_text()
    assert rc == 128 + signal.SIGINT, text[-2000:]
    assert sim_gone is not None and sim_gone <= SIM_STOPPED_S and took <= EXITED_S
    assert "gcs: stopped by SIGINT" in text and "Traceback" not in text
    assert not alive(sim)


def _serve(tmp_path: Path) -> tuple[subprocess.Popen[bytes], str, Path]:
    port = free_port()
    log = tmp_path / "serve.log"
    env = {**os.environ, "GCS_API_TOKEN": TOKEN}
    env.pop("GCS_CONFIG", None)
    proc = start(["serve", "--port", str(port), "--database", str(tmp_path / "m.sqlite"),
                  "--scenario", str(FIGURE12), "--speedup", "5"], log, env)
    return proc, f"http://127.0.0.1:{port}", log


def _healthy(proc: subprocess.Popen[bytes], url: str, log: Path) -> None:
    def ok() -> bool:
        assert proc.poll() is None, log.read_text()[-2000:]
        try:
            return httpx.get(f"{url}/api/health", timeout=2.0).status_code == 200
        except httpx.TransportError:
            return False

    wait_for("gcs serve answered", ok, 60.0)


def test_gcs_serve_stops_on_sigterm_while_running_and_during_start_up(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    proc, url, log = _serve(tmp_path / "a")
    _healthy(proc, url, log)
    sim = simulator_of(proc.pid)
    assert sim is not None
    time.sleep(2.0)  # flying
    proc.send_signal(signal.SIGTERM)
    rc, took, sim_gone = stopped_within(proc, 20.0, sim)
    text = log.read_text()
    assert rc == 0, text[-2000:]  # an operator's (or a service manager's) normal stop
    assert "gcs serve: stopped (station and vehicles closed)" in text
    assert sim_gone is not None and sim_gone <= SIM_STOPPED_S and took <= EXITED_S
    no_send_failure_burst(log)

    (tmp_path / "b").mkdir()
    proc, url, log = _serve(tmp_path / "b")
    sim = wait_for("the simulator started", lambda: simulator_of(proc.pid), 30.0)
    proc.send_signal(signal.SIGTERM)
    rc, took, sim_gone = stopped_within(proc, 20.0, sim)
    text = log.read_text()
    assert rc == 128 + signal.SIGTERM, text[-2000:]
    assert "gcs serve: stopped by SIGTERM during its start-up" in text
    assert "Traceback" not in text
    assert sim_gone is not None and sim_gone <= SIM_STOPPED_S and took <= EXITED_S


def test_gcs_serve_whose_simulator_is_killed_keeps_serving_and_shows_it(tmp_path: Path) -> None:
    proc, url, log = _serve(tmp_path)
    try:
        _healthy(proc, url, log)
        auth = {"Authorization": f"Bearer {TOKEN}"}
        wait_for("the UAVs in the air", lambda: all(
            u["in_air"] for u in httpx.get(f"{url}/api/fleet", headers=auth).json()), 60.0)
        sim = simulator_of(proc.pid)
        assert sim is not None
        os.kill(sim, signal.SIGKILL)
        fleet = wait_for("every UAV lost", lambda: (lambda f: f if all(
            u["role"] == "lost" for u in f) else None)(
            httpx.get(f"{url}/api/fleet", headers=auth).json()), 15.0)
        assert {u["id"] for u in fleet} == {"uav-1", "uav-2"}
        events = httpx.get(f"{url}/api/events", params={"kind": "vehicle-error", "limit": 100},
                           headers=auth).json()
        gone = [e for e in events if "simulator" in e["message"] and "exited" in e["message"]]
        assert gone and "killed by SIGKILL" in gone[0]["message"]
        assert httpx.get(f"{url}/api/health").status_code == 200  # still serving
        assert proc.poll() is None
    finally:
        proc.send_signal(signal.SIGTERM)
        stopped_within(proc, 20.0)
