"""Faults on real ArduPilot SITL (inside a loopback-only network namespace) and their twins on
the built-in simulator.

``python -m tests.reliability.ardupilot_cases CASE OUT [BACKEND]`` flies one case (figure12 with
spare UAVs, ``--backend ardupilot`` unless BACKEND is ``builtin``) through
:func:`gcs.station.flown.run_flown`, injects its fault from a tick hook and writes the report to
``OUT`` plus ``OUT/fault.json`` (what was done, when, in mission time).  The test
(:mod:`tests.reliability.test_ardupilot_faults`) starts it under ``unshare -rn`` (real SITL binds
every interface) and asserts on what it wrote; the built-in twins (:func:`main` with
``builtin``, in the test's own process) are asserted the same way.  On the built-in simulator a
process's SIGSTOP / SIGCONT / SIGKILL is its ``freeze:K`` / ``thaw:K`` / ``crash:K`` switch, and
the parameters go over the same SERIAL1 port (the vehicle's port + 2).

Faults:

* ``kill``: SIGKILL of the instance of the UAV flying to T1 (mid-dispatch), and 40 s later of an
  escort (mid-escort);
* ``freeze``: SIGSTOP of one escort's instance, SIGCONT 15 s of mission later;
* ``failsafe``: the GPS switched off on one escort (``SIM_GPS1_ENABLE=0``: this ArduPilot, 4.7-dev,
  has no ``SIM_GPS_DISABLE`` any more), and later a battery that reads 9.5 V
  (``SIM_BATT_VOLTAGE``, with ``BATT_LOW_VOLT`` 10.5 V and ``BATT_FS_LOW_ACT`` = RTL) on another,
  sent as PARAM_SET over the instance's second MAVLink port (SERIAL1, another ground station);
  ArduPilot's own failsafe takes each over.
"""

from __future__ import annotations

import asyncio
import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any, ClassVar

from gcs.commands.run import check_flyable
from gcs.scenario import Scenario
from gcs.station.flown import run_flown
from gcs.station.mission import Mission
from gcs.station.state import MissionPhase, UavRole
from tests.reliability.procs import TOKEN
from tests.station.conftest import scenario_with

SPEEDUP = 5.0  # real SITL
BUILTIN_SPEEDUP = 10.0
SWITCHES = {signal.SIGSTOP: "freeze", signal.SIGCONT: "thaw", signal.SIGKILL: "crash"}


