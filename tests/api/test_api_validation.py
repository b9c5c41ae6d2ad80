"""Auth, idempotency and invalid input against a real ``gcs serve``: 4xx problem+json, nothing
changes."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed, InvalidStatus

from tests.api.server import TOKEN, Server, is_problem, running_server

pytestmark = pytest.mark.e2e


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with running_server(tmp_path_factory.mktemp("serve"), speedup=2.0) as srv:
        yield srv


def _state(server: Server) -> tuple[Any, ...]:
    """What operator writes could change: threats, the operator's route, operator inputs."""
    threats = server.get("/api/threats")
    route = server.get("/api/convoy/route")["waypoints"]
    inputs = server.get("/api/events", params={"kind": "operator-input", "limit": 1000})
    reported = server.get("/api/events", params={"kind": "threat-reported", "limit": 1000})
    return ([(t["id"], t["position"], t["note"]) for t in threats], route, len(inputs),
            len(reported))


def _writes(server: Server) -> list[tuple[str, str, dict[str, Any] | None]]:
    near = server.to_geo(100.0, 20.0)
    return [
        ("POST", "/api/threats", near),
        ("POST", "/api/threats/T1/inspection", {"persistent": False}),
        ("DELETE", "/api/threats/T1", None),
        ("POST", "/api/convoy/route/waypoints", near),
        ("PUT", "/api/convoy/route/waypoints/0", near),
        ("DELETE", "/api/convoy/route/waypoints/0", None),
        ("POST", "/api/mission/commands", {"command": "hold-convoy"}),
    ]


def test_writes_without_the_token_get_401_and_change_nothing(server: Server) -> None:
    r = server.client.post("/api/threats", json=server.to_geo(50.0, 50.0), headers=server.auth)
    assert r.status_code == 201  # there is a T1 for the threat routes to hit
    before = _state(server)
    for headers in ({}, {"Authorization": "Bearer wrong-token-0000000000"},
                    {"Authorization": f"Basic {TOKEN}"}, {"Authorization": TOKEN}):
        for method, path, body in _writes(server):
            r = server.client.request(method, path, json=body, headers=headers)
            problem = is_problem(r, 401)
            assert r.headers["www-authenticate"] == "Bearer"
            assert "token" in problem["detail"]
            assert TOKEN not in r.text
    assert _state(server) == before


def test_reads_are_open_on_loopback(server: Server) -> None:
    for path in ("/api/fleet", "/api/convoy", "/api/threats", "/api/protection",
                 "/api/decisions", "/api/events", "/api/mission", "/api/snapshot"):
        assert server.client.get(path).status_code == 200, path
    assert server.get("/api/mission")["reads_need_token"] is False


def test_a_retried_idempotency_key_creates_one_threat(server: Server) -> None:
    body = {**server.to_geo(120.0, -30.0), "note": "retried"}
    headers = {**server.auth, "Idempotency-Key": "report-42"}
    first = server.client.post("/api/threats", json=body, headers=headers)
    assert first.status_code == 201, first.text
    before = _state(server)
    for _ in range(3):
        again = server.client.post("/api/threats", json=body, headers=headers)
        assert again.status_code == 201
        assert again.json()["id"] == first.json()["id"]
    assert _state(server)[0] == before[0]
    assert [t["id"] for t in server.get("/api/threats")].count(first.json()["id"]) == 1
    assert sum(t["note"] == "retried" for t in server.get("/api/threats")) == 1
    # the same key for a different report is refused, and changes nothing
    other = {**server.to_geo(-50.0, 60.0), "note": "another one"}
    is_problem(server.client.post("/api/threats", json=other, headers=headers), 422)
    # a new key is a new threat
    new = server.client.post("/api/threats", json=body,
                             headers={**server.auth, "Idempotency-Key": "report-43"})
    assert new.status_code == 201 and new.json()["id"] != first.json()["id"]


def _raw(server: Server, method: str, path: str, content: bytes,
         ctype: str = "application/json") -> Any:
    return server.client.request(method, path, content=content,
                                 headers={**server.auth, "Content-Type": ctype})


