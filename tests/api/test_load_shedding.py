"""Load shedding (findings.md F6): past its limits the API refuses at once with 503 +
Retry-After (reads before writes, accepted requests always finished), and the station's control
loop keeps its rate while the API is flooded."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path
from typing import Any

import httpx
import pytest
from starlette.types import Receive, Scope, Send

from gcs.api.shedding import LoadShedder
from tests.api.server import running_server


class Gate:
    """An ASGI app that holds every request until released: requests stay in flight."""

    def __init__(self) -> None:
        self.open = asyncio.Event()
        self.served: list[str] = []

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        await self.open.wait()
        self.served.append(f"{scope['method']} {scope['path']}")
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"{}"})


def _client(app: Any) -> httpx.AsyncClient:
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://127.0.0.1")


async def test_reads_over_the_in_flight_limit_get_503_writes_later_and_accepted_ones_finish(
) -> None:
    gate = Gate()
    shedder = LoadShedder(gate, max_in_flight=1, max_loop_lag_s=10.0)
    async with _client(shedder) as c:
        first = asyncio.create_task(c.get("/api/snapshot"))  # let in, held
        while shedder.in_flight < 1:
            await asyncio.sleep(0.001)
        r = await c.get("/api/fleet")
        assert r.status_code == 503 and r.headers["retry-after"] == "1"
        assert r.headers["content-type"] == "application/problem+json"
        assert r.json()["status"] == 503 and "1 requests are already" in r.json()["detail"]
        write = asyncio.create_task(c.post("/api/threats", json={}))  # writes: twice the limit
        while shedder.in_flight < 2:
            await asyncio.sleep(0.001)
        assert (await c.delete("/api/threats/T1")).status_code == 503  # now writes too
        health = asyncio.create_task(c.get("/api/health"))  # never shed
        await asyncio.sleep(0.01)
        assert not health.done()
        gate.open.set()
        assert [(await t).status_code for t in (first, write, health)] == [200, 200, 200]
        assert sorted(gate.served) == ["GET /api/health", "GET /api/snapshot", "POST /api/threats"]
        assert shedder.shed == 2 and shedder.in_flight == 0
        assert (await c.get("/api/fleet")).status_code == 200  # the limit is per moment


async def test_a_lagging_loop_sheds_reads_first_then_writes() -> None:
    gate = Gate()
    gate.open.set()
    lag = [0.0]
    wrote: list[int] = []
    shedder = LoadShedder(gate, max_in_flight=100, max_loop_lag_s=0.025,
                          loop_lag_s=lambda: lag[0], after_write=lambda: wrote.append(1))
    async with _client(shedder) as c:
        assert (await c.get("/api/snapshot")).status_code == 200
        lag[0] = 0.040  # over the limit for reads, under twice it for writes
        assert (await c.get("/api/snapshot")).status_code == 200  # but the API is not busy
        shedder._busy_s = 0.5  # as if requests had kept the loop busy for the last 0.5 s
        r = await c.get("/api/snapshot")
        assert r.status_code == 503 and "40 ms late" in r.json()["detail"]
        assert (await c.post("/api/threats", json={})).status_code == 200
        lag[0] = 0.060
        assert (await c.post("/api/threats", json={})).status_code == 503
        assert (await c.get("/api/health")).status_code == 200
    assert wrote == [1]  # the one accepted write, after it finished


async def _flood(port: int, seconds: float, connections: int) -> dict[int, int]:
    """Closed-loop GETs as fast as ``connections`` keep-alive sockets allow."""
    counts: dict[int, int] = {}
    paths = ("/api/snapshot", "/api/fleet", "/api/threats", "/api/events", "/api/protection")
    t0 = time.perf_counter()

    async def one(i: int) -> None:
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            while time.perf_counter() - t0 < seconds:
                path = paths[i % len(paths)]
                writer.write(f"GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n".encode())
                head = (await reader.readuntil(b"\r\n\r\n")).decode("latin-1").split("\r\n")
                length = next(int(h.split(":", 1)[1]) for h in head
                              if h.lower().startswith("content-length:"))
                await reader.readexactly(length)
                status = int(head[0].split()[1])
                counts[status] = counts.get(status, 0) + 1
        finally:
            writer.close()

    async with asyncio.timeout(seconds + 20):
        await asyncio.gather(*(one(i) for i in range(connections)))
    return counts


@pytest.mark.e2e
def test_the_control_loop_keeps_its_rate_while_the_api_is_flooded(tmp_path: Path) -> None:
    """``gcs serve --backend fast`` flooded for 4 s by 64 connections asking as fast as they
    can, with a 10 ms loop-lag limit: it sheds (503s), and its control loop keeps ~10 Hz."""
    env = {"GCS_BACKEND": "fast", "GCS_MAX_LOOP_LAG_MS": "10", "GCS_MAX_REQUESTS_IN_FLIGHT": "8"}
    with running_server(tmp_path, speedup=1.0, env=env) as srv:
        time.sleep(1.0)
        counts = asyncio.run(_flood(int(srv.url.rsplit(":", 1)[1]), 4.0, 64))
        loop = srv.get("/api/health", params={"window_s": 4.0})["control_loop"]
    assert counts.get(503, 0) > 0 and counts.get(200, 0) > 0, counts
    assert set(counts) <= {200, 503}, counts
    assert loop["rate_hz"] >= 9.5, (loop, counts)


@pytest.mark.parametrize("bad", [{"max_requests_in_flight": 0}, {"max_loop_lag_ms": 0}])
def test_the_limits_are_checked_settings(bad: dict[str, Any], tmp_path: Path) -> None:
    from gcs.errors import InputError
    from gcs.settings import load_settings

    with pytest.raises(InputError, match=next(iter(bad))):
        load_settings(**bad)
