"""``--speedup auto``: the fastest simulation speed-up this machine holds for a scenario.

A flown result must not depend on whether the machine kept up, so ``auto`` measures it: it
flies the scenario's start (take-off and forming, :data:`PROBE_MISSION_S` of mission time) at
each candidate speed-up, fastest first, and takes the first at which the station's control
loop kept up with the vehicles' clock (:class:`~gcs.station.clock.LoopLag`), the simulator
held the speed-up (within :data:`HELD_FRACTION`) and no link was taken for lost.  The full run
reports its own ``control_loop`` again, so a machine that got busier later shows.
"""

from __future__ import annotations

import argparse
import logging
import tempfile
from pathlib import Path
from typing import Any

from gcs.scenario import Scenario

log = logging.getLogger(__name__)

CANDIDATES = (20.0, 10.0, 6.0, 4.0, 2.0, 1.0)
PROBE_MISSION_S = 30.0
HELD_FRACTION = 0.85


def parse_speedup(text: str) -> float | str:
    """argparse type for ``--speedup``: a positive number or ``auto``."""
    if text.strip().lower() == "auto":
        return "auto"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is neither a number nor 'auto'") from None
    return value


def held(summary: dict[str, Any], speedup: float) -> bool:
    """Whether a run at ``speedup`` kept up: loop on time, speed-up held, no link lost."""
    loop = summary.get("control_loop") or {}
    achieved = summary.get("speedup_achieved") or 0.0
    return bool(loop.get("kept_up")) and achieved >= HELD_FRACTION * speedup \
        and summary.get("links_lost", 0) == 0


async def pick_speedup(scenario: Scenario, mode: str, backend: str,
                       candidates: tuple[float, ...] = CANDIDATES,
                       announce: Any = print) -> float:
    """The first of ``candidates`` at which a short probe flight held (else the slowest)."""
    from gcs.station.flown import run_flown

    probe = scenario.model_copy(update={"duration_s": PROBE_MISSION_S})
    for speedup in candidates:
        with tempfile.TemporaryDirectory(prefix="gcs-speedup-") as tmp:
            out = Path(tmp)
            summary = await run_flown(probe, out, out / "probe.sqlite", mode, backend=backend,
                                      speedup=speedup)
        loop = summary.get("control_loop") or {}
        ok = held(summary, speedup)
        announce(f"speed-up probe {speedup:g}x: achieved {summary['speedup_achieved']:.2f}x, "
                 f"{loop.get('late_ticks', 0)} of {loop.get('ticks', 0)} ticks late, "
                 f"{summary.get('links_lost', 0)} links lost: {'held' if ok else 'not held'}")
        if ok:
            return speedup
    log.warning("no speed-up candidate held; flying at %gx", candidates[-1])
    return candidates[-1]
