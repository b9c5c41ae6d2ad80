"""End to end: the plane scenarios flown by the station through MAVSDK against the built-in
simulator and against real ArduPlane SITL (when ``ARDUPILOT_SITL_BIN`` is set), and served by
``gcs serve``.  One flight per scenario and backend (module-scoped); several assertions read it.

Issue 10's targets, on both backends: coverage >= 0.99 with the chapter's minimum team (these
scenarios leave 16 % slack), orbit radius error <= 5 % of R (mean), slot error <= 2 s (mean),
and figure12-plane's outcome the same as its copter version's.  At the end of moving-plane (the
convoy arrived) the planes fly ArduPlane's landing sequence home: each lands near its NAV_LAND
point (its take-off point), disarms, and the station reports it (``landed``)."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from bench.bench_plane import fly
from gcs.scenario import load_scenario
from sitl.ardupilot import can_isolate

from ..api.server import running_server
from .conftest import SCENARIOS

pytestmark = [pytest.mark.e2e]
ROOT = Path(__file__).resolve().parents[2]
REAL_BIN = os.environ.get("ARDUPILOT_SITL_BIN")


def _shortened(name: str, tmp: Path, replace: dict[str, str]) -> Path:
    """A copy of a shipped scenario under ``tmp/scenarios`` with lines replaced."""
    text = (SCENARIOS / f"{name}.toml").read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    (tmp / "scenarios").mkdir(exist_ok=True)
    path = tmp / "scenarios" / f"{name}.toml"
    path.write_text(text)
    load_scenario(path)  # still valid
    return path


SHORT = {
    "static-plane": {"duration_s = 240.0": "duration_s = 200.0"},
    "moving-plane": {"route = [[0.0, 0.0], [1000.0, 0.0]]": "route = [[0.0, 0.0], [600.0, 0.0]]"},
}


def _fly_builtin(name: str, tmp: Path, speedup: float) -> dict[str, Any]:
    """One flight; flown again at 2x if the control loop did not keep up with the vehicles'
    clock (then the run measured the machine, not the guidance: summary's ``control_loop``)."""
    path = _shortened(name, tmp, SHORT.get(name, {}))
    r = asyncio.run(fly(name, "builtin", speedup, tmp / "out", scenarios_dir=path.parent))
    if not r["kept_up"] and speedup > 2.0:
        r = asyncio.run(fly(name, "builtin", 2.0, tmp / "out-2x", scenarios_dir=path.parent))
    return r


@pytest.fixture(scope="module")
def static_builtin(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _fly_builtin("static-plane", tmp_path_factory.mktemp("static"), 5.0)


@pytest.fixture(scope="module")
def moving_builtin(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _fly_builtin("moving-plane", tmp_path_factory.mktemp("moving"), 5.0)


def _targets(r: dict[str, Any]) -> None:
    assert r["coverage"] >= 0.99, r
    assert r["radius_err_mean_pct"] <= 5.0, r
    assert r["slot_err_mean_s"] <= 2.0, r


@pytest.mark.timeout(360)
def test_static_planes_on_the_builtin_simulator(static_builtin: dict[str, Any]) -> None:
    _targets(static_builtin)
    assert static_builtin["phase"] == "escorting"


@pytest.mark.timeout(360)
def test_moving_planes_on_the_builtin_simulator(moving_builtin: dict[str, Any]) -> None:
    _targets(moving_builtin)
    assert moving_builtin["phase"] == "complete"  # the convoy drove its whole route


LANDED_WITHIN_M = 25.0  # measured stops: real ArduPlane 1-10 m, built-in 3-4 m from the point


def _landed_near_home(r: dict[str, Any]) -> None:
    """Every plane was sent home when the mission completed, landed (the station's ``landed``
    event, after flying back), stopped near its land point, on the ground, disarmed, in AUTO."""
    landings = r["landings"]
    assert len(landings) == 4, r
    for uid, end in landings.items():
        assert end["role"] == "returning-to-launch", (uid, end)
        assert end["landed_after_complete_s"] is not None, (uid, end)
        assert end["landed_after_complete_s"] > 30.0, (uid, end)  # the way back and the glide
        assert end["from_home_m"] <= LANDED_WITHIN_M, (uid, end)
        assert end["in_air"] is False and end["armed"] is False and end["mode"] == "AUTO", end


@pytest.mark.timeout(360)
def test_moving_planes_land_home_at_the_end_on_the_builtin_simulator(
        moving_builtin: dict[str, Any]) -> None:
    _landed_near_home(moving_builtin)


@pytest.mark.timeout(300)
def test_figure12_planes_clear_one_threat_and_replan_around_the_persistent(
        tmp_path: Path) -> None:
    # at the end the two planes loiter over home (RTL) instead of landing: the flown check of
    # plane_return = "loiter", and a shorter end than the landing's
    path = _shortened("figure12-plane", tmp_path, {
        'uav_kind = "plane"': 'uav_kind = "plane"\nplane_return = "loiter"'})
    r = asyncio.run(fly("figure12-plane", "builtin", 5.0, tmp_path / "out",
                        scenarios_dir=path.parent))
    assert r["threats_cleared"] == 1 and r["threats_persistent"] == 1, r
    assert r["phase"] == "complete", r
    assert r["keep_out_clearance_m"] >= 0.0, r
    assert r["dispatches"] == 2 and all(f is not None for *_, f in r["ti_pairs"]), r
    for uid, end in r["landings"].items():
        assert end["home_loiter_after_complete_s"] is not None, (uid, end)
        assert end["landed_after_complete_s"] is None, (uid, end)
        assert end["in_air"] is True and end["mode"] == "RTL", (uid, end)
        assert end["from_home_m"] <= 200.0, (uid, end)


# ---- real ArduPlane SITL ---------------------------------------------------------------------


REAL_SCRIPT = """
import asyncio, json, sys
from pathlib import Path
from bench.bench_plane import fly
r = asyncio.run(fly(sys.argv[1], "ardupilot", float(sys.argv[2]), Path(sys.argv[3]),
                    scenarios_dir=Path(sys.argv[4])))
print("RESULT " + json.dumps(r), flush=True)
import os
os._exit(0)  # a MAVSDK call left blocked in the hub's pool (link lost) must not hold the exit
"""


def _fly_real(name: str, tmp: Path, speedup: float) -> dict[str, Any]:
    if not REAL_BIN:
        pytest.skip("ARDUPILOT_SITL_BIN is not set (no real ArduPlane SITL binaries)")
    if not can_isolate():
        pytest.skip("cannot create a user + network namespace here (unshare -rn failed); real "
                    "SITL binds all interfaces, so it is only run isolated")
    path = _shortened(name, tmp, SHORT.get(name, {}))
    cmd = ["unshare", "-rn", "sh", "-c",
           f'ip link set lo up && exec "{sys.executable}" -c "$0" "$1" "$2" "$3" "$4"',
           REAL_SCRIPT, name, str(speedup), str(tmp / "out"), str(path.parent)]
    started = time.monotonic()
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=400, cwd=ROOT)
    lines = [ln for ln in done.stdout.splitlines() if ln.startswith("RESULT ")]
    assert done.returncode == 0 and lines, done.stderr[-3000:]
    result: dict[str, Any] = json.loads(lines[-1].removeprefix("RESULT "))
    result["wall_s"] = time.monotonic() - started
    return result


@pytest.fixture(scope="module")
def static_real(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _fly_real("static-plane", tmp_path_factory.mktemp("static-real"), 5.0)


@pytest.fixture(scope="module")
def moving_real(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    return _fly_real("moving-plane", tmp_path_factory.mktemp("moving-real"), 5.0)


@pytest.mark.timeout(420)
def test_static_planes_on_real_arduplane(static_real: dict[str, Any]) -> None:
    _targets(static_real)


@pytest.mark.timeout(420)
def test_moving_planes_on_real_arduplane(moving_real: dict[str, Any]) -> None:
    _targets(moving_real)
    assert moving_real["phase"] == "complete"


@pytest.mark.timeout(420)
def test_moving_planes_land_home_at_the_end_on_real_arduplane(moving_real: dict[str, Any]) -> None:
    _landed_near_home(moving_real)


# ---- gcs serve ---------------------------------------------------------------------------------

@pytest.mark.timeout(240)
def test_gcs_serve_flies_static_planes_and_reports_their_orbits(tmp_path: Path) -> None:
    """``gcs serve --scenario static-plane.toml``: the planes form the team, the API says they
    are planes and gives each slot's circle (what the dashboard draws), and the convoy is in
    view at every sample once formed."""
    scenario = SCENARIOS / "static-plane.toml"

    def snapshot() -> dict[str, Any] | None:
        r = srv.client.get("/api/snapshot")
        if r.status_code == 503:  # shed under load (problem+json, retry after 1 s)
            return None
        assert r.status_code == 200, r.text
        return dict(r.json())

    with running_server(tmp_path, speedup=5.0, args=("--scenario", str(scenario))) as srv:
        snap = srv.wait_for("the team of 4 planes to form", lambda: (
            s if (s := snapshot()) is not None and s.get("phase") == "escorting"
            and len(s["protection"]["slots"]) == 4 else None), 200.0)
        assert {u["kind"] for u in snap["uavs"]} == {"plane"}
        slots = snap["protection"]["slots"]
        assert len(slots) == 4
        # the four orbits are the same orbit turned by 90 degrees about the convoy: their
        # centres are sqrt(R^2 - r^2) from their mean (the convoy where it stands)
        centres = [slot["orbit_center_m"] for slot in slots]
        mx = sum(c[0] for c in centres) / 4
        my = sum(c[1] for c in centres) / 4
        for slot, (x, y) in zip(slots, centres, strict=True):
            assert slot["orbit_radius_m"] == 120.0 and slot["orbit_clockwise"] is False
            assert abs(((x - mx) ** 2 + (y - my) ** 2) ** 0.5
                       - (120.0**2 - 95.0**2) ** 0.5) < 1.0
        covered = []
        for _ in range(40):
            if (later := snapshot()) is not None:
                covered.append(later["protection"]["covered_now"])
            time.sleep(0.25)
        assert len(covered) >= 10 and all(covered), covered
