"""The web page in headless Chromium against a real service on a loopback port."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import threading
import time
from collections.abc import AsyncIterator, Callable, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import pytest
from fastapi import APIRouter, FastAPI, Request
from fastapi.responses import JSONResponse, StreamingResponse
from playwright.sync_api import Browser, Page, sync_playwright

from api.settings import Settings
from api.telemetry import TelemetryHub
from mavlink_bridge.convert import local_to_geodetic
from planner.area_doc import area_from_doc
from sitl_mock.fleet import Fleet
from tests.api.api_support import AUTH, TOKEN, live_server, small_area, wait_plan_sync

pytestmark = pytest.mark.socket

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]
# The page's first path colours, in plan vehicle order.
COLOURS = ["#22d3ee", "#f472b6", "#facc15", "#a3e635"]
EARTH_RADIUS_M = 6378137.0
WAIT_MS = 30_000
# How long a fake telemetry stream stays open at most, so a stuck page cannot hang the server.
STREAM_LIMIT_S = 30.0

COUNT_COLOUR_JS = """(hex) => {
  const cv = document.getElementById("map");
  const d = cv.getContext("2d").getImageData(0, 0, cv.width, cv.height).data;
  const want = [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16));
  let n = 0;
  for (let i = 0; i < d.length; i += 4) {
    if (Math.abs(d[i] - want[0]) <= 6 && Math.abs(d[i + 1] - want[1]) <= 6
        && Math.abs(d[i + 2] - want[2]) <= 6) n++;
  }
  return n;
}"""


def _move_to_front(app: FastAPI, router: APIRouter) -> None:
    """Include `router` so its routes win over any the app already has at the same paths."""
    before = len(app.router.routes)
    app.include_router(router)
    added = app.router.routes[before:]
    del app.router.routes[before:]
    app.router.routes[0:0] = added


def serving(db_url: str, extra: Callable[[FastAPI], None] | None = None
            ) -> contextlib.AbstractContextManager[str]:
    """The service (plus any stand-in routes) under uvicorn on a free port, always stopped."""
    settings = Settings(database_url=db_url, token=TOKEN, plan_workers=1)
    return live_server(settings, hub_factory=TelemetryHub, configure=extra)


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    """Debian's Chromium, headless, for the whole module."""
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS, headless=True)
        try:
            yield b
        finally:
            b.close()


@contextlib.contextmanager
def open_page(browser: Browser, base: str, path: str = "/"
              ) -> Iterator[tuple[Page, list[str], list[str]]]:
    """A fresh page with every requested URL and every uncaught page error recorded."""
    context = browser.new_context(viewport={"width": 1440, "height": 900})
    page = context.new_page()
    requests: list[str] = []
    errors: list[str] = []
    page.on("request", lambda r: requests.append(r.url))
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.set_default_timeout(WAIT_MS)
    try:
        page.goto(base + path)
        yield page, requests, errors
    finally:
        context.close()


def make_plan(client: httpx.Client, area_id: int, vehicles: int) -> tuple[int, dict[str, Any]]:
    """A finished lawnmower plan of the area and its plan.json."""
    r = client.post("/plans", json={"area_id": area_id, "vehicle_count": vehicles,
                                    "planner": "lawnmower"})
    assert r.status_code == 202, r.text
    plan_id = r.json()["id"]
    assert wait_plan_sync(client, plan_id)["status"] == "done"
    doc = client.get(f"/plans/{plan_id}/plan.json").json()
    return plan_id, doc


def connect(page: Page, token: str = TOKEN) -> None:
    """Type the token and press Connect."""
    page.fill("#token", token)
    page.click("#connect")


def only_loopback(requests: list[str]) -> None:
    """Every request the page made went to 127.0.0.1."""
    assert requests
    hosts = {urlsplit(u).hostname for u in requests}
    assert hosts == {"127.0.0.1"}, hosts


