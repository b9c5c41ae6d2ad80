"""The ``--backend ardupilot`` launcher: start real ArduPilot SITL binaries for a fleet.

Instance ``I`` of the fleet runs ``arducopter`` / ``arduplane`` / ``ardurover`` with ArduPilot's
documented SITL options::

    -I I --model MODEL --home LAT,LON,ALT,HEADING --speedup K --sysid I+1 [--defaults FILE]

in its own working directory ``workdir/<type>-<I>`` (each instance writes its own ``eeprom.bin``,
logs and terrain there; its console output goes to ``sitl.log`` in that directory).  Its MAVLink
address follows ArduPilot's convention, the same the built-in simulator announces: TCP
``5760 + 10 * I`` (see :mod:`sitl.spec`).  The simulation starts when the first client connects.

The binaries are found in the directory named by the environment variable ``ARDUPILOT_SITL_BIN``
or else on ``PATH``.  Each vehicle type's default parameter file (``copter.parm``,
``plane.parm``, ``rover.parm``) is taken from the directory in ``ARDUPILOT_SITL_DEFAULTS``, or
next to the binary, or from the ArduPilot source tree the binary was built in
(``Tools/autotest/default_params``); when none is found the firmware's built-in defaults apply.

**Network exposure:** real SITL binds its TCP ports on *all* interfaces (``0.0.0.0``), not only
loopback, so anyone who can reach this machine can command the simulated vehicles.  Run it on a
trusted network or inside a network namespace; the project's tests start it inside
``unshare -rn`` (a namespace that has only a loopback interface).

Each instance is started in its own process group; on cancellation every group gets SIGTERM and,
after :data:`STOP_TIMEOUT_S`, SIGKILL, and the launcher waits for every child, so no process is
left behind.

**One instance that exits does not stop the others** (a crashed vehicle costs the fleet one
vehicle, as the built-in simulator's ``crash:K`` switch does): the launcher announces it with one
line, the vehicle's own line with ``exited`` and how (see :func:`exit_line`, e.g.
``copter sysid 3: exited (killed by SIGKILL); sitl.log ends: ...``), and runs on with the rest.
When the last one has exited it raises :class:`ArduPilotSitlError`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import pathlib
import shutil
import signal
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from sitl.spec import Home, VehicleSpec, VehicleType

logger = logging.getLogger(__name__)

BIN_ENV = "ARDUPILOT_SITL_BIN"
DEFAULTS_ENV = "ARDUPILOT_SITL_DEFAULTS"
STOP_TIMEOUT_S = 5.0
LOG_TAIL_LINES = 3  # of an exited instance's sitl.log, in its exit line

BINARY_NAMES: Mapping[VehicleType, str] = {
    VehicleType.COPTER: "arducopter",
    VehicleType.PLANE: "arduplane",
    VehicleType.ROVER: "ardurover",
}
MODELS: Mapping[VehicleType, str] = {  # what sim_vehicle.py passes for the default frames
    VehicleType.COPTER: "+",  # a quad in "+" configuration
    VehicleType.PLANE: "plane",
    VehicleType.ROVER: "rover",
}
DEFAULT_PARAM_FILES: Mapping[VehicleType, str] = {
    VehicleType.COPTER: "copter.parm",
    VehicleType.PLANE: "plane.parm",
    VehicleType.ROVER: "rover.parm",
}


class ArduPilotSitlError(RuntimeError):
    """Real ArduPilot SITL could not be started or stopped running (sitl does not import gcs)."""


class ArduPilotBinaryMissing(ArduPilotSitlError):
    """A required ``arducopter`` / ``arduplane`` / ``ardurover`` binary was not found."""


@dataclass(frozen=True)
class InstanceLaunch:
    """Everything needed to start one SITL instance."""

    spec: VehicleSpec
    argv: tuple[str, ...]
    cwd: pathlib.Path


def find_binary(vtype: VehicleType, env: Mapping[str, str] | None = None) -> pathlib.Path:
    """The SITL binary for ``vtype`` from ``$ARDUPILOT_SITL_BIN`` or ``PATH``."""
    env = os.environ if env is None else env
    name = BINARY_NAMES[vtype]
    bin_dir = env.get(BIN_ENV)
    if bin_dir:
        candidate = pathlib.Path(bin_dir) / name
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
        where = f"in {BIN_ENV}={bin_dir}"
    else:
        found = shutil.which(name, path=env.get("PATH"))
        if found:
            return pathlib.Path(found)
        where = f"on PATH and {BIN_ENV} is not set"
    raise ArduPilotBinaryMissing(
        f"the ArduPilot SITL binary {name!r} was not found {where}: build ArduPilot with "
        f"`./waf configure --board sitl && ./waf copter plane rover` and set {BIN_ENV} to its "
        "build/sitl/bin directory."
    )


def find_default_params(
    vtype: VehicleType, binary: pathlib.Path, env: Mapping[str, str] | None = None
) -> pathlib.Path | None:
    """The vehicle type's default parameter file, or None to use the firmware's defaults."""
    env = os.environ if env is None else env
    name = DEFAULT_PARAM_FILES[vtype]
    candidates: list[pathlib.Path] = []
    if env.get(DEFAULTS_ENV):
        candidates.append(pathlib.Path(env[DEFAULTS_ENV]) / name)
    bin_dir = binary.resolve().parent
    candidates.append(bin_dir / name)
    # <ardupilot>/build/sitl/bin/arducopter -> <ardupilot>/Tools/autotest/default_params
    if len(bin_dir.parents) >= 3:
        candidates.append(bin_dir.parents[2] / "Tools" / "autotest" / "default_params" / name)
    return next((c for c in candidates if c.is_file()), None)


def plan_launches(
    specs: list[VehicleSpec],
    home: Home,
    speedup: float,
    workdir: pathlib.Path,
    env: Mapping[str, str] | None = None,
) -> list[InstanceLaunch]:
    """The command line and working directory of every instance; raises before starting any."""
    if not specs:
        raise ValueError("no vehicles to start: give at least one vehicle spec")
    if not speedup > 0:
        raise ValueError(f"speed-up {speedup} must be a positive number")
    binaries = {vtype: find_binary(vtype, env) for vtype in {s.type for s in specs}}
    launches = []
    for spec in specs:
        binary = binaries[spec.type]
        argv = [
            str(binary),
            "-I", str(spec.instance),
            "--model", MODELS[spec.type],
            "--home", spec.home(home).as_arg(),
            "--speedup", f"{speedup:g}",
            "--sysid", str(spec.sysid),
        ]
        defaults = find_default_params(spec.type, binary, env)
        if defaults is not None:
            argv += ["--defaults", str(defaults)]
        cwd = workdir / f"{spec.type.value}-{spec.instance}"
        launches.append(InstanceLaunch(spec, tuple(argv), cwd))
    return launches


def address_line(spec: VehicleSpec) -> str:
    """What the launcher prints for one vehicle: its type, system id and MAVLink address."""
    return f"{spec.type.value} sysid {spec.sysid}: tcp://127.0.0.1:{spec.tcp_port}"


async def _start(launch: InstanceLaunch) -> asyncio.subprocess.Process:
    launch.cwd.mkdir(parents=True, exist_ok=True)
    with open(launch.cwd / "sitl.log", "ab") as log:
        proc = await asyncio.create_subprocess_exec(
            *launch.argv,
            cwd=launch.cwd,
            stdin=asyncio.subprocess.DEVNULL,
            stdout=log,
            stderr=asyncio.subprocess.STDOUT,
            start_new_session=True,  # its own process group, so we can stop all it started
        )
    logger.info("started %s (pid %d) in %s", " ".join(launch.argv), proc.pid, launch.cwd)
    return proc


def _signal_group(proc: asyncio.subprocess.Process, sig: signal.Signals) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)  # start_new_session: the group id is the child's pid


async def _stop_all(procs: list[asyncio.subprocess.Process], timeout_s: float) -> None:
    """SIGTERM every process group, SIGKILL what is left after ``timeout_s``, reap all."""
    for proc in procs:
        _signal_group(proc, signal.SIGTERM)
    waits = [asyncio.ensure_future(p.wait()) for p in procs]
    if waits:
        _, pending = await asyncio.wait(waits, timeout=timeout_s)
        if pending:
            logger.warning("%d SITL instance(s) ignored SIGTERM; killing them", len(pending))
    for proc in procs:
        # SIGKILL the whole group even if the leader exited: it may have left children behind.
        _signal_group(proc, signal.SIGKILL)
    if waits:
        await asyncio.gather(*waits)


def how_it_exited(returncode: int) -> str:
    """``exit code 3`` / ``killed by SIGKILL`` (asyncio reports a signal as ``-signum``)."""
    if returncode < 0:
        try:
            name = signal.Signals(-returncode).name
        except ValueError:
            name = f"signal {-returncode}"
        return f"killed by {name}"
    return f"exit code {returncode}"


def log_tail(path: pathlib.Path, lines: int = LOG_TAIL_LINES, max_chars: int = 400) -> str:
    """The last ``lines`` non-empty lines of a console log, joined with `` | `` (bounded)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - 8192))
            data = fh.read().decode(errors="replace")
    except OSError:
        return ""
    tail = [line.strip() for line in data.splitlines() if line.strip()][-lines:]
    text = " | ".join(tail)
    return text if len(text) <= max_chars else "..." + text[-max_chars:]


