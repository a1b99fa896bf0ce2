"""Plan jobs over HTTP: queueing, progress, results, refusals, and many jobs at once."""

from __future__ import annotations

import asyncio
import json
import time

import pytest
from api_support import PLAN_TIMEOUT_S, SMALL_PSO, service, small_area, wait_plan
from sqlalchemy.orm import Session

from api.db import AreaRecord, PlanRecord
from mavlink_bridge.files import import_qgc_plan, import_waypoints
from planner.verify import verify_plan

pytestmark = pytest.mark.anyio


async def _area(c) -> int:
    r = await c.post("/areas", json=small_area())
    assert r.status_code == 201, r.text
    return r.json()["id"]


async def _vehicles(c, n: int) -> list[int]:
    ids = []
    for k in range(n):
        r = await c.post("/vehicles", json={"name": f"v{k}", "url": f"tcp:127.0.0.1:{5760 + k}",
                                            "sysid": k + 1})
        ids.append(r.json()["id"])
    return ids


async def test_lawnmower_plan_and_all_its_outputs(db_url: str) -> None:
    async with service(db_url) as (_, c):
        area_id = await _area(c)
        vids = await _vehicles(c, 2)
        r = await c.post("/plans", json={"area_id": area_id, "vehicle_ids": vids,
                                         "planner": "lawnmower"})
        assert r.status_code == 202, r.text
        accepted = r.json()
        assert accepted["status"] == "queued"
        assert r.headers["location"] == f"/plans/{accepted['id']}"
        pid = accepted["id"]
        plan = await wait_plan(c, pid)
        assert plan["status"] == "done", plan
        assert (plan["progress"], plan["error"], plan["verified"]) == (1.0, None, True)
        assert plan["vehicle_ids"] == vids and plan["vehicle_count"] == 2
        assert plan["metrics"]["coverage"] == 1.0

        doc = (await c.get(f"/plans/{pid}/plan.json")).json()
        assert doc["schema"] == "gcs.plan/1"
        assert [v["id"] for v in doc["vehicles"]] == ["uav1", "uav2"]
        assert [z["name"] for z in doc["restricted"]] == ["tower"]
        assert verify_plan(doc).ok

        ver = (await c.get(f"/plans/{pid}/verification")).json()
        assert ver["ok"] is True and ver["violations"] == [] and ver["coverage"] == 1.0

        missions = (await c.get(f"/plans/{pid}/missions")).json()
        assert [m["vehicle_id"] for m in missions] == ["uav1", "uav2"]
        for m, v in zip(missions, doc["vehicles"], strict=True):
            # home, take-off, speed, one waypoint per path point, land
            assert len(m["mission"]) == len(v["path_m"]) + 4
            assert [it["command"] for it in m["mission"][:3]] == [16, 22, 178]
            assert m["mission"][-1]["command"] == 21
            assert [it["seq"] for it in m["mission"]] == list(range(len(m["mission"])))
            assert m["fence"] and m["rally"]

        r = await c.get(f"/plans/{pid}/missions/uav2.plan")
        assert r.status_code == 200
        assert r.headers["content-disposition"] == 'attachment; filename="uav2.plan"'
        qgc = import_qgc_plan(r.json(), "uav2")
        assert len(qgc.mission) == len(missions[1]["mission"])
        r = await c.get(f"/plans/{pid}/missions/uav1.waypoints")
        assert r.status_code == 200 and r.text.startswith("QGC WPL 110\n")
        items = import_waypoints(r.text)
        assert [it.command for it in items] == [it["command"] for it in missions[0]["mission"]]

        geo = (await c.get(f"/plans/{pid}/paths.geojson")).json()
        kinds = [(f["properties"]["kind"], f["geometry"]["type"]) for f in geo["features"]]
        assert kinds == [("area", "Polygon"), ("zone", "Polygon"), ("path", "LineString"),
                         ("path", "LineString")]
        line = geo["features"][2]["geometry"]["coordinates"]
        assert len(line) == len(doc["vehicles"][0]["path_m"])
        lon, lat = line[0]
        assert 8.545 < lon < 8.55 and 47.397 < lat < 47.401
        ring = geo["features"][1]["geometry"]["coordinates"][0]
        assert ring[0] == ring[-1] and len(ring) == 5

        for name in ("paths_2d", "paths_3d"):
            r = await c.get(f"/plans/{pid}/figures/{name}.png")
            assert r.status_code == 200 and r.headers["content-type"] == "image/png"
            assert r.content.startswith(b"\x89PNG\r\n\x1a\n")
        r = await c.get(f"/plans/{pid}/figures/convergence.png")
        assert r.status_code == 404
        assert "lawnmower planner, which records no convergence history" in r.json()["detail"]

        r = await c.get(f"/plans/{pid}/missions/uav9.plan")
        assert r.status_code == 404
        assert r.json()["detail"] == (f"plan {pid} has no vehicle 'uav9'; "
                                      "its vehicles are uav1, uav2")
        r = await c.get(f"/plans/{pid}/missions/uav9.waypoints")
        assert r.status_code == 404


