"""Per-message CPU of the MAVLink tap (.tlog, forwarding): ``python3 -m bench.bench_tap``.

20,000 each of a GLOBAL_POSITION_INT, a HEARTBEAT and a SET_POSITION_TARGET_LOCAL_NED (as MAVSDK
hands them over: name and JSON fields) through :class:`gcs.vehicles.mavsdk_tlog.MessageTap`
with no sink (packing only: the baseline), the ``.tlog`` writer, one forward endpoint (a local
UDP socket), and both; CPU time per message, median of 3 runs, and the ratio to the baseline.
Run by hand, not in CI.
"""

from __future__ import annotations

import json
import socket
import statistics
import tempfile
import time
from pathlib import Path

from gcs.vehicles.mavsdk_forward import MavlinkForwarder
from gcs.vehicles.mavsdk_tlog import MessageTap, Sink, TlogRecorder

GPI = json.dumps({"time_boot_ms": 123456, "lat": -353632610, "lon": 1491652300, "alt": 614000,
                  "relative_alt": 30000, "vx": 120, "vy": -30, "vz": 1, "hdg": 9000}).encode()
HB = json.dumps({"type": 2, "autopilot": 3, "base_mode": 217, "custom_mode": 4,
                 "system_status": 4, "mavlink_version": 3}).encode()
SP = json.dumps({"time_boot_ms": 0, "target_system": 1, "target_component": 1,
                 "coordinate_frame": 1, "type_mask": 3520, "x": 1.0, "y": 2.0, "z": -30.0,
                 "vx": 1.0, "vy": 0.0, "vz": 0.0, "afx": 0, "afy": 0, "afz": 0, "yaw": 0.5,
                 "yaw_rate": 0}).encode()


def _drain(sock: socket.socket) -> None:
    try:
        while True:
            sock.recv(65536, socket.MSG_DONTWAIT)
    except BlockingIOError:
        pass


def us_per_message(kind: str, sink: socket.socket, n: int = 20_000) -> float:
    port = sink.getsockname()[1]
    with tempfile.TemporaryDirectory() as tmp:
        sinks: list[Sink] = []
        tlog = TlogRecorder(Path(tmp)) if "tlog" in kind else None
        if tlog is not None:
            sinks.append(tlog)
        forwarder = None
        if "forward" in kind:
            forwarder = MavlinkForwarder([f"udpout://127.0.0.1:{port}"])
            out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            out.connect(("127.0.0.1", port))
            forwarder._sockets.append(out)  # what start() opens, without an event loop
            sinks.append(forwarder)
        tap = MessageTap(sinks)
        t0 = time.process_time()
        for i in range(n):
            tap.handle(False, 1, 1, 1, b"GLOBAL_POSITION_INT", GPI)
            tap.handle(False, 1, 1, 1, b"HEARTBEAT", HB)
            tap.handle(True, 1, 245, 190, b"SET_POSITION_TARGET_LOCAL_NED", SP)
            if i % 2000 == 0:
                _drain(sink)
        dt = time.process_time() - t0
        if tlog is not None:
            tlog.close()
        if forwarder is not None:
            for s in forwarder._sockets:
                s.close()
        return dt / (3 * n) * 1e6


def main() -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    base = 0.0
    print("bench_tap: CPU time per message through the MAVLink tap (median of 3 runs)")
    for kind in ("packing only", "tlog", "forward", "tlog+forward"):
        runs = [us_per_message(kind, sink) for _ in range(3)]
        med = statistics.median(runs)
        base = base or med
        print(f"{kind:>13}: {med:6.1f} us/message ({med / base:.2f} x packing only; runs "
              f"{', '.join(f'{r:.1f}' for r in runs)})")
    sink.close()


if __name__ == "__main__":
    main()