def test_page_draws_the_picked_plan_and_plans_an_area(browser: Browser, db_url: str) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    with serving(db_url) as base, httpx.Client(base_url=base, headers=AUTH, timeout=30) as c:
        area_id = c.post("/areas", json=small_area()).json()["id"]
        plan_id, doc = make_plan(c, area_id, 3)
        with open_page(browser, base) as (page, requests, errors):
            connect(page)
            page.wait_for_selector(f"#plan-select option[value='{plan_id}']", state="attached")
            page.select_option("#plan-select", str(plan_id))
            page.wait_for_function("() => window.gcsPage.drawnPaths === 3")
            assert page.evaluate("() => window.gcsPage.legend") == ["uav1", "uav2", "uav3"]
            entries = page.locator("#legend li.legend-entry")
            assert entries.count() == 3
            assert entries.nth(0).inner_text().startswith("uav1 · ")
            for colour in COLOURS[:3]:
                assert page.evaluate(COUNT_COLOUR_JS, colour) > 100, colour
            assert page.evaluate(COUNT_COLOUR_JS, COLOURS[3]) == 0
            status = page.inner_text("#status")
            assert status.startswith(f"plan #{plan_id} · lawnmower 3 UAV · "
                                     f"planned coverage {100 * doc['metrics']['coverage']:.1f} %")
            page.screenshot(path=str(ARTIFACTS / "page.png"))
            assert page.evaluate("() => localStorage.getItem('gcs-token')") == TOKEN

            # Plan: no vehicles are registered, so the page asks for four.
            page.select_option("#planner-select", "lawnmower")
            with page.expect_request(lambda r: r.method == "POST"
                                     and urlsplit(r.url).path == "/plans") as posted:
                page.click("#plan-btn")
            assert json.loads(posted.value.post_data or "") == {
                "area_id": area_id, "planner": "lawnmower", "vehicle_count": 4}
            page.wait_for_function(f"() => window.gcsPage.planId === {plan_id + 1} "
                                   "&& window.gcsPage.drawnPaths === 4")
            assert page.inner_text("#plan-result") == f"plan #{plan_id + 1} done"
            assert page.locator("#legend li.legend-entry").count() == 4
        only_loopback(requests)
        assert errors == []


def test_a_wrong_token_is_shown_as_refused(browser: Browser, db_url: str) -> None:
    with serving(db_url) as base:
        with open_page(browser, base) as (page, requests, errors):
            connect(page, "not-the-token")
            page.wait_for_function("() => document.getElementById('conn').textContent "
                                   "=== 'token refused'")
            assert page.inner_text("#notices") in (
                "GET /areas: token refused (401): invalid bearer token",
                "GET /plans: token refused (401): invalid bearer token")
        only_loopback(requests)
        assert errors == []


def test_a_token_in_the_link_fragment_connects_and_is_wiped(browser: Browser,
                                                              db_url: str) -> None:
    with serving(db_url) as base:
        with open_page(browser, base, f"/#token={TOKEN}") as (page, requests, errors):
            page.wait_for_function("() => document.getElementById('conn').textContent "
                                   "=== 'connected'")
            assert page.url == base + "/"
            assert page.input_value("#token") == TOKEN
            assert page.evaluate("() => localStorage.getItem('gcs-token')") == TOKEN
            # The fragment never went to the server.
            assert all("token=" not in u for u in requests)
        only_loopback(requests)
        assert errors == []


def _lat_lon(doc: dict[str, Any], x_m: float, y_m: float) -> tuple[float, float]:
    """The inverse of the page's equirectangular projection about the plan origin."""
    lat0, lon0 = doc["origin"]["lat"], doc["origin"]["lon"]
    lat = lat0 + math.degrees(y_m / EARTH_RADIUS_M)
    lon = lon0 + math.degrees(x_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
    return lat, lon


def _samples(path_m: list[list[float]], step_m: float) -> list[tuple[float, float]]:
    """Points every step_m along a path, nudged off the cell lattice so no distance ties."""
    out: list[tuple[float, float]] = []
    for (x0, y0, _), (x1, y1, _) in zip(path_m, path_m[1:], strict=False):
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / step_m))
        out += [(x0 + (x1 - x0) * k / n + 0.123, y0 + (y1 - y0) * k / n + 0.071)
                for k in range(n)]
    return out


def _expected_covered(doc: dict[str, Any], points: list[tuple[float, float]]) -> int:
    """Free cells whose centre lies within the sensor radius of any point."""
    rows, cols = doc["area"]["rows"], doc["area"]["cols"]
    cell = doc["area"]["cell_size_m"]
    radius = doc["constraints"]["sensor_radius_m"]
    zones = [z["polygon_m"] for z in doc["restricted"]]

    def inside(x: float, y: float, poly: list[list[float]]) -> bool:
        xs = [p[0] for p in poly]
        ys = [p[1] for p in poly]
        return min(xs) < x < max(xs) and min(ys) < y < max(ys)  # the test zone is a rectangle

    count = 0
    for r in range(rows):
        for c in range(cols):
            cx, cy = (c + 0.5) * cell, (r + 0.5) * cell
            if any(inside(cx, cy, z) for z in zones):
                continue
            if any(math.hypot(cx - x, cy - y) <= radius for x, y in points):
                count += 1
    return count