def instance_pid(instance: int) -> int:
    """The pid of ``arducopter -I instance`` started under this process."""
    me = os.getpid()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            argv = Path(f"/proc/{entry}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if not argv or not argv[0].endswith(b"arducopter"):
            continue
        if b"-I" in argv and argv[argv.index(b"-I") + 1] == str(instance).encode() \
                and _descends_from(int(entry), me):
            return int(entry)
    raise LookupError(f"no arducopter -I {instance} under pid {me}")


def _descends_from(pid: int, ancestor: int) -> bool:
    for _ in range(10):
        if pid == ancestor:
            return True
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return False
        pid = int(stat.rsplit(")", 1)[1].split()[1])
        if pid <= 1:
            return False
    return False


def sysid(uav_id: str) -> int:
    return int(uav_id.split("-")[1])  # uav-k is system id k, instance k - 1


def set_params(uav_id: str, params: dict[str, float], done: list[str], port: int) -> None:
    """PARAM_SET over the vehicle's SERIAL1 ``port`` in a thread (a second ground station); each
    parameter the vehicle confirmed (PARAM_VALUE with the value) goes into ``done``."""
    def send() -> None:
        from pymavlink import mavutil

        link = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=250)
        try:
            link.wait_heartbeat(timeout=10)
            for name, value in params.items():
                for _ in range(3):  # PARAM_SET answers with PARAM_VALUE; resend if not
                    link.mav.param_set_send(sysid(uav_id), 1, name.encode(), float(value),
                                            mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
                    if _confirmed(link, name, value):
                        done.append(f"{uav_id}:{name}")
                        break
        finally:
            link.close()

    threading.Thread(target=send, daemon=True).start()


def _confirmed(link: Any, name: str, value: float, timeout_s: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        got = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=left)
        if got is not None and got.param_id == name and abs(got.param_value - value) < 1e-3:
            return True
    return False


class Fault:
    """Base of the tick hooks: records what it did in ``record``."""

    def __init__(self, backend: str = "ardupilot") -> None:
        self.record: dict[str, Any] = {}
        self.backend = backend
        self.console: list[str] = []  # the built-in simulator's fault switches
        self.ports: list[int] = []  # each vehicle's (SERIAL0) TCP port, by instance

    def on_simulator(self, sim: Any) -> None:
        self.ports = list(sim.tcp_ports)

    def signal(self, uav_id: str, sig: signal.Signals) -> None:
        """The vehicle's process gets ``sig`` (the built-in simulator: the matching switch)."""
        if self.backend == "builtin":
            self.console.append(f"{SWITCHES[sig]}:{sysid(uav_id)}")
        else:
            os.kill(instance_pid(sysid(uav_id) - 1), sig)

    def serial1(self, uav_id: str) -> int:
        return self.ports[sysid(uav_id) - 1] + 2

    def formed_moving(self, m: Mission) -> bool:
        return m.phase == MissionPhase.ESCORTING and m.convoy.driving and bool(m.escorts())


class Kill(Fault):
    def __call__(self, m: Mission, now_s: float) -> None:
        r = self.record
        if "dispatch_uav" not in r:
            for u in m.uavs.values():
                if u.role == UavRole.DISPATCHED and u.threat_id == "T1":
                    self.signal(u.uav_id, signal.SIGKILL)
                    r.update(dispatch_uav=u.uav_id, dispatch_kill_s=m.time_s,
                             dispatch_last_seen_s=u.last_seen_s)
        elif "escort_uav" not in r and m.time_s >= r["dispatch_kill_s"] + 40.0:
            escorts = [u for u in m.escorts() if u.uav_id != r["dispatch_uav"]]
            if escorts:
                u = escorts[-1]
                self.signal(u.uav_id, signal.SIGKILL)
                r.update(escort_uav=u.uav_id, escort_kill_s=m.time_s,
                         escort_last_seen_s=u.last_seen_s)


class Freeze(Fault):
    FOR_S = 15.0

    def __call__(self, m: Mission, now_s: float) -> None:
        r = self.record
        if "uav" not in r:
            if self.formed_moving(m) and m.start_time_s is not None \
                    and m.time_s - m.start_time_s > 30.0:
                u = m.escorts()[0]
                self.signal(u.uav_id, signal.SIGSTOP)
                r.update(uav=u.uav_id, stop_s=m.time_s, last_seen_s=u.last_seen_s)
        elif "cont_s" not in r and m.time_s >= r["stop_s"] + self.FOR_S:
            self.signal(r["uav"], signal.SIGCONT)
            r["cont_s"] = m.time_s


class Failsafe(Fault):
    BATTERY: ClassVar[dict[str, float]] = {
        "BATT_LOW_VOLT": 10.5, "BATT_LOW_TIMER": 2, "BATT_FS_LOW_ACT": 2, "SIM_BATT_VOLTAGE": 9.5}

    def __init__(self, backend: str = "ardupilot") -> None:
        super().__init__(backend)
        self.sent: list[str] = []

    def __call__(self, m: Mission, now_s: float) -> None:
        r = self.record
        if "gps_uav" not in r:
            if self.formed_moving(m) and m.start_time_s is not None \
                    and m.time_s - m.start_time_s > 30.0:
                u = m.escorts()[0]
                set_params(u.uav_id, {"SIM_GPS1_ENABLE": 0}, self.sent, self.serial1(u.uav_id))
                r.update(gps_uav=u.uav_id, gps_s=m.time_s, gps_mode=_mode(u))
        elif "battery_uav" not in r and m.time_s >= r["gps_s"] + 30.0:
            others = [u for u in m.escorts() if u.uav_id != r["gps_uav"]]
            if others:
                u = others[0]
                set_params(u.uav_id, self.BATTERY, self.sent, self.serial1(u.uav_id))
                r.update(battery_uav=u.uav_id, battery_s=m.time_s, battery_mode=_mode(u))
        r["params_confirmed"] = list(self.sent)
        modes = r.setdefault("modes", {})
        for u in m.uavs.values():
            mode = _mode(u)
            if mode is not None and modes.get(u.uav_id, [[None, None]])[-1][1] != mode:
                modes.setdefault(u.uav_id, []).append([m.time_s, mode])


def _mode(u: Any) -> str | None:
    return u.tel.mode if u.tel is not None else None


CASES: dict[str, tuple[int, type[Fault]]] = {"kill": (4, Kill), "freeze": (3, Freeze),
                                             "failsafe": (4, Failsafe)}
RESTART_UAVS = 3


def restart(out: Path) -> int:
    """Real SITL (``python -m sitl --backend ardupilot``) keeps flying; ``gcs serve --connect``
    on one database is SIGKILLed once the team flies the escort, and started again."""
    import subprocess

    import httpx

    from tests.reliability.procs import kill_group, start_serve, wait_healthy

    out.mkdir(parents=True, exist_ok=True)
    s = scenario(RESTART_UAVS)
    text = (Path(__file__).parents[2] / "scenarios" / "figure12.toml").read_text()
    scenario_file = out / "figure12-3.toml"
    scenario_file.write_text(text.replace("uav_count = 2", f"uav_count = {RESTART_UAVS}")
                             .replace("duration_s = 400.0", "duration_s = 600.0"))
    h = s.home
    sim = subprocess.Popen(
        [sys.executable, "-m", "sitl", "--vehicles", f"copter:{RESTART_UAVS},rover:1",
         f"--home={h.lat_deg},{h.lon_deg},{h.alt_m},{h.heading_deg}", "--speedup",
         f"{SPEEDUP:g}", "--backend", "ardupilot", "--workdir", str(out / "sitl")],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, start_new_session=True)
    record: dict[str, Any] = {}
    client = httpx.Client(headers={"Authorization": f"Bearer {TOKEN}"}, timeout=5.0)
    try:
        assert sim.stdout is not None
        addrs = [f"tcpout://127.0.0.1:{sim.stdout.readline().split(':')[-1].strip()}"
                 for _ in range(RESTART_UAVS + 1)]
        env_speedup = {"GCS_SPEEDUP": f"{SPEEDUP:g}"}
        os.environ.update(env_speedup)
        first = start_serve(out / "m.sqlite", scenario_file, addrs, out / "serve-1.log")
        wait_healthy(first, client, 120.0)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 150.0:
            mission = client.get(f"{first.url}/api/mission").json()
            if mission["phase"] == "escorting" and _formed(client, first.url):
                break
            time.sleep(0.5)
        fleet = client.get(f"{first.url}/api/fleet").json()
        record["killed_at_s"] = mission["time_s"]
        record["killed_phase"] = mission["phase"]
        record["in_air_at_kill"] = {u["id"]: u["in_air"] for u in fleet}
        kill_group(first.process)  # type: ignore[arg-type]
        time.sleep(3.0)  # the vehicles fly on without a station
        second = start_serve(out / "m.sqlite", scenario_file, addrs, out / "serve-2.log")
        wait_healthy(second, client, 120.0)
        fleet = client.get(f"{second.url}/api/fleet").json()
        record["in_air_after_restart"] = {u["id"]: u["in_air"] for u in fleet}
        t0 = time.monotonic()
        while time.monotonic() - t0 < 150.0:
            mission = client.get(f"{second.url}/api/mission").json()
            if mission["phase"] == "complete":
                break
            time.sleep(0.5)
        record["end_phase"] = mission["phase"]
        record["end_time_s"] = mission["time_s"]
        record["events"] = client.get(f"{second.url}/api/events",
                                      params={"limit": 1000}).json()
        record["threats"] = client.get(f"{second.url}/api/threats").json()
        second.process.send_signal(signal.SIGTERM)
        second.process.wait(20)
    finally:
        (out / "fault.json").write_text(json.dumps(record, indent=1))
        client.close()
        sim.send_signal(signal.SIGTERM)
        sim.wait(20)
    return 0


def _formed(client: Any, url: str) -> bool:
    return bool(client.get(f"{url}/api/events", params={"kind": "team-formed"}).json())


def scenario(uavs: int) -> Scenario:
    # 600 s instead of 400 s: real SITL instances on a loaded machine take off and form the
    # team more slowly (the test asserts that the mission completes, not how soon)
    return scenario_with("figure12", {"uav_count = 2": f"uav_count = {uavs}",
                                      "duration_s = 400.0": "duration_s = 600.0"})


async def main(case: str, out: Path, backend: str = "ardupilot") -> int:
    if case == "restart":
        return await asyncio.to_thread(restart, out)
    uavs, fault_type = CASES[case]
    s = scenario(uavs)
    fault = fault_type(backend)
    out.mkdir(parents=True, exist_ok=True)
    try:
        await run_flown(s, out, out / "m.sqlite", check_flyable(s), backend=backend,
                        speedup=SPEEDUP if backend == "ardupilot" else BUILTIN_SPEEDUP,
                        extra_hooks=(fault,), console=fault.console,
                        on_simulator=fault.on_simulator)
    finally:
        (out / "fault.json").write_text(json.dumps(fault.record, indent=1))
    return 0


if __name__ == "__main__":
    import logging

    logging.basicConfig(level=logging.WARNING, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    sys.exit(asyncio.run(main(sys.argv[1], Path(sys.argv[2]), *sys.argv[3:4])))
