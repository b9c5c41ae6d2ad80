"""A real ``gcs serve`` in a child process on 127.0.0.1 (a free port), for the API's tests."""

from __future__ import annotations

import contextlib
import itertools
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

from gcs.geo import EnuPoint, GeoPoint, LocalFrame

TOKEN = "test-operator-token-0123456789"
START_TIMEOUT_S = 30.0
SHED_RETRY_S = 10.0


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Server:
    url: str
    process: subprocess.Popen[str]
    client: httpx.Client
    frame: LocalFrame

    @property
    def auth(self) -> dict[str, str]:
        return {"Authorization": f"Bearer {TOKEN}"}

    def get(self, path: str, **kw: Any) -> Any:
        """GET, retried (at most 10 s) while the server sheds load with 503 + Retry-After, as a
        client is told to: on a busy CI machine reads are shed now and then."""
        deadline = time.monotonic() + SHED_RETRY_S
        r = self.client.get(path, **kw)
        while r.status_code == 503 and "retry-after" in r.headers and (
                time.monotonic() < deadline):
            time.sleep(0.5)
            r = self.client.get(path, **kw)
        assert r.status_code == 200, r.text
        return r.json()

    def to_geo(self, x_m: float, y_m: float) -> dict[str, float]:
        g = self.frame.to_geo(EnuPoint(x_m, y_m, 0.0))
        return {"lat_deg": g.lat_deg, "lon_deg": g.lon_deg}

    def to_enu(self, coords: list[float]) -> EnuPoint:
        return self.frame.to_enu(GeoPoint(coords[1], coords[0], coords[2]))

    def wait_for(self, what: str, predicate: Callable[[], Any], timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            value = predicate()
            if value:
                return value
            time.sleep(0.1)
        raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@contextlib.contextmanager
def running_server(tmp: Path, *, speedup: float = 5.0, env: dict[str, str] | None = None,
                   args: tuple[str, ...] = (), global_args: tuple[str, ...] = (),
                   port: int | None = None) -> Iterator[Server]:
    """``gcs [global_args] serve --port P [args]`` with the token ``TOKEN`` (unless ``env``
    sets ``GCS_API_TOKEN`` to "", then it is generated and read from the first output lines);
    ``P`` a free port unless given (a restart on the same port)."""
    port = port or free_port()
    full_env = {**os.environ, "GCS_API_TOKEN": TOKEN, "GCS_DATABASE": str(tmp / "mission.db"),
                "GCS_SPEEDUP": str(speedup), **(env or {})}
    full_env.pop("GCS_CONFIG", None)
    if not full_env["GCS_API_TOKEN"]:
        del full_env["GCS_API_TOKEN"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", *global_args, "serve", "--port", str(port), *args],
        env=full_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    url = f"http://127.0.0.1:{port}"
    client = httpx.Client(base_url=url, timeout=10.0)
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            if proc.poll() is not None:
                out = proc.stdout.read() if proc.stdout else ""
                raise AssertionError(f"gcs serve exited: {out}")
            with contextlib.suppress(httpx.TransportError):
                r = client.get("/api/health")
                if r.status_code == 200 and r.json()["status"] == "ok":
                    break
            if time.monotonic() > deadline:
                raise AssertionError("gcs serve did not answer within 30 s")
            time.sleep(0.1)
        origin = client.get("/api/mission", headers={"Authorization": f"Bearer {TOKEN}"}).json()[
            "origin"]
        frame = LocalFrame(GeoPoint(origin["lat_deg"], origin["lon_deg"], origin["alt_m"]))
        yield Server(url, proc, client, frame)
    finally:
        client.close()
        stop(proc)


def stop(proc: subprocess.Popen[str], timeout_s: float = 15.0) -> int:
    """Ctrl-C (SIGINT) and wait; kill only if it does not stop in time."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    return int(proc.returncode)


def point_ahead_of_convoy(server: Server, ahead_m: float, offset_m: float = 0.0) -> EnuPoint:
    """A point ``ahead_m`` along the convoy's route from where it is (``offset_m`` to its left)."""
    convoy = server.get("/api/convoy", headers=server.auth)
    route = [server.to_enu(c) for c in convoy["route"]["coordinates"]]
    s = convoy["progress_m"] + ahead_m
    for a, b in itertools.pairwise(route):
        seg = a.distance_xy_m(b)
        if s <= seg:
            ux, uy = (b.x_m - a.x_m) / seg, (b.y_m - a.y_m) / seg
            return EnuPoint(a.x_m + ux * s - uy * offset_m, a.y_m + uy * s + ux * offset_m)
        s -= seg
    raise AssertionError(f"the route is shorter than {ahead_m} m ahead of the convoy")


def is_problem(r: httpx.Response, status: int) -> dict[str, Any]:
    assert r.status_code == status, (r.status_code, r.text)
    assert r.headers["content-type"].startswith("application/problem+json"), r.headers
    body: dict[str, Any] = r.json()
    assert body["status"] == status
    assert isinstance(body["detail"], str) and len(body["detail"]) > 10
    return body
