"""API latency under load: ``python3 -m bench.bench_api``.

Starts ``gcs serve`` (built-in simulator, real time, its own process) on a free loopback port
and drives it from this process with an open-loop load (requests are sent on a fixed schedule;
latency is measured from the *scheduled* time, so a stalled server cannot hide its queue):
a mix of reads (snapshot, fleet, threats, convoy, events, protection), threat reports (each
with a new Idempotency-Key, beside the far end of the road, beyond D) and as many
withdrawals of earlier reports (so the number of open threats, and the station's work per
tick, stays bounded).
For each rate it runs ``RUNS`` times and prints the median p50 / p99, the rate achieved, and
the station's own control-loop rate and jitter over the same window
(``GET /api/health?window_s=...``).  The baseline is the same mix at 20 requests per second,
measured in the same run; ratios are p99 against it.  Bounded: every run has a fixed request
count, each request a 5 s timeout, the whole benchmark a few minutes at most.
Target: p99 < 25 ms at 200 requests per second.

``python3 -m bench.bench_api [builtin|fast]``: the station on the built-in MAVLink simulator
through MAVSDK (default, the flown path) or on in-process simulated vehicles.
"""

from __future__ import annotations

import asyncio
import collections
import itertools
import json
import os
import random
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import httpx

from gcs.geo import EnuPoint, GeoPoint, LocalFrame

TOKEN = "bench-operator-token-0123456789"
RATES_RPS = (20, 200, 1000)  # the first is the baseline
DURATION_S = {20: 4.0, 200: 5.0, 1000: 3.0}
RUNS = 3
REPORT_SHARE = 0.05  # as many withdrawals of earlier reports; the rest are reads
READS = ("/api/snapshot", "/api/fleet", "/api/threats", "/api/convoy",
         "/api/events?limit=50", "/api/protection")
REQUEST_TIMEOUT_S = 5.0
first_detail: dict[str, str] = {}  # the first answer of each kind of error, to print
CONNECTIONS = 32


@dataclass
class RunResult:
    rate_rps: int
    sent: int
    errors: collections.Counter[str]
    p50_ms: float
    p99_ms: float
    achieved_rps: float
    loop_rate_hz: float
    jitter_p50_ms: float
    jitter_p99_ms: float
    lag_p99_ms: float


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _pct(xs: list[float], q: float) -> float:
    ys = sorted(xs)
    return ys[min(len(ys) - 1, int(q * len(ys)))]


class RawClient:
    """A minimal keep-alive HTTP/1.1 client over asyncio streams: a pool of connections, far
    less CPU per request than a full client, so the load generator is not what we measure."""

    def __init__(self, host: str, port: int, connections: int) -> None:
        self.host, self.port, self.size = host, port, connections
        self.pool: asyncio.Queue[tuple[asyncio.StreamReader, asyncio.StreamWriter]] = (
            asyncio.Queue())

    async def open(self) -> None:
        for _ in range(self.size):
            self.pool.put_nowait(await asyncio.open_connection(self.host, self.port))

    async def close(self) -> None:
        while not self.pool.empty():
            _, w = self.pool.get_nowait()
            w.close()

    async def request(self, method: str, path: str, body: bytes = b"",
                      headers: dict[str, str] | None = None) -> tuple[int, bytes]:
        reader, writer = await self.pool.get()
        try:
            head = [f"{method} {path} HTTP/1.1", f"Host: {self.host}:{self.port}",
                    f"Content-Length: {len(body)}"]
            if body:
                head.append("Content-Type: application/json")
            head += [f"{k}: {v}" for k, v in (headers or {}).items()]
            writer.write(("\r\n".join(head) + "\r\n\r\n").encode() + body)
            async with asyncio.timeout(REQUEST_TIMEOUT_S):
                raw = await reader.readuntil(b"\r\n\r\n")
                lines = raw.decode("latin-1").split("\r\n")
                status = int(lines[0].split()[1])
                length = next(int(x.split(":", 1)[1]) for x in lines
                              if x.lower().startswith("content-length:"))
                payload = await reader.readexactly(length)
        except BaseException:
            writer.close()
            self.pool.put_nowait(await asyncio.open_connection(self.host, self.port))
            raise
        self.pool.put_nowait((reader, writer))
        return status, payload


