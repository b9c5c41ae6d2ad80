"""How fast the convoy's rover drives: real ArduRover SITL against the built-in simulator
(``python3 -m bench.rover_speed``; docs/plane-ops.md).

One dialogue in plain pymavlink over TCP, flown against real ArduRover (``--model rover`` with
``rover.parm``, as ``--backend ardupilot`` starts it; it binds every interface, so run the bench
as ``unshare -rn sh -c 'ip link set lo up && python3 -m bench.rover_speed'`` with
``ARDUPILOT_SITL_BIN`` / ``ARDUPILOT_SITL_DEFAULTS`` set) and against the built-in rover
(``python -m sitl --vehicles rover:1``): WP_SPEED and CRUISE_SPEED as read, then a mission north
for 20 km driven in AUTO with no speed (WP_SPEED), with a DO_CHANGE_SPEED item (9, 12, 20, 30
m/s, what the station sends the convoy) and with a DO_CHANGE_SPEED command (30 m/s) in AUTO: the
command's result and the speed driven (median ground speed over the last 10 s of 40 s of the
rover's own clock, so neither the speed-up nor the load changes it).  Each number is the median
of ``--runs`` runs; the last column is the built-in's as a ratio of real ArduRover's (the
baseline), measured in the same run.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav

from bench.plane_link import start_one

HOME = (-35.363261, 149.165230, 584.0, 0.0)
CASES: list[tuple[str, float | None, float | None]] = [  # label, mission item, command
    ("no speed (WP_SPEED)", None, None),
    ("mission DO_CHANGE_SPEED 9", 9.0, None),
    ("mission DO_CHANGE_SPEED 12", 12.0, None),
    ("mission DO_CHANGE_SPEED 20", 20.0, None),
    ("mission DO_CHANGE_SPEED 30", 30.0, None),
    ("command DO_CHANGE_SPEED 30 in AUTO", None, 30.0),
    ("no speed again (WP_SPEED)", None, None),
]
DRIVE_S = 40.0  # rover seconds per case
LEG_M = 20000.0  # the mission's waypoints, north and south of home


@contextlib.contextmanager
def start(backend: str, speedup: float, workdir: Path) -> Iterator[int]:
    """Start one rover; yields its TCP port; stops its process group on exit."""
    with start_one("rover", backend, speedup, workdir, HOME, log=False) as port:
        yield port


class Rover:
    def __init__(self, port: int) -> None:
        deadline = time.monotonic() + 30.0
        while True:
            try:
                self.m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255,
                                                    retries=0)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.m.wait_heartbeat(timeout=30)
        for msg_id in (mav.MAVLINK_MSG_ID_VFR_HUD, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                       mav.MAVLINK_MSG_ID_GPS_RAW_INT):
            self.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 2e5)

    def command(self, cmd: int, *params: float) -> int | None:
        p = [*params, *[0.0] * (7 - len(params))]
        self.m.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.m.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
        return None if ack is None else int(ack.result)

    def param(self, name: str) -> float | None:
        self.m.mav.param_request_read_send(1, 1, name.encode(), -1)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            msg = self.m.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
            if msg is not None and msg.param_id == name:
                return float(msg.param_value)
        return None

    def wait_fix(self) -> None:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline:
            g = self.m.recv_match(type="GPS_RAW_INT", blocking=True, timeout=1)
            if g is not None and g.fix_type >= 3:
                return
        raise TimeoutError("no GPS fix within 120 s")

    def upload(self, speed_m_s: float | None) -> int | None:
        lat, lon = HOME[0], HOME[1]
        items = [(mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_FRAME_GLOBAL_INT, [0.0] * 4, lat, lon,
                  HOME[2])]
        if speed_m_s is not None:
            items.append((mav.MAV_CMD_DO_CHANGE_SPEED, mav.MAV_FRAME_MISSION,
                          [1.0, speed_m_s, -1.0, 0.0], 0.0, 0.0, 0.0))
        for north_m in (LEG_M, -LEG_M):  # far enough never to reach in a case
            items.append((mav.MAV_CMD_NAV_WAYPOINT, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                          [0.0] * 4, lat + north_m / 111320.0, lon, 0.0))
        self.m.mav.mission_count_send(1, 1, len(items), 0)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            r = self.m.recv_match(type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"],
                                  blocking=True, timeout=1)
            if r is None:
                continue
            if r.get_type() == "MISSION_ACK":
                return int(r.type)
            cmd, frame, p, x, y, z = items[r.seq]
            self.m.mav.mission_item_int_send(1, 1, r.seq, frame, cmd, 0, 1, *p, int(x * 1e7),
                                             int(y * 1e7), z, 0)
        return None

    def arm(self) -> bool:
        for _ in range(30):
            if self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED:
                return True
            time.sleep(1.0)
        return False

    def drive(self, drive_s: float) -> list[tuple[float, float]]:
        """(rover seconds, ground speed) for ``drive_s`` of the rover's clock."""
        out: list[tuple[float, float]] = []
        t0: float | None = None
        speed = 0.0
        while True:
            msg = self.m.recv_match(type=["VFR_HUD", "GLOBAL_POSITION_INT"], blocking=True,
                                    timeout=5)
            if msg is None:
                raise TimeoutError("the rover stopped reporting")
            if msg.get_type() == "VFR_HUD":
                speed = float(msg.groundspeed)
                continue
            t = msg.time_boot_ms / 1000.0
            t0 = t if t0 is None else t0
            out.append((t - t0, speed))
            if t - t0 >= drive_s:
                return out