async def test_pso_plan_reports_progress_over_events_and_has_convergence(db_url: str) -> None:
    async with service(db_url) as (_, c):
        area_id = await _area(c)
        r = await c.post("/plans", json={"area_id": area_id, "vehicle_count": 2, "seed": 3,
                                         **SMALL_PSO})
        pid = r.json()["id"]
        r = await c.get(f"/plans/{pid}/events")
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        events = []
        for block in r.text.strip().split("\n\n"):
            lines = dict(line.split(": ", 1) for line in block.splitlines()
                         if not line.startswith(":"))
            events.append((lines["event"], json.loads(lines["data"])))
        assert events[-1][0] == "done"
        assert all(kind == "progress" for kind, _ in events[:-1])
        progress = [data["progress"] for _, data in events]
        assert progress == sorted(progress) and progress[-1] == 1.0
        assert all(0.0 <= p <= 1.0 for p in progress)
        plan = (await c.get(f"/plans/{pid}")).json()
        assert plan["status"] == "done" and plan["verified"] is True
        assert plan["params"] == {"planner": "pso", "variant": "mpso", "particles": 16,
                                  "iterations": 20, "waypoints": 6, "weights": {}, "seed": 3,
                                  "vehicle_count": 2}
        assert plan["started_at"] is not None and plan["finished_at"] >= plan["started_at"]
        r = await c.get(f"/plans/{pid}/figures/convergence.png")
        assert r.status_code == 200 and r.content.startswith(b"\x89PNG")
        # A finished plan's stream ends at once with its final state.
        r = await c.get(f"/plans/{pid}/events")
        assert r.text.startswith("event: done\n")


async def test_results_of_a_plan_not_done_are_409_and_unknown_plans_404(db_url: str) -> None:
    async with service(db_url) as (app, c):
        area_id = await _area(c)
        with Session(app.state.engine) as s:
            document = s.get(AreaRecord, area_id).document
            s.add_all([PlanRecord(area_id=area_id, status="running", progress=0.25,
                                  params={"planner": "pso", "vehicle_count": 2},
                                  area_document=document),
                       PlanRecord(area_id=area_id, status="failed", error="no free cell",
                                  params={"planner": "pso", "vehicle_count": 2},
                                  area_document=document)])
            s.commit()
        outputs = ["plan.json", "verification", "missions", "missions/uav1.plan",
                   "missions/uav1.waypoints", "paths.geojson", "figures/paths_2d.png",
                   "figures/paths_3d.png", "figures/convergence.png"]
        for path in outputs:
            r = await c.get(f"/plans/1/{path}")
            assert r.status_code == 409, path
            assert r.json() == {"detail": "plan 1 is running (25 %); its results are ready "
                                          "when status is done"}
            r = await c.get(f"/plans/2/{path}")
            assert r.status_code == 409
            assert r.json() == {"detail": "plan 2 failed (no free cell); it has no results"}
            r = await c.get(f"/plans/99/{path}")
            assert r.status_code == 404 and r.json() == {"detail": "plan 99 not found"}
        for method, path in [("GET", "/plans/99"), ("DELETE", "/plans/99"),
                             ("GET", "/plans/99/events")]:
            r = await c.request(method, path)
            assert r.status_code == 404 and r.json() == {"detail": "plan 99 not found"}
        assert (await c.get("/plans/2/events")).text.startswith("event: failed\n")


@pytest.mark.parametrize("body, status, needle", [
    ({"area_id": 42}, 404, "area 42 not found"),
    ({"vehicle_ids": [77, 78]}, 404, "vehicle_ids: vehicles [77, 78] not found"),
    ({"vehicle_ids": []}, 422, "vehicle_ids"),
    ({"vehicle_ids": [1, 1]}, 422, "vehicle_ids lists a vehicle twice"),
    ({"vehicle_ids": [1], "vehicle_count": 3}, 422, "does not match"),
    ({"vehicle_count": 0}, 422, "vehicle_count"),
    ({"planner": "astar"}, 422, "planner"),
    ({"particles": 1}, 422, "particles"),
    ({"iterations": 0}, 422, "iterations"),
    ({"waypoints": 65}, 422, "waypoints"),
    ({"weights": {"charm": 1.0}}, 422, "unknown weights charm"),
    ({"seed": -1}, 422, "seed"),
    ({"area_id": "one"}, 422, "area_id"),
])
async def test_bad_plan_requests_are_refused(db_url: str, body: dict, status: int,
                                             needle: str) -> None:
    async with service(db_url) as (_, c):
        area_id = await _area(c)
        await _vehicles(c, 1)
        r = await c.post("/plans", json={"area_id": area_id, **SMALL_PSO, **body})
        assert r.status_code == status, r.text
        assert needle in json.dumps(r.json()["detail"])
        assert (await c.get("/plans")).json() == []


