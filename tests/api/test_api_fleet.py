"""End to end over uvicorn on a loopback port: the paper's area planned, put on four mock
autopilots, flown and watched until every required cell is covered."""

from __future__ import annotations

import asyncio
import json
import socket
import time
from typing import Any

import httpx
import pytest
from api_support import TOKEN, live_server

from api.settings import Settings
from api.telemetry import TelemetryHub
from mavlink_bridge.convert import local_to_geodetic
from planner.scenarios import paper_20x20
from sitl_mock.fleet import Fleet

pytestmark = [pytest.mark.socket, pytest.mark.anyio]
KEY = bytes(range(32))
STATE_FIELDS = {"connected", "heartbeat_age_s", "mode", "armed", "lat_deg", "lon_deg",
                "alt_rel_m", "heading_deg", "battery_pct", "mission_seq", "mission_total",
                "mission_state", "items_reached"}
# High enough that the four ~3.5 km flights take seconds of wall time.
TIME_SCALE = 40.0
FLIGHT_TIMEOUT_S = 90.0
PLAN_TIMEOUT_S = 120.0


def paper_area_document() -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """The paper-20x20 scenario as an area document (no zones) and its zones."""
    a = paper_20x20().area
    c = a.constraints
    doc = {"name": "paper-20x20", "rows": a.rows, "cols": a.cols, "cell_size_m": a.cell_size_m,
           "origin": {"lat": a.origin.lat_deg, "lon": a.origin.lon_deg,
                      "alt_amsl_m": a.origin.alt_amsl_m},
           "base_station_m": list(a.base_station_m),
           "constraints": {k: getattr(c, k) for k in (
               "alt_min_m", "alt_max_m", "terrain_clearance_m", "sensor_radius_m",
               "min_separation_m", "max_turn_deg", "speed_mps")},
           "terrain": {"shekel": {"peak_m": 30.0, "resolution_m": 10.0}},
           "vehicles": 4}
    zones = [{"name": z.name, "polygon_m": [list(p) for p in z.polygon_m]} for z in a.zones]
    return doc, zones


async def _wait_plan(c: httpx.AsyncClient, pid: int) -> dict[str, Any]:
    deadline = time.monotonic() + PLAN_TIMEOUT_S
    while True:
        body = (await c.get(f"/plans/{pid}")).json()
        if body["status"] in ("done", "failed"):
            return body
        assert time.monotonic() < deadline, f"plan still {body['status']}"
        await asyncio.sleep(0.1)


async def _read_state_events(base: str, count: int) -> list[dict[str, Any]]:
    """The first `count` state events of the stream, authenticated by ?token= alone."""
    events: list[dict[str, Any]] = []
    async with httpx.AsyncClient(base_url=base, timeout=10.0) as raw, raw.stream(
            "GET", "/telemetry/events", params={"token": TOKEN}) as stream:
        assert stream.status_code == 200
        assert stream.headers["content-type"].startswith("text/event-stream")
        kind = None
        async for line in stream.aiter_lines():
            if line.startswith("event: "):
                kind = line.removeprefix("event: ")
            elif line.startswith("data: ") and kind == "state":
                events.append(json.loads(line.removeprefix("data: ")))
                if len(events) >= count:
                    return events
    return events


