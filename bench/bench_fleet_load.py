"""Fleet and API load on this machine: ``python3 -m bench.bench_fleet_load [--sizes ...] [--api]``.

1. **Team size.** For each team size N (``--sizes``, default 2,5,10,20,30,40,60): the built-in
   simulator with N copters and one rover in its own process (real time), one station in this
   process flying them through MAVSDK in static protection (setpoints at 10 Hz per UAV).  Once
   every UAV escorts, for ``--measure-s`` seconds: the station process's CPU (all its threads,
   MAVSDK's included; 100 % = one core), the control loop's jitter (|tick interval - 0.1 s|,
   p50 / p99), setpoints sent per UAV per second, and the telemetry-to-setpoint latency (from
   the arrival of the snapshot a tick used to the moment that tick's setpoint was handed to
   MAVSDK, p50 / p99).  A size *holds* when p99 jitter < 20 ms and the median UAV gets >= 9.5
   setpoints/s (the minimum over UAVs is printed too); the sweep stops after two sizes in a
   row that do not.  Baseline, same run: the same
   control loop with no vehicles (its jitter is what the machine itself adds).
2. **Cost of forwarding and telemetry logs** (``--taps``, sizes default 10,40): each size flown
   ``--repeats`` times without and with a forward endpoint (a UDP sink drained by a thread of
   this process) and ``.tlog`` files, alternating; medians of CPU and control-loop jitter and
   their ratio (taps / none), measured in the same run.
3. **API under load** (``--api``): ``gcs serve`` (built-in simulator, 10 copters + 1 rover, its
   own process) and an open-loop load at 1,000 requests per second for 60 s from this process
   (the request mix and client of ``bench.bench_api``): p50 / p99 latency, errors, the rate
   reached, and the station's control-loop jitter over the same window (``/api/health``).

Everything is bounded: each size has a formation timeout and a fixed window, each request a 5 s
timeout.  Run by hand (minutes), not in CI.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import itertools
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.scenario import parse_scenario
from gcs.station.clock import VehicleClock
from gcs.station.mission import Mission

JITTER_LIMIT_MS = 20.0
MIN_SETPOINT_HZ = 9.5
FORM_TIMEOUT_S = 150.0

TEAM = """
name = "load-{n}"
duration_s = 100000.0
end_when_route_done = false
[home]
lat_deg = -35.363261
lon_deg = 149.165230
alt_m = 584.0
[geofence]
vertices = [[-400.0, -400.0], [900.0, -400.0], [900.0, 400.0], [-400.0, 400.0]]
max_alt_m = 120.0
[fleet]
uav_count = {n}
turn_radius_m = 30.0
camera_radius_m = 22.0
cruise_speed_m_s = 6.0
dash_speed_m_s = 9.0
escort_altitude_m = 10.0
altitude_layer_m = {layer}
[convoy]
speed_m_s = 3.0
route = [[{x}, 0.0]]
"""


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _pct(xs: list[float], q: float) -> float:
    ys = sorted(xs)
    return ys[min(len(ys) - 1, int(q * len(ys)))] if ys else float("nan")


@dataclass
class SizeResult:
    n: int
    formed: int
    loop_hz: float
    cpu_pct: float
    jitter_p50_ms: float
    jitter_p99_ms: float
    setpoint_hz_min: float
    setpoint_hz_median: float
    latency_p50_ms: float
    latency_p99_ms: float

    @property
    def holds(self) -> bool:
        return (self.formed == self.n and self.jitter_p99_ms < JITTER_LIMIT_MS
                and self.setpoint_hz_median >= MIN_SETPOINT_HZ)


async def idle_jitter_ms(seconds: float) -> tuple[float, float]:
    clock = VehicleClock(0.1, 1.0)
    stamps: list[float] = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        await clock.next_tick()
        stamps.append(time.perf_counter())
    dev = [abs(b - a - 0.1) * 1000 for a, b in itertools.pairwise(stamps)]
    return _pct(dev, 0.5), _pct(dev, 0.99)


class Probe:
    """Tick stamps, telemetry arrival per vehicle, and telemetry-to-setpoint latencies."""

    def __init__(self) -> None:
        self.measuring = False
        self.ticks: list[float] = []
        self.arrival: dict[str, float] = {}
        self.used: dict[str, float] = {}
        self.latencies_ms: list[float] = []

    def on_telemetry(self, vehicle_id: str) -> None:
        self.arrival[vehicle_id] = time.perf_counter()

    def __call__(self, m: Mission, now_s: float) -> None:  # a tick hook
        self.used = dict(self.arrival)
        if self.measuring:
            self.ticks.append(time.perf_counter())

    def wrap_follow(self, vehicle: Any) -> None:
        inner = vehicle.follow
        vid = vehicle.vehicle_id

        async def follow(setpoint: Any) -> None:
            await inner(setpoint)
            if self.measuring and vid in self.used:
                self.latencies_ms.append((time.perf_counter() - self.used[vid]) * 1000)

        vehicle.follow = follow


async def one_size(n: int, measure_s: float, taps: bool = False) -> SizeResult:
    from gcs.station.flown import flown_station, simulator, wait_for_fleet
    from gcs.station.scenario_run import start_escort
    from gcs.vehicles.mavsdk_tlog import TlogRecorder

    layer = min(2.0, 100.0 / max(n, 1))
    s = parse_scenario(TEAM.format(n=n, layer=f"{layer:.3f}", x=5.0 * (n + 2)), f"load-{n}")
    probe = Probe()
    original = Mission.on_telemetry

    def on_telemetry(m: Mission, tel: Any) -> None:
        probe.on_telemetry(tel.vehicle_id)
        original(m, tel)

    Mission.on_telemetry = on_telemetry  # type: ignore[method-assign,assignment]
    window: dict[str, float] = {}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            sink = _UdpSink() if taps else None
            forward = [f"udpout://127.0.0.1:{sink.port}"] if sink is not None else []
            tlog = TlogRecorder(Path(tmp) / "tlogs") if taps else None
            async with simulator(s, "builtin", 1.0) as sim, \
                    flown_station(s, sim, Path(tmp) / "m.sqlite", 1.0, forward=forward,
                                  tlog=tlog) as run:
                station = run.station
                station.hooks.append(probe)
                for vid, v in station.vehicles.items():
                    if vid.startswith("uav-"):
                        probe.wrap_follow(v)
                await wait_for_fleet(station, timeout_s=120.0)
                await start_escort(station)
                t_start = time.monotonic()

                def stop(m: Mission) -> bool:
                    escorting = sum(u.role.value == "escorting" for u in m.uavs.values())
                    if "start" not in window and (escorting == n or (
                            time.monotonic() - t_start > FORM_TIMEOUT_S)):
                        window.update(start=time.monotonic(), cpu=_cpu_s(),
                                      sent=sum(station.setpoints_sent.values()),
                                      formed=escorting)
                        window.update({f"sent-{k}": float(v)
                                       for k, v in station.setpoints_sent.items()})
                        probe.measuring = True
                    return "start" in window and time.monotonic() - window["start"] >= measure_s

                station.stop_when = stop
                async with asyncio.timeout(FORM_TIMEOUT_S + measure_s + 60.0):
                    await station.run()
                wall = time.monotonic() - window["start"]
                cpu = _cpu_s() - window["cpu"]
                rates = [(station.setpoints_sent[vid] - window[f"sent-{vid}"]) / wall
                         for vid in station.setpoints_sent if vid.startswith("uav-")]
    finally:
        Mission.on_telemetry = original  # type: ignore[method-assign]
        if taps and sink is not None:
            sink.close()
    dev = [abs(b - a - 0.1) * 1000 for a, b in itertools.pairwise(probe.ticks)]
    loop_hz = (len(probe.ticks) - 1) / (probe.ticks[-1] - probe.ticks[0])
    return SizeResult(n, int(window["formed"]), loop_hz, 100.0 * cpu / wall, _pct(dev, 0.5),
                      _pct(dev, 0.99), min(rates), statistics.median(rates),
                      _pct(probe.latencies_ms, 0.5), _pct(probe.latencies_ms, 0.99))


def team_sizes(sizes: list[int], measure_s: float) -> None:
    base50, base99 = asyncio.run(idle_jitter_ms(5.0))
    print(f"bench_fleet_load: static protection, 10 Hz setpoints, simulator in its own process "
          f"(real time), {measure_s:g} s window per size; {os.cpu_count()} CPUs; load average "
          f"{os.getloadavg()[0]:.2f} at start")
    print(f"baseline (control loop with no vehicles): jitter p50 {base50:.2f} ms, "
          f"p99 {base99:.2f} ms")
    print(f"{'UAVs':>5} {'formed':>6} {'loop Hz':>7} {'CPU %':>6} {'CPU %/UAV':>9} {'jit p50':>8} "
          f"{'jit p99':>8} {'p99/base':>8} {'sp Hz min':>9} {'sp Hz med':>9} "
          f"{'lat p50':>8} {'lat p99':>8} holds")
    largest, failed = 0, 0
    for n in sizes:
        r = asyncio.run(one_size(n, measure_s))
        print(f"{r.n:>5} {r.formed:>6} {r.loop_hz:>7.2f} {r.cpu_pct:>6.0f} {r.cpu_pct / r.n:>9.1f} "
              f"{r.jitter_p50_ms:>8.2f} {r.jitter_p99_ms:>8.2f} "
              f"{r.jitter_p99_ms / max(base99, 1e-3):>8.1f} {r.setpoint_hz_min:>9.2f} "
              f"{r.setpoint_hz_median:>9.2f} {r.latency_p50_ms:>8.1f} {r.latency_p99_ms:>8.1f} "
              f"{'yes' if r.holds else 'no'}", flush=True)
        failed = 0 if r.holds else failed + 1
        if r.holds:
            largest = n
        if failed == 2:  # two sizes in a row do not hold: larger ones will not either
            break
    print(f"largest team held (p99 jitter < {JITTER_LIMIT_MS:g} ms, median UAV >= "
          f"{MIN_SETPOINT_HZ:g} setpoints/s): {largest} UAVs "
          f"(load average now {os.getloadavg()[0]:.2f})")


class _UdpSink:
    """A forward endpoint's client: a UDP socket drained by a thread."""

    def __init__(self) -> None:
        import socket
        import threading

        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = int(self.sock.getsockname()[1])
        self.received = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while not self._stop.is_set():
            try:
                self.sock.recv(65536)
                self.received += 1
            except OSError:
                continue

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)
        self.sock.close()


