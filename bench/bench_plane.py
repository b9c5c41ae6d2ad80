"""Fixed-wing teams on the built-in simulator and on real ArduPlane SITL, side by side
(``python3 -m bench.bench_plane``; issue 10's measured table).

For each plane scenario (``scenarios/*-plane.toml``) and each backend it flies the scenario end
to end (``gcs run``'s path: :func:`gcs.station.flown.run_flown`) and samples every control tick
after the team formed:

* coverage fraction and longest gap (the run's report);
* orbit radius error: the escort's distance from the centre of the circle its reference is on
  minus ``R`` (mean of the absolute error and max, as % of R), sampled while it is on it;
* slot phase error: the along-track distance to its reference on that circle over ``v`` (s);
* per dispatch: the planner's predicted ``T_i`` (to the threat, inspect, back at ``Va``) and the
  flown time from the decision until the UAV is an escort again;
* fuel imbalance (figure14-plane) and the convoy's closest approach to a keep-out circle
  (figure12-plane);
* how long after the last take-off the first team formed (``--formations nearest matched``
  compares a fresh static schedule started now with one matched to the planes), and per
  dispatch the predicted outbound against the flown phases (stderr).

Real ArduPlane needs ``ARDUPILOT_SITL_BIN`` (and ``ARDUPILOT_SITL_DEFAULTS``) and a network
namespace: run the bench as ``unshare -rn sh -c 'ip link set lo up && python3 -m
bench.bench_plane'`` (real SITL binds every interface).  Each number is the median of
``--runs`` runs; the last column is real ArduPlane's value as a ratio of the built-in
simulator's (with ``--methods circles look-ahead``: the look-ahead point's as a ratio of the
circles'), measured in the same run (the baseline).
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import statistics
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.commands.run import check_flyable, run_fast
from gcs.planner import dispatch as pd
from gcs.planner import plane_times
from gcs.scenario import load_scenario
from gcs.station import plane_guidance
from gcs.station.flown import run_flown
from gcs.station.mission import Mission
from gcs.station.state import UavRole

SCENARIOS = ("static-plane", "moving-plane", "figure12-plane", "figure14-plane")
ROOT = Path(__file__).resolve().parents[1]


@dataclass
class PlaneSampler:
    """A tick hook: radius and slot errors of the escorts, dispatch times."""

    radius_err_m: list[float] = field(default_factory=list)
    slot_err_s: list[float] = field(default_factory=list)
    turn_radius_m: float = 0.0
    dispatches: list[tuple[str, float, float, float | None]] = field(default_factory=list)
    # the chapter's straight-line T_i of the same dispatches (the baseline), by threat id
    straight_s: dict[str, float] = field(default_factory=dict)
    _open: dict[str, tuple[str, float, float]] = field(default_factory=dict)
    _seen_decisions: int = 0
    mission: Mission | None = None  # the last one seen: its UAVs' end (landed, where)
    # per dispatch (threat id): predicted outbound (s) and the flown phase times (s after the
    # decision: inspection start, return start)
    phases: dict[str, dict[str, float]] = field(default_factory=dict)
    up_s: float | None = None  # first tick with every UAV up (none launching)
    formed_s: float | None = None  # first tick the first team had formed

    def __call__(self, m: Mission, now_s: float) -> None:
        self.mission = m
        self.turn_radius_m = m.config.turn_radius_m
        if self.up_s is None and all(u.role not in (UavRole.LAUNCHING, UavRole.STANDBY)
                                     for u in m.uavs.values()):
            self.up_s = m.time_s
        if self.formed_s is None and m.team_formed:
            self.formed_s = m.time_s
        for d in m.decisions[self._seen_decisions:]:
            cost = next((c for c in d.costs if c.uav_id == d.chosen_uav_id), None)
            if d.chosen_uav_id is not None and cost is not None:
                self._open[d.chosen_uav_id] = (d.threat_id, d.time_s, cost.time_to_clear_s)
                self.straight_s[d.threat_id] = _straight_t_i(m, d.chosen_uav_id, d.threat_id)
                self.phases[d.threat_id] = {
                    "out_pred": _outbound_s(m, d.chosen_uav_id, d.threat_id),
                    "t_pred": cost.time_to_clear_s}
        self._seen_decisions = len(m.decisions)
        for uid, (tid, t0, predicted) in list(self._open.items()):
            ph = self.phases.setdefault(tid, {})
            role = m.uavs[uid].role
            if role == UavRole.INSPECTING and "inspect" not in ph:
                ph["inspect"] = m.time_s - t0
            if role == UavRole.RETURNING and "return" not in ph:
                ph["return"] = m.time_s - t0
            if m.uavs[uid].role == UavRole.ESCORTING:
                self.dispatches.append((tid, t0, predicted, m.time_s - t0))
                self.phases.setdefault(tid, {})["flown"] = m.time_s - t0
                del self._open[uid]
        if not m.team_formed:
            return  # joining or re-phasing: not yet held to the slot
        v = m.config.cruise_speed_m_s
        for uav in m.escorts():
            found = plane_guidance.escort_circle(m, uav.uav_id)
            if found is None or uav.tel is None:
                continue
            circle, ref = found
            here = uav.tel.position
            if not plane_guidance.on_circle(circle, here):
                continue
            flown = math.hypot(here.x_m - circle.center_x_m, here.y_m - circle.center_y_m)
            self.radius_err_m.append(flown - circle.radius_m)
            self.slot_err_s.append(
                circle.along_track_m(ref.x_m, ref.y_m, here.x_m, here.y_m) / v)

    def landings(self) -> dict[str, dict[str, Any]]:
        """Each UAV's end of flight: seen landed (mission seconds after the mission completed),
        its distance from where it took off, and whether it is on the ground and disarmed."""
        m = self.mission
        out: dict[str, dict[str, Any]] = {}
        if m is None:
            return out
        for uid, u in m.uavs.items():
            tel = u.tel
            out[uid] = {
                "role": u.role.value,
                "landed_after_complete_s": (None if u.landed_s is None or m.completed_s is None
                                            else round(u.landed_s - m.completed_s, 1)),
                "home_loiter_after_complete_s": (
                    None if u.home_loiter_s is None or m.completed_s is None
                    else round(u.home_loiter_s - m.completed_s, 1)),
                "from_home_m": (None if tel is None or u.home is None
                                else round(tel.position.distance_xy_m(u.home), 1)),
                "in_air": None if tel is None else tel.in_air,
                "armed": None if tel is None else tel.armed,
                "mode": None if tel is None else tel.mode,
            }
        return out

    def finish(self) -> None:
        for tid, t0, predicted in self._open.values():
            self.dispatches.append((tid, t0, predicted, None))
        self._open.clear()


def _outbound_s(m: Mission, uav_id: str, threat_id: str) -> float:
    """The planner's outbound time (decision until the inspection starts) of this dispatch."""
    tel, threat = m.uavs[uav_id].tel, m.threats[threat_id]
    if tel is None:
        return math.nan
    timing = plane_guidance.dispatch_timing(m.config, m.plane.limits)
    go = plane_times.outbound([[tel.position.x_m, tel.position.y_m]], [tel.heading_rad],
                              (threat.position.x_m, threat.position.y_m), timing)
    return float(go.length_m[0]) / m.config.dash_speed_m_s


