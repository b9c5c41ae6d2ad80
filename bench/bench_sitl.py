"""Benchmarks of the built-in simulator (``python3 -m bench.bench_sitl``).

1. Capacity: how many simulated copters one process holds at 1x, with their default streams
   (ArduCopter: heartbeat only), with the streams a MAVSDK station asks for, and with those
   streams actually written to a TCP client per vehicle (the readers run in a separate
   process), while the world keeps its physics at >= 50 Hz of wall-clock time (target: >= 50
   copters).  The search doubles the fleet, then bisects to within ~10 %.
2. Headless speed: how fast a 2-plane + 1-rover world (planes flying, rover driving, 1 Hz
   default streams encoded) runs without a clock, as a multiple of real time (target >= 20x).

Each number is the median of several runs; each is also given as a ratio against a baseline
measured in the same run: the pure physics (``sitl.physics.step``) of the same vehicles without
the MAVLink endpoint.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import statistics
import sys
import time

from pymavlink.dialects.v20 import ardupilotmega as mav

from sitl import physics
from sitl.spec import DEFAULT_HOME, VehicleSpec, VehicleType, parse_vehicles
from sitl.world import World

RUNS = 3
MEASURE_S = 2.0
MAVSDK_STREAMS_HZ = {
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0, mav.MAVLINK_MSG_ID_ATTITUDE: 10.0,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 2.0, mav.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0, mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_VFR_HUD: 4.0,
}


def _world(specs: list[VehicleSpec], speedup: float = 1.0) -> World:
    """Vehicles on OS-chosen free ports (TCP and UDP, one socket pair each)."""
    return World(specs, DEFAULT_HOME, speedup=speedup, tcp_base_port=0, udp_base_port=0,
                 position_delay_s=1.0, wait_for_client=False)


_SINK = """
import asyncio, sys
async def drain(port):
    reader, _ = await asyncio.open_connection("127.0.0.1", port)
    while await reader.read(65536):
        pass
async def main():
    await asyncio.gather(*(drain(int(p)) for p in sys.argv[1:]))
