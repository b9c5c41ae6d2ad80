"""``POST /api/fleet/{uav_id}/release`` and ``POST /api/convoy/rovers/{rover_id}/release`` on a
running ``gcs serve``: they need the operator's token, name an unknown vehicle (404) or one that
is not taken over (422) in one sentence, and the fleet / convoy say which vehicles are taken over
(the contract the dashboard draws its alerts from)."""

from __future__ import annotations

from pathlib import Path

import httpx

from .server import running_server


def test_release_needs_the_token_and_a_taken_over_uav(tmp_path: Path) -> None:
    with running_server(tmp_path, args=("--backend", "fast", "--tlog-dir", "off")) as srv:
        fleet = srv.get("/api/fleet")
        assert fleet and all(u["taken_over"] is False for u in fleet)
        uav = fleet[0]["id"]
        url = f"{srv.url}/api/fleet/{uav}/release"
        assert httpx.post(url, timeout=5).status_code == 401
        refused = httpx.post(url, headers=srv.auth, timeout=5)
        assert refused.status_code == 422
        assert "is not taken over" in refused.json()["detail"]
        unknown = httpx.post(f"{srv.url}/api/fleet/nobody/release", headers=srv.auth, timeout=5)
        assert unknown.status_code == 404 and "there is no UAV 'nobody'" in unknown.json()["detail"]
        assert all(u["taken_over"] is False for u in srv.get("/api/fleet"))


def test_rover_release_needs_the_token_and_a_taken_over_rover(tmp_path: Path) -> None:
    with running_server(tmp_path, args=("--backend", "fast", "--tlog-dir", "off")) as srv:
        convoy = srv.get("/api/convoy")
        assert convoy["taken_over"] == [] and convoy["rover_ids"]
        url = f"{srv.url}/api/convoy/rovers/{convoy['rover_ids'][0]}/release"
        assert httpx.post(url, timeout=5).status_code == 401
        refused = httpx.post(url, headers=srv.auth, timeout=5)
        assert refused.status_code == 422
        assert "is not taken over" in refused.json()["detail"]
        unknown = httpx.post(f"{srv.url}/api/convoy/rovers/nobody/release", headers=srv.auth,
                             timeout=5)
        assert unknown.status_code == 404
        assert "there is no rover 'nobody'" in unknown.json()["detail"]
        assert srv.get("/api/convoy")["taken_over"] == []