async def test_plan_upload_start_and_fly_to_full_coverage(tmp_path) -> None:
    doc, zones = paper_area_document()
    area = paper_20x20().area
    lat, lon = local_to_geodetic(*area.base_station_m, area.origin)
    home = (float(lat), float(lon), area.origin.alt_amsl_m)
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'gcs.db'}", token=TOKEN,
                        plan_workers=1)
    texts: list[str] = []
    async with Fleet(4, 0, time_scale=TIME_SCALE, homes=[home] * 4, signing_key=KEY) as fleet:
        with live_server(settings, hub_factory=TelemetryHub) as base:
            async with httpx.AsyncClient(base_url=base, timeout=30.0,
                                         headers={"Authorization": f"Bearer {TOKEN}"}) as c:
                async def call(method: str, path: str, **kw: Any) -> httpx.Response:
                    r = await c.request(method, path, **kw)
                    texts.append(r.text)
                    return r

                r = await call("POST", "/areas", json=doc)
                assert r.status_code == 201, r.text
                aid = r.json()["id"]
                for z in zones:
                    assert (await call("POST", f"/areas/{aid}/zones", json=z)).status_code == 201
                vids = []
                for k in range(1, 5):
                    r = await call("POST", "/vehicles", json={
                        "name": f"copter-{k}", "url": fleet.urls[k - 1], "sysid": k,
                        "signing_key": KEY.hex()})
                    assert r.status_code == 201, r.text
                    vids.append(r.json()["id"])
                r = await call("POST", "/plans", json={
                    "area_id": aid, "vehicle_ids": vids, "planner": "pso", "particles": 16,
                    "iterations": 10, "waypoints": 6, "seed": 1})
                assert r.status_code == 202, r.text
                pid = r.json()["id"]
                plan = await _wait_plan(c, pid)
                assert (plan["status"], plan["verified"]) == ("done", True), plan

                before = (await call("GET", f"/plans/{pid}/progress")).json()
                assert before == {"vehicles": {}, "covered_fraction": 0.0}

                r = await call("POST", f"/plans/{pid}/upload")
                assert r.status_code == 200, r.text
                up = r.json()
                assert up["plan_id"] == pid and up["ok"] is True, up
                assert [(v["vehicle_id"], v["plan_vehicle"], v["error"])
                        for v in up["vehicles"]] == [
                    (vid, f"uav{k}", None) for k, vid in enumerate(vids, start=1)]
                for k, v in enumerate(up["vehicles"], start=1):
                    assert len(fleet.state(k).mission) == v["mission_items"] > 10
                    assert len(fleet.state(k).fence) == v["fence_items"] > 0

                # The hub heard every (signed) vehicle over its own links.
                deadline = time.monotonic() + 15.0
                while True:
                    listed = (await call("GET", "/vehicles")).json()
                    if all(v["state"]["connected"] for v in listed):
                        break
                    assert time.monotonic() < deadline, listed
                    await asyncio.sleep(0.1)
                one = (await call("GET", f"/vehicles/{vids[0]}")).json()
                assert set(one["state"]) == STATE_FIELDS
                assert one["state"]["mode"] == "STABILIZE" and one["state"]["armed"] is False

                r = await call("POST", f"/plans/{pid}/start")
                assert r.status_code == 200, r.text
                assert r.json() == {"ok": True, "vehicles": [
                    {"vehicle_id": vid, "ok": True, "error": None} for vid in vids]}

                events = await _read_state_events(base, 8)
                assert {e["vehicle_id"] for e in events} == set(vids)
                assert {e["plan_vehicle"] for e in events} == {"uav1", "uav2", "uav3", "uav4"}
                assert all(set(e) == STATE_FIELDS | {"vehicle_id", "plan_vehicle"}
                           for e in events)

                deadline = time.monotonic() + FLIGHT_TIMEOUT_S
                seen_flying = False
                while True:
                    r = await call("GET", f"/plans/{pid}/progress")
                    assert r.status_code == 200, r.text
                    prog = r.json()
                    assert set(prog["vehicles"]) == {"uav1", "uav2", "uav3", "uav4"}
                    if all(v["complete"] for v in prog["vehicles"].values()):
                        break
                    seen_flying |= 0.0 < prog["covered_fraction"] < 1.0
                    assert time.monotonic() < deadline, prog
                    await asyncio.sleep(0.25)
                assert seen_flying
                assert prog["covered_fraction"] == 1.0
                for k, (name, v) in enumerate(sorted(prog["vehicles"].items()), start=1):
                    assert v["vehicle_id"] == vids[k - 1] and v["mission_state"] == 5
                    assert v["mission_total"] == up["vehicles"][k - 1]["mission_items"] - 1
                    assert v["items_reached"] >= v["mission_total"], (name, v)
                    assert not fleet.state(k).armed
                final = (await call("GET", "/vehicles")).json()
                assert all(v["state"]["items_reached"] >= 1 for v in final)
                r = await call("GET", f"/plans/{pid}/plan.json", params={"token": TOKEN},
                               headers={"Authorization": ""})
                assert r.status_code == 200 and r.json()["schema"] == "gcs.plan/1"
    everything = "\n".join(texts).lower()
    assert len(texts) > 20 and KEY.hex() not in everything


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def test_a_vehicle_nobody_listens_on_fails_per_vehicle_without_hanging(tmp_path) -> None:
    from api_support import service, wait_plan

    url = f"tcp:127.0.0.1:{_closed_port()}"
    async with service(f"sqlite:///{tmp_path / 'gcs.db'}", hub_factory=TelemetryHub) as (_, c):
        vid = (await c.post("/vehicles", json={"name": "ghost", "url": url})).json()["id"]
        area = (await c.post("/areas", json=paper_area_document()[0])).json()["id"]
        pid = (await c.post("/plans", json={"area_id": area, "vehicle_ids": [vid],
                                            "planner": "lawnmower"})).json()["id"]
        assert (await wait_plan(c, pid))["status"] == "done"
        r = await c.post(f"/plans/{pid}/upload")
        assert r.status_code == 200, r.text
        [v] = r.json()["vehicles"]
        assert r.json()["ok"] is False and v["ok"] is False and v["vehicle_id"] == vid
        assert v["error"] == f"{url}: connection refused (is the vehicle listening?)"
        r = await c.post(f"/plans/{pid}/start")
        assert r.status_code == 409
        assert r.json() == {"detail": f"plan {pid} has not been uploaded to any vehicle; "
                                      f"POST /plans/{pid}/upload first"}
        r = await c.post(f"/vehicles/{vid}/start")
        assert r.status_code == 200
        assert r.json() == {"ok": False, "vehicles": [{
            "vehicle_id": vid, "ok": False,
            "error": f"{url}: connection refused (is the vehicle listening?)"}]}
        state = (await c.get(f"/vehicles/{vid}")).json()["state"]
        assert state["connected"] is False and state["heartbeat_age_s"] is None
