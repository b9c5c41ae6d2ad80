"""``POST /api/fleet/{uav_id}/release`` on a running ``gcs serve``: it needs the operator's
token, names an unknown UAV (404) or one that is not taken over (422) in one sentence, and the
fleet says which UAVs are taken over (the contract the dashboard draws its alert from)."""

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