def taps_cost(sizes: list[int], measure_s: float, repeats: int) -> None:
    print(f"bench_fleet_load --taps: forwarding (one endpoint) + .tlog files vs none, "
          f"{repeats} runs each, {measure_s:g} s windows; {os.cpu_count()} CPUs; load average "
          f"{os.getloadavg()[0]:.2f} at start")
    print(f"{'UAVs':>5} {'taps':>5} {'CPU %':>6} {'jit p50':>8} {'jit p99':>8} {'sp Hz med':>9}")
    for n in sizes:
        got: dict[bool, list[SizeResult]] = {False: [], True: []}
        for _ in range(repeats):
            for taps in (False, True):
                got[taps].append(asyncio.run(one_size(n, measure_s, taps)))
        med = {t: (statistics.median(r.cpu_pct for r in rs),
                   statistics.median(r.jitter_p50_ms for r in rs),
                   statistics.median(r.jitter_p99_ms for r in rs),
                   statistics.median(r.setpoint_hz_median for r in rs)) for t, rs in got.items()}
        for t in (False, True):
            c, j50, j99, hz = med[t]
            print(f"{n:>5} {'yes' if t else 'no':>5} {c:>6.0f} {j50:>8.2f} {j99:>8.2f} {hz:>9.2f}")
        (c0, _, j0, _), (c1, _, j1, _) = med[False], med[True]
        print(f"{n:>5} ratio taps/none: CPU {c1 / max(c0, 1e-6):.2f}, jitter p99 "
              f"{j1 / max(j0, 1e-6):.2f}", flush=True)


