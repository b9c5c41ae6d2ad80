"""The mission database (SQLite): every operator input and event, written before it is
acknowledged, and enough state to resume a mission after a restart.

One table per kind of record: ``events`` (the append-only log, ``seq`` is its order),
``threats`` (latest state of each threat, upserted), ``decisions`` (dispatch decisions with every
UAV's projected cost), and ``meta`` (small JSON values: the current route, fuel used per UAV, the
mission phase, ...).  :meth:`MissionStore.write` stores one batch of all of these in a single
transaction, so a crash leaves either all of a change or none of it.  SQLite errors become
:class:`gcs.errors.StoreError`.
"""

from __future__ import annotations

import dataclasses
import json
import sqlite3
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.errors import StoreError
from gcs.geo import EnuPoint
from gcs.station.state import Decision, Event, EventKind, Threat, ThreatState, UavCost

_SCHEMA = """
CREATE TABLE IF NOT EXISTS events (
    seq INTEGER PRIMARY KEY AUTOINCREMENT,
    time_s REAL NOT NULL,
    kind TEXT NOT NULL,
    message TEXT NOT NULL,
    data TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS events_kind_time ON events(kind, time_s);
CREATE INDEX IF NOT EXISTS events_time ON events(time_s);
CREATE TABLE IF NOT EXISTS threats (
    threat_id TEXT PRIMARY KEY,
    idempotency_key TEXT UNIQUE,
    body TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS decisions (
    n INTEGER PRIMARY KEY AUTOINCREMENT,
    decision_id TEXT UNIQUE NOT NULL,
    body TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (
    key TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
"""


def _point_to_json(p: EnuPoint) -> list[float]:
    return [p.x_m, p.y_m, p.z_m]


def threat_to_json(t: Threat) -> dict[str, Any]:
    d = dataclasses.asdict(t)
    d["position"] = _point_to_json(t.position)
    d["state"] = t.state.value
    return d


def threat_from_json(d: Mapping[str, Any]) -> Threat:
    d = dict(d)
    d["position"] = EnuPoint(*d["position"])
    d["state"] = ThreatState(d["state"])
    return Threat(**d)


def decision_to_json(dec: Decision) -> dict[str, Any]:
    return dataclasses.asdict(dec)


def decision_from_json(d: Mapping[str, Any]) -> Decision:
    d = dict(d)
    d["costs"] = tuple(UavCost(**c) for c in d["costs"])
    return Decision(**d)


@dataclass
class StoredMission:
    """What a restarted station reads back."""

    threats: list[Threat] = field(default_factory=list)
    decisions: list[Decision] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    last_seq: int = 0
    last_time_s: float = 0.0


class MissionStore:
    """A SQLite file (or ``":memory:"``).  Not thread-safe: one station owns it."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
        except sqlite3.Error as exc:
            raise StoreError(f"cannot open the mission database {self.path}: {exc}") from exc

    def close(self) -> None:
        self._db.close()

    # ---- writes ------------------------------------------------------------------------------

    def write(
        self,
        events: Sequence[Event] = (),
        threats: Iterable[Threat] = (),
        decisions: Iterable[Decision] = (),
        meta: Mapping[str, Any] | None = None,
    ) -> list[Event]:
        """Store one batch in one transaction; returns the events with their ``seq``."""
        stored: list[Event] = []
        try:
            cur = self._db.cursor()
            cur.execute("BEGIN IMMEDIATE")
            try:
                for ev in events:
                    cur.execute(
                        "INSERT INTO events(time_s, kind, message, data) VALUES (?, ?, ?, ?)",
                        (ev.time_s, ev.kind.value, ev.message, json.dumps(ev.data)),
                    )
                    seq = cur.lastrowid
                    assert seq is not None
                    stored.append(dataclasses.replace(ev, seq=int(seq)))
                for t in threats:
                    cur.execute(
                        "INSERT INTO threats(threat_id, idempotency_key, body) VALUES (?, ?, ?) "
                        "ON CONFLICT(threat_id) DO UPDATE SET body = excluded.body",
                        (t.threat_id, t.idempotency_key, json.dumps(threat_to_json(t))),
                    )
                for dec in decisions:
                    cur.execute(
                        "INSERT OR REPLACE INTO decisions(decision_id, body) VALUES (?, ?)",
                        (dec.decision_id, json.dumps(decision_to_json(dec))),
                    )
                for key, value in (meta or {}).items():
                    cur.execute(
                        "INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)",
                        (key, json.dumps(value)),
                    )
                cur.execute("COMMIT")
            except BaseException:
                cur.execute("ROLLBACK")
                raise
        except sqlite3.Error as exc:
            raise StoreError(f"cannot write to the mission database {self.path}: {exc}") from exc
        return stored

    # ---- reads -------------------------------------------------------------------------------

    def threat_by_idempotency_key(self, key: str) -> Threat | None:
        row = self._db.execute(
            "SELECT body FROM threats WHERE idempotency_key = ?", (key,)
        ).fetchone()
        return None if row is None else threat_from_json(json.loads(row[0]))

    def all_events(self) -> list[Event]:
        """Every stored event, in order (paged, so a long log is not one query)."""
        events: list[Event] = []
        while True:
            page = self.events(offset=len(events), limit=1000)
            events.extend(page)
            if len(page) < 1000:
                return events

    def events(
        self,
        kind: EventKind | None = None,
        since_s: float | None = None,
        until_s: float | None = None,
        offset: int = 0,
        limit: int = 100,
        after_seq: int | None = None,
    ) -> list[Event]:
        where: list[str] = []
        args: list[Any] = []
        if kind is not None:
            where.append("kind = ?")
            args.append(EventKind(kind).value)
        if since_s is not None:
            where.append("time_s >= ?")
            args.append(since_s)
        if until_s is not None:
            where.append("time_s <= ?")
            args.append(until_s)
        if after_seq is not None:
            where.append("seq > ?")
            args.append(after_seq)
        sql = "SELECT seq, time_s, kind, message, data FROM events"
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY seq LIMIT ? OFFSET ?"
        args += [limit, offset]
        try:
            rows = self._db.execute(sql, args).fetchall()
        except sqlite3.Error as exc:
            raise StoreError(f"cannot read the mission database {self.path}: {exc}") from exc
        return [Event(int(s), float(t), EventKind(k), m, json.loads(d)) for s, t, k, m, d in rows]

    def decisions(self, offset: int = 0, limit: int = 100) -> list[Decision]:
        rows = self._db.execute(
            "SELECT body FROM decisions ORDER BY n LIMIT ? OFFSET ?", (limit, offset)
        ).fetchall()
        return [decision_from_json(json.loads(r[0])) for r in rows]

    def load(self) -> StoredMission:
        try:
            threats = [
                threat_from_json(json.loads(r[0]))
                for r in self._db.execute("SELECT body FROM threats ORDER BY rowid")
            ]
            decisions = [
                decision_from_json(json.loads(r[0]))
                for r in self._db.execute("SELECT body FROM decisions ORDER BY n")
            ]
            meta = {k: json.loads(v) for k, v in self._db.execute("SELECT key, value FROM meta")}
            row = self._db.execute("SELECT MAX(seq), MAX(time_s) FROM events").fetchone()
        except sqlite3.Error as exc:
            raise StoreError(f"cannot read the mission database {self.path}: {exc}") from exc
        return StoredMission(threats, decisions, meta, int(row[0] or 0), float(row[1] or 0.0))