def _phase_text(phases: dict[str, dict[str, float]], insp_s: float) -> str:
    """Per dispatch: outbound / back, predicted -> flown (s)."""
    out = []
    for tid, ph in phases.items():
        op, tp = ph.get("out_pred", math.nan), ph.get("t_pred", math.nan)
        fi, fr = ph.get("inspect", math.nan), ph.get("return", math.nan)
        out.append(f"{tid}: out {op:.1f}->{fi:.1f} insp {insp_s:.1f}->{fr - fi:.1f} "
                   f"back {tp - op - insp_s:.1f}->{ph.get('flown', math.nan) - fr:.1f}")
    return "; ".join(out)


def _straight_t_i(m: Mission, uav_id: str, threat_id: str) -> float:
    """The chapter's T_i (straight lines at Va) for this dispatch, from where the UAV is now."""
    route, tel, threat = m.convoy.planner, m.uavs[uav_id].tel, m.threats[threat_id]
    if route is None or tel is None:
        return math.nan
    cfg = m.config
    arc = min(max(m.convoy.progress_m, 0.0), route.length_m)
    t = pd.round_trip_times_s(route, [[tel.position.x_m, tel.position.y_m]],
                              (threat.position.x_m, threat.position.y_m), arc,
                              cfg.convoy_speed_m_s, cfg.dash_speed_m_s, cfg.inspection_time_s)
    return float(t[0])