def exit_line(spec: VehicleSpec, returncode: int, log: pathlib.Path) -> str:
    """What the launcher announces when one instance exits on its own (one line)."""
    tail = log_tail(log)
    said = f"; {log.name} ends: {tail}" if tail else f"; {log.name} is empty"
    return (f"{spec.type.value} sysid {spec.sysid}: exited ({how_it_exited(returncode)}){said} "
            f"(full log: {log})")


async def run_ardupilot(
    specs: list[VehicleSpec],
    home: Home,
    speedup: float,
    workdir: pathlib.Path,
    announce: Callable[[str], None],
) -> None:
    """Start one real SITL instance per spec and run until cancelled (then stop them all).

    An instance that exits on its own is announced (:func:`exit_line`) and the others run on.
    Raises :class:`ArduPilotBinaryMissing` before starting anything when a binary is missing,
    and :class:`ArduPilotSitlError` when the last instance has exited.
    """
    launches = plan_launches(specs, home, speedup, workdir)
    procs: list[asyncio.subprocess.Process] = []
    try:
        for launch in launches:
            procs.append(await _start(launch))
            announce(address_line(launch.spec))
        pairs = zip(procs, launches, strict=True)
        running = {asyncio.ensure_future(proc.wait()): (proc, launch) for proc, launch in pairs}
        last = ""
        try:
            while running:
                done, _ = await asyncio.wait(running, return_when=asyncio.FIRST_COMPLETED)
                for fut in done:
                    proc, launch = running.pop(fut)
                    _signal_group(proc, signal.SIGKILL)  # what it started goes with it
                    last = exit_line(launch.spec, fut.result(), launch.cwd / "sitl.log")
                    logger.warning("ArduPilot SITL instance %d: %s", launch.spec.instance, last)
                    announce(last)
        finally:
            for fut in running:
                fut.cancel()
        raise ArduPilotSitlError(f"every ArduPilot SITL instance has exited; the last: {last}")
    finally:
        # Runs on cancellation too; shield it so a second cancel cannot leave orphans.
        stopping = asyncio.ensure_future(_stop_all(procs, STOP_TIMEOUT_S))
        try:
            await asyncio.shield(stopping)
        except asyncio.CancelledError:
            await stopping
            raise


def can_isolate() -> bool:
    """Whether this machine lets us start a loopback-only network namespace (``unshare -rn``)."""
    import subprocess

    if shutil.which("unshare") is None or shutil.which("ip") is None:
        return False
    try:
        done = subprocess.run(["unshare", "-rn", "ip", "link", "set", "lo", "up"],
                              capture_output=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return done.returncode == 0


def isolated_argv(argv: list[str]) -> list[str]:
    """``argv`` run inside a new user + network namespace whose only interface is loopback.

    Real SITL binds every interface; started (with its ground station) through this, nothing
    outside the namespace can reach it, and its fixed ports cannot collide with anybody else's.
    """
    return ["unshare", "-rn", "sh", "-c", 'ip link set lo up && exec "$0" "$@"', *argv]
