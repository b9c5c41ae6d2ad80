"""The station process killed with SIGKILL at random moments and restarted on its database.

The vehicles live in the built-in simulator (its own process, kept running, as real aircraft
keep flying when the ground station dies); the station is ``gcs serve --connect`` on one SQLite
file.  Each trial starts the station, writes through the API from a second thread (reports
with an Idempotency-Key, inspection results, withdrawals) and SIGKILLs the station's process
group at a seeded random moment (sometimes before it answers at all).  After every restart:

* every write answered 2xx before the kill is still there (the threat exists, in the state the
  answer said; terminal states do not change);
* retrying every key ever sent returns one threat per key, and the operator's threats are
  exactly those (nothing duplicated, nothing phantom);
* no threat is handled twice (at most one inspection result or withdrawal per threat, no
  dispatch decision for a threat after its result);
* the mission resumes: not idle, its clock moves past where it was when the station died.

After the last trial the station runs to the end: the mission completes with the scenario's
threats handled (each
resolved once; with the operators' many reports keeping the UAVs busy, a scenario threat may be
avoided by a re-plan rather than inspected).
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest

from gcs.geo import EnuPoint
from tests.reliability.procs import (
    PortTaken,
    Serve,
    kill_group,
    simulator,
    start_serve,
    wait_healthy,
)
from tests.station.conftest import scenario_text, shipped

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(420)]

TRIALS = 20
SEED = 20261213
SPEEDUP = 5.0
TERMINAL = {"cleared", "persistent", "not-inspected-in-time", "avoided-by-replan", "withdrawn"}


@dataclass
class Acks:
    reports: dict[str, str] = field(default_factory=dict)  # idempotency key -> threat id
    states: dict[str, str] = field(default_factory=dict)  # threat id -> acknowledged terminal
    keys_sent: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    answers: Counter[int] = field(default_factory=Counter)
    transport_errors: int = 0


class Writer(threading.Thread):
    """Operator writes in a loop until stopped; records what was acknowledged (2xx)."""

    def __init__(self, serve: Serve, acks: Acks, rng: random.Random, trial: int,
                 to_geo: Any) -> None:
        super().__init__(daemon=True)
        self.serve, self.acks, self.rng, self.trial, self.to_geo = serve, acks, rng, trial, to_geo
        self.stop = threading.Event()

    def run(self) -> None:
        with httpx.Client(base_url=self.serve.url, headers=self.serve.auth, timeout=3.0) as c:
            i = 0
            while not self.stop.is_set():
                try:
                    self._one(c, i)
                except httpx.TransportError:
                    self.acks.transport_errors += 1
                    time.sleep(0.05)
                i += 1
                self.stop.wait(0.05)

    def _one(self, c: httpx.Client, i: int) -> None:
        open_ids = [tid for tid in self.acks.reports.values() if tid not in self.acks.states]
        op = self.rng.random()
        if op < 0.5 or not open_ids:
            key = f"trial{self.trial}-{i}"
            # beside the road (never on it: a threat on it makes the convoy hold, by design)
            side = self.rng.choice([-1.0, 1.0])
            p = EnuPoint(self.rng.uniform(50, 330), side * self.rng.uniform(70, 150))
            body = {**self.to_geo(p), "note": key}
            self.acks.keys_sent.append((key, body))
            r = c.post("/api/threats", json=body, headers={"Idempotency-Key": key})
            self.acks.answers[r.status_code] += 1
            if r.is_success:
                self.acks.reports[key] = r.json()["id"]
            return
        tid = self.rng.choice(open_ids)
        if op < 0.8:
            r = c.post(f"/api/threats/{tid}/inspection", json={"persistent": False})
        else:
            r = c.delete(f"/api/threats/{tid}")
        self.acks.answers[r.status_code] += 1
        if r.is_success:
            state = r.json()["state"]
            assert state in TERMINAL, state
            self.acks.states[tid] = state


def _all(c: httpx.Client, path: str, **params: Any) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    while True:
        r = c.get(path, params={**params, "offset": len(out), "limit": 1000})
        assert r.status_code == 200, r.text
        page = r.json()
        out += page
        if len(page) < 1000:
            return out


def _check_database(c: httpx.Client, acks: Acks) -> dict[str, Any]:
    threats = {t["id"]: t for t in _all(c, "/api/threats")}
    for key, tid in acks.reports.items():
        assert tid in threats, f"acknowledged report {key} -> {tid} is gone"
    for tid, state in acks.states.items():
        assert threats[tid]["state"] == state, (tid, threats[tid]["state"], state)
    # one threat per key, whether or not the first attempt was acknowledged
    by_key: dict[str, str] = {}
    for key, body in acks.keys_sent:
        if key in by_key:
            continue
        r = c.post("/api/threats", json=body, headers={"Idempotency-Key": key})
        assert r.status_code == 201, r.text
        by_key[key] = r.json()["id"]
        if key in acks.reports:
            assert by_key[key] == acks.reports[key]
    acks.reports.update(by_key)
    threats = {t["id"]: t for t in _all(c, "/api/threats")}
    operator = {tid for tid, t in threats.items() if t["source"] == "operator"}
    assert operator == set(by_key.values()), "a threat without its own key, or a key twice"
    # no threat handled twice
    results = Counter(e["data"]["threat_id"]
                      for e in _all(c, "/api/events", kind="inspection-result"))
    withdrawn = Counter(e["data"]["threat_id"]
                        for e in _all(c, "/api/events", kind="threat-withdrawn"))
    assert max(results.values(), default=0) <= 1, results.most_common(3)
    assert max(withdrawn.values(), default=0) <= 1
    assert not set(results) & set(withdrawn)
    done_at = {e["data"]["threat_id"]: e["time_s"]
               for kind in ("inspection-result", "threat-withdrawn")
               for e in _all(c, "/api/events", kind=kind)}
    for d in _all(c, "/api/decisions"):  # (events?kind=decision: findings.md F3)
        tid = d["threat_id"]
        assert tid not in done_at or d["time_s"] <= done_at[tid], f"{tid} re-dispatched"
    return threats


def _mission(c: httpx.Client) -> dict[str, Any]:
    r = c.get("/api/mission")
    assert r.status_code == 200
    return dict(r.json())


def test_sigkill_at_random_moments_loses_no_acknowledged_write(tmp_path: Path) -> None:
    s = shipped("figure12")
    scenario = tmp_path / "figure12.toml"
    scenario.write_text(scenario_text("figure12").replace("duration_s = 400.0",
                                                           "duration_s = 100000.0"))
    frame = s.frame()

    def to_geo(p: EnuPoint) -> dict[str, float]:
        g = frame.to_geo(p)
        return {"lat_deg": g.lat_deg, "lon_deg": g.lon_deg}

    h = s.home
    home = f"{h.lat_deg},{h.lon_deg},{h.alt_m},{h.heading_deg}"
    rng = random.Random(SEED)
    acks = Acks()
    db, log = tmp_path / "mission.sqlite", tmp_path / "serve.log"
    kills: list[tuple[int, str, float]] = []
    last_time_s = 0.0
    with simulator("copter:2,rover:1", SPEEDUP, home) as connect, \
            httpx.Client(headers={"Authorization": "Bearer x"}, timeout=5.0) as probe:
        serve: Serve | None = None
        try:
            for trial in range(TRIALS + 1):
                serve = start_serve(db, scenario, connect, log)
                early = trial < TRIALS and rng.random() < 0.2  # killed before it answers
                if early:
                    time.sleep(rng.uniform(0.2, 3.0))
                    kill_group(serve.process)
                    kills.append((trial, "starting", time.monotonic() - serve.started_wall_s))
                    continue
                for _ in range(3):
                    try:
                        wait_healthy(serve, probe)
                        break
                    except PortTaken:  # someone took the free port we chose: choose another
                        serve = start_serve(db, scenario, connect, log)
                with httpx.Client(base_url=serve.url, headers=serve.auth, timeout=10.0) as c:
                    _check_database(c, acks)
                    deadline = time.monotonic() + 15.0
                    while True:  # the mission resumes: its clock passes where it was
                        m = _mission(c)
                        if m["phase"] != "idle" and m["time_s"] > last_time_s:
                            break
                        assert time.monotonic() < deadline, ("no progress after restart", m)
                        time.sleep(0.1)
                    if trial == TRIALS:
                        _finish(c, acks)
                        break
                    writer = Writer(serve, acks, rng, trial, to_geo)
                    writer.start()
                    time.sleep(rng.uniform(0.1, 2.0))
                    last_time_s = _mission(c)["time_s"]
                    kill_group(serve.process)  # SIGKILL, mid-write most of the time
                    kills.append((trial, "running", time.monotonic() - serve.started_wall_s))
                    writer.stop.set()
                    writer.join(10)
        finally:  # whatever happened, no station is left running
            if serve is not None:
                kill_group(serve.process, 15)
    logging.getLogger(__name__).info(
        "%d trials: %d killed running, %d killed starting; %d reports and %d results/withdrawals "
        "acknowledged, answers %s, %d transport errors at the kills", TRIALS,
        sum(k[1] == "running" for k in kills), sum(k[1] == "starting" for k in kills),
        len(acks.reports), len(acks.states), dict(acks.answers), acks.transport_errors)
    assert len([k for k in kills if k[1] == "running"]) >= 12
    assert len(acks.reports) >= 20 and len(acks.states) >= 5  # the trials really wrote
    assert acks.answers[500] == 0


def _finish(c: httpx.Client, acks: Acks) -> None:
    """Resolve the operator's open threats, let the mission end, check it did."""
    for tid in list(acks.reports.values()):
        t = c.get(f"/api/threats/{tid}").json()
        if t["state"] not in TERMINAL:
            r = c.delete(f"/api/threats/{tid}")
            if r.status_code == 422:  # resolved by the station meanwhile (e.g. not in time)
                assert c.get(f"/api/threats/{tid}").json()["state"] in TERMINAL
                continue
            assert r.status_code == 200, r.text
            acks.states[tid] = "withdrawn"
    deadline = time.monotonic() + 150.0
    while _mission(c)["phase"] != "complete":
        assert time.monotonic() < deadline, _mission(c)
        time.sleep(0.5)
    threats = _check_database(c, acks)
    scenario = [t for t in threats.values() if t["source"] == "scenario"]
    assert len(scenario) == 2 and all(t["state"] in TERMINAL for t in scenario), scenario
    resumed = _all(c, "/api/events", kind="station-resumed")
    assert len(resumed) >= 10