@dataclass
class EscortMethod:
    """A tick hook that sets how escorts are flown (plane_guidance.CIRCLES or LOOK_AHEAD)."""

    method: str
    formation: str = plane_guidance.MATCHED

    def __call__(self, m: Mission, now_s: float) -> None:
        m.plane.escort = self.method
        m.plane.formation = self.formation


async def fly(name: str, backend: str, speedup: float, out: Path,
              method: str = plane_guidance.CIRCLES, scenarios_dir: Path | None = None,
              formation: str = plane_guidance.MATCHED) -> dict[str, Any]:
    """Fly ``scenarios_dir/name.toml`` (default: the shipped scenarios) end to end."""
    scenario = load_scenario((scenarios_dir or ROOT / "scenarios") / f"{name}.toml")
    out.mkdir(parents=True, exist_ok=True)
    (out / "m.sqlite").unlink(missing_ok=True)
    sampler = PlaneSampler()
    escort = EscortMethod(method, formation)
    if backend == "fast":  # in-process planes (the built-in simulator's physics), no MAVLink

        def hooks(m: Mission, now_s: float) -> None:
            escort(m, now_s)
            sampler(m, now_s)

        summary = await run_fast(scenario, out, out / "m.sqlite", check_flyable(scenario),
                                 hooks)
    else:
        summary = await run_flown(scenario, out, out / "m.sqlite", check_flyable(scenario),
                                  backend=backend, speedup=speedup, extra_hooks=(escort, sampler))
    sampler.finish()
    big_r = scenario.fleet.turn_radius_m
    abs_err = [abs(e) for e in sampler.radius_err_m]
    slot = [abs(e) for e in sampler.slot_err_s]
    flown_ratio = [f / p for _, _, p, f in sampler.dispatches if f is not None and p > 0]
    line_ratio = [f / sampler.straight_s[t] for t, _, _, f in sampler.dispatches
                  if f is not None and sampler.straight_s.get(t, 0.0) > 0]
    return {
        "coverage": summary["coverage_fraction"],
        "longest_gap_s": summary["longest_gap_s"],
        "radius_err_mean_pct": 100 * statistics.fmean(abs_err) / big_r if abs_err else math.nan,
        "radius_err_max_pct": 100 * max(abs_err) / big_r if abs_err else math.nan,
        "slot_err_mean_s": statistics.fmean(slot) if slot else math.nan,
        "slot_err_max_s": max(slot) if slot else math.nan,
        "dispatches": len(sampler.dispatches),
        "ti_flown_over_predicted_max": max(flown_ratio) if flown_ratio else math.nan,
        "ti_flown_over_predicted_min": min(flown_ratio) if flown_ratio else math.nan,
        "ti_line_flown_over_predicted_max": max(line_ratio) if line_ratio else math.nan,
        "ti_line_flown_over_predicted_min": min(line_ratio) if line_ratio else math.nan,
        "ti_pairs": [(t, round(sampler.straight_s.get(t, math.nan), 1), round(p, 1),
                      None if f is None else round(f, 1))
                     for t, _, p, f in sampler.dispatches],
        "formed_after_up_s": (sampler.formed_s - sampler.up_s
                              if sampler.formed_s is not None and sampler.up_s is not None
                              else math.nan),
        "phases": _phase_text(sampler.phases, scenario.dispatch.inspection_time_s),
        "threats_cleared": summary["threats_cleared"],
        "threats_persistent": summary["threats_persistent"],
        "threats_total": summary["threats_total"],
        "fuel_imbalance": summary["fuel_imbalance"],
        "keep_out_clearance_m": summary["min_keep_out_clearance_m"],
        "phase": summary["phase"],
        "landings": sampler.landings(),
        "links_lost": summary["links_lost"],
        "kept_up": bool((summary.get("control_loop") or {}).get("kept_up", True)),
    }


