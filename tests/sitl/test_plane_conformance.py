"""The built-in simulator's plane against real ArduPlane SITL: the same dialogue, the same answers.

One scripted ground-station dialogue (:mod:`bench.plane_dialogues`: every command a station
sends a plane, the parameters it reads, TAKEOFF mode, loiters, airspeed / altitude / heading
changes, SET_POSITION_TARGET in GUIDED, a DO_LAND_START landing) is flown once per module and
backend, the two backends at once: the built-in simulator (``python -m sitl``) always, real
ArduPlane SITL where ``ARDUPILOT_SITL_BIN`` names its folder (inside ``unshare -rn``: it binds
every interface).  Every backend must give ArduPlane's answers (``ARDUPLANE_*`` below, measured
on the real binary of /work/shared/ardupilot-sitl, ArduPilot 4.7.0-dev 2598e9d4b2e7, with
plane.parm); with both present, the built-in figures must also lie within the same tolerances
of the real ones flown in the same session.  Times are simulated seconds.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import os
import pathlib
from typing import Any

import pytest

from bench.plane_dialogues import run_isolated
from sitl.ardupilot import BIN_ENV, can_isolate

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(900)]
SPEEDUP = {"builtin": 20.0, "ardupilot": 10.0}
_BIN = os.environ.get(BIN_ENV, "")
REAL_REASON = (
    f"{BIN_ENV} is not set (no real ArduPlane SITL binary)" if not _BIN
    else f"no arduplane in {BIN_ENV}={_BIN}" if not (pathlib.Path(_BIN) / "arduplane").is_file()
    else "cannot create a loopback-only network namespace (unshare -rn) for real SITL"
    if not can_isolate() else None
)
BACKENDS = ["builtin", "ardupilot"]

# -- what real ArduPlane answers (measured) -----------------------------------------------------

ARDUPLANE_RESULTS = {
    "ground: NAV_TAKEOFF (long)": "FAILED",
    "ground: NAV_TAKEOFF (int, relative alt)": "DENIED",
    "ground: DO_LAND_START (no mission)": "FAILED",
    "ground: DO_CHANGE_SPEED 20 in MANUAL": "FAILED",
    "ground: GUIDED_CHANGE_SPEED in MANUAL": "FAILED",
    "ground: GUIDED_CHANGE_ALTITUDE in MANUAL": "FAILED",
    "ground: GUIDED_CHANGE_HEADING in MANUAL": "FAILED",
    "ground: DO_REPOSITION (long)": "UNSUPPORTED",
    "ground: DO_REPOSITION (int) no mode flag": "FAILED",
    "ground: MISSION_START (no mission)": "ACCEPTED",
    "ground: DISARM while disarmed": "ACCEPTED",
    "ground: DO_SET_MODE 99 (unknown)": "FAILED",
    "ground: DO_SET_MODE GUIDED": "ACCEPTED",
    "ground: DO_SET_MODE MANUAL": "ACCEPTED",
    "ground: ARM (MANUAL)": "ACCEPTED",
    "ground: DISARM": "ACCEPTED",
    "ground: ARM again": "ACCEPTED",
    "TAKEOFF: DO_SET_MODE TAKEOFF": "ACCEPTED",
    "TAKEOFF: DO_CHANGE_SPEED 20 in TAKEOFF": "FAILED",
    "TAKEOFF: NAV_TAKEOFF in flight": "FAILED",
    "TAKEOFF: DO_LAND_START (no mission) in flight": "FAILED",
    "TAKEOFF: DISARM in flight": "FAILED",
    "TAKEOFF: DO_REPOSITION (int) no mode flag": "FAILED",
    "TAKEOFF: DO_REPOSITION (long) mode flag": "UNSUPPORTED",
    "loiter 150 CW: DO_REPOSITION": "ACCEPTED",
    "GUIDED: DO_CHANGE_SPEED 5 (below AIRSPEED_MIN)": "FAILED",
    "GUIDED: DO_CHANGE_SPEED 40 (above AIRSPEED_MAX)": "FAILED",
    "GUIDED: DO_CHANGE_SPEED 28": "ACCEPTED",
    "GUIDED: GUIDED_CHANGE_SPEED 40 (above max)": "FAILED",
    "GUIDED: GUIDED_CHANGE_SPEED groundspeed type": "DENIED",
    "GUIDED: GUIDED_CHANGE_SPEED 18 (int)": "ACCEPTED",
    "GUIDED: GUIDED_CHANGE_SPEED 22 (long)": "ACCEPTED",
    "GUIDED: GUIDED_CHANGE_ALTITUDE 0 (int)": "DENIED",
    "GUIDED: GUIDED_CHANGE_ALTITUDE 130 (int)": "ACCEPTED",
    "GUIDED: GUIDED_CHANGE_HEADING 400 deg": "DENIED",
    "GUIDED: GUIDED_CHANGE_HEADING 90 deg": "ACCEPTED",
    "GUIDED: GUIDED_CHANGE_HEADING type 7 (unknown)": "DENIED",
    "GUIDED: GUIDED_CHANGE_HEADING default (stop)": "ACCEPTED",
    "GUIDED: NAV_TAKEOFF in flight": "FAILED",
    "GUIDED: DO_REPOSITION (long)": "UNSUPPORTED",
    "GUIDED: DO_REPOSITION (int) invalid lat": "DENIED",
    "loiter 200 CCW (param4=1): DO_REPOSITION": "ACCEPTED",
    "loiter -120 (negative radius): DO_REPOSITION": "ACCEPTED",
    "loiter 20 (below turn radius): DO_REPOSITION": "ACCEPTED",
    "loiter 100 before SET_POSITION_TARGET: DO_REPOSITION": "ACCEPTED",
    "after a mode change: DO_SET_MODE LOITER": "ACCEPTED",
    "loiter 100 after LOITER: DO_REPOSITION": "ACCEPTED",
    "RTL: NAV_RETURN_TO_LAUNCH": "ACCEPTED",
    "landing: mission upload ack": "ACCEPTED",
    "landing: DO_LAND_START": "ACCEPTED",
}

# name -> (default value, MAVLink type); BATT_CAPACITY's value is deliberately the built-in
# battery model's (its type is ArduPilot's)
ARDUPLANE_PARAMS: dict[str, tuple[float | None, str]] = {
    "AIRSPEED_CRUISE": (22.0, "REAL32"), "AIRSPEED_MIN": (10.0, "INT16"),
    "AIRSPEED_MAX": (30.0, "INT16"), "ROLL_LIMIT_DEG": (65.0, "REAL32"),
    "PTCH_LIM_MAX_DEG": (25.0, "REAL32"), "PTCH_LIM_MIN_DEG": (-20.0, "REAL32"),
    "WP_LOITER_RAD": (80.0, "INT16"), "WP_RADIUS": (50.0, "INT16"),
    "RTL_RADIUS": (0.0, "INT16"), "RTL_ALTITUDE": (100.0, "REAL32"),
    "RTL_AUTOLAND": (0.0, "INT8"), "TKOFF_ALT": (50.0, "INT16"), "TKOFF_DIST": (200.0, "INT16"),
    "TKOFF_LVL_ALT": (10.0, "INT16"), "TKOFF_ROTATE_SPD": (0.0, "REAL32"),
    "NAVL1_PERIOD": (15.0, "REAL32"), "NAVL1_DAMPING": (0.75, "REAL32"),
    "NAVL1_LIM_BANK": (0.0, "REAL32"), "TECS_CLMB_MAX": (5.0, "REAL32"),
    "TECS_SINK_MAX": (5.0, "REAL32"), "TECS_SINK_MIN": (2.0, "REAL32"),
    "TECS_TIME_CONST": (5.0, "REAL32"), "TECS_SPDWEIGHT": (1.0, "REAL32"),
    "LAND_FLARE_ALT": (3.0, "REAL32"), "LAND_FLARE_SEC": (3.0, "REAL32"),
    "LAND_PF_ALT": (10.0, "REAL32"), "LAND_DISARMDELAY": (20.0, "INT8"),
    "SCALING_SPEED": (15.0, "REAL32"), "TRIM_THROTTLE": (50.0, "INT8"),
    "THR_MAX": (100.0, "INT8"), "BATT_CAPACITY": (None, "INT32"),
    "ARMING_CHECK": (1.0, "INT32"), "FENCE_ENABLE": (0.0, "INT8"),
    # PARAM_SET of the integer TKOFF_ALT: the echo keeps its type; a float is truncated
    "PARAM_SET TKOFF_ALT 60 as INT16": (60.0, "INT16"),
    "PARAM_SET TKOFF_ALT 55.7 as REAL32": (55.0, "INT16"),
    "PARAM_SET TKOFF_ALT 70 as INT16": (70.0, "INT16"),
}

# figure -> (real ArduPlane's value, tolerance): metres, seconds, degrees, m/s
ARDUPLANE_FIGURES: dict[str, tuple[float, float]] = {
    "takeoff: time to TKOFF_ALT-2 s": (10.7, 3.0),
    "takeoff: airspeed at TKOFF_ALT-2 m/s": (27.5, 2.5),
    "takeoff: distance from home at TKOFF_ALT-2 m": (213.0, 45.0),
    "takeoff: climb rate 10-50 m m/s": (9.8, 2.0),
    "takeoff loiter: centre distance from home m": (200.0, 10.0),
    "takeoff loiter: radius m": (96.5, 0.05 * 96.5),
    "takeoff: altitude in loiter m": (70.0, 2.0),
    "loiter 150 CW: radius_m": (166.7, 0.05 * 166.7),
    "loiter 150 CW: direction": (-1.0, 0.0),
    "loiter 150 CW: converge_s": (15.4, 6.0),
    "airspeed step to 28: time to 90% s": (9.0, 3.0),
    "airspeed step to 28: final m/s": (28.0, 0.5),
    "airspeed step to 18: time to 90% s": (14.0, 3.0),
    "airspeed step to 18: final m/s": (17.9, 0.5),
    "altitude 100->130: time to 127 m s": (11.8, 3.0),
    "heading hold 90: heading after 20 s deg": (87.0, 5.0),
    "loiter 200 CCW (param4=1): radius_m": (219.0, 0.05 * 219.0),
    "loiter 200 CCW (param4=1): direction": (1.0, 0.0),
    "loiter 200 CCW (param4=1): converge_s": (17.2, 6.0),
    # GUIDED_CHANGE_ALTITUDE holds until the mode changes: DO_REPOSITION's 100 m is ignored
    "loiter 200 CCW (param4=1): altitude m": (130.0, 2.0),
    # a negative radius is not taken: the active radius (200) stays, clockwise
    "loiter -120 (negative radius): radius_m": (219.0, 0.05 * 219.0),
    "loiter -120 (negative radius): direction": (-1.0, 0.0),
    # asked for less than it can fly: real ArduPlane wanders (+-7 m) about ~50 m
    "loiter 20 (below turn radius): radius_m": (50.7, 0.15 * 50.7),
    # ROLL_LIMIT_DEG 65: real ArduPlane overshoots it by 2-4.5 deg, the built-in never does
    "bank limit: max |roll| deg": (67.0, 5.0),
    "loiter 100 before SET_POSITION_TARGET: radius_m": (116.2, 0.05 * 116.2),
    "loiter 100 before SET_POSITION_TARGET: converge_s": (12.8, 6.0),
    # SET_POSITION_TARGET_GLOBAL_INT in GUIDED: ArduPlane takes the altitude only
    "SET_POSITION_TARGET: closest approach to the target point m": (503.0, 60.0),
    "SET_POSITION_TARGET: altitude after 40 s m": (130.0, 2.0),
    "loiter 100 after LOITER: altitude m": (100.0, 2.0),
    "SET_POSITION_TARGET after a mode change: altitude after 40 s m": (80.0, 3.0),
    "RTL: loiter radius m": (98.8, 0.05 * 98.8),
    "RTL: loiter direction": (-1.0, 0.0),
    "RTL: altitude m": (100.0, 3.0),
    "RTL: mode": (11.0, 0.0),
    "landing: mode after DO_LAND_START": (10.0, 0.0),
    "landing: touchdown along-track m": (-43.7, 20.0),
    "landing: touchdown cross-track m": (0.0, 5.0),
    "landing: stop along-track m": (-7.9, 20.0),
    "landing: along-track at 10 m": (-220.6, 30.0),
    "landing: disarm after touchdown s": (29.5, 5.0),
    "landing: mode after landing": (10.0, 0.0),
}


@pytest.fixture(scope="module")
def flown(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """The dialogue's results per backend (the backends fly at the same time)."""
    tmp = tmp_path_factory.mktemp("plane-conformance")
    wanted = [b for b in BACKENDS if b == "builtin" or REAL_REASON is None]
    out: dict[str, dict[str, Any]] = {}
    with concurrent.futures.ThreadPoolExecutor(len(wanted)) as pool:
        futures = {b: pool.submit(run_isolated, b, SPEEDUP[b], tmp / f"{b}.json", 600.0)
                   for b in wanted}
        for b, fut in futures.items():
            done = fut.result()
            if done.returncode != 0:
                out[b] = {"error": done.stderr[-3000:]}
            else:
                out[b] = json.loads((tmp / f"{b}.json").read_text())
    return out