asyncio.run(main())
"""


async def _physics_rate_hz(n: int, streams: dict[int, float], clients: bool = False) -> float:
    """The physics rate of n flying copters at 1x, in worlds of at most 250 (MAVLink system
    ids end at 254), all in this one asyncio loop: the slowest world's rate of loop ticks
    that each ran one 20 ms step (a loop that falls behind runs several steps per tick: its
    simulated clock still keeps up, but the physics no longer runs at 50 Hz of wall time)."""
    sizes = [min(250, n - start) for start in range(0, n, 250)]
    worlds = [_world([VehicleSpec(VehicleType.COPTER, i) for i in range(size)])
              for size in sizes]
    for world in worlds:
        world.advance(1.5)  # past the no-position phase
        for v in world.vehicles:
            v.mode = 4
            v.armed = True
            v.behaviour.cmd_takeoff(v, _takeoff(10.0))  # type: ignore[attr-defined]
            for msg_id, rate_hz in streams.items():
                v.set_interval(msg_id, 1.0 / rate_hz)
    async with contextlib.AsyncExitStack() as stack:
        for world in worlds:
            await stack.enter_async_context(world)
        if clients:  # a reader per vehicle, in another process, so writes really happen
            ports = [str(v.tcp_port) for w in worlds for v in w.vehicles]
            sink = await asyncio.create_subprocess_exec(sys.executable, "-c", _SINK, *ports)
            stack.push_async_callback(_stop, sink)
            vehicles = [v for w in worlds for v in w.vehicles]
            for _ in range(200):
                if all(v.transport.tcp_clients for v in vehicles):
                    break
                await asyncio.sleep(0.05)
        await asyncio.sleep(0.5)
        steps0, ticks0 = [w.steps for w in worlds], [w.ticks for w in worlds]
        t0 = time.perf_counter()
        await asyncio.sleep(MEASURE_S)
        elapsed = time.perf_counter() - t0
        rates = []
        for w, s0, k0 in zip(worlds, steps0, ticks0, strict=True):
            steps_hz, ticks_hz = (w.steps - s0) / elapsed, (w.ticks - k0) / elapsed
            rates.append(min(steps_hz, ticks_hz))
        return min(rates)


async def _stop(proc: asyncio.subprocess.Process) -> None:
    proc.terminate()
    await proc.wait()


def _takeoff(alt_m: float):  # type: ignore[no-untyped-def]
    from sitl.modes import Command

    return Command(mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, alt_m),
                   mav.MAV_FRAME_GLOBAL_RELATIVE_ALT, False)


def _median_rate(n: int, streams: dict[int, float], clients: bool) -> float:
    runs = [asyncio.run(_physics_rate_hz(n, streams, clients)) for _ in range(RUNS)]
    return statistics.median(runs)


def _capacity(streams: dict[int, float], label: str, clients: bool = False) -> int:
    """The largest fleet (searched by doubling, then bisection) that keeps >= 50 Hz."""
    ok, n = 0, 25
    bad: int | None = None
    while bad is None or bad - ok > max(5, ok // 10):
        rate = _median_rate(n, streams, clients)
        print(f"  {label}: {n:4d} copters -> physics {rate:6.1f} Hz (median of {RUNS})",
              flush=True)
        if rate >= 49.5:
            ok = n
            n = n * 2 if bad is None else (n + bad) // 2
        else:
            bad = n
            n = (ok + bad) // 2
        if n > 2000:
            break
    return ok


def _physics_only_steps_per_s(kinds: list[VehicleType], seconds: float) -> float:
    """Baseline: vehicle-steps per second of sitl.physics alone (no MAVLink)."""
    params = [physics.default_params(k) for k in kinds]
    states = [physics.parked_state() for _ in kinds]
    targets = [physics.Takeoff(10.0) if k is not VehicleType.ROVER
               else physics.GoTo(1000.0, 0.0, 0.0) for k in kinds]
    dt, steps = 0.02, 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for i in range(len(kinds)):
            states[i] = physics.step(params[i], states[i], targets[i], dt)
        steps += len(kinds)
    return steps / (time.perf_counter() - t0)


def _headless_factor(sim_s: float) -> float:
    world = _world(parse_vehicles("plane:2,rover:1"))
    world.advance(1.5)
    for v in world.vehicles:
        v.armed = True
        if v.spec.type is VehicleType.PLANE:
            v.behaviour.set_mode(v, 13)  # TAKEOFF, then it loiters
        else:
            v.behaviour.set_mode(v, 15)
            v.behaviour.goto(v, 2000.0, 500.0, None)  # type: ignore[attr-defined]
    t0 = time.perf_counter()
    world.advance(sim_s)
    return sim_s / (time.perf_counter() - t0)


def main() -> None:
    print("bench_sitl: built-in simulator, one process, one asyncio loop; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    baselines = [_physics_only_steps_per_s([VehicleType.COPTER] * 50, 1.0)]
    default_n = _capacity({}, "default streams")
    baselines.append(_physics_only_steps_per_s([VehicleType.COPTER] * 50, 1.0))
    mavsdk_n = _capacity(MAVSDK_STREAMS_HZ, "MAVSDK streams")
    client_n = _capacity(MAVSDK_STREAMS_HZ, "MAVSDK streams + TCP client each", clients=True)
    baselines.append(_physics_only_steps_per_s([VehicleType.COPTER] * 50, 1.0))
    copter_baseline = statistics.median(baselines)
    print(f"baseline: copter physics alone {copter_baseline:,.0f} vehicle-steps/s "
          f"= {copter_baseline / 50:,.0f} copters at 50 Hz (median of 3, measured before, "
          f"between and after the searches: {', '.join(f'{b:,.0f}' for b in baselines)})")
    per_copter = sum(MAVSDK_STREAMS_HZ.values()) + 1
    print(f"capacity at 1x, physics >= 50 Hz: {default_n} copters with default streams "
          f"(target >= 50); {mavsdk_n} with MAVSDK-like streams ({per_copter:.0f} msg/s "
          f"each, no client); {client_n} with those streams written to a TCP client each")
    baseline_n = copter_baseline / 50
    print(f"  ratio to the physics-only baseline: {default_n / baseline_n:.3f} (default), "
          f"{mavsdk_n / baseline_n:.3f} (MAVSDK streams), {client_n / baseline_n:.3f} "
          "(with clients)")
    factors = [_headless_factor(600.0) for _ in range(5)]
    kinds = [VehicleType.PLANE, VehicleType.PLANE, VehicleType.ROVER]
    base = _physics_only_steps_per_s(kinds, 1.0) / len(kinds) / 50  # x real time at 50 Hz
    median = statistics.median(factors)
    print(f"headless 2 planes + 1 rover: {median:,.0f}x real time (median of 5 runs of "
          f"600 simulated s; runs {', '.join(f'{f:,.0f}' for f in factors)}; target >= 20x)")
    print(f"  baseline physics alone {base:,.0f}x; ratio {median / base:.2f}")
    print(f"load average at the end {os.getloadavg()[0]:.1f} (the machine is shared: "
          "numbers move with the other work on it)")


if __name__ == "__main__":
    main()
