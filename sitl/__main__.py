"""``python -m sitl`` (console script ``sitl``): start a simulated fleet and print its addresses.

::

    python -m sitl --vehicles copter:3,rover:1 --home -35.363261,149.165230,584,353 --speedup 5

prints one line per vehicle (type, system id, MAVLink addresses), e.g.
``copter sysid 1: tcp://127.0.0.1:5760``, and runs until Ctrl-C (or SIGTERM), which stops
everything.  Instance I has system id I+1 and TCP port 5760+10*I (SERIAL0, one client at a time;
SERIAL1 / SERIAL2 on 5762 / 5763 + 10*I for further ground stations); ``--udp-base-port P``
also serves UDP on P+10*I (none by default: a ground station may listen on 14550 itself).
A vehicle starts simulating when its first client connects.  ``--backend ardupilot`` starts
real ArduPilot SITL binaries instead (see :mod:`sitl.ardupilot`).  Fault switches (built-in
backend): ``--fault`` (see :mod:`sitl.faults`, e.g. ``--fault drop:2@30 --fault restore:2@40``)
and the same text typed on standard input while it runs.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import os
import pathlib
import signal
import sys
import tempfile

from sitl.faults import Fault, parse_fault
from sitl.spec import DEFAULT_HOME, TCP_BASE_PORT, UDP_BASE_PORT, Home, parse_home, parse_vehicles
from sitl.world import World

log = logging.getLogger("sitl")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sitl",
        description="ArduPilot-compatible simulated fleet: prints each vehicle's type, system id "
        "and MAVLink addresses (instance I: sysid I+1, TCP 5760+10*I, UDP 14550+10*I).",
        epilog="Faults (also typed on stdin while running): drop:K restore:K loss:K:IN[:OUT] "
        "latency:K:SECONDS crash:K battery:K deny:K allow:K freeze:K thaw:K, each with an "
        "optional @T (simulated seconds). --backend ardupilot finds arducopter/arduplane/"
        "ardurover in $ARDUPILOT_SITL_BIN or on PATH; real SITL binds its TCP ports on all "
        "interfaces.",
    )
    p.add_argument("--vehicles", required=True, help="e.g. copter:3,rover:1,plane:2")
    p.add_argument("--home", default=DEFAULT_HOME.as_arg(), help="LAT,LON,ALT,HEADING")
    p.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per second")
    p.add_argument("--backend", choices=("builtin", "ardupilot"), default="builtin",
                   help="builtin simulator (default) or real ArduPilot SITL binaries")
    p.add_argument("--tcp-base-port", type=int, default=TCP_BASE_PORT,
                   help=f"TCP port of instance 0 (default {TCP_BASE_PORT}; 0: the OS picks)")
    p.add_argument("--udp-base-port", type=int, default=None,
                   help=f"also serve MAVLink on UDP (udpin), instance 0 on this port (e.g. "
                        f"{UDP_BASE_PORT}; 0: the OS picks); default: TCP only, as real SITL, so "
                        f"a ground station can listen on {UDP_BASE_PORT} itself")
    p.add_argument("--position-delay", type=float, default=5.0,
                   help="simulated seconds without a position after boot")
    p.add_argument("--no-wait", action="store_true",
                   help="start simulating at once, not at the first client")
    p.add_argument("--fault", action="append", default=[], metavar="KIND:SYSID[:ARG][@T]",
                   help="inject a fault (repeatable); kinds are listed below")
    p.add_argument("--workdir", type=pathlib.Path, default=None,
                   help="working directories of real SITL instances (ardupilot backend)")
    p.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    return p


def _announce(line: str) -> None:
    print(line, flush=True)


async def _run_faults(world: World, faults: list[Fault]) -> None:
    for fault in sorted(faults, key=lambda f: f.at_s or 0.0):
        while fault.at_s is not None and world.sim_time_s < fault.at_s:
            await asyncio.sleep(0.01)
        fault.apply(world)
        log.info("fault %s applied at t=%.1f s", fault, world.sim_time_s)


def _console(world: World) -> None:
    """Apply fault lines typed on standard input (ignored when stdin is not readable).  The fd
    is read directly, so several lines that arrive in one write are all applied."""
    loop = asyncio.get_running_loop()
    try:
        fd = sys.stdin.fileno()
    except (OSError, ValueError):
        return
    pending = bytearray()

    def on_readable() -> None:
        try:
            data = os.read(fd, 65536)
        except OSError:
            data = b""
        if not data:
            loop.remove_reader(fd)
            return
        pending.extend(data)
        while (end := pending.find(b"\n")) >= 0:
            line = pending[:end].decode(errors="replace").strip()
            del pending[: end + 1]
            if line:
                _apply_line(world, line)

    with contextlib.suppress(OSError, ValueError, NotImplementedError, PermissionError):
        loop.add_reader(fd, on_readable)


def _apply_line(world: World, line: str) -> None:
    try:
        parse_fault(line).apply(world)
        print(f"ok: {line}", file=sys.stderr, flush=True)
    except ValueError as exc:
        print(f"sitl: {exc}", file=sys.stderr, flush=True)


async def _builtin(args: argparse.Namespace, home: Home, faults: list[Fault]) -> None:
    specs = parse_vehicles(args.vehicles)
    world = World(specs, home, speedup=args.speedup, tcp_base_port=args.tcp_base_port,
                  udp_base_port=args.udp_base_port, position_delay_s=args.position_delay,
                  wait_for_client=not args.no_wait)
    for fault in faults:
        world.vehicle(fault.sysid)  # unknown system ids fail before anything starts
    async with world:
        for line in world.address_lines():
            _announce(line)
        print(f"sitl: {len(specs)} vehicles at {args.speedup:g}x; Ctrl-C stops",
              file=sys.stderr, flush=True)
        _console(world)
        await _run_faults(world, faults)
        await asyncio.Event().wait()


async def _ardupilot(args: argparse.Namespace, home: Home) -> None:
    from sitl.ardupilot import run_ardupilot

    specs = parse_vehicles(args.vehicles)
    if args.workdir is not None:
        await run_ardupilot(specs, home, args.speedup, args.workdir, _announce)
        return
    with tempfile.TemporaryDirectory(prefix="sitl-") as tmp:
        await run_ardupilot(specs, home, args.speedup, pathlib.Path(tmp), _announce)


async def _main_async(args: argparse.Namespace) -> None:
    loop = asyncio.get_running_loop()
    task = asyncio.current_task()
    if task is not None:
        with contextlib.suppress(NotImplementedError):
            loop.add_signal_handler(signal.SIGTERM, task.cancel)
    home = parse_home(args.home)
    faults = [parse_fault(text) for text in args.fault]
    if args.backend == "ardupilot":
        if faults:
            raise ValueError("fault switches are only available with the builtin backend")
        await _ardupilot(args, home)
    else:
        await _builtin(args, home, faults)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    # Ctrl-C stops it also when it was started with SIGINT ignored (a shell's `&` without job
    # control does that, and its children inherit it): asyncio.run takes SIGINT over only from
    # Python's default handler.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        asyncio.run(_main_async(args))
    except (KeyboardInterrupt, asyncio.CancelledError):
        pass
    except ValueError as exc:
        print(f"sitl: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"sitl: cannot open the simulator's sockets ({exc}); is another instance "
              "running on these ports? Use --tcp-base-port / --udp-base-port.", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # ArduPilot SITL errors (missing binaries, instance died)
        print(f"sitl: {exc}", file=sys.stderr)
        return 1
    print("sitl: stopped", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
