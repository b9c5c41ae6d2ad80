"""The operator's dashboard as an operator uses it (issue 12), in Debian's chromium against a real
``gcs serve``: the vehicle list against ``/api/fleet``, honest status and alerts, safe input,
stale data when the station stops, a station restart resetting the page, and ``/docs``.

Screenshots are kept under the test's tmp dir, or under ``$GCS_DASHBOARD_SHOTS`` when set.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcs.scenario import load_scenario
from tests.api.server import (
    TOKEN,
    Server,
    free_port,
    point_ahead_of_convoy,
    running_server,
    stop,
)

CHROMIUM = "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run"]
SCRIPTS_READY = "() => Boolean(window.gcsState && window.gcsAlerts)"
LIVE = "() => Boolean(window.gcsState.snapshot && window.gcsState.connected)"
FAST = {"GCS_BACKEND": "fast"}  # in-process vehicles: the page's logic, at a fraction of the CPU
SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (.ci/run)"),
]
playwright_api = pytest.importorskip("playwright.sync_api")


@pytest.fixture
def shots(tmp_path: Path) -> Iterator[Path]:
    out = tmp_path / "shots"
    out.mkdir()
    yield out
    keep = os.environ.get("GCS_DASHBOARD_SHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        for f in out.glob("*.png"):
            shutil.copy(f, Path(keep) / f.name)


pages: list[Any] = []  # the pages of the running test: a screenshot of each when it fails


@pytest.fixture
def browser(shots: Path) -> Iterator[Any]:
    pages.clear()
    with playwright_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            yield b
        except BaseException:
            raise
        finally:
            for i, page in enumerate(pages):
                with contextlib.suppress(Exception):
                    page.screenshot(path=str(shots / f"zz-last-{i}.png"))
            b.close()


ROWS_AND_SNAPSHOT = """() => ({
  uavs: window.gcsState.snapshot.uavs,
  rows: [...document.querySelectorAll('#vehicles tbody tr[data-uav^=uav]')].map((r) =>
    Object.fromEntries([...r.children].map((td) => [td.className.split(' ')[0],
                                                    td.innerText.trim()]))),
})"""


CLICK_LONELIEST_UAV = """() => {
  const pts = window.gcsState.snapshot.uavs.map((u) => ({id: u.id,
    ...window.gcsMap.pt(u.position.coordinates)}));
  const gap = (p) => Math.min(...pts.filter((q) => q !== p).map((q) =>
    Math.hypot(q.x - p.x, q.y - p.y)), 1e9);
  const p = pts.reduce((a, b) => (gap(b) > gap(a) ? b : a));
  const r = document.querySelector('#map').getBoundingClientRect();
  document.querySelector('#map').dispatchEvent(new MouseEvent('click', {bubbles: true,
    clientX: r.left + p.x, clientY: r.top + p.y}));
  return p;
}"""


def get(srv: Server, path: str) -> Any:
    return srv.get(path, headers=srv.auth)  # retried while the server sheds load


def open_page(browser: Any, srv: Server, problems: list[str]) -> Any:
    page = browser.new_page(viewport={"width": 1600, "height": 900})
    pages.append(page)
    page.on("pageerror", lambda exc: problems.append(str(exc)))
    page.goto(srv.url + "/")
    page.wait_for_function(SCRIPTS_READY, timeout=15_000)
    page.fill("#token", TOKEN)
    page.click("#token-form button")
    page.wait_for_function(LIVE, timeout=15_000)
    return page


def click_at(page: Any, srv: Server, x_m: float, y_m: float) -> None:
    geo = srv.to_geo(x_m, y_m)
    xy = page.evaluate(f"window.gcsMap.toScreen({geo['lat_deg']}, {geo['lon_deg']})")
    box = page.locator("#map").bounding_box()
    page.mouse.click(box["x"] + xy["x"], box["y"] + xy["y"])


def row_cells(page: Any, uav_id: str) -> dict[str, str]:
    row = page.locator(f"#vehicles tr[data-uav='{uav_id}']")
    return {c: row.locator(f"td.{c}").inner_text().strip()
            for c in ("mode", "armed", "fuel-cell", "alt", "speed", "link", "task")}


def alert(page: Any, key: str) -> Any:
    return page.locator(f"#alerts .alert[data-key='{key}']")


def test_operator_runs_a_mission_from_the_page(tmp_path: Path, browser: Any, shots: Path
                                               ) -> None:
    """Default fleet at 5x (fast backend): vehicle list = /api/fleet, the token checked when
    entered, look as the starting mode, a preview pin with a note, a threat beyond D with its
    reason, the verdict alert, confirmations; then the station stops (stale data) and another
    starts on the same port (the page resets)."""
    port = free_port()
    problems: list[str] = []
    (tmp_path / "first").mkdir()
    (tmp_path / "second").mkdir()
    with running_server(tmp_path / "first", speedup=5.0, port=port, env=FAST) as srv:
        srv.wait_for("the convoy to move", lambda: (
            (s := get(srv, "/api/snapshot"))["phase"] == "escorting"
            and s["convoy"]["speed_m_s"] > 1.0), timeout_s=90)
        page = browser.new_page(viewport={"width": 1600, "height": 900})
        pages.append(page)
        page.on("pageerror", lambda exc: problems.append(str(exc)))
        page.goto(srv.url + "/")
        page.wait_for_function(SCRIPTS_READY, timeout=15_000)
        # the token is checked when it is entered: a wrong one is refused and not kept
        page.fill("#token", "wrong-token-000000000000")
        page.click("#token-form button")
        page.locator("#token-state", has_text="token rejected").wait_for(timeout=15_000)
        assert page.evaluate("sessionStorage.getItem('gcs-token')") is None
        page.fill("#token", TOKEN)
        page.click("#token-form button")
        page.locator("#token-state", has_text="token accepted").wait_for(timeout=15_000)
        page.wait_for_function(LIVE, timeout=15_000)
        assert not page.locator("#errors .error", has_text="503").count()  # no start-up toast

        # the top bar fits on one row at 1,600 px
        bar = page.evaluate("(() => { const b = document.querySelector('#topbar');"
                            " return [b.scrollWidth, b.clientWidth, b.offsetHeight]; })()")
        assert bar[0] <= bar[1] and bar[2] < 45, bar

        # the vehicle list: each row against the snapshot it was drawn from (read in one go),
        # and that against /api/fleet (the same source: slow values equal, motion within bounds)
        page.wait_for_timeout(300)
        seen = page.evaluate(ROWS_AND_SNAPSHOT)
        fleet = get(srv, "/api/fleet")
        assert page.locator("#vehicles tbody tr").count() == len(fleet) + 1, problems  # + convoy
        assert [u["id"] for u in seen["uavs"]] == [u["id"] for u in fleet]
        for u, drawn, c in zip(fleet, seen["uavs"], seen["rows"], strict=True):
            assert c["id"].endswith(u["id"])
            assert c["mode"] == drawn["mode"] == u["mode"]
            assert c["armed"] == ("air" if u["in_air"] else "armed" if u["armed"] else "disarmed")
            pct = int(c["fuel-cell"].rstrip("%"))
            assert pct == round(100 * drawn["fuel_left"] / drawn["fuel_capacity"])
            assert abs(pct - 100 * u["fuel_left"] / u["fuel_capacity"]) <= 1.5
            assert c["alt"] == f"{drawn['altitude_m']:.1f}"
            assert abs(drawn["altitude_m"] - u["altitude_m"]) < 5.0
            assert c["speed"] == f"{drawn['speed_m_s']:.1f}"
            assert c["link"] == f"ok {drawn['telemetry_age_s']:.1f} s" and u["link_ok"]
            assert c["task"] == ("escorting" if drawn["role"] == "escorting" else c["task"])
            row = page.locator(f"#vehicles tr[data-uav='{u['id']}']")
            assert row.evaluate("r => r.offsetHeight <= 24"), "a row wraps"
        # the fuel bar is scaled to the capacity, not to the UAV that used most
        widths = page.eval_on_selector_all(
            "#vehicles tr[data-uav^=uav] .bar > span",
            "els => els.map(e => parseFloat(e.style.width))")
        for w, u in zip(widths, fleet, strict=True):
            assert abs(w - 100 * u["fuel_left"] / u["fuel_capacity"]) < 1.5

        # status: the team against the chapter's minimum, the colour the truth says
        p = get(srv, "/api/protection")
        status = page.locator("#status")
        assert f"team {p['team_present']} of {p['team_needed']} needed" in status.inner_text()
        level = status.get_attribute("data-level")
        assert level in ("green", "red", "amber")
        if p["team_present"] < p["team_needed"] and level != "red":
            assert level == "amber"
        assert re.search(r"(\d+ %|–) covered over the last minute|last minute", status.inner_text())

        # "look" is the starting mode: a click selects, it reports nothing
        assert page.locator("input[name=mode][value=look]").is_checked()
        known = {t["id"] for t in get(srv, "/api/threats")}
        spot = point_ahead_of_convoy(srv, 200.0, 30.0)  # within D: a dash of ~20 s
        click_at(page, srv, spot.x_m, spot.y_m)
        page.locator("#vehicles tr[data-uav='uav-1']").click()
        assert page.evaluate("window.gcsState.selected") == "uav-1"
        assert "selected" in (page.locator("#vehicles tr[data-uav='uav-1']")
                              .get_attribute("class") or "")
        click_at(page, srv, spot.x_m, spot.y_m)  # on nothing: the selection is cleared
        assert page.evaluate("window.gcsState.selected") is None
        # on the map: the UAV drawn farthest from the others, clicked where it is drawn now (in
        # the same JS turn: at 5x a UAV crosses pixels faster than a round trip to the browser)
        target = page.evaluate(CLICK_LONELIEST_UAV)
        assert page.evaluate("window.gcsState.selected") == target["id"], target
        assert "selected" in (page.locator(f"#vehicles tr[data-uav='{target['id']}']")
                              .get_attribute("class") or "")
        assert {t["id"] for t in get(srv, "/api/threats")} == known

        # report a threat: a preview pin with a note first, sent only on "Send threat"
        page.check("input[name=mode][value=threat]")
        click_at(page, srv, spot.x_m, spot.y_m)
        page.locator("#pin-form").wait_for(state="visible", timeout=2_000)
        page.wait_for_timeout(300)
        assert {t["id"] for t in get(srv, "/api/threats")} == known  # nothing sent yet
        page.screenshot(path=str(shots / "01-preview-pin.png"))
        page.fill("#pin-note", "vehicle parked at the roadside")
        page.click("#pin-send")
        threat = srv.wait_for("the reported threat", lambda: next(
            (t for t in get(srv, "/api/threats") if t["id"] not in known), None), timeout_s=5)
        assert threat["note"] == "vehicle parked at the roadside"
        page.locator("#pin-form").wait_for(state="hidden", timeout=5_000)  # sent: pin gone

        # a threat beyond the detection range waits, and says why
        d = get(srv, "/api/mission")["detection_range_m"]
        far = point_ahead_of_convoy(srv, d + 200.0, 10.0)
        click_at(page, srv, far.x_m, far.y_m)
        page.click("#pin-send")
        far_t = srv.wait_for("the far threat", lambda: next(
            (t for t in get(srv, "/api/threats")
             if t["id"] not in known and t["id"] != threat["id"]), None), timeout_s=5)
        card = page.locator(f".threat[data-threat={far_t['id']}]")
        card.filter(has_text="beyond the detection range").wait_for(timeout=5_000)
        assert re.search(rf"beyond the detection range: \d+ m ahead, D = {d:.0f} m",
                         card.inner_text())
        page.check("input[name=mode][value=look]")

        # the inspection: the task column shows the dash with its ETA, then the verdict alert
        tid = threat["id"]
        page.locator("#vehicles td.task", has_text=f"→ {tid}").first.wait_for(timeout=20_000)
        assert re.search(rf"→ {tid}, \d+ s", page.locator(
            "#vehicles td.task", has_text=f"→ {tid}").first.inner_text())
        page.locator("#decision .sentence", has_text=tid).wait_for(timeout=5_000)
        sentence = page.locator("#decision .sentence").inner_text()
        chosen = get(srv, f"/api/threats/{tid}")["assigned_uav_id"]
        assert sentence.startswith(f"{chosen} → {tid}: lowest"), sentence
        assert page.locator("#decision th[title^='T_i']").count() == 1
        assert page.locator("#decision th[title^='P (Lemma']").count() == 1
        assert page.locator("#decision th[title^='P1']").count() == 1
        alert(page, f"verdict:{tid}").wait_for(timeout=40_000)
        assert get(srv, f"/api/threats/{tid}")["awaiting_verdict"] is True
        card = page.locator(f".threat[data-threat={tid}]")
        assert "awaiting your verdict" in card.inner_text()
        page.screenshot(path=str(shots / "02-awaiting-verdict.png"))
        card.locator("button", has_text="Cleared").click()
        srv.wait_for("the threat cleared", lambda: get(srv,
            f"/api/threats/{tid}")["state"] == "cleared", timeout_s=5)
        # the alert stays (resolved) until acknowledged
        page.wait_for_function(
            f"() => document.querySelector(\"#alerts .alert[data-key='verdict:{tid}']\")"
            ".classList.contains('resolved')", timeout=5_000)
        alert(page, f"verdict:{tid}").locator("button.ack").click()
        assert alert(page, f"verdict:{tid}").count() == 0

        # deleting a waypoint and Return all ask first; Cancel changes nothing
        route = get(srv, "/api/convoy/route")["waypoints"]
        page.locator(f".waypoint[data-index='{len(route) - 1}'] button").click()
        assert page.locator("#confirm").is_visible()
        assert "Remove waypoint" in page.locator("#confirm-text").inner_text()
        page.click("#confirm-cancel")
        page.click("button[data-command=return-all]")
        assert page.locator("#confirm").is_visible()
        page.screenshot(path=str(shots / "03-confirm-return-all.png"))
        page.click("#confirm-cancel")
        page.wait_for_timeout(500)
        assert get(srv, "/api/convoy/route")["waypoints"] == route
        assert get(srv, "/api/snapshot")["phase"] == "escorting"
        first_mission = page.evaluate("window.gcsState.missionId")
        assert first_mission == get(srv, "/api/mission")["mission_id"]
        page.screenshot(path=str(shots / "04-running.png"))

        # the station stops: the page greys its data and says how old it is
        stop(srv.process)
        page.locator("#stale-banner", has_text="no data from the station").wait_for(
            timeout=6_000)
        assert "stale" in (page.locator("body").get_attribute("class") or "")
        assert page.locator("#status").get_attribute("data-level") == "grey"
        assert "coverage unknown" in page.locator("#status").inner_text()
        assert page.locator("#link").inner_text().startswith("no data")
        page.wait_for_timeout(1200)
        page.screenshot(path=str(shots / "05-stale.png"))

    # a new station on the same port (a new database): the page notices and resets
    with running_server(tmp_path / "second", speedup=5.0, port=port, env=FAST) as srv2:
        new_id = get(srv2, "/api/mission")["mission_id"]
        assert new_id != first_mission
        alert(page, "restart").wait_for(timeout=20_000)
        page.wait_for_function(LIVE, timeout=10_000)
        assert page.evaluate("window.gcsState.missionId") == new_id
        ids = {t["id"] for t in get(srv2, "/api/threats")}
        shown_ids = set(page.eval_on_selector_all(
            ".threat", "els => els.map(e => e.dataset.threat)"))
        assert shown_ids <= ids  # none of the old mission's threats
        # the new station's events are shown although their seq restarted from 1
        page.wait_for_function("() => window.gcsState.events.length > 0 && !window.gcsState"
                               ".resetting", timeout=10_000)
        seqs = page.evaluate("window.gcsState.events.map(e => e.seq)")
        assert min(seqs) == 1 and seqs == sorted(set(seqs)), seqs  # its whole history, in order
        assert page.locator("#events li").count() == len(seqs)
        assert page.locator("#stale-banner").is_hidden()
        page.screenshot(path=str(shots / "06-after-restart.png"))
    assert not problems, problems


def test_team_short_and_a_link_cut_raise_alerts(tmp_path: Path, browser: Any, shots: Path
                                               ) -> None:
    """moving.toml with one UAV fewer than Corollary 2.6's minimum and uav-1's link cut by the
    simulator's ``drop:K`` (a scenario fault): amber team status, a link-lost alert that stays
    (resolved) after the link is back until it is acknowledged."""
    sc = load_scenario(SCENARIOS / "moving.toml")
    text = (SCENARIOS / "moving.toml").read_text()
    text = text.replace("uav_count = 3", "uav_count = 2").replace(
        "require_minimum_team = true", "require_minimum_team = false")
    text += ("\n[[faults]]\nkind = \"link-loss\"\nvehicle = \"uav-1\"\nat_s = 30.0\n"
             "duration_s = 40.0\n")
    path = tmp_path / "short.toml"
    path.write_text(text)
    assert sc.fleet.uav_count == 3
    problems: list[str] = []
    with running_server(tmp_path, speedup=5.0, args=("--scenario", str(path))) as srv:
        srv.wait_for("the team to form", lambda: get(srv, "/api/snapshot")["phase"] == "escorting",
                     timeout_s=90)
        page = open_page(browser, srv, problems)
        # amber: the team is short of the chapter's minimum (2 of 3; 1 of 3 once uav-1 is cut)
        page.wait_for_function(
            "() => document.querySelector('#status').dataset.level === 'amber'", timeout=10_000)
        text = page.locator("#status").inner_text()
        m = re.search(r"team (\d) of 3 needed \(moving\) · (\d) UAVs? short", text)
        assert m and int(m.group(1)) in (1, 2) and int(m.group(1)) + int(m.group(2)) == 3, text
        p = get(srv, "/api/protection")
        assert p["team_needed"] == 3 and p["team_present"] < 3
        alert(page, "team").wait_for(timeout=5_000)

        # the link cut: an alert, the row marked lost with the age of its last message
        page.wait_for_function(
            "() => document.querySelector(\"#vehicles tr[data-uav='uav-1'] td.link\")"
            ".textContent.startsWith('LOST')", timeout=40_000)
        assert "link lost" in alert(page, "link:uav-1").inner_text()
        assert "lost" in (page.locator("#vehicles tr[data-uav='uav-1']").get_attribute("class")
                          or "")
        page.screenshot(path=str(shots / "11-link-lost.png"))
        # the link comes back: the alert stays, resolved, until acknowledged
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not all(u["link_ok"] for u in get(srv, "/api/fleet")):
            time.sleep(0.3)
        assert all(u["link_ok"] for u in get(srv, "/api/fleet"))
        page.wait_for_function(
            "() => document.querySelector(\"#alerts .alert[data-key='link:uav-1']\")"
            ".classList.contains('resolved')", timeout=5_000)
        alert(page, "link:uav-1").locator("button.ack").click()
        assert alert(page, "link:uav-1").count() == 0
        assert alert(page, "team").count() == 1  # still below the minimum: stays
        page.screenshot(path=str(shots / "12-team-short.png"))
    assert not problems, problems


def test_docs_render_every_route_offline_and_a_takeover_offers_release(
        tmp_path: Path, browser: Any, shots: Path) -> None:
    """/docs from the vendored Swagger UI 5; and (the pilot-takeover branch adds the field) a
    fleet entry with ``taken_over`` raises an alert with a "Release to station" button that
    posts to ``/api/fleet/{id}/release``, while a snapshot without the field raises none; a rover in
    the convoy's ``taken_over`` likewise, posting to ``/api/convoy/rovers/{id}/release``."""
    with running_server(tmp_path, speedup=5.0, env=FAST) as srv:
        problems: list[str] = []
        page = open_page(browser, srv, problems)
        assert page.locator("#alerts .alert[data-key^='takeover:']").count() == 0
        posted: list[str] = []
        page.on("request", lambda req: posted.append(req.url) if req.method == "POST" else None)
        page.evaluate("""() => {
          const s = structuredClone(window.gcsState.snapshot);
          s.uavs[0].taken_over = true;
          window.gcsAlerts.fromSnapshot(s, (m, p) => fetch(p, {method: m}));
        }""")
        uid = get(srv, "/api/fleet")[0]["id"]
        taken = alert(page, f"takeover:{uid}")
        assert "taken over" in taken.inner_text()
        taken.locator("button", has_text="Release to station").click()
        page.wait_for_timeout(500)
        assert any(u.endswith(f"/api/fleet/{uid}/release") for u in posted), posted
        rid = get(srv, "/api/convoy")["rover_ids"][0]
        page.evaluate("""(rid) => {
          const s = structuredClone(window.gcsState.snapshot);
          s.convoy.taken_over = [rid];
          window.gcsAlerts.fromSnapshot(s, (m, p) => fetch(p, {method: m}));
        }""", rid)
        rover = alert(page, f"takeover:{rid}")
        assert "convoy rover" in rover.inner_text() and "taken over" in rover.inner_text()
        rover.locator("button", has_text="Release to station").click()
        page.wait_for_timeout(500)
        assert any(u.endswith(f"/api/convoy/rovers/{rid}/release") for u in posted), posted
        assert not problems, problems
        schema = get(srv, "/openapi.json")
        assert schema["openapi"].startswith("3.1")
        expected = {(m.upper(), path) for path, ops in schema["paths"].items() for m in ops}
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        hosts: set[str] = set()
        page.on("request", lambda req: hosts.add(req.url.split("/")[2]))
        page.goto(srv.url + "/docs")
        page.locator(".opblock").first.wait_for(timeout=15_000)
        assert page.locator("text=Unable to render").count() == 0
        shown = {tuple(x) for x in page.eval_on_selector_all(
            ".opblock", "els => els.map(e => [e.querySelector('.opblock-summary-method')"
            ".textContent.trim(), e.querySelector('.opblock-summary-path').dataset.path])")}
        assert shown == expected
        page.screenshot(path=str(shots / "21-docs.png"))
    assert hosts == {srv.url.split("/")[2]}  # Swagger UI from the app itself: no CDN
