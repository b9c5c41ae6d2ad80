"""End to end over HTTP: a real ``gcs serve`` (uvicorn + the station on the built-in simulator)."""

from __future__ import annotations

import asyncio
import itertools
import json
import math
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from websockets.asyncio.client import connect

from gcs.geo import EnuPoint
from tests.api.server import Server, point_ahead_of_convoy, running_server, stop

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with running_server(tmp_path_factory.mktemp("serve")) as srv:
        srv.wait_for("the team to form and the convoy to move", lambda: (
            (s := srv.get("/api/snapshot"))["phase"] == "escorting"
            and s["convoy"]["speed_m_s"] > 1.0), timeout_s=60)
        yield srv


def _policy_choice(decision: dict) -> str:
    """The UAV the decision's own policy picks from its projected costs (P: f_i + Q(Va) T_i;
    P1: the max of eq. 24), among the UAVs that can reach the threat in time."""
    key = ("projected_fuel_if_chosen" if decision["policy"] == "P"
           else "projected_max_fuel_if_chosen")
    able = [c for c in decision["costs"] if c["can_reach_in_time"]]
    assert able, decision
    return min(able, key=lambda c: c[key])["uav_id"]


def _report(server: Server, p: EnuPoint, note: str) -> dict:
    r = server.client.post("/api/threats", json={**server.to_geo(p.x_m, p.y_m), "note": note},
                           headers=server.auth)
    assert r.status_code == 201, r.text
    assert r.headers["location"] == f"/api/threats/{r.json()['id']}"
    return r.json()


def _wait_inspecting(server: Server, threat_id: str) -> dict:
    return server.wait_for(f"a UAV over threat {threat_id}", lambda: (
        t if (t := server.get(f"/api/threats/{threat_id}"))["state"] == "inspecting" else None
    ), timeout_s=40)


def test_reported_threat_goes_to_the_uav_the_policy_picks_and_clears(server: Server) -> None:
    before = len(server.get("/api/decisions"))
    threat = _report(server, point_ahead_of_convoy(server, 120.0, 25.0), "vehicle by the road")
    assert threat["state"] in ("reported", "detected")
    assert threat["note"] == "vehicle by the road"
    decision = server.wait_for("a dispatch decision", lambda: next(
        (d for d in server.get("/api/decisions") if d["threat_id"] == threat["id"]), None),
        timeout_s=20)
    assert len(server.get("/api/decisions")) == before + 1
    assert decision["policy"] in ("P", "P1")
    assert decision["chosen_uav_id"] == _policy_choice(decision)
    assert {c["uav_id"] for c in decision["costs"]} <= {u["id"] for u in server.get("/api/fleet")}
    seen = server.get(f"/api/threats/{threat['id']}")
    assert seen["assigned_uav_id"] == decision["chosen_uav_id"]
    assert seen["state"] in ("assigned", "inspecting")
    uav = server.get(f"/api/fleet/{decision['chosen_uav_id']}")
    assert uav["role"] in ("dispatched", "inspecting") and uav["assigned_threat_id"] == seen["id"]
    snap = server.get("/api/snapshot")
    assert snap["last_decision"]["id"] == decision["id"]

    _wait_inspecting(server, threat["id"])
    r = server.client.post(f"/api/threats/{threat['id']}/inspection",
                           json={"persistent": False}, headers=server.auth)
    assert r.status_code == 200, r.text
    assert r.json()["state"] == "cleared" and r.json()["persistent"] is False
    assert server.get(f"/api/threats/{threat['id']}")["state"] == "cleared"
    kinds = [e["kind"] for e in server.get("/api/events", params={"limit": 1000})]
    assert "decision" in kinds and "inspection-result" in kinds
    results = server.get("/api/events", params={"kind": "inspection-result"})
    assert results and all(e["kind"] == "inspection-result" for e in results)
    # the inspection result was stored: it cannot be given twice
    again = server.client.post(f"/api/threats/{threat['id']}/inspection",
                               json={"persistent": True}, headers=server.auth)
    assert again.status_code == 422, again.text


def _distance_to_polyline_m(p: EnuPoint, pts: list[EnuPoint]) -> float:
    best = math.inf
    for a, b in itertools.pairwise(pts):
        dx, dy = b.x_m - a.x_m, b.y_m - a.y_m
        length_sq = dx * dx + dy * dy
        t = 0.0 if length_sq == 0 else ((p.x_m - a.x_m) * dx + (p.y_m - a.y_m) * dy) / length_sq
        t = min(max(t, 0.0), 1.0)
        best = min(best, math.hypot(a.x_m + t * dx - p.x_m, a.y_m + t * dy - p.y_m))
    return best


def test_persistent_inspection_replans_the_route_around_the_threat(server: Server) -> None:
    replans = server.get("/api/mission")["replans"]
    spot = point_ahead_of_convoy(server, 150.0, 5.0)
    threat = _report(server, spot, "roadblock")
    _wait_inspecting(server, threat["id"])
    r = server.client.post(f"/api/threats/{threat['id']}/inspection",
                           json={"persistent": True}, headers=server.auth)
    assert r.status_code == 200, r.text
    assert r.json()["state"] in ("persistent", "avoided-by-replan")
    keep_out_m = r.json()["keep_out_radius_m"]
    assert keep_out_m > 0
    assert server.get("/api/mission")["replans"] == replans + 1
    convoy = server.get("/api/convoy")
    route = [server.to_enu(c) for c in convoy["route"]["coordinates"]]
    # the part of the new route still ahead keeps out of the keep-out circle
    assert _distance_to_polyline_m(spot, route) >= keep_out_m - 1.0
    original = [server.to_enu(c) for c in convoy["original_route"]["coordinates"]]
    assert _distance_to_polyline_m(spot, original) < keep_out_m  # it really had to move
    assert server.get("/api/events", params={"kind": "replan"})