# ---- the API under load while the station flies 10 UAVs ------------------------------------

def api_load(duration_s: float, rate: int) -> None:
    import httpx

    from bench import bench_api

    port = bench_api._free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "GCS_API_TOKEN": bench_api.TOKEN,
               "GCS_DATABASE": str(Path(tmp) / "b.db"), "GCS_SPEEDUP": "1",
               "GCS_BACKEND": "builtin", "GCS_FLEET": "copter:10,rover:1"}
        env.pop("GCS_CONFIG", None)
        proc = subprocess.Popen([sys.executable, "-m", "gcs", "serve", "--port", str(port)],
                                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            bench_api._wait_up(url, proc)
            deadline = time.monotonic() + FORM_TIMEOUT_S
            while time.monotonic() < deadline:  # all 10 in the air before the load starts
                fleet = httpx.get(url + "/api/fleet", timeout=5).json()
                if sum(u["role"] == "escorting" for u in fleet) == 10:
                    break
                time.sleep(1.0)
            escorting = sum(u["role"] == "escorting" for u in fleet)
            quiet = httpx.get(url + "/api/health?window_s=5", timeout=5).json()["control_loop"]
            result = asyncio.run(_api_run(port, rate, duration_s))
        finally:
            proc.send_signal(2)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:  # its simulator child too: the whole group
                os.killpg(proc.pid, 9)
                proc.wait(5)
    errors = sum(result.errors.values())
    h = result.health
    print(f"API load: gcs serve (built-in simulator, 10 copters + 1 rover, {escorting} "
          f"escorting at the start), open loop {rate} req/s for {duration_s:g} s, mix of "
          f"bench_api (5 % reports, 5 % withdrawals, reads); a request unanswered "
          f"{bench_api.REQUEST_TIMEOUT_S:g} s after its scheduled time is a timeout")
    print(f"  sent {result.sent}, answered OK {result.answered} ({result.answered_rps:.0f} "
          f"req/s), errors {errors} {result.errors}, latency of the answered p50 "
          f"{result.p50_ms:.1f} ms, p99 {result.p99_ms:.1f} ms")
    timeouts = sum(v for k, v in result.errors.items() if k == "TimeoutError")
    shed = sum(v for k, v in result.errors.items() if k.endswith(" 503"))
    print(f"  503 (shed) {shed}, timeouts {timeouts}, other errors {errors - shed - timeouts}; "
          f"answered writes p50 {result.writes_p50_ms:.1f} ms, p99 {result.writes_p99_ms:.1f} ms")
    print(f"  control loop during the load: {float(h.get('rate_hz', 0)):.2f} Hz, jitter p50 "
          f"{float(h.get('jitter_p50_ms', 0)):.1f} ms, p99 {float(h.get('jitter_p99_ms', 0)):.1f}"
          f" ms, event-loop lag p99: station's {float(h.get('loop_lag_p99_ms', 0)):.1f} ms, "
          f"API's {float(h.get('api_loop_lag_p99_ms', float('nan'))):.1f} ms (one loop before "
          f"the threads); before the load (5 s): jitter p99 "
          f"{float(quiet.get('jitter_p99_ms', float('nan'))):.1f} ms; load average "
          f"{os.getloadavg()[0]:.2f} at the end")


@dataclass
class LoadResult:
    sent: int
    answered: int
    errors: dict[str, int]
    p50_ms: float
    p99_ms: float
    answered_rps: float
    health: dict[str, Any]
    writes_p50_ms: float = float("nan")
    writes_p99_ms: float = float("nan")


async def _api_run(port: int, rate: int, duration_s: float) -> LoadResult:
    """bench_api's open-loop mix, but bounded: a request not answered within
    ``REQUEST_TIMEOUT_S`` of its scheduled time (queueing for a connection included) counts as
    a timeout error, so the whole run ends at most that long after the last scheduled one."""
    import collections
    import json
    import random

    from bench import bench_api
    from gcs.geo import EnuPoint, GeoPoint, LocalFrame

    client = bench_api.RawClient("127.0.0.1", port, bench_api.CONNECTIONS)
    await client.open()
    rng = random.Random(6)
    auth = {"Authorization": f"Bearer {bench_api.TOKEN}"}
    latencies: list[float] = []
    write_latencies: list[float] = []
    errors: collections.Counter[str] = collections.Counter()
    reported: list[str] = []
    keys = itertools.count()
    try:
        _, payload = await client.request("GET", "/api/mission")
        origin = json.loads(payload)["origin"]
        frame = LocalFrame(GeoPoint(origin["lat_deg"], origin["lon_deg"], origin["alt_m"]))
        n = int(rate * duration_s)
        start = time.perf_counter() + 0.05

        async def request(i: int) -> tuple[str, bool]:
            u = rng.random()
            if u < bench_api.REPORT_SHARE:
                g = frame.to_geo(EnuPoint(rng.uniform(-280, -100), rng.uniform(-280, -100)))
                body = json.dumps({"lat_deg": g.lat_deg, "lon_deg": g.lon_deg}).encode()
                status, detail = await client.request(
                    "POST", "/api/threats", body, {**auth, "Idempotency-Key": f"l-{next(keys)}"})
                if status == 201:
                    reported.append(json.loads(detail)["id"])
                return f"POST {status}", status == 201
            if u < 2 * bench_api.REPORT_SHARE and reported:
                status, _ = await client.request("DELETE", f"/api/threats/{reported.pop(0)}",
                                                 headers=auth)
                return f"DELETE {status}", status == 200
            status, _ = await client.request("GET", bench_api.READS[i % len(bench_api.READS)])
            return f"GET {status}", status == 200

        async def fire(i: int) -> None:
            scheduled = start + i * (1.0 / rate)
            left = scheduled + bench_api.REQUEST_TIMEOUT_S - time.perf_counter()
            try:
                key, ok = await asyncio.wait_for(request(i), timeout=max(left, 0.001))
            except (TimeoutError, OSError, asyncio.IncompleteReadError, ValueError) as exc:
                key, ok = f"{type(exc).__name__}", False
            if ok:
                latencies.append((time.perf_counter() - scheduled) * 1000.0)
                if not key.startswith("GET"):
                    write_latencies.append(latencies[-1])
            else:
                errors[key] += 1

        # each request is started at its scheduled time (not n sleeping tasks made up front:
        # their garbage-collector passes stalled this client by 100+ ms), collector frozen
        gc.collect()
        gc.freeze()
        running: set[asyncio.Task[None]] = set()
        for i in range(n):
            delay = start + i / rate - time.perf_counter()
            if delay > 0:
                await asyncio.sleep(delay)
            task = asyncio.create_task(fire(i))
            running.add(task)
            task.add_done_callback(running.discard)
        if running:
            await asyncio.wait(running)
        wall = time.perf_counter() - start
        gc.unfreeze()
        _, payload = await client.request("GET", f"/api/health?window_s={wall:.3f}")
        health = dict(json.loads(payload)["control_loop"])
    finally:
        await client.close()
    return LoadResult(n, len(latencies), dict(errors), _pct(latencies, 0.5),
                      _pct(latencies, 0.99), len(latencies) / wall, health,
                      _pct(write_latencies, 0.5), _pct(write_latencies, 0.99))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--sizes", default="2,5,10,20,30,40,60")
    p.add_argument("--measure-s", type=float, default=10.0)
    p.add_argument("--api", action="store_true", help="only the API-under-load part")
    p.add_argument("--api-duration-s", type=float, default=60.0)
    p.add_argument("--api-rate", type=int, default=1000)
    p.add_argument("--taps", action="store_true",
                   help="only the cost of forwarding and .tlog files (sizes default 10,40)")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    if args.taps:
        sizes = "10,40" if args.sizes == "2,5,10,20,30,40,60" else args.sizes
        taps_cost([int(x) for x in sizes.split(",")], args.measure_s, args.repeats)
    elif args.api:
        api_load(args.api_duration_s, args.api_rate)
    else:
        team_sizes([int(x) for x in args.sizes.split(",")], args.measure_s)


if __name__ == "__main__":
    main()
