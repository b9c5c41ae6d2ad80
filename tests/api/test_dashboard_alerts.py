"""The dashboard's fuel-reserve and geofence alerts and its re-plan count (issue 12), in Debian's
chromium against one real ``gcs serve`` (fast backend, 10x) shared by this module's tests.

The scenario gets there within a minute or two of mission time: the geofence runs 22 m south of
the road, so the moving protection's orbits (R = 30 m) reach beyond it and setpoints are pulled
in; each copter carries 0.3 g of fuel with a 30 % reserve, so all three reach it after about
two minutes and return to launch; a persistent threat on the road (the scenario's oracle gives
the verdict) makes the station re-plan the route around it.
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.api.server import Server, running_server
from tests.api.test_dashboard_operator import (
    CHROMIUM,
    FAST,
    FLAGS,
    alert,
    click_at,
    get,
    open_page,
    playwright_api,
)

pytestmark = [
    pytest.mark.e2e,
    pytest.mark.skipif(not Path(CHROMIUM).exists(), reason="needs Debian's chromium (.ci/run)"),
]

SCENARIO = """
name = "dashboard-alerts"
description = "a geofence 22 m south of the road, little fuel, one persistent threat"
duration_s = 1000.0
end_when_route_done = false

[home]
lat_deg = -35.363261
lon_deg = 149.165230
alt_m = 584.0

[geofence]
vertices = [[-100.0, -22.0], [900.0, -22.0], [900.0, 300.0], [-100.0, 300.0]]
max_alt_m = 100.0

[fleet]
uav_kind = "copter"
uav_count = 3
turn_radius_m = 30.0
camera_radius_m = 22.0
cruise_speed_m_s = 6.0
dash_speed_m_s = 9.0
fuel_capacity = 0.0003
fuel_reserve_frac = 0.3

[convoy]
rover_count = 1
speed_m_s = 3.5
route = [[15.0, 0.0], [700.0, 0.0]]

