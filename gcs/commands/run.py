"""``gcs run SCENARIO --out DIR``: fly a scenario headless and write its report.

Backends: ``fast`` (in-process simulated vehicles on a simulated clock: the same station code,
no sockets), ``builtin`` (the built-in MAVLink simulator started by this command, flown through
MAVSDK) and ``ardupilot`` (real ArduPilot SITL, started by the simulator's launcher).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import os
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Coroutine
from pathlib import Path
from typing import Any, TypeVar

from gcs.errors import InputError, ScenarioError
from gcs.scenario import Scenario, load_scenario
from gcs.station.mission import Mission
from gcs.station.speedup import parse_speedup

log = logging.getLogger(__name__)
T = TypeVar("T")


def register(subparsers: Any) -> None:
    parser: argparse.ArgumentParser = subparsers.add_parser(
        "run",
        help="fly a scenario headless and write summary.json, events, trajectory and plots",
        description="Fly a scenario headless (simulated) and write its report to DIR.",
    )
    parser.add_argument("scenario", type=Path, help="scenario TOML file")
    parser.add_argument("--out", type=Path, required=True, help="directory for the report")
    parser.add_argument("--backend", choices=["builtin", "ardupilot", "fast"], default="builtin",
                        help="builtin simulator via MAVSDK (default), ArduPilot SITL, or fast "
                             "in-process vehicles")
    parser.add_argument("--speedup", type=parse_speedup, default=10.0,
                        help="simulation speed-up for builtin/ardupilot (default 10), or 'auto': "
                             "the fastest at which short probe flights kept up on this machine; "
                             "MAVSDK's timeouts are scaled by it")
    parser.add_argument("--db", type=Path, default=None,
                        help="mission database (default: DIR/mission.sqlite, started fresh)")
    parser.add_argument("--forward", metavar="ADDR", action="append", default=[],
                        help="builtin/ardupilot: forward every vehicle's MAVLink traffic to this "
                             "endpoint too, e.g. udpout://127.0.0.1:14550 for QGroundControl "
                             "(repeatable; GCS_FORWARD, comma-separated)")
    parser.add_argument("--no-tlog", action="store_true",
                        help="builtin/ardupilot: do not write the vehicles' .tlog files into DIR")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=_handle)


def check_flyable(scenario: Scenario) -> str:
    """The mode the mission flies; ScenarioError if the scenario cannot be flown."""
    from gcs.station.config import config_from_scenario
    from gcs.station.protection import ProtectionController
    from gcs.station.state import ProtectionMode

    config = config_from_scenario(scenario)
    moving = len(scenario.convoy.route) >= 2 and scenario.convoy.start == "when-formed"
    mode = ProtectionMode.MOVING if moving else ProtectionMode.STATIC
    if scenario.threats and len(scenario.convoy.route) < 2:
        raise ScenarioError(
            "the scenario has threats but the convoy has no route to drive (give at least two "
            "convoy.route waypoints)"
        )
    try:
        needed = ProtectionController(config).minimum_team(mode)
    except ValueError as exc:
        raise ScenarioError(f"the protection cannot be planned: {exc}") from exc
    if scenario.protection.require_minimum_team and scenario.fleet.uav_count < needed:
        raise ScenarioError(
            f"the scenario asks for full coverage but has {scenario.fleet.uav_count} UAVs; "
            f"{mode.value} protection with r = {scenario.fleet.camera_radius_m:g} m and "
            f"R = {scenario.fleet.turn_radius_m:g} m needs at least {needed}"
        )
    if scenario.threats and scenario.fleet.uav_count < 2:
        raise ScenarioError("dispatching to threats needs at least two UAVs (one stays)")
    return mode.value


class Progress:
    """A one-line progress bar on stderr (a tick hook)."""

    def __init__(self, total_s: float, enabled: bool) -> None:
        self.total_s = total_s
        self.enabled = enabled and sys.stderr.isatty()
        self._last_wall = 0.0
        self.start_s: float | None = None

    def __call__(self, m: Mission, now_s: float) -> None:
        if not self.enabled or m.start_time_s is None:
            return
        wall = time.monotonic()
        if wall - self._last_wall < 0.25:
            return
        self._last_wall = wall
        frac = min(max((now_s - m.start_time_s) / self.total_s, 0.0), 1.0)
        bar = "#" * int(30 * frac)
        open_threats = sum(t.state.is_open for t in m.threats.values())
        sys.stderr.write(f"\r[{bar:<30}] {now_s - m.start_time_s:7.1f} s  {m.phase.value:<10} "
                         f"threats open {open_threats:<3}")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\n")


def _handle(args: argparse.Namespace) -> int:
    scenario = load_scenario(args.scenario)
    mode = check_flyable(scenario)
    if args.speedup != "auto" and not (math.isfinite(args.speedup) and args.speedup > 0):
        raise InputError("--speedup must be a positive number or 'auto'")
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    db = args.db or out / "mission.sqlite"
    if args.db is None and db.exists():
        db.unlink()
    (out / "summary.json").unlink(missing_ok=True)  # a stopped run says whether it wrote one
    forward = forward_setting(args.forward)
    progress = Progress(scenario.duration_s, not args.quiet)
    stop = StopOnSignal()
    stop.until_the_loop_runs()
    try:
        if args.backend == "fast":
            summary = asyncio.run(stop.around(run_fast(scenario, out, db, mode, progress)))
        else:
            from gcs.station.flown import run_flown

            if args.speedup == "auto":
                from gcs.station.speedup import pick_speedup

                args.speedup = asyncio.run(pick_speedup(scenario, mode, args.backend))
                print(f"--speedup auto: flying at {args.speedup:g}x")
            summary = asyncio.run(stop.around(
                run_flown(scenario, out, db, mode, progress, backend=args.backend,
                          speedup=args.speedup, forward=forward, tlog=not args.no_tlog)))
    except asyncio.CancelledError:
        if stop.signum is None:
            raise
        progress.close()
        where = (f"its report (so far) is in {out}" if (out / "summary.json").exists()
                 else "it had not started flying, so there is no report")
        print(f"gcs: {stop.reason}; the run was stopped and {where}", file=sys.stderr)
        return 128 + stop.signum
    finally:
        progress.close()
    print(f"coverage {summary['coverage_fraction']:.4f}, cleared {summary['threats_cleared']}, "
          f"persistent {summary['threats_persistent']}, replans {summary['replans']}, "
          f"fuel imbalance {summary['fuel_imbalance']:.3f}, "
          f"{summary['sim_duration_s']:.0f} s simulated in {summary['wall_duration_s']:.1f} s; "
          f"report in {out}")
    loop = summary.get("control_loop") or {}
    if args.backend != "fast" and not loop.get("kept_up", True):
        print(f"gcs: warning: the control loop fell behind the vehicles' clock in "
              f"{loop['late_ticks']} of {loop['ticks']} ticks (up to {loop['max_late_s']:.2f} s "
              "late in vehicle time): this result may depend on the machine's load; fly again "
              "with a lower --speedup or --speedup auto", file=sys.stderr)
    return 0


class StopOnSignal:
    """SIGINT and SIGTERM cancel the run (whatever it is doing, also when the shell started it
    with SIGINT ignored): the run closes its vehicles, MAVSDK and the simulator and writes its
    report, then ``asyncio.run`` raises ``CancelledError``.  A second signal is only logged:
    the first one's clean-up is bounded."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None

    def until_the_loop_runs(self) -> None:
        """Before the event loop takes the signals over: both raise KeyboardInterrupt (the
        CLI's "interrupted"), also SIGINT that the shell had set to be ignored."""
        def interrupt(signum: int, frame: object) -> None:
            raise KeyboardInterrupt

        for sig in self.SIGNALS:
            signal.signal(sig, interrupt)

    @property
    def reason(self) -> str:
        return f"stopped by {signal.Signals(self.signum).name}" if self.signum else "running"

    async def around(self, coro: Coroutine[Any, Any, T]) -> T:
        loop = asyncio.get_running_loop()
        task = asyncio.current_task()
        assert task is not None

        def on_signal(signum: int) -> None:
            if self.signum is not None:
                log.warning("%s again: already stopping", signal.Signals(signum).name)
                return
            self.signum = signum
            task.cancel(self.reason)

        installed = []
        for sig in self.SIGNALS:
            with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
                loop.add_signal_handler(sig, on_signal, sig)
                installed.append(sig)
        try:
            return await coro
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)


