"""Cheap reads (findings.md F6): the snapshot is built and serialised once per station tick and
shared by ``GET /api/snapshot``, ``GET /api/fleet`` and the stream; a write renews it at once."""

from __future__ import annotations

import json
from typing import Any

from gcs.api.snapshot_cache import SnapshotCache


class CountingFacade:
    def __init__(self) -> None:
        self.ticks = 0
        self.snapshots = 0

    def snapshot(self) -> int:
        self.snapshots += 1
        return self.snapshots


class PlainView:
    def snapshot(self, s: int) -> dict[str, Any]:
        return {"n": s, "uavs": [{"id": "uav-1", "n": s}]}


def _cache() -> tuple[SnapshotCache, CountingFacade]:
    facade = CountingFacade()
    return SnapshotCache(facade, PlainView()), facade  # type: ignore[arg-type]


def test_many_readers_in_one_tick_share_one_snapshot() -> None:
    cache, facade = _cache()
    bodies = {cache.snapshot_json() for _ in range(100)}
    fleets = {cache.fleet_json() for _ in range(100)}
    messages = {cache.message() for _ in range(100)}
    assert facade.snapshots == 1 and cache.builds == 1
    assert len(bodies) == len(fleets) == len(messages) == 1
    assert json.loads(bodies.pop()) == {"n": 1, "uavs": [{"id": "uav-1", "n": 1}]}
    assert json.loads(fleets.pop()) == [{"id": "uav-1", "n": 1}]
    assert json.loads(messages.pop()) == {"type": "snapshot",
                                          "data": {"n": 1, "uavs": [{"id": "uav-1", "n": 1}]}}


def test_a_tick_or_a_write_renews_it() -> None:
    cache, facade = _cache()
    assert json.loads(cache.snapshot_json())["n"] == 1
    facade.ticks += 1
    assert json.loads(cache.snapshot_json())["n"] == 2
    assert json.loads(cache.fleet_json())[0]["n"] == 2
    cache.invalidate()  # an operator write finished: read your own write
    assert json.loads(cache.message())["data"]["n"] == 3
    assert facade.snapshots == 3
