"""Upload, start, progress and telemetry routes refuse bad input with a 4xx and a message;
the token may come as ?token= on the event stream and plan.json only. No sockets: the hub
here fails every link, upload and start at once."""

from __future__ import annotations

import asyncio
import json

import httpx
import pytest
from api_support import AUTH, OFFLINE, TOKEN, live_server, service, small_area, wait_plan
from sqlalchemy.orm import Session

from api.db import AreaRecord, PlanRecord
from api.routes import telemetry
from api.settings import Settings

pytestmark = pytest.mark.anyio
NO_AUTH = {"Authorization": ""}


async def _setup(c, vehicles: int = 2) -> tuple[int, list[int], int]:
    """An area, `vehicles` registered vehicles and a done lawnmower plan assigning them."""
    area = (await c.post("/areas", json=small_area())).json()["id"]
    vids = [(await c.post("/vehicles", json={"name": f"v{k}", "url": f"tcp:127.0.0.1:{9 + k}",
                                             "sysid": k + 1})).json()["id"]
            for k in range(vehicles)]
    pid = (await c.post("/plans", json={"area_id": area, "vehicle_ids": vids,
                                        "planner": "lawnmower"})).json()["id"]
    assert (await wait_plan(c, pid))["status"] == "done"
    return area, vids, pid


async def test_upload_refusals_name_what_is_wrong(db_url: str) -> None:
    async with service(db_url) as (app, c):
        area, vids, pid = await _setup(c)
        unassigned = (await c.post("/plans", json={"area_id": area, "vehicle_count": 2,
                                                   "planner": "lawnmower"})).json()["id"]
        assert (await wait_plan(c, unassigned))["status"] == "done"
        with Session(app.state.engine) as s:
            doc = s.get(AreaRecord, area).document
            running = PlanRecord(area_id=area, status="running", progress=0.5,
                                 params={"planner": "pso", "vehicle_count": 2},
                                 area_document=doc)
            s.add(running)
            s.commit()
            running_id = running.id
        cases = [
            (f"/plans/{running_id}/upload", None, 409,
             f"plan {running_id} is running (50 %); its results are ready when status is done"),
            ("/plans/999/upload", None, 404, "plan 999 not found"),
            (f"/plans/{unassigned}/upload", None, 409,
             f'plan {unassigned} has no registered vehicles; send {{"vehicle_ids": [...]}} '
             "with 2 vehicle ids"),
            (f"/plans/{pid}/upload", {"vehicle_ids": [vids[0]]}, 422,
             f"vehicle_ids: plan {pid} has 2 vehicles (uav1, uav2), 1 ids were given"),
            (f"/plans/{pid}/upload", {"vehicle_ids": [vids[0], 777]}, 404,
             "vehicle_ids: vehicles [777] not found"),
        ]
        for path, body, code, detail in cases:
            r = await c.post(path, json=body)
            assert (r.status_code, r.json()) == (code, {"detail": detail}), path
        for body, field in [({"vehicle_ids": []}, "vehicle_ids"),
                            ({"vehicle_ids": [vids[0], vids[0]]}, "vehicle_ids"),
                            ({"vehicle_ids": "1,2"}, "vehicle_ids"),
                            ({"vehicle_ids": vids, "force": True}, "force"),
                            ([1, 2], "body")]:
            r = await c.post(f"/plans/{pid}/upload", json=body)
            assert r.status_code == 422, (body, r.text)
            assert [e["loc"][-1] for e in r.json()["detail"]] == [field], body
            assert all(e["msg"] for e in r.json()["detail"])
        r = await c.post("/plans/abc/upload")
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["path", "plan_id"]


async def test_failed_vehicles_are_reported_per_vehicle_not_as_errors(db_url: str) -> None:
    async with service(db_url) as (_, c):
        _, vids, pid = await _setup(c)
        for body in (None, {"vehicle_ids": vids[::-1]}):
            r = await c.post(f"/plans/{pid}/upload", json=body)
            assert r.status_code == 200, r.text
            order = vids if body is None else vids[::-1]
            assert r.json() == {"plan_id": pid, "ok": False, "vehicles": [
                {"vehicle_id": vid, "plan_vehicle": f"uav{k}", "ok": False, "mission_items": 0,
                 "fence_items": 0, "rally_items": 0, "retries": 0, "elapsed_s": 0.0,
                 "error": OFFLINE} for k, vid in enumerate(order, start=1)]}
        r = await c.post(f"/vehicles/{vids[0]}/start")
        assert r.status_code == 200
        assert r.json() == {"ok": False, "vehicles": [
            {"vehicle_id": vids[0], "ok": False, "error": OFFLINE}]}