def test_invalid_input_gets_a_4xx_problem_and_changes_nothing(server: Server) -> None:
    before = _state(server)
    ok = server.to_geo(100.0, 0.0)
    outside = server.to_geo(5_000.0, 0.0)  # valid WGS84, outside the operating area
    cases: list[tuple[Any, int, str]] = [
        (server.client.post("/api/threats", json={"lat_deg": 91.0, "lon_deg": 149.0},
                            headers=server.auth), 422, "lat_deg"),
        (server.client.post("/api/threats", json={"lat_deg": -35.0, "lon_deg": 181.0},
                            headers=server.auth), 422, "lon_deg"),
        (_raw(server, "POST", "/api/threats", b'{"lat_deg": NaN, "lon_deg": 149.1}'), 422, ""),
        (_raw(server, "POST", "/api/threats", b'{"lat_deg": Infinity, "lon_deg": 1}'), 422, ""),
        (_raw(server, "POST", "/api/threats", b'{"lat_deg": 1e999, "lon_deg": 1}'), 422, ""),
        (server.client.post("/api/threats", json=outside, headers=server.auth), 422,
         "geofence"),
        (server.client.post("/api/convoy/route/waypoints", json=outside, headers=server.auth),
         422, "geofence"),
        (server.client.post("/api/threats", json={**ok, "note": "x" * 501},
                            headers=server.auth), 422, "note"),
        (server.client.post("/api/threats", json={**ok, "colour": "red"}, headers=server.auth),
         422, "colour"),
        (server.client.post("/api/threats/T999/inspection", json={"persistent": True},
                            headers=server.auth), 404, "T999"),
        (server.client.delete("/api/threats/T999", headers=server.auth), 404, "T999"),
        (server.client.get("/api/threats/T999"), 404, "T999"),
        (server.client.get("/api/fleet/uav-99"), 404, "uav-99"),
        (server.client.post("/api/threats/T1/inspection", json={"persistent": "yes"},
                            headers=server.auth), 422, "persistent"),
        (server.client.put("/api/convoy/route/waypoints/999", json=ok, headers=server.auth),
         422, ""),
        (server.client.post("/api/mission/commands", json={"command": "self-destruct"},
                            headers=server.auth), 422, "command"),
        (_raw(server, "POST", "/api/threats", b'{"lat_deg": '), 422, ""),
        (_raw(server, "POST", "/api/threats", b"lat=1", "text/plain"), 422, ""),
        (_raw(server, "POST", "/api/threats", b'{"pad": "' + b"x" * 40_000 + b'"}'), 413,
         "larger"),
        (server.client.get("/api/events", params={"limit": 0}), 422, "limit"),
        (server.client.get("/api/events", params={"kind": "nonsense"}), 422, "kind"),
        (server.client.get("/api/events", params={"since_s": "nan"}), 422, "since_s"),
        (server.client.get("/api/no-such-thing"), 404, ""),
        (server.client.patch("/api/threats", headers=server.auth), 405, ""),
    ]
    for response, status, mentions in cases:
        problem = is_problem(response, status)
        assert mentions in problem["detail"], (mentions, problem)
    assert _state(server) == before


def test_oversized_body_is_refused_even_without_content_length(server: Server) -> None:
    before = _state(server)

    def chunks() -> Iterator[bytes]:
        yield b'{"lat_deg": -35.36, "lon_deg": 149.16, "note": "'
        for _ in range(40):
            yield b"y" * 1000
        yield b'"}'

    r = server.client.post("/api/threats", content=chunks(),
                           headers={**server.auth, "Content-Type": "application/json"})
    is_problem(r, 413)
    assert _state(server) == before


def test_the_stream_needs_no_token_on_loopback(server: Server) -> None:
    async def first() -> dict[str, Any]:
        async with connect(server.url.replace("http", "ws") + "/api/stream") as ws:
            return dict(json.loads(await asyncio.wait_for(ws.recv(), 5)))

    assert asyncio.run(first())["type"] == "snapshot"