def test_stream_sends_snapshots_at_5_hz_or_more_and_events_as_they_happen(
        server: Server) -> None:
    async def listen() -> tuple[int, float, list[dict], str]:
        ws_url = server.url.replace("http://", "ws://") + "/api/stream"
        snapshots, events = 0, []
        async with connect(ws_url) as ws:
            first = json.loads(await asyncio.wait_for(ws.recv(), 5))
            assert first["type"] == "snapshot" and first["data"]["uavs"]
            t0 = time.monotonic()
            threat = await asyncio.to_thread(
                _report, server, point_ahead_of_convoy(server, 250.0, 30.0), "from the stream")
            while time.monotonic() - t0 < 2.0:
                msg = json.loads(await asyncio.wait_for(ws.recv(), 2))
                if msg["type"] == "snapshot":
                    snapshots += 1
                else:
                    events.append(msg["data"])
            return snapshots, time.monotonic() - t0, events, threat["id"]

    snapshots, elapsed_s, events, threat_id = asyncio.run(listen())
    assert snapshots / elapsed_s >= 5.0, (snapshots, elapsed_s)
    reported = [e for e in events if e["kind"] == "threat-reported"]
    assert [e["data"]["threat_id"] for e in reported] == [threat_id]
    assert {"lat_deg", "lon_deg"} <= set(reported[0]["data"])  # positions in WGS84 too


def test_route_edits_round_trip_in_wgs84(server: Server) -> None:
    route = server.get("/api/convoy/route")["waypoints"]
    end = server.to_enu([route[-1]["lon_deg"], route[-1]["lat_deg"], 0.0])
    new = server.to_geo(end.x_m - 100.0, end.y_m)
    r = server.client.post("/api/convoy/route/waypoints", json=new, headers=server.auth)
    assert r.status_code == 201, r.text
    after = r.json()["waypoints"]
    assert len(after) == len(route) + 1
    assert abs(after[-1]["lat_deg"] - new["lat_deg"]) < 1e-6
    assert abs(after[-1]["lon_deg"] - new["lon_deg"]) < 1e-6
    assert r.json()["geometry"]["type"] == "LineString"
    assert server.get("/api/convoy/route")["waypoints"] == after
    r = server.client.delete(f"/api/convoy/route/waypoints/{len(after) - 1}", headers=server.auth)
    assert r.status_code == 200 and len(r.json()["waypoints"]) == len(route)


def test_ctrl_c_stops_the_server_cleanly(tmp_path: Path) -> None:
    with running_server(tmp_path, speedup=2.0) as srv:
        code = stop(srv.process)
        out = srv.process.stdout.read() if srv.process.stdout else ""
    assert code == 0, out
    assert "Traceback" not in out
    assert "gcs serve: stopped (station and vehicles closed)" in out
    assert "operator token: the one in GCS_API_TOKEN" in out


def test_a_generated_token_is_printed_once_and_never_logged(tmp_path: Path) -> None:
    with running_server(tmp_path, speedup=2.0, env={"GCS_API_TOKEN": ""},
                        global_args=("--log-level", "DEBUG"), args=("--access-log",)) as srv:
        assert srv.process.stdout is not None
        lines = [srv.process.stdout.readline() for _ in range(2)]
        token = lines[1].rsplit(":", 1)[1].strip()
        assert "operator token (shown once)" in lines[1] and len(token) >= 16
        auth = {"Authorization": f"Bearer {token}"}
        assert srv.client.post("/api/threats", json=srv.to_geo(50, 50)).status_code == 401
        r = srv.client.post("/api/threats", json=srv.to_geo(50, 50), headers=auth)
        assert r.status_code == 201
        assert srv.client.get("/api/fleet", headers=auth).status_code == 200
        bad = srv.client.post("/api/threats", json=srv.to_geo(50, 50),
                              headers={"Authorization": f"Bearer {token}x"})
        assert bad.status_code == 401 and token not in bad.text
        stop(srv.process)
        rest = srv.process.stdout.read()
    assert "POST /api/threats" in rest  # the access log is on, and ...
    assert token not in rest  # ... the token is in no log line


def test_every_answer_matches_its_public_model(server: Server) -> None:
    from pydantic import TypeAdapter

    from gcs.api import schemas as s

    assert server.get("/api/decisions")  # the tests above left decisions, threats, events
    cases = {
        "/api/snapshot": s.SnapshotPublic, "/api/fleet": list[s.UavPublic],
        "/api/fleet/uav-1": s.UavPublic, "/api/convoy": s.ConvoyPublic,
        "/api/convoy/route": s.RoutePublic, "/api/threats": list[s.ThreatPublic],
        "/api/threats/T1": s.ThreatPublic, "/api/decisions": list[s.DecisionPublic],
        "/api/events": list[s.EventPublic], "/api/protection": s.ProtectionPublic,
        "/api/mission": s.MissionPublic, "/api/health": s.HealthPublic,
    }
    for path, model in cases.items():
        body = server.get(path)
        TypeAdapter(model).validate_python(body, strict=False)
        if isinstance(body, dict):  # no key the model does not declare
            fields = TypeAdapter(model).json_schema()["properties"]
            assert set(body) <= set(fields), (path, set(body) - set(fields))
    threats = server.get("/api/threats", params={"limit": 1, "offset": 1})
    assert [t["id"] for t in threats] == ["T2"]
