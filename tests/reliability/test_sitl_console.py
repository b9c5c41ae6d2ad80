"""The simulator's console (``python -m sitl`` standard input) applies every fault line, also
several written at once (the station's flown runs write a tick's faults together)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

pytestmark = pytest.mark.timeout(60)
ROUNDS = 6


def test_every_line_of_one_write_is_applied() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--vehicles", "copter:2", "--tcp-base-port", "0",
         "--udp-base-port", "0", "--no-wait"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        assert proc.stdout is not None and proc.stdin is not None
        for _ in range(2):  # its two address lines: it is up
            assert "sysid" in proc.stdout.readline()
        for i in range(ROUNDS):  # each round: three lines in one write
            proc.stdin.write(f"loss:1:{i}:{i}\nloss:2:{i}:{i}\nlatency:1:0.{i}\n")
            proc.stdin.flush()
            time.sleep(0.3)
        time.sleep(0.5)
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=15)
    applied = [line for line in err.splitlines() if line.startswith("ok: ")]
    expected = [f"ok: {x}" for i in range(ROUNDS)
                for x in (f"loss:1:{i}:{i}", f"loss:2:{i}:{i}", f"latency:1:0.{i}")]
    assert applied == expected, err
