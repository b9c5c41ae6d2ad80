"""The dashboard in a real browser: Debian's chromium driven by Playwright, against gcs serve."""

from __future__ import annotations

import math
import os
import re
import shutil
from pathlib import Path
from urllib.parse import urlsplit

import pytest

from tests.api.server import TOKEN, point_ahead_of_convoy, running_server

CHROMIUM = "/usr/bin/chromium"
# a function, not an expression: Playwright polls expressions with eval(), which the
# dashboard's Content-Security-Policy (rightly) forbids
LIVE = "() => Boolean(window.gcsState.snapshot && window.gcsState.connected)"
pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (.ci/run)"),
]
playwright_api = pytest.importorskip("playwright.sync_api")


def test_dashboard_shows_the_fleet_moving_and_reports_a_threat_by_click(tmp_path: Path) -> None:
    with running_server(tmp_path, speedup=5.0) as srv, playwright_api.sync_playwright() as pw:
        srv.wait_for("the convoy to move", lambda: (
            (s := srv.get("/api/snapshot"))["phase"] == "escorting"
            and s["convoy"]["speed_m_s"] > 1.0), timeout_s=60)
        browser = pw.chromium.launch(
            executable_path=CHROMIUM,
            args=["--headless", "--no-sandbox", "--disable-gpu",
                  "--disable-background-networking"])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 850})
            hosts: set[str] = set()
            problems: list[str] = []
            page.on("request", lambda req: hosts.add(urlsplit(req.url).netloc))
            page.on("pageerror", lambda exc: problems.append(str(exc)))
            page.on("console", lambda m: problems.append(m.text) if m.type == "error" else None)
            page.goto(srv.url + "/")
            page.fill("#token", TOKEN)
            page.click("#token-form button")
            page.wait_for_function(LIVE, timeout=10_000)
            assert page.locator("#vehicles tbody tr[data-uav^=uav]").count() == len(
                srv.get("/api/fleet"))
            before = page.evaluate("window.gcsState.snapshot.uavs.map(u => u.position.coordinates)")
            page.wait_for_timeout(1500)
            after = page.evaluate("window.gcsState.snapshot.uavs.map(u => u.position.coordinates)")
            moved = [a != b for a, b in zip(before, after, strict=True)]
            assert all(moved), (before, after)

            # report a threat by clicking the map where it is (mode "Report threat"), then
            # sending the preview pin
            page.check("input[name=mode][value=threat]")
            spot = point_ahead_of_convoy(srv, 110.0, 20.0)
            geo = srv.to_geo(spot.x_m, spot.y_m)
            xy = page.evaluate(f"window.gcsMap.toScreen({geo['lat_deg']}, {geo['lon_deg']})")
            box = page.locator("#map").bounding_box()
            assert box is not None
            known = {t["id"] for t in srv.get("/api/threats")}
            page.mouse.click(box["x"] + xy["x"], box["y"] + xy["y"])
            page.click("#pin-send")
            threat = srv.wait_for("the clicked threat", lambda: next(
                (t for t in srv.get("/api/threats") if t["id"] not in known), None), timeout_s=5)
            reported = srv.to_enu(threat["position"]["coordinates"])
            assert reported.distance_xy_m(spot) < 5.0  # where it was clicked (a pixel is ~2 m)

            card = page.locator(f".threat[data-threat={threat['id']}]")
            card.filter(has_text=re.compile(r"uav-\d+ (on its way|inspecting)|inspected")
                        ).wait_for(timeout=20_000)
            chosen = srv.get(f"/api/threats/{threat['id']}")["assigned_uav_id"]
            assert chosen and (chosen in card.inner_text() or "inspected" in card.inner_text())
            page.locator("#decision").filter(has_text=threat["id"]).wait_for(timeout=5_000)
            assert page.locator("#covered").count() == 1
            page.wait_for_timeout(500)
            shot = tmp_path / "dashboard.png"  # README's picture (GCS_SCREENSHOT)
            page.screenshot(path=str(shot))
            assert shot.stat().st_size > 10_000
            if os.environ.get("GCS_SCREENSHOT"):
                shutil.copy(shot, os.environ["GCS_SCREENSHOT"])

            # mark the inspection result from the panel
            srv.wait_for("the UAV over the threat", lambda: srv.get(
                f"/api/threats/{threat['id']}")["state"] == "inspecting", timeout_s=40)
            page.locator(f".threat[data-threat={threat['id']}] button",
                         has_text="Cleared").click()
            srv.wait_for("the threat cleared", lambda: srv.get(
                f"/api/threats/{threat['id']}")["state"] == "cleared", timeout_s=5)

            # add a waypoint by clicking (mode "Add waypoint"), then remove it from the panel
            route = srv.get("/api/convoy/route")["waypoints"]
            page.check("input[name=mode][value=waypoint]")
            end = srv.to_enu([route[-1]["lon_deg"], route[-1]["lat_deg"], 0.0])
            wp = srv.to_geo(end.x_m - 60.0, end.y_m)
            xy = page.evaluate(f"window.gcsMap.toScreen({wp['lat_deg']}, {wp['lon_deg']})")
            page.mouse.click(box["x"] + xy["x"], box["y"] + xy["y"])
            srv.wait_for("the new waypoint", lambda: len(
                srv.get("/api/convoy/route")["waypoints"]) == len(route) + 1, timeout_s=5)
            last = page.locator(f".waypoint[data-index='{len(route)}'] button")
            last.wait_for(timeout=5_000)
            last.click()
            page.click("#confirm-ok")  # deleting a waypoint asks first
            srv.wait_for("the waypoint removed", lambda: srv.get("/api/convoy/route")[
                "waypoints"] == route, timeout_s=5)
            assert not problems, problems  # no script errors, no failed loads so far
            # an API error is shown, not swallowed: a write with a wrong token
            page.evaluate("sessionStorage.setItem('gcs-token', 'wrong-token-000000')")
            page.click("button[data-command=hold-convoy]")
            page.locator("#errors .error").filter(has_text="401").wait_for(timeout=5_000)
            assert srv.get("/api/convoy")["holding"] is False
        finally:
            browser.close()
    assert hosts == {urlsplit(srv.url).netloc}  # everything from the app itself: no CDN