def test_live_telemetry_moves_markers_and_fills_coverage(browser: Browser, db_url: str) -> None:
    holder: dict[str, Any] = {}
    seen_tokens: list[str | None] = []

    def stand_ins(app: FastAPI) -> None:
        router = APIRouter()

        @router.get("/telemetry/events")
        async def telemetry(request: Request) -> StreamingResponse:
            seen_tokens.append(request.query_params.get("token"))
            doc = holder["doc"]

            async def stream() -> AsyncIterator[str]:
                for x, y in holder["points"]:
                    lat, lon = _lat_lon(doc, x, y)
                    state = {"vehicle_id": 1, "plan_vehicle": "uav1", "connected": True,
                             "mode": "AUTO", "armed": True, "lat_deg": lat, "lon_deg": lon,
                             "alt_rel_m": 20.0, "heading_deg": 90.0, "battery_pct": 87,
                             "mission_seq": 4, "mission_total": 10, "mission_state": 3,
                             "items_reached": 3}
                    yield f"event: state\ndata: {json.dumps(state)}\n\n"
                end = time.monotonic() + STREAM_LIMIT_S
                while time.monotonic() < end and not await request.is_disconnected():
                    await asyncio.sleep(0.1)

            return StreamingResponse(stream(), media_type="text/event-stream")

        @router.get("/plans/{plan_id}/progress")
        def progress(plan_id: int) -> JSONResponse:
            return JSONResponse({"vehicles": {"uav1": {
                "vehicle_id": 1, "items_reached": 3, "mission_total": 10, "mission_state": 3,
                "complete": False}}, "covered_fraction": 0.5})

        _move_to_front(app, router)

    with serving(db_url, stand_ins) as base, \
            httpx.Client(base_url=base, headers=AUTH, timeout=30) as c:
        area_id = c.post("/areas", json=small_area()).json()["id"]
        plan_id, doc = make_plan(c, area_id, 2)
        path = doc["vehicles"][0]["path_m"]
        # The first half of uav1's path, as if the flight were under way.
        points = _samples(path[: max(2, len(path) // 2)], 10.0)
        holder.update(doc=doc, points=points)
        expected = _expected_covered(doc, points)
        assert 0 < expected
        with open_page(browser, base) as (page, requests, errors):
            connect(page)
            page.wait_for_function(f"() => window.gcsPage.planId === {plan_id} "
                                   "&& window.gcsPage.drawnPaths === 2")
            page.wait_for_function(f"() => window.gcsPage.telemetryEvents >= {len(points)}")
            page.wait_for_function("() => document.getElementById('status').textContent"
                                   ".includes('service: 50.0 % covered')")
            assert page.evaluate("() => window.gcsPage.coveredCells") == expected
            assert page.evaluate("() => window.gcsPage.markers") == 1
            required = page.evaluate("() => window.gcsPage.requiredCells")
            assert required == 6 * 6 - 1  # the zone covers one cell centre
            status = page.inner_text("#status")
            assert (f"seen covered {100 * expected / required:.1f} % ({expected}/{required} "
                    "cells)") in status
            assert "uav1 3/10" in status
            row = page.locator("#progress tbody tr").nth(0).inner_text()
            assert row.split() == ["uav1", "AUTO", "●", "20", "87%", "3/10"]
            page.screenshot(path=str(ARTIFACTS / "page-live.png"))
        assert seen_tokens and set(seen_tokens) == {TOKEN}
        only_loopback(requests)
        assert errors == []


def test_missing_and_refusing_routes_are_shown(browser: Browser, db_url: str) -> None:
    def stand_ins(app: FastAPI) -> None:
        router = APIRouter()

        # What Starlette answers for a path it does not know.
        def not_found() -> JSONResponse:
            return JSONResponse({"detail": "Not Found"}, status_code=404)

        router.add_api_route("/telemetry/events", not_found, methods=["GET"])
        router.add_api_route("/plans/{plan_id}/progress", not_found, methods=["GET"])
        router.add_api_route("/plans/{plan_id}/upload", not_found, methods=["POST"])

        @router.post("/plans/{plan_id}/start")
        def start(plan_id: int) -> JSONResponse:
            return JSONResponse({"detail": f"plan {plan_id} has no vehicles assigned"},
                                status_code=409)

        _move_to_front(app, router)

    with serving(db_url, stand_ins) as base, \
            httpx.Client(base_url=base, headers=AUTH, timeout=30) as c:
        area_id = c.post("/areas", json=small_area()).json()["id"]
        plan_id, _ = make_plan(c, area_id, 2)
        with open_page(browser, base) as (page, requests, errors):
            connect(page)
            page.wait_for_function("() => window.gcsPage.drawnPaths === 2")
            page.wait_for_function("() => window.gcsPage.notices.length === 2")
            assert sorted(page.evaluate("() => window.gcsPage.notices")) == [
                "live telemetry unavailable: GET /telemetry/events: this service has no "
                "such route (404)",
                f"mission progress unavailable: GET /plans/{plan_id}/progress: this service "
                "has no such route (404)"]
            page.click("#upload-btn")
            page.wait_for_function("() => document.getElementById('upload-result')"
                                   ".textContent.startsWith('Upload failed')")
            assert page.inner_text("#upload-result") == (
                f"Upload failed: POST /plans/{plan_id}/upload: this service has no such "
                "route (404)")
            page.click("#start-btn")
            page.wait_for_function("() => document.getElementById('start-result')"
                                   ".textContent.startsWith('Start failed')")
            assert page.inner_text("#start-result") == (
                f"Start failed: POST /plans/{plan_id}/start: 409: plan {plan_id} has no "
                "vehicles assigned")
            # The map still shows the plan.
            assert page.evaluate(COUNT_COLOUR_JS, COLOURS[0]) > 100
        only_loopback(requests)
        assert errors == []


@contextlib.contextmanager
def mock_fleet(vehicles: int, time_scale: float,
               home: tuple[float, float, float]) -> Iterator[tuple[str, ...]]:
    """Mock copters on their own event loop in a thread; their URLs; always stopped."""
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    fleet = Fleet(vehicles, 0, time_scale=time_scale, home=home)
    try:
        asyncio.run_coroutine_threadsafe(fleet.start(), loop).result(timeout=10)
        yield fleet.urls
    finally:
        with contextlib.suppress(Exception):
            asyncio.run_coroutine_threadsafe(fleet.stop(), loop).result(timeout=10)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(timeout=10)
        loop.close()
        assert not thread.is_alive(), "the vehicle loop did not stop"


def test_plan_upload_start_and_watch_a_flight_from_the_page(browser: Browser,
                                                            db_url: str) -> None:
    doc = small_area()
    area, _ = area_from_doc(doc)
    bx, by = area.base_station_m
    lat, lon = local_to_geodetic(bx, by, area.origin)
    home = (float(lat), float(lon), area.origin.alt_amsl_m + float(area.terrain.height_at(bx, by)))
    with mock_fleet(2, 20.0, home) as urls, serving(db_url) as base, \
            httpx.Client(base_url=base, headers=AUTH, timeout=30) as c:
        for k, url in enumerate(urls, start=1):
            assert c.post("/vehicles", json={"name": f"mock-{k}", "url": url,
                                             "sysid": k}).status_code == 201
        area_id = c.post("/areas", json=doc).json()["id"]
        with open_page(browser, base) as (page, requests, errors):
            connect(page)
            page.wait_for_function("() => document.getElementById('conn').textContent "
                                   "=== 'connected'")
            assert page.inner_text("#fleet-note") == "fleet: 2 registered"
            page.select_option("#area-select", str(area_id))
            page.select_option("#planner-select", "lawnmower")
            with page.expect_request(lambda r: r.method == "POST"
                                     and urlsplit(r.url).path == "/plans") as posted:
                page.click("#plan-btn")
            assert json.loads(posted.value.post_data or "") == {
                "area_id": area_id, "planner": "lawnmower", "vehicle_ids": [1, 2]}
            page.wait_for_function("() => window.gcsPage.drawnPaths === 2")
            plan_id = page.evaluate("() => window.gcsPage.planId")
            missions = c.get(f"/plans/{plan_id}/missions").json()
            page.click("#upload-btn")
            page.wait_for_function("() => /^Upload (done|failed)/.test("
                                   "document.getElementById('upload-result').textContent)")
            assert page.inner_text("#upload-result").splitlines() == ["Upload done"] + [
                f"uav{k} → vehicle {k}: ok {len(m['mission'])} items"
                for k, m in enumerate(missions, start=1)]
            page.click("#start-btn")
            page.wait_for_function("() => /^Start (done|failed)/.test("
                                   "document.getElementById('start-result').textContent)")
            assert page.inner_text("#start-result").splitlines() == [
                "Start done", "vehicle 1: ok", "vehicle 2: ok"]
            page.wait_for_function("() => window.gcsPage.markers === 2")
            page.wait_for_function("() => document.getElementById('status').textContent"
                                   ".includes('service: 100.0 % covered')")
            page.wait_for_function("() => document.querySelectorAll('#progress tbody tr')"
                                   ".length === 2 && [...document.querySelectorAll("
                                   "'#progress tbody tr')].every((r) => r.textContent"
                                   ".endsWith('✓'))")
            assert page.evaluate("() => window.gcsPage.coveredCells") > 0
            page.screenshot(path=str(ARTIFACTS / "page-flown.png"))
        only_loopback(requests)
        assert errors == []
