"""The real-ArduPilot-SITL launcher, against fake binaries that record how they were started."""

from __future__ import annotations

import asyncio
import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from sitl import ardupilot
from sitl.ardupilot import ArduPilotBinaryMissing, ArduPilotSitlError, run_ardupilot
from sitl.spec import Home, VehicleType, parse_vehicles

HOME = Home(-35.363261, 149.165230, 584.0, 353.0)

# Records argv/cwd/pid (and the pid of a grandchild it starts) into record-<pid>.json next to
# itself, then sleeps; exits 0 on SIGTERM unless FAKE_SITL_IGNORE_TERM is set.
FAKE_SITL = textwrap.dedent(
    """\
    #!{python}
    import json, os, pathlib, signal, subprocess, sys, time
    if os.environ.get("FAKE_SITL_IGNORE_TERM"):
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    else:
        signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    record = {{"argv": sys.argv, "cwd": os.getcwd(), "pid": os.getpid(), "child": child.pid}}
    out = pathlib.Path(__file__).parent / f"record-{{os.getpid()}}.json"
    out.with_suffix(".tmp").write_text(json.dumps(record))
    out.with_suffix(".tmp").rename(out)
    if os.environ.get("FAKE_SITL_EXIT"):
        sys.exit(3)
    while True:
        time.sleep(0.1)
    """
)


def make_fake_bin(directory: pathlib.Path, names: tuple[str, ...]) -> pathlib.Path:
    directory.mkdir(parents=True, exist_ok=True)
    for name in names:
        path = directory / name
        path.write_text(FAKE_SITL.format(python=sys.executable))
        path.chmod(0o755)
    return directory


def records(bin_dir: pathlib.Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(bin_dir.glob("record-*.json"))]


async def wait_for_records(bin_dir: pathlib.Path, count: int, timeout_s: float = 10.0) -> list:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        found = records(bin_dir)
        if len(found) >= count:
            return found
        await asyncio.sleep(0.05)
    raise AssertionError(f"only {len(records(bin_dir))} of {count} fake SITL instances started")


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie still answers kill(0); it is gone for our purposes once reaped by its parent.
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split(")")[-1].split()[0] != "Z"


@pytest.fixture
def fake_bin(tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch) -> pathlib.Path:
    bin_dir = make_fake_bin(tmp_path / "bin", ("arducopter", "arduplane", "ardurover"))
    monkeypatch.setenv(ardupilot.BIN_ENV, str(bin_dir))
    monkeypatch.delenv(ardupilot.DEFAULTS_ENV, raising=False)
    return bin_dir


async def run_until_started(specs, workdir, bin_dir, speedup=3.0):
    lines: list[str] = []
    task = asyncio.create_task(run_ardupilot(specs, HOME, speedup, workdir, lines.append))
    found = await wait_for_records(bin_dir, len(specs))
    return task, found, lines


async def cancel(task: asyncio.Task) -> None:
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await asyncio.wait_for(task, timeout=15)