def test_dashboard_asks_for_the_token_when_reads_need_it(tmp_path: Path) -> None:
    """Also: with a tile URL configured the map loads tiles (here a stand-in from the app)."""
    env = {"GCS_READS_NEED_TOKEN": "true", "GCS_BACKEND": "fast",
           "GCS_TILE_URL": "/static/favicon.svg?z={z}&x={x}&y={y}"}
    with running_server(tmp_path, speedup=1.0, env=env) as srv, \
            playwright_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=CHROMIUM,
            args=["--headless", "--no-sandbox", "--disable-gpu",
                  "--disable-background-networking"])
        try:
            page = browser.new_page()
            tiles: list[str] = []
            page.on("request", lambda req: tiles.append(req.url) if "?z=" in req.url else None)
            page.goto(srv.url + "/")
            page.locator("#errors .error").filter(has_text="401").wait_for(timeout=5_000)
            assert page.evaluate("window.gcsState.snapshot") is None
            page.fill("#token", TOKEN)
            page.click("#token-form button")
            page.wait_for_function(LIVE, timeout=10_000)
            assert page.locator("#link").inner_text() == "live"
            page.wait_for_timeout(500)
            assert tiles, "no tile was requested"
            z, x, y = (int(v.split("=")[1]) for v in tiles[0].split("?")[1].split("&"))
            n = 2 ** z  # a real slippy-map tile near the mission origin (OSM tile formula)
            lat = math.radians(srv.frame.origin.lat_deg)
            x0 = (srv.frame.origin.lon_deg + 180.0) / 360.0 * n
            y0 = (1.0 - math.asinh(math.tan(lat)) / math.pi) / 2.0 * n
            assert 12 <= z <= 19
            assert abs(x - x0) < 8 and abs(y - y0) < 8, (z, x, y, x0, y0)
        finally:
            browser.close()