def _result(flown: dict[str, dict[str, Any]], backend: str) -> dict[str, Any]:
    if backend == "ardupilot" and REAL_REASON is not None:
        pytest.skip(REAL_REASON)
    result = flown[backend]
    assert "error" not in result, f"the {backend} dialogue failed: {result.get('error')}"
    return result


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", list(ARDUPLANE_RESULTS))
def test_command_result_is_arduplanes(flown: dict[str, dict[str, Any]], backend: str,
                                      name: str) -> None:
    assert _result(flown, backend)["commands"][name] == ARDUPLANE_RESULTS[name]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", list(ARDUPLANE_PARAMS))
def test_parameter_name_type_and_default_are_arduplanes(flown: dict[str, dict[str, Any]],
                                                        backend: str, name: str) -> None:
    got = _result(flown, backend)["params"][name]
    assert got is not None, f"{name} is missing"
    value, ptype = ARDUPLANE_PARAMS[name]
    assert got[1] == ptype
    if value is not None:
        assert got[0] == pytest.approx(value)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("name", list(ARDUPLANE_FIGURES))
def test_manoeuvre_figure_is_arduplanes(flown: dict[str, dict[str, Any]], backend: str,
                                        name: str) -> None:
    value, tolerance = ARDUPLANE_FIGURES[name]
    got = _result(flown, backend)["figures"][name]
    assert math.isfinite(got), f"{name} was not measured"
    assert abs(got - value) <= tolerance, f"{name}: {got:.4g}, ArduPlane {value} +- {tolerance}"


@pytest.mark.parametrize("name", list(ARDUPLANE_FIGURES))
def test_builtin_figure_is_the_one_real_arduplane_flew_in_this_session(
        flown: dict[str, dict[str, Any]], name: str) -> None:
    real = _result(flown, "ardupilot")["figures"][name]
    built = _result(flown, "builtin")["figures"][name]
    tolerance = ARDUPLANE_FIGURES[name][1]
    assert abs(built - real) <= tolerance, f"{name}: built-in {built:.4g}, real {real:.4g}"


def test_both_backends_were_asked_the_same_dialogue(flown: dict[str, dict[str, Any]]) -> None:
    real, built = _result(flown, "ardupilot"), _result(flown, "builtin")
    for section in ("commands", "params", "figures"):
        assert list(real[section]) == list(built[section])
