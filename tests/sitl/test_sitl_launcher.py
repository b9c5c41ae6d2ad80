"""``python -m sitl``: prints each vehicle's addresses, serves MAVLink there, applies fault
switches from the command line and from standard input, and stops cleanly on SIGINT."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from tests.sitl.sim_support import free_port_block

pytestmark = pytest.mark.timeout(60)
LINE = re.compile(r"^(copter|plane|rover) sysid (\d+): tcp://127\.0\.0\.1:(\d+) "
                  r"udp://127\.0\.0\.1:(\d+)$")


def _start(*args: str) -> tuple[subprocess.Popen[str], int]:
    base = free_port_block(4)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--tcp-base-port", str(base), "--udp-base-port",
         str(base + 5), *args],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    return proc, base


def _heartbeats(port: int, seconds: float) -> list[int]:
    """System ids of the heartbeats received on a TCP connection within `seconds`."""
    parser = mav.MAVLink(None, 255, 190)
    parser.robust_parsing = True
    seen: list[int] = []
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.settimeout(0.2)
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                data = s.recv(4096)
            except TimeoutError:
                continue
            if not data:
                break
            seen += [m.get_srcSystem() for m in parser.parse_buffer(data) or []
                     if m.get_type() == "HEARTBEAT"]
    return seen


def _stop(proc: subprocess.Popen[str]) -> tuple[int, str]:
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=10)
    return proc.returncode, err


def test_launcher_prints_addresses_serves_them_and_stops_on_sigint() -> None:
    proc, base = _start("--vehicles", "copter:2,rover:1", "--speedup", "5")
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline().strip() for _ in range(3)]
        parsed = [LINE.match(line) for line in lines]
        assert all(parsed), lines
        rows = [(m.group(1), int(m.group(2)), int(m.group(3)), int(m.group(4)))
                for m in parsed if m]
        assert rows == [("copter", 1, base, base + 5), ("copter", 2, base + 10, base + 15),
                        ("rover", 3, base + 20, base + 25)]
        assert set(_heartbeats(base + 20, 1.0)) == {3}
    finally:
        code, err = _stop(proc)
    assert code == 0, err
    assert "Traceback" not in err
    with socket.socket() as s:  # the ports were released
        s.bind(("127.0.0.1", base))


def test_launcher_stops_on_sigint_also_when_started_with_sigint_ignored() -> None:
    """A shell's `&` (no job control) starts its commands with SIGINT ignored, and a test run
    started that way passes it on: Ctrl-C must still stop the launcher."""
    base = free_port_block(4)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--vehicles", "copter:1", "--speedup", "5",
         "--tcp-base-port", str(base), "--udp-base-port", str(base + 5)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    try:
        assert proc.stdout is not None
        assert LINE.match(proc.stdout.readline().strip())
        assert set(_heartbeats(base, 1.0)) == {1}
    finally:
        try:
            code, err = _stop(proc)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            raise
    assert code == 0 and "sitl: stopped" in err, err


def test_launcher_fault_switches_from_the_command_line_and_stdin() -> None:
    proc, base = _start("--vehicles", "copter:2", "--speedup", "2", "--fault", "drop:2")
    try:
        assert proc.stdout is not None and proc.stdin is not None
        for _ in range(2):
            proc.stdout.readline()
        assert _heartbeats(base + 10, 1.5) == []  # vehicle 2's link is down from the start
        assert _heartbeats(base, 1.5)
        proc.stdin.write("restore:2\n")
        proc.stdin.flush()
        time.sleep(0.3)
        assert set(_heartbeats(base + 10, 1.5)) == {2}
    finally:
        code, err = _stop(proc)
    assert code == 0, err
    assert "ok: restore:2" in err


def test_launcher_explains_bad_input_in_one_sentence() -> None:
    for args in (["--vehicles", "boat:2"], ["--vehicles", "copter:1", "--home", "1,2,3"],
                 ["--vehicles", "copter:1", "--fault", "drop:7"]):
        done = subprocess.run([sys.executable, "-m", "sitl", *args], capture_output=True,
                              text=True, timeout=20)
        assert done.returncode == 2
        assert done.stderr.startswith("sitl: ") and "Traceback" not in done.stderr
        assert len(done.stderr.strip().splitlines()) == 1


def test_ardupilot_backend_without_binaries_says_how_to_get_them(tmp_path: Path) -> None:
    env = dict(os.environ, ARDUPILOT_SITL_BIN=str(tmp_path), PATH="/nonexistent")
    done = subprocess.run([sys.executable, "-m", "sitl", "--vehicles", "copter:1",
                           "--backend", "ardupilot"], capture_output=True, text=True,
                          timeout=20, env=env)
    assert done.returncode == 1
    assert done.stderr.startswith("sitl: ") and "Traceback" not in done.stderr
    assert "arducopter" in done.stderr


def test_ardupilot_backend_runs_the_binaries_and_leaves_no_orphans(tmp_path: Path) -> None:
    fake = tmp_path / "arducopter"
    pid_file = tmp_path / "pids"
    fake.write_text(f"#!/bin/sh\necho $$ >> {pid_file}\nexec sleep 60\n")
    fake.chmod(0o755)
    env = dict(os.environ, ARDUPILOT_SITL_BIN=str(tmp_path))
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--vehicles", "copter:2", "--backend", "ardupilot",
         "--workdir", str(tmp_path / "work")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline().strip() for _ in range(2)]
        assert lines == ["copter sysid 1: tcp://127.0.0.1:5760",
                         "copter sysid 2: tcp://127.0.0.1:5770"]
        for _ in range(50):
            if pid_file.exists() and len(pid_file.read_text().split()) == 2:
                break
            time.sleep(0.1)
        pids = [int(p) for p in pid_file.read_text().split()]
    finally:
        code, err = _stop(proc)
    assert code == 0, err
    for pid in pids:
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(
            f"/proc/{pid}/status").read_text().lower()
