"""Can the load shedder starve the dashboard's reads? ``python3 -m bench.bench_dashboard_reads``

Starts ``gcs serve`` (the built-in MAVLink simulator through MAVSDK, the default fleet, at
``--speedup 5``; ``python3 -m bench.bench_dashboard_reads [SPEEDUP [SCENARIO.toml]]``) on a free
loopback port, opens the dashboard in Debian's chromium (``/usr/bin/chromium``, headless) and,
once the team escorts, runs ``RUNS`` windows of ``WINDOW_S`` seconds each.  In every window:

* a poller in this process GETs ``/api/snapshot`` at ``POLL_HZ`` on a fixed schedule (what a
  page polling the snapshot would do; the dashboard itself gets its snapshots over the
  WebSocket stream, which is never shed) and ``/api/health`` right after each (never shed:
  the baseline, measured in the same run);
* the page is reloaded once: its start-up reads (``/api/mission``, ``/api/events``) are
  recorded with their answers, and the time until its event history is on the page.

The page's first load, right after ``/api/health`` answers (the station still starting), is
reported too.  Prints, per window and the median over the windows: the share of snapshot polls
answered 503, the longest stretch without a 200 ("starved"), p50 / p99 latency of the snapshot
and of the health baseline and their ratio, and for the page: 503s among its start-up reads,
and whether (and how fast) its history arrived.  Bounded: each request has a 5 s timeout,
each wait 90 s.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

TOKEN = "bench-operator-token-0123456789"
CHROMIUM = "/usr/bin/chromium"
RUNS = 3
WINDOW_S = 20.0
POLL_HZ = 5.0
REQUEST_TIMEOUT_S = 5.0
FIRST_LOAD: list[tuple[str, Any]] = []  # the page's reads as the station starts, and when
HISTORY_READY = ("() => Boolean(window.gcsState && window.gcsState.started && "
                 "!window.gcsState.loadingEvents && window.gcsState.events.length > 0)")


@dataclass
class Window:
    snap_ms: list[float] = field(default_factory=list)
    snap_status: list[int] = field(default_factory=list)
    health_ms: list[float] = field(default_factory=list)
    longest_starved_s: float = 0.0
    page_reads: list[tuple[str, int]] = field(default_factory=list)
    history_s: float | None = None

    @property
    def shed_share(self) -> float:
        return sum(s == 503 for s in self.snap_status) / max(1, len(self.snap_status))


def _pct(xs: list[float], q: float) -> float:
    ys = sorted(xs)
    return ys[min(len(ys) - 1, int(q * len(ys)))] if ys else float("nan")


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _poll(url: str, w: Window, stop: threading.Event) -> None:
    """Open loop: one snapshot + one health read every 1 / POLL_HZ s until ``stop``."""
    with httpx.Client(base_url=url, timeout=REQUEST_TIMEOUT_S) as c:
        t0 = time.monotonic()
        last_ok = t0
        for i in range(10**6):
            due = t0 + i / POLL_HZ
            if stop.is_set():
                break
            time.sleep(max(0.0, due - time.monotonic()))
            s0 = time.monotonic()
            try:
                r = c.get("/api/snapshot")
                status = r.status_code
            except httpx.HTTPError:
                status = 0
            now = time.monotonic()
            w.snap_ms.append((now - s0) * 1000.0)
            w.snap_status.append(status)
            if status == 200:
                last_ok = now
            w.longest_starved_s = max(w.longest_starved_s, now - last_ok)
            h0 = time.monotonic()
            with contextlib.suppress(httpx.HTTPError):
                c.get("/api/health")
            w.health_ms.append((time.monotonic() - h0) * 1000.0)


def _wait(what: str, pred: Any, timeout_s: float = 90.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            if pred():
                return
        except (httpx.HTTPError, ValueError, KeyError):
            pass
        time.sleep(0.3)
    raise SystemExit(f"bench_dashboard_reads: no {what} within {timeout_s:.0f} s")


def _windows(url: str) -> list[Window]:
    from playwright.sync_api import sync_playwright

    out: list[Window] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=[
            "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"])
        page = browser.new_page(viewport={"width": 1600, "height": 900})
        reads: list[tuple[str, int]] = []
        page.on("response", lambda r: reads.append((r.url.split("/", 3)[-1], r.status))
                if "/api/" in r.url else None)
        t0 = time.monotonic()
        page.goto(url + "/")
        page.wait_for_function(HISTORY_READY, timeout=90_000)
        FIRST_LOAD.extend(reads)
        FIRST_LOAD.append(("history s", round(time.monotonic() - t0, 2)))
        _wait("escort", lambda: httpx.get(url + "/api/snapshot", timeout=5).json()["phase"]
              == "escorting")
        for _ in range(RUNS):
            w = Window()
            stop = threading.Event()
            poller = threading.Thread(target=_poll, args=(url, w, stop))
            poller.start()
            t_end = time.monotonic() + WINDOW_S
            time.sleep(WINDOW_S / 4)
            reads.clear()
            t0 = time.monotonic()
            page.reload()
            page.wait_for_function(HISTORY_READY, timeout=90_000)
            w.history_s = time.monotonic() - t0
            w.page_reads = list(reads)
            time.sleep(max(0.0, t_end - time.monotonic()))
            stop.set()
            poller.join()
            out.append(w)
        browser.close()
    return out


def main() -> int:
    speedup = float(sys.argv[1]) if len(sys.argv) > 1 else 5.0
    scenario = sys.argv[2] if len(sys.argv) > 2 else None
    if not Path(CHROMIUM).exists():
        raise SystemExit(f"bench_dashboard_reads: needs Debian's chromium at {CHROMIUM}")
    port = _free_port()
    url = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "GCS_API_TOKEN": TOKEN, "GCS_DATABASE": str(Path(tmp) / "b.db"),
               "GCS_SPEEDUP": str(speedup)}
        env.pop("GCS_CONFIG", None)
        env.pop("GCS_BACKEND", None)
        args = [sys.executable, "-m", "gcs", "serve", "--port", str(port)]
        if scenario:
            args += ["--scenario", scenario]
        proc = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            _wait("answer from gcs serve", lambda: httpx.get(url + "/api/health", timeout=1)
                  .json()["status"] == "ok")
            windows = _windows(url)
        finally:
            proc.send_signal(2)
            try:
                proc.wait(15)
            except subprocess.TimeoutExpired:
                proc.kill()
    print(f"bench_dashboard_reads: gcs serve --speedup {speedup:g} "
          f"({scenario or 'default fleet'}, built-in simulator) with the dashboard open; "
          f"{RUNS} windows of {WINDOW_S:.0f} s, /api/snapshot polled at {POLL_HZ:g} Hz, "
          "/api/health (never shed) as the baseline; the page reloaded once per window")
    print(f"{'run':>4} {'polls':>6} {'503 %':>6} {'starved s':>9} {'snap p50':>9} "
          f"{'snap p99':>9} {'health p99':>10} {'p99/base':>8} {'page 503s':>9} "
          f"{'history s':>9}")
    rows = []
    for i, w in enumerate(windows, 1):
        page_503 = sum(s == 503 for _, s in w.page_reads)
        history_ok = any(p.startswith("api/events") and s == 200 for p, s in w.page_reads)
        row = (len(w.snap_status), 100 * w.shed_share, w.longest_starved_s, _pct(w.snap_ms, 0.5),
               _pct(w.snap_ms, 0.99), _pct(w.health_ms, 0.99), page_503,
               w.history_s if history_ok else float("nan"))
        rows.append(row)
        print(f"{i:>4} {row[0]:>6} {row[1]:>6.1f} {row[2]:>9.2f} {row[3]:>9.1f} {row[4]:>9.1f} "
              f"{row[5]:>10.1f} {row[4] / max(row[5], 1e-3):>8.2f} {row[6]:>9} {row[7]:>9.2f}")
        refused = [p for p, s in w.page_reads if s == 503]
        if refused:
            print(f"     page reads refused: {refused}")
    first_503 = [p for p, st in FIRST_LOAD if st == 503]
    print(f"first load, right after /api/health answered: {len(FIRST_LOAD) - 1} API reads, "
          f"{len(first_503)} answered 503 {first_503 or ''}; history after "
          f"{FIRST_LOAD[-1][1]} s")
    med = [statistics.median(r[k] for r in rows) for k in range(8)]
    print(f"{'med':>4} {med[0]:>6.0f} {med[1]:>6.1f} {med[2]:>9.2f} {med[3]:>9.1f} "
          f"{med[4]:>9.1f} {med[5]:>10.1f} {med[4] / max(med[5], 1e-3):>8.2f} {med[6]:>9.0f} "
          f"{med[7]:>9.2f}")
    print("starved: the longest stretch without a 200 for the snapshot poller; history s: from "
          "the page's reload until its event history is shown (nan: /api/events never answered)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
