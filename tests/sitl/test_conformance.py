"""The same MAVLink dialogue spoken to the built-in simulator and to real ArduPilot SITL.

:mod:`tests.sitl.conformance_probe` connects with pymavlink over TCP (SERIAL0, and a second
ground station on SERIAL1) and records what comes back: command results, parameter names and
types, streamed message sets and rates per channel, the mission protocol, mode numbers, arming
checks, home.  ``conformance_reference/*.json`` is what the real binaries (ArduPilot 4.7.0-dev
SITL, copter and rover) answered; the built-in simulator is compared with it everywhere, and
where the binaries are (``ARDUPILOT_SITL_BIN``) real SITL is probed live too: it must still
answer as recorded (else re-record: ``python tests/sitl/conformance_probe.py ardupilot copter
tests/sitl/conformance_reference/copter.json`` inside ``unshare -rn``) and as the built-in
simulator does.  The deliberate differences are listed in conformance_probe and docs/simulator.md.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import pytest

from sitl import ardupilot
from tests.sitl.conformance_probe import compare
from tests.sitl.sim_support import _port_free, free_port_block

HERE = pathlib.Path(__file__).resolve().parent
PROBE = HERE / "conformance_probe.py"
ROOT = HERE.parents[1]
VEHICLES = ("copter", "rover")

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(240)]


def free_serial_ports() -> int:
    """A TCP port P with P, P + 2, P + 3 (SERIAL0, 1, 2) free."""
    for _ in range(50):
        base = free_port_block(1)
        if _port_free(base + 2) and _port_free(base + 3):
            return base
    raise RuntimeError("no free ports for SERIAL0..2")


def reference(vehicle: str) -> dict:
    return json.loads((HERE / "conformance_reference" / f"{vehicle}.json").read_text())


def probe(backend: str, vehicle: str, out: pathlib.Path) -> dict:
    if backend == "ardupilot":
        argv = ardupilot.isolated_argv([sys.executable, str(PROBE), backend, vehicle, str(out)])
    else:
        argv = [sys.executable, str(PROBE), backend, vehicle, str(out), str(free_serial_ports())]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(argv, capture_output=True, text=True, timeout=200, cwd=ROOT, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(out.read_text())


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_builtin_answers_as_real_sitl_answered(vehicle: str, tmp_path: pathlib.Path) -> None:
    builtin = probe("builtin", vehicle, tmp_path / "builtin.json")
    assert compare(reference(vehicle), builtin) == []


def test_the_comparison_finds_a_difference() -> None:
    ref = reference("copter")
    changed = json.loads(json.dumps(ref))
    changed["heartbeat_disarmed"]["base_mode"] ^= 64
    del changed["serial0_rates_hz"]["VIBRATION"]
    changed["params"]["types"]["NOT_A_PARAM"] = 9
    changed["serial1"]["replies_to_serial0_seen"] = ["COMMAND_ACK"]
    diffs = compare(ref, changed)
    assert len(diffs) == 4, diffs
    assert any("VIBRATION" in d for d in diffs) and any("NOT_A_PARAM" in d for d in diffs)
    assert compare(ref, ref) == []


@pytest.mark.parametrize("vehicle", VEHICLES)
def test_real_sitl_answers_as_recorded_and_as_the_builtin(vehicle: str,
                                                          tmp_path: pathlib.Path) -> None:
    if not os.environ.get(ardupilot.BIN_ENV):
        pytest.skip(f"{ardupilot.BIN_ENV} is not set (no real ArduPilot SITL binaries here)")
    if not ardupilot.can_isolate():
        pytest.skip("cannot create a loopback-only network namespace (unshare -rn failed)")
    real = probe("ardupilot", vehicle, tmp_path / "real.json")
    assert compare(reference(vehicle), real) == [], "re-record conformance_reference"
    builtin = probe("builtin", vehicle, tmp_path / "builtin.json")
    assert compare(real, builtin) == []