async def _one_run(client: RawClient, rate: int, frame: LocalFrame, rng: random.Random,
                   keys: itertools.count[int], reported: list[str]) -> RunResult:
    n = int(rate * DURATION_S[rate])
    period = 1.0 / rate
    latencies: list[float] = []
    errors: collections.Counter[str] = collections.Counter()
    auth = {"Authorization": f"Bearer {TOKEN}"}
    start = time.perf_counter() + 0.05

    async def fire(i: int) -> None:
        scheduled = start + i * period
        delay = scheduled - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        u = rng.random()
        method, detail = "GET", b""
        try:
            if u < REPORT_SHARE:
                method = "POST"
                g = frame.to_geo(EnuPoint(rng.uniform(620, 680), rng.uniform(300, 440)))
                body = json.dumps({"lat_deg": g.lat_deg, "lon_deg": g.lon_deg}).encode()
                status, detail = await client.request(
                    "POST", "/api/threats", body, {**auth, "Idempotency-Key": f"b-{next(keys)}"})
                ok = status == 201
                if ok:
                    reported.append(json.loads(detail)["id"])
            elif u < 2 * REPORT_SHARE and reported:
                method = "DELETE"
                status, detail = await client.request(
                    "DELETE", f"/api/threats/{reported.pop(0)}", headers=auth)
                ok = status == 200
            else:
                status, detail = await client.request("GET", READS[i % len(READS)])
                ok = status == 200
        except (OSError, TimeoutError, asyncio.IncompleteReadError, ValueError) as exc:
            ok, status = False, type(exc).__name__
        if not ok:
            key = f"{method} {status}"
            if key not in errors and detail:
                first_detail.setdefault(key, detail.decode(errors="replace")[:200])
        latencies.append((time.perf_counter() - scheduled) * 1000.0)
        if not ok:
            errors[f"{method} {status}"] += 1

    await asyncio.gather(*(fire(i) for i in range(n)))
    wall = time.perf_counter() - start
    _, payload = await client.request("GET", f"/api/health?window_s={wall:.3f}")
    health = json.loads(payload)["control_loop"]
    return RunResult(rate, n, errors, _pct(latencies, 0.5), _pct(latencies, 0.99), n / wall,
                     float(health.get("rate_hz", 0.0)), float(health.get("jitter_p50_ms", 0.0)),
                     float(health.get("jitter_p99_ms", 0.0)),
                     float(health.get("loop_lag_p99_ms", 0.0)))


async def _bench(port: int) -> dict[int, list[RunResult]]:
    client = RawClient("127.0.0.1", port, CONNECTIONS)
    await client.open()
    try:
        _, payload = await client.request("GET", "/api/mission")
        origin = json.loads(payload)["origin"]
        frame = LocalFrame(GeoPoint(origin["lat_deg"], origin["lon_deg"], origin["alt_m"]))
        rng = random.Random(1)
        keys = itertools.count()
        reported: list[str] = []
        await _one_run(client, 20, frame, rng, keys, reported)  # warm-up
        results: dict[int, list[RunResult]] = {r: [] for r in RATES_RPS}
        for _ in range(RUNS):
            for rate in RATES_RPS:
                results[rate].append(await _one_run(client, rate, frame, rng, keys, reported))
                await asyncio.sleep(0.5)
        return results
    finally:
        await client.close()


def _wait_up(url: str, proc: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit("bench_api: gcs serve exited early")
        try:
            if httpx.get(url + "/api/health", timeout=1).json()["status"] == "ok":
                return
        except (httpx.HTTPError, ValueError):
            pass
        time.sleep(0.2)
    raise SystemExit("bench_api: gcs serve did not come up within 30 s")


def main() -> int:
    backend = sys.argv[1] if len(sys.argv) > 1 else "builtin"
    if backend not in ("builtin", "fast"):
        raise SystemExit("usage: python3 -m bench.bench_api [builtin|fast]")
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "GCS_API_TOKEN": TOKEN, "GCS_DATABASE": str(Path(tmp) / "b.db"),
               "GCS_SPEEDUP": "1", "GCS_BACKEND": backend}
        env.pop("GCS_CONFIG", None)
        proc = subprocess.Popen([sys.executable, "-m", "gcs", "serve", "--port", str(port)],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            _wait_up(url, proc)
            time.sleep(3.0)  # let the team take off
            results = asyncio.run(_bench(port))
        finally:
            proc.send_signal(2)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
    base_p99 = statistics.median(r.p99_ms for r in results[RATES_RPS[0]])
    print(f"bench_api: gcs serve --backend {backend} on loopback; {REPORT_SHARE:.0%} threat "
          f"reports, {REPORT_SHARE:.0%} withdrawals, the rest reads; open loop; median of {RUNS} "
          "runs (station control loop nominal 10 Hz)")
    print(f"{'rate':>6} {'sent':>6} {'err':>4} {'achieved':>9} {'p50 ms':>8} {'p99 ms':>8} "
          f"{'p99/base':>8} {'loop Hz':>8} {'jit p50':>8} {'jit p99':>8} {'lag p99':>8}")
    for rate in RATES_RPS:
        rs = results[rate]

        def med(attr: str, rs: list[RunResult] = rs) -> float:
            return statistics.median(getattr(r, attr) for r in rs)

        errs = sum((r.errors for r in rs), collections.Counter[str]())
        print(f"{rate:>6} {int(med('sent')):>6} {sum(errs.values()):>4} "
              f"{med('achieved_rps'):>9.0f} {med('p50_ms'):>8.2f} {med('p99_ms'):>8.2f} "
              f"{med('p99_ms') / base_p99:>8.2f} {med('loop_rate_hz'):>8.2f} "
              f"{med('jitter_p50_ms'):>8.2f} {med('jitter_p99_ms'):>8.2f} "
              f"{med('lag_p99_ms'):>8.2f}"
              + (f"  errors: {dict(errs)}" if errs else ""))
    for key, detail in first_detail.items():
        print(f"first {key}: {detail}")
    print("jit: |tick interval - 100 ms| of the station's control loop; lag: how late the "
          "server's event loop wakes a 10 ms sleeper (both over each run's window)")
    p99_200 = statistics.median(r.p99_ms for r in results[200])
    verdict = "meets" if p99_200 < 25.0 else "MISSES"
    print(f"target p99 < 25 ms at 200 rps: {p99_200:.2f} ms ({verdict})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
