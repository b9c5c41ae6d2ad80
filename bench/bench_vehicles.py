"""Benchmarks of the MAVSDK vehicle driver (``python3 -m bench.bench_vehicles [N]``).

The built-in simulator runs N copters in a separate process (``python -m sitl``); this process is
the station side: one MAVSDK hub, N :class:`~gcs.vehicles.mavsdk_driver.MavsdkVehicle`.

1. Telemetry cost: CPU seconds of this process per telemetry snapshot consumed, with every
   vehicle streaming positions at 10 Hz and one consumer per vehicle iterating ``telemetry()``.
   Baseline, same run, same vehicles: the same consumers on MAVSDK's own asyncio stream
   (``mavsdk.asyncio`` ``TelemetryAsync.subscribe_position``, one per vehicle), which yields a
   bare position (no velocity, mode, clock, local frame) per update.
2. Setpoints: every copter flying, a 10 Hz ``follow()`` loop per copter for a few seconds:
   the setpoint rate reached per UAV and the p99 latency of one ``follow()`` call.
3. A burst of commands: all N copters armed at once (each waits for its COMMAND_ACK), wall
   time, with the driver's hub pool (64 threads) and, as the baseline, a pool the size of
   asyncio's default (``min(32, cpu_count + 4)``), which MAVSDK's asyncio wrappers run on.

Every link has the simulator's 0.1 s latency each way (``--fault latency:I:0.1``), like a radio.

Each number is the median of RUNS runs.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import statistics
import sys
import time
from collections.abc import AsyncIterator

from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from gcs.geo import EnuPoint, GeoPoint, LocalFrame
from gcs.vehicles.base import PositionVelocitySetpoint
from gcs.vehicles.fleet import Fleet, open_fleet, parse_address_line
from sitl.spec import DEFAULT_HOME

RUNS = 3
WINDOW_S = 3.0
SETPOINT_HZ = 10.0
LATENCY_S = 0.1
FRAME = LocalFrame(GeoPoint(DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_m))


@contextlib.asynccontextmanager
async def simulator(n: int) -> AsyncIterator[list[str]]:
    latency = [arg for i in range(1, n + 1) for arg in ("--fault", f"latency:{i}:{LATENCY_S}")]
    proc = await asyncio.create_subprocess_exec(
        sys.executable, "-m", "sitl", "--vehicles", f"copter:{n}", "--tcp-base-port",
        "0", "--udp-base-port", "0", "--position-delay", "1", *latency,
        stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
    try:
        assert proc.stdout is not None
        lines = []
        async with asyncio.timeout(30):
            while len(lines) < n:
                line = (await proc.stdout.readline()).decode()
                if not line:
                    assert proc.stderr is not None
                    error = (await proc.stderr.read()).decode().strip()
                    raise RuntimeError(f"the simulator exited: {error}")
                lines.append(line)
        yield [parse_address_line(line).url for line in lines]
    finally:
        proc.terminate()
        await proc.wait()


async def _consume(stream: AsyncIterator[object], counter: list[int], stop: asyncio.Event):
    async for _ in stream:
        counter[0] += 1
        if stop.is_set():
            return


async def cpu_per_update_us(streams: list[AsyncIterator[object]]) -> float:
    counter, stop = [0], asyncio.Event()
    async with asyncio.TaskGroup() as group:
        for stream in streams:
            group.create_task(_consume(stream, counter, stop))
        await asyncio.sleep(0.5)  # warm up
        counter[0], cpu0 = 0, time.process_time()
        await asyncio.sleep(WINDOW_S)
        cpu, count = time.process_time() - cpu0, counter[0]
        stop.set()
    return cpu / max(count, 1) * 1e6


async def telemetry_cost(fleet: Fleet) -> tuple[float, float, float]:
    ours = [await cpu_per_update_us([v.telemetry() for v in fleet]) for _ in range(RUNS)]
    plugins = [TelemetryAsync(fleet.hub.system(v.system_id)) for v in fleet]
    base = [await cpu_per_update_us([p.subscribe_position() for p in plugins])
            for _ in range(RUNS)]
    rate = len(fleet) * 10.0
    return statistics.median(ours), statistics.median(base), rate


async def follow_loop(vehicle, latencies: list[float], stop: asyncio.Event) -> int:
    sent, period = 0, 1.0 / SETPOINT_HZ
    t0 = time.monotonic()
    target = EnuPoint(5.0 * (vehicle.system_id - 1), 10.0, 6.0)
    while not stop.is_set():
        started = time.monotonic()
        await vehicle.follow(PositionVelocitySetpoint(target))
        latencies.append(time.monotonic() - started)
        sent += 1
        await asyncio.sleep(max(0.0, t0 + sent * period - time.monotonic()))
    return sent


async def setpoint_run(fleet: Fleet) -> tuple[float, float]:
    latencies: list[float] = []
    stop = asyncio.Event()
    async with asyncio.TaskGroup() as group:
        tasks = [group.create_task(follow_loop(v, latencies, stop)) for v in fleet]
        await asyncio.sleep(WINDOW_S)
        stop.set()
    rate = statistics.mean(t.result() for t in tasks) / WINDOW_S
    return rate, statistics.quantiles(latencies, n=100)[98] * 1e3


async def main(n: int) -> None:
    default_workers = min(32, (os.cpu_count() or 1) + 4)
    async with simulator(n) as urls, open_fleet(urls, FRAME, timeout_s=60) as fleet:
        ours, base, rate = await telemetry_cost(fleet)
        print(f"telemetry, {n} copters at 10 Hz ({rate:.0f} snapshots/s): "
              f"{ours:.0f} us CPU per snapshot (driver) vs {base:.0f} us per position update "
              f"(MAVSDK asyncio stream): ratio {ours / base:.2f}")
        arm_hub_s = await arm_burst_s(fleet)
        await asyncio.gather(*(v.takeoff(6.0) for v in fleet))
        runs = [await setpoint_run(fleet) for _ in range(RUNS)]
        print(f"setpoints, {n} copters: {statistics.median(r[0] for r in runs):.1f} Hz per UAV "
              f"(asked {SETPOINT_HZ:g}), p99 follow() latency "
              f"{statistics.median(r[1] for r in runs):.1f} ms")
    async with simulator(n) as urls, \
            open_fleet(urls, FRAME, timeout_s=60, max_workers=default_workers) as fleet:
        arm_default_s = await arm_burst_s(fleet)
    print(f"arming {n} copters at once ({LATENCY_S * 2:g} s round trip): {arm_hub_s:.2f} s "
          f"with the hub pool of 64 vs {arm_default_s:.2f} s with {default_workers} threads: "
          f"ratio {arm_hub_s / arm_default_s:.2f}")


async def arm_burst_s(fleet: Fleet) -> float:
    started = time.monotonic()
    await asyncio.gather(*(v.arm() for v in fleet))
    return time.monotonic() - started


if __name__ == "__main__":
    asyncio.run(main(int(sys.argv[1]) if len(sys.argv) > 1 else 50))