async def test_each_instance_gets_its_documented_arguments_and_own_directory(
    fake_bin: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    (fake_bin / "plane.parm").write_text("AIRSPEED_CRUISE 16\n")
    specs = parse_vehicles("copter:2,plane:1,rover:1")
    workdir = tmp_path / "run"
    task, found, lines = await run_until_started(specs, workdir, fake_bin)
    try:
        by_instance = {int(r["argv"][r["argv"].index("-I") + 1]): r for r in found}
        assert sorted(by_instance) == [0, 1, 2, 3]
        expected_bin = {"copter": "arducopter", "plane": "arduplane", "rover": "ardurover"}
        expected_model = {"copter": "+", "plane": "plane", "rover": "rover"}
        for spec in specs:
            rec = by_instance[spec.instance]
            argv = rec["argv"]
            opts = dict(zip(argv[1::2], argv[2::2], strict=True))
            assert pathlib.Path(argv[0]).name == expected_bin[spec.type.value]
            assert opts["--model"] == expected_model[spec.type.value]
            assert opts["--home"] == spec.home(HOME).as_arg()
            assert opts["--speedup"] == "3"
            assert opts["--sysid"] == str(spec.instance + 1)
            if spec.type is VehicleType.PLANE:
                assert opts["--defaults"] == str(fake_bin / "plane.parm")
            else:
                assert "--defaults" not in opts
            cwd = pathlib.Path(rec["cwd"])
            assert cwd == workdir / f"{spec.type.value}-{spec.instance}"
        assert len({r["cwd"] for r in found}) == len(specs)
        # Homes are offset per instance, so no two start at the same place.
        assert len({by_instance[i]["argv"][by_instance[i]["argv"].index("--home") + 1]
                    for i in by_instance}) == len(specs)
        assert lines == [
            f"{s.type.value} sysid {s.sysid}: tcp://127.0.0.1:{5760 + 10 * s.instance}"
            for s in specs
        ]
    finally:
        await cancel(task)


async def test_defaults_come_from_the_env_directory_or_the_source_tree(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "ardupilot"
    bin_dir = make_fake_bin(tree / "build" / "sitl" / "bin", ("arducopter", "ardurover"))
    params = tree / "Tools" / "autotest" / "default_params"
    params.mkdir(parents=True)
    (params / "copter.parm").write_text("")
    (params / "rover.parm").write_text("")
    override = tmp_path / "mine"
    override.mkdir()
    (override / "rover.parm").write_text("")
    env = {ardupilot.BIN_ENV: str(bin_dir), ardupilot.DEFAULTS_ENV: str(override)}
    launches = ardupilot.plan_launches(parse_vehicles("copter,rover"), HOME, 1.0, tmp_path, env)
    defaults = [launch.argv[launch.argv.index("--defaults") + 1] for launch in launches]
    assert defaults == [str(params / "copter.parm"), str(override / "rover.parm")]


def test_a_missing_binary_is_one_sentence_saying_which_and_how_to_get_it(
    tmp_path: pathlib.Path,
) -> None:
    bin_dir = make_fake_bin(tmp_path / "bin", ("arducopter",))
    env = {ardupilot.BIN_ENV: str(bin_dir)}
    with pytest.raises(ArduPilotBinaryMissing) as info:
        ardupilot.plan_launches(parse_vehicles("copter,rover"), HOME, 1.0, tmp_path, env)
    message = str(info.value)
    assert "'ardurover'" in message and "arducopter'" not in message
    assert "./waf configure --board sitl && ./waf copter plane rover" in message
    assert ardupilot.BIN_ENV in message
    assert message.count(". ") == 0 and message.endswith(".")
    with pytest.raises(ArduPilotBinaryMissing, match=r"'arduplane'.*on PATH"):
        ardupilot.find_binary(VehicleType.PLANE, {"PATH": str(tmp_path / "empty")})


async def test_missing_binary_starts_nothing(fake_bin: pathlib.Path, tmp_path: pathlib.Path):
    (fake_bin / "ardurover").unlink()
    with pytest.raises(ArduPilotBinaryMissing):
        await run_ardupilot(parse_vehicles("copter,rover"), HOME, 1.0, tmp_path / "w", print)
    await asyncio.sleep(0.3)
    assert records(fake_bin) == []


async def test_cancellation_stops_every_instance_and_its_children(
    fake_bin: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    specs = parse_vehicles("copter:2,rover:1")
    task, found, _ = await run_until_started(specs, tmp_path / "run", fake_bin)
    pids = [r["pid"] for r in found] + [r["child"] for r in found]
    assert all(alive(pid) for pid in pids)
    await cancel(task)
    assert not [pid for pid in pids if alive(pid)]


async def test_instances_that_ignore_sigterm_are_killed(
    fake_bin: pathlib.Path, tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_SITL_IGNORE_TERM", "1")
    monkeypatch.setattr(ardupilot, "STOP_TIMEOUT_S", 0.5)
    task, found, _ = await run_until_started(parse_vehicles("plane"), tmp_path / "run", fake_bin)
    started = time.monotonic()
    await cancel(task)
    assert time.monotonic() - started >= 0.5
    assert not alive(found[0]["pid"]) and not alive(found[0]["child"])


async def test_an_instance_that_exits_on_its_own_is_announced_and_the_rest_run_on(
    fake_bin: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    (fake_bin / "ardurover").write_text(
        FAKE_SITL.format(python=sys.executable).replace(
            'os.environ.get("FAKE_SITL_EXIT")',
            'print("EKF3 IMU0 is using GPS", flush=True) or True',
        )
    )
    specs = parse_vehicles("copter,rover")
    task, found, lines = await run_until_started(specs, tmp_path / "run", fake_bin)
    try:
        deadline = time.monotonic() + 10
        while len(lines) < 3 and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        assert lines[2].startswith("rover sysid 2: exited (exit code 3); sitl.log ends: ")
        assert "EKF3 IMU0 is using GPS" in lines[2]
        assert str(tmp_path / "run" / "rover-1" / "sitl.log") in lines[2]
        await asyncio.sleep(0.5)
        assert not task.done()  # the copter runs on
        copter = next(r for r in found if "arducopter" in r["argv"][0])
        assert alive(copter["pid"])
    finally:
        await cancel(task)
    assert not [r for r in records(fake_bin) if alive(r["pid"]) or alive(r["child"])]


async def test_a_killed_instance_says_which_signal_and_the_last_one_ends_the_launcher(
    fake_bin: pathlib.Path, tmp_path: pathlib.Path
) -> None:
    specs = parse_vehicles("copter:2")
    task, found, lines = await run_until_started(specs, tmp_path / "run", fake_bin)
    by_instance = {int(r["argv"][r["argv"].index("-I") + 1]): r for r in found}
    os.kill(by_instance[1]["pid"], signal.SIGKILL)
    deadline = time.monotonic() + 10
    while len(lines) < 3 and time.monotonic() < deadline:
        await asyncio.sleep(0.05)
    assert lines[2].startswith("copter sysid 2: exited (killed by SIGKILL); sitl.log is empty")
    assert not task.done() and alive(by_instance[0]["pid"])
    os.kill(by_instance[0]["pid"], signal.SIGTERM)  # the fake exits 0 on SIGTERM
    with pytest.raises(ArduPilotSitlError,
                       match=r"every ArduPilot SITL instance has exited; the last: copter sysid 1:"
                             r" exited \(exit code 0\)"):
        await asyncio.wait_for(task, timeout=15)
    assert lines[3].startswith("copter sysid 1: exited (exit code 0)")
    await asyncio.sleep(0.2)  # SIGKILL is delivered asynchronously
    assert not [r for r in records(fake_bin) if alive(r["pid"]) or alive(r["child"])]


def test_exit_reasons_and_log_tails(tmp_path: pathlib.Path) -> None:
    assert ardupilot.how_it_exited(0) == "exit code 0"
    assert ardupilot.how_it_exited(-9) == "killed by SIGKILL"
    assert ardupilot.how_it_exited(-11) == "killed by SIGSEGV"
    log = tmp_path / "sitl.log"
    log.write_text("boot\n\n" + "".join(f"line {i}\n" for i in range(500)))
    assert ardupilot.log_tail(log) == "line 497 | line 498 | line 499"
    log.write_text("x" * 5000 + "\n")
    tail = ardupilot.log_tail(log)
    assert tail.startswith("...") and len(tail) == 403
    assert ardupilot.log_tail(tmp_path / "absent.log") == ""


def test_bad_speedup_and_empty_fleet_are_refused(fake_bin: pathlib.Path, tmp_path) -> None:
    with pytest.raises(ValueError, match="speed-up"):
        ardupilot.plan_launches(parse_vehicles("copter"), HOME, 0.0, tmp_path)
    with pytest.raises(ValueError, match="no vehicles"):
        ardupilot.plan_launches([], HOME, 1.0, tmp_path)


REAL_BIN = os.environ.get(ardupilot.BIN_ENV)
REAL_SCRIPT = textwrap.dedent(
    """\
    import asyncio, pathlib, socket, sys, time
    from sitl.ardupilot import run_ardupilot
    from sitl.spec import DEFAULT_HOME, parse_vehicles

    async def main():
        task = asyncio.create_task(run_ardupilot(
            parse_vehicles("copter"), DEFAULT_HOME, 1.0, pathlib.Path(sys.argv[1]), print))
        deadline = time.monotonic() + 30
        while True:
            try:
                sock = socket.create_connection(("127.0.0.1", 5760), timeout=1)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.5)
            if task.done():
                task.result()
        sock.settimeout(10)
        data = b""
        while b"\\xfd" not in data and b"\\xfe" not in data:
            data += await asyncio.to_thread(sock.recv, 4096)
        print("MAVLINK-OK")
        sock.close()
        task.cancel()
        try:
            await task
        except asyncio.CancelledError:
            pass

    asyncio.run(main())
    """
)



@pytest.mark.skipif(not REAL_BIN, reason=f"{ardupilot.BIN_ENV} is not set (no real SITL binaries)")
def test_real_arducopter_in_a_loopback_only_namespace(tmp_path: pathlib.Path) -> None:
    if not ardupilot.can_isolate():
        pytest.skip("cannot create a user + network namespace here (unshare -rn failed); real "
                    "SITL binds all interfaces, so it is only run isolated")
    cmd = ["unshare", "-rn", "sh", "-c",
           f'ip link set lo up && exec "{sys.executable}" -c "$0" "$1"',
           REAL_SCRIPT, str(tmp_path)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "copter sysid 1: tcp://127.0.0.1:5760" in done.stdout
    assert "MAVLINK-OK" in done.stdout
    assert (tmp_path / "copter-0" / "eeprom.bin").exists()