def one_run(backend: str, speedup: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="rover-speed-") as tmp, \
            start(backend, speedup, Path(tmp)) as port:
        time.sleep(1.0)
        r = Rover(port)
        res: dict[str, Any] = {n: r.param(n) for n in ("WP_SPEED", "CRUISE_SPEED")}
        r.wait_fix()
        r.drive(20.0)  # the EKF settles after the fix (real ArduRover ignored AUTO before)
        for label, item_speed, cmd_speed in CASES:
            r.command(mav.MAV_CMD_DO_SET_MODE, 1, 4)  # HOLD
            up = r.upload(item_speed)
            armed = r.arm()
            auto = r.command(mav.MAV_CMD_DO_SET_MODE, 1, 10)  # AUTO
            res[f"{label}: upload / arm / AUTO"] = (
                f"{'ok' if up == 0 else up} / {'ok' if armed else 'refused'} / "
                f"{'ACCEPTED' if auto == 0 else auto}")
            r.m.mav.mission_set_current_send(1, 1, 1)
            if cmd_speed is not None:
                ack = r.command(mav.MAV_CMD_DO_CHANGE_SPEED, 1, cmd_speed, -1)
                res[f"{label}: result"] = "ACCEPTED" if ack == 0 else str(ack)
            track = r.drive(DRIVE_S)
            res[f"{label}: speed m/s"] = statistics.median(
                s for t, s in track if t >= DRIVE_S - 10.0)
            r.command(mav.MAV_CMD_DO_SET_MODE, 1, 4)
            r.drive(25.0)  # brake to a stop (20 m/s at 1 m/s^2)
        return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=10.0)
    args = ap.parse_args(argv)
    backends = ["ardupilot", "builtin"]
    if not os.environ.get("ARDUPILOT_SITL_BIN"):
        print("ARDUPILOT_SITL_BIN is not set: real ArduRover left out", file=sys.stderr)
        backends = ["builtin"]
    runs = {b: [one_run(b, args.speedup) for _ in range(args.runs)] for b in backends}
    keys = list(runs[backends[0]][0])
    print(f"| measure (median of {args.runs}) | " + " | ".join(backends)
          + " | built-in / real |")
    print("|---|" + "---|" * (len(backends) + 1))
    for k in keys:
        cells: list[Any] = []
        for b in backends:
            values = [r[k] for r in runs[b]]
            nums = [v for v in values if isinstance(v, int | float)]
            cells.append(statistics.median(nums) if len(nums) == len(values) else values[0])
        ratio = (f"{cells[-1] / cells[0]:.2f}" if len(cells) == 2 and all(
            isinstance(c, float) for c in cells) and cells[0] else "-")
        print(f"| {k} | " + " | ".join(f"{c:.2f}" if isinstance(c, float) else str(c)
                                       for c in cells) + f" | {ratio} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
