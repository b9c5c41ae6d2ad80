"""The simulator as a child process of the station (``python -m sitl``, built-in or real SITL).

:func:`simulator` starts it on free local ports and yields a :class:`Simulator` once it printed
every vehicle's address; leaving the block stops it (SIGTERM, then SIGKILL).  It runs in a
session of its own, so that a signal sent to the station's process group (a terminal's Ctrl-C,
``kill -TERM -PGID``) does not kill it under the station's feet: the station closes its MAVSDK
links first and then stops it (no "Sending message failed" burst on the way out); and it is
asked to receive SIGTERM if the station dies without stopping it (Linux ``PR_SET_PDEATHSIG``).

:meth:`Simulator.watch` reads what the simulator says after its addresses: a vehicle's process
that exited (the real-SITL launcher's ``copter sysid 3: exited (killed by SIGKILL); ...``) is
kept in :attr:`Simulator.exits`, and when the whole simulator has exited, :attr:`Simulator.gone`
says how.  :class:`SimulatorReport` (a tick hook) turns both into ``vehicle-error`` events.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import re
import signal
import socket
import sys
import time
from collections.abc import AsyncIterator, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gcs.errors import SimulatorError
from gcs.scenario import Scenario
from gcs.station import safety
from gcs.station.state import EventKind

if TYPE_CHECKING:
    from gcs.station.mission import Mission

log = logging.getLogger(__name__)

SIM_START_TIMEOUT_S = 30.0
SIM_STOP_TIMEOUT_S = 10.0
_EXIT_LINE = re.compile(r"^\w+ sysid (\d+): exited \((.*?)\)")
_PR_SET_PDEATHSIG = 1


def free_port_base(count: int, stride: int = 10) -> int:
    """A base port with ``count`` free TCP ports ``base + stride * i`` on 127.0.0.1."""
    rng = random.Random()
    for _ in range(50):
        base = rng.randrange(40000, 60000 - stride * count, stride)
        if ports_free([base + stride * i for i in range(count)]):
            return base
    raise SimulatorError("no free local ports for the simulator; close other simulators")


def ports_free(ports: list[int]) -> bool:
    """Whether the simulator could listen on every one of ``ports`` on 127.0.0.1.

    Probed as the simulator binds them (``SO_REUSEADDR``, as asyncio's servers do), so a port
    left in TIME_WAIT by an earlier run counts as free, and one somebody listens on does not."""
    try:
        for port in ports:
            with socket.socket() as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                s.bind(("127.0.0.1", port))
                s.listen()
    except OSError:
        return False
    return True


def how_it_exited(returncode: int) -> str:
    """``exit code 1`` / ``killed by SIGKILL`` (asyncio reports a signal as ``-signum``)."""
    if returncode < 0:
        with contextlib.suppress(ValueError):
            return f"killed by {signal.Signals(-returncode).name}"
        return f"killed by signal {-returncode}"
    return f"exit code {returncode}"


@dataclass
class VehicleExit:
    """One vehicle's process that exited while the rest of the simulator runs on."""

    sysid: int
    how: str  # "killed by SIGKILL", "exit code 1"
    line: str  # the launcher's whole line (with the end of the vehicle's log)


@dataclass
class Simulator:
    process: asyncio.subprocess.Process
    tcp_ports: list[int]
    backend: str = "builtin"
    exits: list[VehicleExit] = field(default_factory=list)
    gone: str | None = None  # how the whole simulator ended, once it has
    gone_wall_s: float | None = None  # time.monotonic() when that was seen

    async def fault(self, line: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write((line + "\n").encode())
        await self.process.stdin.drain()

    async def watch(self) -> None:
        """Read the simulator's output until it exits; returns once :attr:`gone` is set."""
        stdout = self.process.stdout
        if stdout is not None:
            while line := await stdout.readline():
                text = line.decode(errors="replace").strip()
                match = _EXIT_LINE.match(text)
                if match:
                    log.warning("simulator: %s", text)
                    self.exits.append(VehicleExit(int(match[1]), match[2], text))
        code = await self.process.wait()
        what = "real ArduPilot SITL" if self.backend == "ardupilot" else "the built-in simulator"
        reason = f"the simulator ({what}, pid {self.process.pid}) exited ({how_it_exited(code)})"
        if self.backend == "ardupilot" and self.exits:
            reason += f" after every vehicle's process had exited; the last: {self.exits[-1].line}"
        self.gone, self.gone_wall_s = reason, time.monotonic()
        log.error("%s", reason)


class SimulatorReport:
    """A tick hook: a vehicle's process that exited, and the simulator's end, as events."""

    def __init__(self, sim: Simulator, vehicle_ids: Mapping[int, str]) -> None:
        self.sim = sim
        self.vehicle_ids = vehicle_ids  # system id -> mission id
        self._exits_told = 0
        self._gone_told = False

    def __call__(self, m: Mission, now_s: float) -> None:
        for ex in self.sim.exits[self._exits_told:]:
            vid = self.vehicle_ids.get(ex.sysid, f"sysid {ex.sysid}")
            m.emit(EventKind.VEHICLE_ERROR,
                   f"{vid}: its simulator process exited ({ex.how}); it is a crashed vehicle "
                   f"(its link is lost). {ex.line}",
                   vehicle_id=vid, command=None, retry=False, exited=ex.how)
            safety.process_exited(m, vid)
        self._exits_told = len(self.sim.exits)
        if self.sim.gone is not None and not self._gone_told:
            self._gone_told = True
            m.emit(EventKind.VEHICLE_ERROR, f"{self.sim.gone}: every vehicle's link will be lost",
                   vehicle_id=None, command=None, retry=False, simulator_gone=self.sim.gone)


# ``python -m sitl`` that asks the kernel for SIGTERM when the thread that started it ends
# (Linux ``prctl(PR_SET_PDEATHSIG)``; elsewhere it runs as plain ``python -m sitl``).  Done in
# the child itself: a ``preexec_fn`` is not safe in a process with threads (MAVSDK's).
_SITL_WITH_PARENT = (
    "import contextlib, ctypes, runpy, signal\n"
    "with contextlib.suppress(Exception):\n"
    f"    ctypes.CDLL(None).prctl({_PR_SET_PDEATHSIG}, int(signal.SIGTERM), 0, 0, 0)\n"
    "runpy.run_module('sitl', run_name='__main__', alter_sys=True)\n"
)


@contextlib.asynccontextmanager
async def simulator(scenario: Scenario, backend: str, speedup: float) -> AsyncIterator[Simulator]:
    n = scenario.fleet.uav_count + scenario.convoy.rover_count
    kinds = (f"{scenario.fleet.uav_kind}:{scenario.fleet.uav_count},"
             f"rover:{scenario.convoy.rover_count}")
    base = free_port_base(n)
    h = scenario.home
    args = [sys.executable, "-c", _SITL_WITH_PARENT, "--vehicles", kinds,
            f"--home={h.lat_deg},{h.lon_deg},{h.alt_m},{h.heading_deg}",
            "--speedup", f"{speedup:g}", "--tcp-base-port", str(base),
            "--udp-base-port", str(base + 5), "--backend", backend]
    if backend == "builtin":
        args += ["--position-delay", "1"]
    try:
        proc = await asyncio.create_subprocess_exec(
            *args, stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.DEVNULL, start_new_session=True)
    except OSError as exc:
        raise SimulatorError(f"cannot start the simulator: {exc}") from exc
    try:
        ports: list[int] = []
        assert proc.stdout is not None
        async with asyncio.timeout(SIM_START_TIMEOUT_S):
            while len(ports) < n:
                line = (await proc.stdout.readline()).decode()
                if not line:
                    raise SimulatorError("the simulator stopped before it printed its addresses")
                for word in line.split():
                    if word.startswith("tcp://"):
                        ports.append(int(word.rsplit(":", 1)[1]))
        yield Simulator(proc, ports, backend)
    except TimeoutError as exc:
        raise SimulatorError(
            f"the simulator did not print its {n} addresses within {SIM_START_TIMEOUT_S:g} s"
        ) from exc
    finally:
        await _stop(proc)


async def _stop(proc: asyncio.subprocess.Process) -> None:
    """SIGTERM, then SIGKILL after SIM_STOP_TIMEOUT_S; shielded, so a second cancel (a second
    Ctrl-C) cannot leave the simulator behind."""
    async def stop() -> None:
        if proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                proc.terminate()
            try:
                async with asyncio.timeout(SIM_STOP_TIMEOUT_S):
                    await proc.wait()
            except TimeoutError:
                with contextlib.suppress(ProcessLookupError):
                    proc.kill()
                await proc.wait()

    stopping = asyncio.ensure_future(stop())
    try:
        await asyncio.shield(stopping)
    except asyncio.CancelledError:
        await stopping
        raise
