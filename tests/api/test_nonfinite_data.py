"""The station's numbers that are not finite (an unreachable UAV's infinite cost) reach the
client as JSON null, in ``GET /api/events`` and ``GET /api/decisions`` (findings.md F3): never a
500.  (The WebSocket stream renders events with the same ``event_view``; tested in
tests/reliability/test_api_event_data.py.)  In-process app (fast backend) with
the facade's log replaced by one that holds such numbers."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from gcs.api.app import create_app
from gcs.settings import Settings
from gcs.station.state import Decision, Event, EventKind, UavCost

INF_COST = UavCost("uav-2", fuel_now=0.1, time_to_clear_s=math.inf, time_to_rejoin_s=math.nan,
                   projected_fuel_if_chosen=math.inf, projected_max_fuel_if_chosen=-math.inf,
                   can_reach_in_time=False)
DECISION = Decision("D1", 3.0, "T1", "uav-1", "P", (INF_COST,), "uav-1 is the only one in time")
EVENT = Event(5, 3.0, EventKind.DECISION, "uav-1 chosen for T1",
              {"threat_id": "T1", "x_m": 10.0, "y_m": 5.0,
               "costs": [{"uav_id": "uav-2", "p_cost_kg": math.inf, "rt_s": [1.0, math.nan]}]})


class LogWithInfinities:
    """The running station's facade, but its log holds the decision above."""

    def __init__(self, inner: Any) -> None:
        self._inner = inner

    def __getattr__(self, name: str) -> Any:
        return getattr(self._inner, name)

    def events(self, **_: Any) -> Sequence[Event]:
        return [EVENT]

    def decisions(self, **_: Any) -> Sequence[Decision]:
        return [DECISION]


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = Settings(backend="fast", autostart=False, database=tmp_path / "m.db")
    with TestClient(create_app(settings), base_url="http://127.0.0.1") as c:
        c.app.state.facade = LogWithInfinities(c.app.state.facade)  # type: ignore[attr-defined]
        yield c


def _check_event(ev: dict[str, Any]) -> None:
    cost = ev["data"]["costs"][0]
    assert cost == {"uav_id": "uav-2", "p_cost_kg": None, "rt_s": [1.0, None]}
    assert ev["data"]["lat_deg"] is not None and ev["kind"] == "decision"


def test_events_with_infinite_costs_are_answered_with_null(client: TestClient) -> None:
    r = client.get("/api/events")
    assert r.status_code == 200, r.text
    [ev] = json.loads(r.text)  # strict JSON: no Infinity / NaN tokens
    _check_event(ev)
    assert EVENT.data["costs"][0]["p_cost_kg"] == math.inf  # the station's copy untouched


def test_decisions_use_the_same_rule(client: TestClient) -> None:
    r = client.get("/api/decisions")
    assert r.status_code == 200, r.text
    [cost] = r.json()[0]["costs"]
    assert cost == {"uav_id": "uav-2", "fuel_now": 0.1, "time_to_clear_s": None,
                    "time_to_rejoin_s": None, "projected_fuel_if_chosen": None,
                    "projected_max_fuel_if_chosen": None, "can_reach_in_time": False}