async def run_fast(scenario: Scenario, out: Path, db: Path, mode: str,
                   progress: Callable[[Mission, float], None] | None = None) -> dict[str, Any]:
    from gcs.report import RunResult, write_report
    from gcs.station.scenario_run import build_fast_station, start_escort

    run = build_fast_station(scenario, db)
    if progress is not None:
        run.station.hooks.append(progress)
    wall0 = time.monotonic()
    sim0 = run.world.time_s
    await start_escort(run.station)
    await run.station.run()
    result = RunResult(
        snapshot=run.station.snapshot(), recorder=run.recorder,
        events=run.station.store.all_events(), sim_duration_s=run.world.time_s - sim0,
        wall_duration_s=time.monotonic() - wall0, mission_mode=mode, backend="fast",
        control_loop=run.station.clock.lag.summary(),
        end_reason="mission complete" if run.station.finished else "the scenario's time ran out",
    )
    run.station.store.close()
    return write_report(result, out)


def all_events(station: Any) -> list[Any]:
    """Every event of a station's mission (kept for callers of the command's old helper; the
    station's store has it: :meth:`gcs.station.store.MissionStore.all_events`)."""
    return list(station.store.all_events())


def forward_setting(given: list[str]) -> list[str]:
    """``--forward`` endpoints, else ``GCS_FORWARD`` (comma-separated), checked."""
    from gcs.vehicles.mavsdk_hub import check_forward_url

    urls = given or [u for u in os.environ.get("GCS_FORWARD", "").split(",") if u.strip()]
    return [check_forward_url(u) for u in urls]


def temp_db() -> Path:
    return Path(tempfile.mkdtemp(prefix="gcs-run-")) / "mission.sqlite"