def test_cors_is_off_by_default_and_the_dashboard_allows_only_this_server(
        server: Server) -> None:
    pre = server.client.options("/api/threats", headers={
        "Origin": "http://elsewhere.example", "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in pre.headers
    got = server.client.get("/api/fleet", headers={"Origin": "http://elsewhere.example"})
    assert "access-control-allow-origin" not in got.headers
    page = server.client.get("/")
    assert page.status_code == 200 and "<canvas" in page.text
    csp = page.headers["content-security-policy"]
    assert "default-src 'self'" in csp and "http" not in csp.replace("https", "")
    for asset in ("/static/app.js", "/static/map.js", "/static/style.css"):
        body = server.client.get(asset).text
        assert "http://" not in body and "https://" not in body, asset  # nothing from a CDN


def test_loopback_server_refuses_foreign_hosts_and_foreign_websocket_origins(
        server: Server) -> None:
    r = server.client.get("/api/fleet", headers={"Host": "rebound.example:8000"})
    assert "loopback" in is_problem(r, 400)["detail"]
    assert server.client.get("/api/fleet", headers={"Host": "localhost"}).status_code == 200

    async def stream(origin: str) -> Any:
        try:
            async with connect(server.url.replace("http", "ws") + "/api/stream",
                               origin=origin) as ws:  # type: ignore[arg-type]
                return json.loads(await asyncio.wait_for(ws.recv(), 5))["type"]
        except InvalidStatus as refused:
            return refused.response.status_code

    assert asyncio.run(stream("http://evil.example")) == 403
    assert asyncio.run(stream(server.url)) == "snapshot"  # the dashboard's own origin


def test_a_report_survives_a_restart_and_its_key_still_deduplicates(tmp_path: Path) -> None:
    key = {"Idempotency-Key": "survives-restart"}
    with running_server(tmp_path, speedup=2.0) as srv:
        body = {**srv.to_geo(-60.0, 40.0), "note": "before the restart"}
        first = srv.client.post("/api/threats", json=body, headers={**srv.auth, **key})
        assert first.status_code == 201
    with running_server(tmp_path, speedup=2.0) as srv:  # same database
        again = srv.client.get(f"/api/threats/{first.json()['id']}")
        assert again.status_code == 200 and again.json()["note"] == "before the restart"
        retry = srv.client.post("/api/threats", json=body, headers={**srv.auth, **key})
        assert retry.status_code == 201 and retry.json()["id"] == first.json()["id"]
        notes = [t["note"] for t in srv.get("/api/threats", params={"limit": 1000})]
        assert notes.count("before the restart") == 1


def test_reads_need_the_token_when_configured(tmp_path: Path) -> None:
    env = {"GCS_READS_NEED_TOKEN": "true", "GCS_CORS_ORIGINS": "http://ops.example"}
    with running_server(tmp_path, speedup=1.0, env=env) as srv:
        pre = srv.client.options("/api/threats", headers={
            "Origin": "http://ops.example", "Access-Control-Request-Method": "POST"})
        assert pre.headers.get("access-control-allow-origin") == "http://ops.example"
        is_problem(srv.client.get("/api/fleet"), 401)
        assert srv.client.get("/api/fleet", headers=srv.auth).status_code == 200
        assert srv.client.get("/api/health").status_code == 200  # liveness stays open

        async def stream(token: str | None) -> Any:
            async with connect(srv.url.replace("http", "ws") + "/api/stream") as ws:
                if token is not None:
                    await ws.send(json.dumps({"type": "auth", "token": token}))
                try:
                    # the server gives a client 5 s to authenticate; wait longer under load
                    return json.loads(await asyncio.wait_for(ws.recv(), 20))
                except ConnectionClosed as closed:
                    return closed.rcvd.code if closed.rcvd else None

        assert asyncio.run(stream(TOKEN))["type"] == "snapshot"
        assert asyncio.run(stream("wrong-token-000000")) == 4401
        assert asyncio.run(stream(None)) == 4401


def test_the_openapi_docs_page_is_served_from_this_machine(server: Server) -> None:
    page = server.client.get("/docs")
    assert page.status_code == 200 and "swagger-ui-bundle.js" in page.text
    assert "cdn." not in page.text  # Swagger UI is vendored in gcs/api/static/swagger-ui
    for asset in ("/docs-assets/swagger-ui-bundle.js", "/docs-assets/swagger-ui.css"):
        got = server.client.get(asset)
        assert got.status_code == 200 and len(got.content) > 10_000, asset
    assert server.client.get("/openapi.json").json()["info"]["title"]
