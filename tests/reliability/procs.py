"""Child processes for the reliability tests: the built-in simulator (``python -m sitl``) and
``gcs serve --connect`` attached to it, each in its own process group so that a SIGKILL takes
everything it started and nothing else."""

from __future__ import annotations

import contextlib
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx

TOKEN = "reliability-operator-token-0123456789"
_TCP = re.compile(r"tcp://127\.0\.0\.1:(\d+)")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def kill_group(proc: subprocess.Popen[str], sig: int = signal.SIGKILL) -> None:
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, sig)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5)


@contextlib.contextmanager
def simulator(vehicles: str, speedup: float, home: str) -> Iterator[list[str]]:
    """The built-in simulator on OS-chosen ports; yields ``tcpout://`` addresses."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--vehicles", vehicles, f"--home={home}",
         "--speedup", f"{speedup:g}", "--tcp-base-port", "0", "--udp-base-port", "0",
         "--position-delay", "1"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        start_new_session=True,
    )
    n = sum(int(part.split(":")[1]) for part in vehicles.split(","))
    try:
        assert proc.stdout is not None
        ports: list[str] = []
        deadline = time.monotonic() + 30.0
        while len(ports) < n and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                raise AssertionError("the simulator stopped before printing its addresses")
            ports += _TCP.findall(line)
        assert len(ports) == n, "the simulator did not print its addresses in 30 s"
        yield [f"tcpout://127.0.0.1:{p}" for p in ports]
    finally:
        kill_group(proc, signal.SIGTERM)


@dataclass
class Serve:
    process: subprocess.Popen[str]
    url: str
    started_wall_s: float

    @property
    def auth(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {TOKEN}"}


def start_serve(db: Path, scenario: Path, connect: list[str], log: Path) -> Serve:
    """``gcs serve --connect ...`` in its own process group (does not wait for it)."""
    port = free_port()
    env = {**os.environ, "GCS_API_TOKEN": TOKEN}
    env.pop("GCS_CONFIG", None)
    out = log.open("a")
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "serve", "--port", str(port), "--database", str(db),
         "--scenario", str(scenario), "--connect", *connect],
        env=env, stdout=out, stderr=subprocess.STDOUT, text=True, start_new_session=True,
    )
    out.close()
    return Serve(proc, f"http://127.0.0.1:{port}", time.monotonic())


class PortTaken(Exception):
    """``gcs serve`` found its port taken between our choice and its bind (exit code 2)."""


def wait_healthy(serve: Serve, client: httpx.Client, timeout_s: float = 40.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if serve.process.poll() is not None:
            if serve.process.returncode == 2:
                raise PortTaken(serve.url)
            raise AssertionError(f"gcs serve exited with {serve.process.returncode}")
        with contextlib.suppress(httpx.TransportError):
            r = client.get(f"{serve.url}/api/health", timeout=2.0)
            if r.status_code == 200 and r.json()["status"] == "ok":
                return
        time.sleep(0.05)
    raise AssertionError(f"gcs serve did not answer within {timeout_s:g} s")