async def test_start_and_progress_refusals(db_url: str) -> None:
    async with service(db_url) as (_, c):
        _, vids, pid = await _setup(c)
        for method, path, code, detail in [
                ("POST", "/plans/999/start", 404, "plan 999 not found"),
                ("POST", f"/plans/{pid}/start", 409,
                 f"plan {pid} has not been uploaded to any vehicle; "
                 f"POST /plans/{pid}/upload first"),
                ("POST", "/vehicles/999/start", 404, "vehicle 999 not found"),
                ("GET", "/plans/999/progress", 404, "plan 999 not found")]:
            r = await c.request(method, path)
            assert (r.status_code, r.json()) == (code, {"detail": detail}), path
        for path in ("/vehicles/x/start", "/plans/x/start", "/plans/x/progress"):
            r = await c.request("GET" if path.endswith("progress") else "POST", path)
            assert r.status_code == 422 and r.json()["detail"][0]["msg"], path
        r = await c.post(f"/vehicles/{vids[0]}/start", json={"unexpected": 1})
        assert r.status_code == 200  # the route takes no body; one sent is ignored
        # Done but never uploaded (the offline upload fails): nothing flown, nothing covered.
        assert (await c.get(f"/plans/{pid}/progress")).json() == {
            "vehicles": {}, "covered_fraction": 0.0}


async def test_vehicle_state_is_null_until_heard(db_url: str) -> None:
    async with service(db_url) as (_, c):
        vid = (await c.post("/vehicles", json={"name": "a", "url": "tcp:127.0.0.1:9"})).json()
        assert vid["state"] == {
            "connected": False, "heartbeat_age_s": None, "mode": None, "armed": None,
            "lat_deg": None, "lon_deg": None, "alt_rel_m": None, "heading_deg": None,
            "battery_pct": None, "mission_seq": None, "mission_total": None,
            "mission_state": None, "items_reached": 0}
        assert [v["state"] for v in (await c.get("/vehicles")).json()] == [vid["state"]]


async def test_query_token_only_on_the_event_stream_and_plan_json(db_url: str) -> None:
    async with service(db_url) as (_, c):
        _, _, pid = await _setup(c)
        r = await c.get(f"/plans/{pid}/plan.json", params={"token": TOKEN}, headers=NO_AUTH)
        assert r.status_code == 200 and r.json()["schema"] == "gcs.plan/1"
        r = await c.get(f"/plans/{pid}/plan.json", params={"token": "wrong"}, headers=NO_AUTH)
        assert (r.status_code, r.json()) == (401, {"detail": "invalid bearer token"})
        # The header wins over the query.
        r = await c.get(f"/plans/{pid}/plan.json", params={"token": "wrong"})
        assert r.status_code == 200
        for path in ("/areas", f"/plans/{pid}", f"/plans/{pid}/progress", "/vehicles"):
            r = await c.get(path, params={"token": TOKEN}, headers=NO_AUTH)
            assert r.status_code == 401, path
            assert r.json() == {"detail": "missing bearer token: send "
                                          "'Authorization: Bearer <token>'"}
        for params in ({}, {"token": "wrong"}):
            r = await c.get("/telemetry/events", params=params, headers=NO_AUTH)
            assert r.status_code == 401
        spec = (await c.get("/openapi.json")).json()["paths"]
        for path in ("/telemetry/events", "/plans/{plan_id}/plan.json"):
            assert [p["name"] for p in spec[path]["get"]["parameters"]
                    if p["in"] == "query"] == ["token"]


@pytest.mark.socket
async def test_state_stream_sends_each_vehicle_and_a_keep_alive(db_url: str,
                                                                monkeypatch) -> None:
    # Over a real socket: an in-process ASGI client waits for the end of a response.
    monkeypatch.setattr(telemetry, "KEEPALIVE_S", 0.3)
    settings = Settings(database_url=db_url, token=TOKEN, plan_workers=1)
    with live_server(settings) as base:
        async with httpx.AsyncClient(base_url=base, timeout=10.0) as c:
            vids = [(await c.post("/vehicles", headers=AUTH, json={
                "name": f"v{k}", "url": f"tcp:127.0.0.1:{9 + k}"})).json()["id"]
                for k in range(2)]
            states, comments = [], 0

            async def read() -> None:
                nonlocal comments
                async with c.stream("GET", "/telemetry/events",
                                    params={"token": TOKEN}) as stream:
                    assert stream.status_code == 200
                    assert stream.headers["content-type"].startswith("text/event-stream")
                    kind = None
                    async for line in stream.aiter_lines():
                        if line.startswith(":"):
                            comments += 1
                        elif line.startswith("event: "):
                            kind = line.removeprefix("event: ")
                        elif line.startswith("data: "):
                            assert kind == "state"
                            states.append(json.loads(line.removeprefix("data: ")))
                        if comments >= 1 and len(states) >= 4:
                            return

            await asyncio.wait_for(read(), timeout=20.0)
    assert {s["vehicle_id"] for s in states} == set(vids)
    assert all(s["plan_vehicle"] is None and s["connected"] is False for s in states)