[[threats]]
position = [250.0, 0.0]
persistent = true
"""
SPEEDUP = 10.0


@pytest.fixture(scope="module")
def shots(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    out = tmp_path_factory.mktemp("shots")
    yield out
    keep = os.environ.get("GCS_DASHBOARD_SHOTS")
    if keep:
        Path(keep).mkdir(parents=True, exist_ok=True)
        for f in out.glob("*.png"):
            shutil.copy(f, Path(keep) / f.name)


@pytest.fixture(scope="module")
def station(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    tmp = tmp_path_factory.mktemp("alerts")
    scenario = tmp / "alerts.toml"
    scenario.write_text(SCENARIO)
    with running_server(tmp, speedup=SPEEDUP, env=FAST,
                        args=("--scenario", str(scenario))) as srv:
        yield srv


@pytest.fixture(scope="module")
def page(station: Server, shots: Path) -> Iterator[tuple[Any, list[str]]]:
    """The page, opened as soon as the station answers (before the first UAV's fuel reserve)."""
    problems: list[str] = []
    with playwright_api.sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            p = open_page(browser, station, problems)
            yield p, problems
            with contextlib.suppress(Exception):
                p.screenshot(path=str(shots / "zz-alerts-last.png"))
        finally:
            browser.close()


def replanned(srv: Server) -> list[dict[str, Any]]:
    """The log's "route re-planned" events (those the station counts)."""
    return [e for e in get(srv, "/api/events?kind=replan&limit=1000")
            if "replan_count" in e["data"]]


def test_replans_in_the_top_bar_match_the_event_log(
        station: Server, page: tuple[Any, list[str]], shots: Path) -> None:
    """One count of route re-plans, whatever caused them: the station's re-plan around the
    persistent threat and the operator's waypoint added from the page both count, and the top
    bar, ``/api/mission``, ``/api/snapshot`` and the page's event log say the same number."""
    srv, (pg, problems) = station, page
    srv.wait_for("the re-plan around the persistent threat", lambda: any(
        e["data"]["reason"].startswith("persistent threat") for e in replanned(srv)),
        timeout_s=60)
    before = get(srv, "/api/mission")["replans"]
    n_waypoints = len(get(srv, "/api/convoy/route")["waypoints"])
    pg.check("input[name=mode][value=waypoint]")
    click_at(pg, srv, 800.0, 100.0)  # an operator's route edit: the station re-plans
    srv.wait_for("the waypoint", lambda: len(get(srv, "/api/convoy/route")["waypoints"])
                 == n_waypoints + 1, timeout_s=10)
    pg.check("input[name=mode][value=look]")
    events = replanned(srv)
    n = get(srv, "/api/mission")["replans"]
    assert n == before + 1 == len(events) >= 2, (n, before, events)
    assert [e["data"]["replan_count"] for e in events] == list(range(1, n + 1))
    assert events[-1]["data"]["reason"] == "operator route edit (append)"
    assert get(srv, "/api/snapshot")["replans"] == n
    # the page: the top bar's number, and as many "route re-planned" lines in its log
    pg.wait_for_function(
        f"() => document.querySelector('#clock').textContent.endsWith('re-plans {n}')",
        timeout=10_000)
    pg.wait_for_function(
        "n => [...document.querySelectorAll('#events li[data-kind=replan]')].filter((li) =>"
        " li.textContent.includes('route re-planned')).length === n", arg=n, timeout=10_000)
    lines = pg.eval_on_selector_all(
        "#events li[data-kind=replan]", "els => els.map((e) => e.textContent)")
    numbered = sorted(int(m.group(1)) for t in lines
                      if (m := re.search(r"route re-planned .*\(re-plan (\d+)\)", t)))
    assert numbered == list(range(1, n + 1)), lines
    # and the page says what it counts
    title = pg.locator("#clock").get_attribute("title") or ""
    assert "whatever caused it" in title and "route edits" in title, title
    pg.screenshot(path=str(shots / "31-replans.png"))
    assert not problems, problems


def test_geofence_and_fuel_reserve_alerts_stay_until_acknowledged(
        station: Server, page: tuple[Any, list[str]], shots: Path) -> None:
    """A ``geofence-clamped`` event and a flying UAV at its fuel reserve raise alerts that say
    which UAV and what; each stays, marked resolved, after its condition ended (clamps stopped,
    the UAV landed) until it is acknowledged."""
    srv, (pg, problems) = station, page
    # the geofence: a clamp of one UAV's setpoint, said in the alert, as the log has it
    first = pg.locator("#alerts .alert[data-key^='geofence:']").first
    first.wait_for(timeout=60_000)
    uav = (first.get_attribute("data-key") or "").removeprefix("geofence:")
    clamps = [e for e in get(srv, "/api/events?kind=geofence-clamped&limit=1000")
              if e["data"]["uav_id"] == uav]
    assert clamps and uav.startswith("uav-"), uav
    text = first.locator(".text").inner_text()
    assert any(text.startswith(f"geofence: {e['message']}") for e in clamps), text
    assert re.search(r"at \(-?\d+ m, -?\d+ m\)", text), text

    # the fuel reserve: the first UAV to reach it, flying home
    fuel = pg.locator("#alerts .alert[data-key^='fuel:']").first
    fuel.wait_for(timeout=90_000)
    low = (fuel.get_attribute("data-key") or "").removeprefix("fuel:")
    u = next(u for u in get(srv, "/api/fleet") if u["id"] == low)
    assert u["fuel_left"] <= u["fuel_reserve"] + 1e-12, u
    assert u["role"] == "returning-to-launch" and u["in_air"], u
    m = re.search(rf"{low}: fuel reserve reached \((\d+\.\d\d) g or less left of (\d+\.\d) g\): "
                  "returning to launch", fuel.inner_text())
    assert m, fuel.inner_text()
    assert float(m.group(1)) == pytest.approx(u["fuel_reserve"] * 1000, abs=0.005)
    assert float(m.group(2)) == pytest.approx(u["fuel_capacity"] * 1000, abs=0.05)
    assert "fuel-reserve" in pg.locator("#events").inner_text()
    pg.screenshot(path=str(shots / "32-fuel-and-geofence-alerts.png"))

    # it lands: the alert stays, resolved, until acknowledged
    srv.wait_for(f"{low} to land", lambda: not next(
        x for x in get(srv, "/api/fleet") if x["id"] == low)["in_air"], timeout_s=90)
    pg.wait_for_function(
        f"() => document.querySelector(\"#alerts .alert[data-key='fuel:{low}']\")"
        ".classList.contains('resolved')", timeout=10_000)
    assert "on the ground" in alert(pg, f"fuel:{low}").inner_text()
    alert(pg, f"fuel:{low}").locator("button.ack").click()
    assert alert(pg, f"fuel:{low}").count() == 0

    # the clamps end (every UAV goes home): the geofence alert stays, resolved, until acked
    pg.wait_for_function(
        f"() => document.querySelector(\"#alerts .alert[data-key='geofence:{uav}']\")"
        ".classList.contains('resolved')", timeout=90_000)
    last = max(e["time_s"] for e in get(srv, "/api/events?kind=geofence-clamped&limit=1000")
               if e["data"]["uav_id"] == uav)
    since = re.search(r"no clamp since (\d+) s", alert(pg, f"geofence:{uav}").inner_text())
    assert since and abs(int(since.group(1)) - last) <= 0.5, (since, last)
    pg.screenshot(path=str(shots / "33-resolved-alerts.png"))
    alert(pg, f"geofence:{uav}").locator("button.ack").click()
    assert alert(pg, f"geofence:{uav}").count() == 0
    assert not problems, problems


def test_a_shed_history_read_is_asked_again(
        station: Server, page: tuple[Any, list[str]]) -> None:
    """The page's one read of its event history, refused twice with the shedder's 503 +
    Retry-After (a fault switch on the browser's network), is asked again: the history from
    ``seq`` 1 is on the page, none dropped (before, it was read once and lost)."""
    srv, (pg, problems) = station, page
    refused: list[str] = []

    def shed_twice(route: Any) -> None:
        if len(refused) < 2:
            refused.append(route.request.url)
            route.fulfill(status=503, headers={"Retry-After": "1"},
                          content_type="application/problem+json",
                          body='{"status": 503, "title": "Service Unavailable", '
                               '"detail": "the station is busy (test); retry after 1 s"}')
        else:
            route.continue_()

    logged = {e["seq"] for e in get(srv, "/api/events?limit=1000")}
    assert 0 < len(logged) < 100  # all of it fits the page's log (it shows the last 100)
    pg.route("**/api/events?*", shed_twice)
    pg.reload()
    pg.wait_for_function("() => Boolean(window.gcsState && window.gcsState.started && "
                         "!window.gcsState.loadingEvents && window.gcsState.events.length > 0)",
                         timeout=20_000)
    pg.unroute("**/api/events?*")
    assert len(refused) == 2, refused
    seqs = pg.evaluate("window.gcsState.events.map((e) => e.seq)")
    assert min(seqs) == 1 and seqs == sorted(set(seqs)) and logged <= set(seqs), seqs
    assert not pg.locator("#errors .error", has_text="503").count()  # retried quietly
    assert not problems, problems
