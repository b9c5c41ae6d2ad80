"""Event data the station logs may hold non-finite numbers (an unreachable UAV's projected cost
is infinite): the API must still answer every event, as JSON (findings.md F3)."""

from __future__ import annotations

import json
import math

from gcs.api.views import GeoView, JsonBody, event_view
from gcs.geo import GeoPoint, LocalFrame
from gcs.station.state import Event, EventKind

GEO = GeoView(LocalFrame(GeoPoint(-35.363261, 149.165230, 584.0)))


def test_an_event_with_infinite_and_nan_data_renders_as_json() -> None:
    data = {"threat_id": "T1", "uav_id": "uav-1", "x_m": 10.0, "y_m": 5.0,
            "costs": [{"uav_id": "uav-2", "time_to_clear_s": math.inf,
                       "projected_fuel_if_chosen": -math.inf, "fuel_now": math.nan}],
            "worst": (math.inf, 1.5)}
    view = event_view(Event(7, 12.5, EventKind.DECISION, "uav-1 chosen", data), GEO)
    body = json.loads(JsonBody(view).body)
    cost = body["data"]["costs"][0]
    # the API's one rule (gcs.api.views.json_safe): a number that is not finite is sent as null
    assert cost["time_to_clear_s"] is None and cost["projected_fuel_if_chosen"] is None
    assert cost["fuel_now"] is None and cost["uav_id"] == "uav-2"
    assert body["data"]["worst"] == [None, 1.5]
    assert body["data"]["lat_deg"] < -35.36 and body["kind"] == "decision"
    assert data["costs"][0]["time_to_clear_s"] == math.inf  # the station's copy is untouched