ROWS = [
    ("formed_after_up_s", "team formed after the last take-off (s)", "{:.1f}"),
    ("coverage", "coverage fraction", "{:.3f}"),
    ("longest_gap_s", "longest gap (s)", "{:.1f}"),
    ("radius_err_mean_pct", "radius error mean (% of R)", "{:.1f}"),
    ("radius_err_max_pct", "radius error max (% of R)", "{:.1f}"),
    ("slot_err_mean_s", "slot error mean (s)", "{:.2f}"),
    ("slot_err_max_s", "slot error max (s)", "{:.2f}"),
    ("dispatches", "dispatches", "{:.0f}"),
    ("ti_flown_over_predicted_min", "flown / predicted T_i, min", "{:.2f}"),
    ("ti_flown_over_predicted_max", "flown / predicted T_i, max", "{:.2f}"),
    ("ti_line_flown_over_predicted_min", "flown / chapter's straight-line T_i, min", "{:.2f}"),
    ("ti_line_flown_over_predicted_max", "flown / chapter's straight-line T_i, max", "{:.2f}"),
    ("threats_cleared", "threats cleared", "{:.0f}"),
    ("threats_persistent", "threats persistent", "{:.0f}"),
    ("fuel_imbalance", "fuel imbalance (max / min)", "{:.3f}"),
    ("keep_out_clearance_m", "keep-out clearance (m)", "{:.1f}"),
]


def _median(runs: list[dict[str, Any]], key: str) -> float:
    values = [r[key] for r in runs if isinstance(r.get(key), int | float)
              and not math.isnan(float(r[key]))]
    return statistics.median(values) if values else math.nan


def _fmt(fmt: str, value: float) -> str:
    return "-" if math.isnan(value) else fmt.format(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", nargs="*", default=list(SCENARIOS))
    parser.add_argument("--backends", nargs="*", default=["builtin", "ardupilot"],
                        help="builtin, ardupilot, or fast (in-process, gcs run --backend fast)")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--speedup", type=float, default=5.0)
    parser.add_argument("--methods", nargs="*", default=[plane_guidance.CIRCLES],
                        choices=[plane_guidance.CIRCLES, plane_guidance.LOOK_AHEAD],
                        help="how escorts are flown (compare both with both names)")
    parser.add_argument("--formations", nargs="*", default=[plane_guidance.MATCHED],
                        choices=[plane_guidance.MATCHED, plane_guidance.NEAREST],
                        help="how a fresh static schedule is started (compare both)")
    parser.add_argument("--keep", type=Path, default=None,
                        help="keep each run's report in "
                        "KEEP/<scenario>-<backend>-<method>-<formation>-<run>")
    args = parser.parse_args(argv)
    backends = list(args.backends)
    if "ardupilot" in backends and not os.environ.get("ARDUPILOT_SITL_BIN"):
        print("ARDUPILOT_SITL_BIN is not set: real ArduPlane left out", file=sys.stderr)
        backends.remove("ardupilot")
    columns = [(b, meth, form) for form in args.formations for meth in args.methods
               for b in backends]
    for name in args.scenarios:
        results: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
        for backend, method, formation in columns:
            for i in range(args.runs):
                with tempfile.TemporaryDirectory(prefix="bench-plane-") as tmp:
                    out = Path(tmp) if args.keep is None else (
                        args.keep / f"{name}-{backend}-{method}-{formation}-{i + 1}")
                    r = asyncio.run(fly(name, backend, args.speedup, out, method,
                                        formation=formation))
                results.setdefault((backend, method, formation), []).append(r)
                print(f"# {name} {backend} {method} {formation} run {i + 1}: T_i (threat, "
                      f"straight-line, predicted, flown) {r['ti_pairs']} phase {r['phase']}; "
                      f"phases {r['phases']}; formed {r['formed_after_up_s']:.1f} s after the "
                      f"last take-off; links lost {r['links_lost']}; end of flight "
                      f"{r['landings']}", file=sys.stderr)
        print(f"\n### {name} (median of {args.runs} run(s), speed-up {args.speedup:g})\n")
        print("| measure | " + " | ".join(f"{b} {meth} {form}" for b, meth, form in columns)
              + " | ratio last / first |")
        print("|---|" + "---|" * (len(columns) + 1))
        for key, label, fmt in ROWS:
            cells = [_median(results[c], key) for c in columns]
            ratio = (cells[-1] / cells[0] if len(cells) >= 2 and cells[0] not in (0, 0.0)
                     and not math.isnan(cells[0]) and not math.isnan(cells[-1]) else math.nan)
            print(f"| {label} | " + " | ".join(_fmt(fmt, c) for c in cells)
                  + f" | {_fmt('{:.2f}', ratio)} |")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    # A MAVSDK call still blocked in the hub's thread pool after a vehicle's link died under load
    # keeps the interpreter's exit waiting for that thread for ever: leave without joining it.
    os._exit(code)