async def test_deleting_plans_and_what_plans_keep(db_url: str) -> None:
    async with service(db_url) as (_, c):
        area_id = await _area(c)
        vids = await _vehicles(c, 1)
        pid = (await c.post("/plans", json={"area_id": area_id, "vehicle_ids": vids,
                                            "planner": "lawnmower"})).json()["id"]
        await wait_plan(c, pid)
        r = await c.delete(f"/areas/{area_id}")
        assert r.status_code == 409
        assert r.json() == {"detail": f"area {area_id} has plans {pid}; delete them first"}
        r = await c.delete(f"/vehicles/{vids[0]}")
        assert r.status_code == 409
        assert r.json() == {"detail": f"vehicle {vids[0]} is assigned in plans {pid}; "
                                      "delete them first"}
        # A zone added later does not change the plan already made.
        await c.post(f"/areas/{area_id}/zones", json={"polygon_m": [[20, 200], [60, 200],
                                                                   [60, 240]]})
        doc = (await c.get(f"/plans/{pid}/plan.json")).json()
        assert [z["name"] for z in doc["restricted"]] == ["tower"]
        assert (await c.delete(f"/plans/{pid}")).status_code == 204
        assert (await c.get(f"/plans/{pid}")).status_code == 404
        assert (await c.delete(f"/vehicles/{vids[0]}")).status_code == 204
        assert (await c.delete(f"/areas/{area_id}")).status_code == 204


async def test_a_plan_deleted_while_planning_is_dropped(db_url: str) -> None:
    async with service(db_url, workers=1) as (app, c):
        area_id = await _area(c)
        pid = (await c.post("/plans", json={"area_id": area_id, "vehicle_count": 2,
                                            **SMALL_PSO})).json()["id"]
        assert (await c.delete(f"/plans/{pid}")).status_code == 204
        later = (await c.post("/plans", json={"area_id": area_id, "vehicle_count": 1,
                                              "planner": "lawnmower"})).json()["id"]
        assert (await wait_plan(c, later))["status"] == "done"
        assert [p["id"] for p in (await c.get("/plans")).json()] == [later]
        assert (await c.get(f"/plans/{pid}")).status_code == 404


async def test_twenty_plans_at_once_finish_while_health_answers(db_url: str) -> None:
    async with service(db_url, workers=2) as (_, c):
        area_id = await _area(c)
        counts = [1, 2, 2, 2] * 5
        bodies = [{"area_id": area_id, "vehicle_count": counts[k], "seed": k,
                   **(SMALL_PSO if k % 2 else {"planner": "lawnmower"})} for k in range(20)]
        replies = await asyncio.gather(*(c.post("/plans", json=b) for b in bodies))
        assert [r.status_code for r in replies] == [202] * 20
        ids = [r.json()["id"] for r in replies]
        assert len(set(ids)) == 20
        busy_health_answers = 0
        deadline = time.monotonic() + PLAN_TIMEOUT_S
        while True:
            health = await c.get("/health")
            assert health.status_code == 200 and health.json()["status"] == "ok"
            plans = {p["id"]: p for p in (await c.get("/plans")).json()}
            if all(plans[i]["status"] in ("done", "failed") for i in ids):
                break
            busy_health_answers += health.json()["plans_active"] > 0
            assert time.monotonic() < deadline, "plans did not finish in time"
            await asyncio.sleep(0.05)
        assert busy_health_answers >= 1
        assert [plans[i]["status"] for i in ids] == ["done"] * 20
        assert all(plans[i]["verified"] for i in ids)
        # PSO plans (odd k) for 2 vehicles, lawnmower plans for 1 and 2.
        assert [plans[i]["vehicle_count"] for i in ids] == counts


async def test_a_planner_refusal_becomes_a_failed_plan_with_its_message(db_url: str) -> None:
    async with service(db_url, workers=1) as (app, c):
        area_id = await _area(c)
        bad = small_area(cell_size_m=-1.0)
        with Session(app.state.engine) as s:
            record = PlanRecord(area_id=area_id, params={"planner": "lawnmower",
                                                         "vehicle_count": 1},
                                area_document=bad)
            s.add(record)
            s.commit()
            pid = record.id
        app.state.runner.submit(pid, bad, {"planner": "lawnmower", "vehicle_count": 1})
        plan = await wait_plan(c, pid)
        assert plan["status"] == "failed"
        assert plan["error"] == "area.cell_size_m must be positive, got -1.0"
        assert plan["finished_at"] is not None
        r = await c.get(f"/plans/{pid}/plan.json")
        assert r.status_code == 409
