"""End to end over a real uvicorn server on a loopback port, restarted on the same SQLite file."""

from __future__ import annotations

import json

import httpx
import pytest
from api_support import AUTH, SMALL_PSO, TOKEN, live_server, small_area, wait_plan_sync
from sqlalchemy import create_engine, text

from api.db import STOPPED_WHILE_PLANNING
from api.settings import Settings

pytestmark = pytest.mark.socket
OUTPUTS = ["plan.json", "verification", "missions", "missions/uav1.plan",
           "missions/uav1.waypoints", "paths.geojson", "figures/paths_2d.png",
           "figures/paths_3d.png"]


def _fetch_all(c: httpx.Client, pid: int) -> dict[str, bytes]:
    got = {}
    for path in OUTPUTS:
        r = c.get(f"/plans/{pid}/{path}")
        assert r.status_code == 200, (path, r.text)
        got[path] = r.content
    return got


def test_plan_restart_and_everything_is_still_there(tmp_path) -> None:
    settings = Settings(database_url=f"sqlite:///{tmp_path / 'gcs.db'}", token=TOKEN,
                        plan_workers=2)
    with live_server(settings) as base, httpx.Client(base_url=base, headers=AUTH,
                                                     timeout=30.0) as c:
        assert httpx.get(f"{base}/health", timeout=5.0).json()["status"] == "ok"
        assert httpx.get(f"{base}/areas", timeout=5.0).status_code == 401
        area = c.post("/areas", json=small_area(zones=[])).json()
        c.post(f"/areas/{area['id']}/zones", json={
            "name": "tower", "polygon_m": [[200, 200], [250, 200], [250, 250], [200, 250]]})
        vids = [c.post("/vehicles", json={"name": f"uav-{k}", "url": f"tcp:127.0.0.1:{5760 + k}",
                                          "sysid": k + 1, "signing_key": "0f" * 32}).json()["id"]
                for k in range(2)]
        lawn = c.post("/plans", json={"area_id": area["id"], "vehicle_ids": vids,
                                      "planner": "lawnmower"}).json()["id"]
        pso = c.post("/plans", json={"area_id": area["id"], "vehicle_ids": vids,
                                     **SMALL_PSO}).json()["id"]
        # The event stream over a real socket, read as it arrives.
        kinds = []
        with c.stream("GET", f"/plans/{pso}/events") as stream:
            assert stream.headers["content-type"].startswith("text/event-stream")
            for line in stream.iter_lines():
                if line.startswith("event: "):
                    kinds.append(line.removeprefix("event: "))
        assert kinds[-1] == "done" and set(kinds[:-1]) <= {"progress"}
        assert wait_plan_sync(c, lawn)["status"] == "done"
        assert wait_plan_sync(c, pso)["verified"] is True
        before = {pid: _fetch_all(c, pid) for pid in (lawn, pso)}
        listing = {p: c.get(p).json() for p in ("/areas", "/vehicles", "/plans",
                                                f"/areas/{area['id']}")}
        assert c.get(f"/plans/{pso}/figures/convergence.png").status_code == 200
        assert "0f" * 32 not in json.dumps(listing)

    with live_server(settings) as base, httpx.Client(base_url=base, headers=AUTH,
                                                     timeout=30.0) as c:
        assert {p: c.get(p).json() for p in listing} == listing
        for pid in (lawn, pso):
            after = _fetch_all(c, pid)
            for path in ("plan.json", "verification", "missions", "missions/uav1.plan",
                         "missions/uav1.waypoints", "paths.geojson"):
                assert after[path] == before[pid][path], path


def test_plans_running_or_queued_when_the_service_stops_are_failed_after_restart(
        tmp_path) -> None:
    url = f"sqlite:///{tmp_path / 'gcs.db'}"
    settings = Settings(database_url=url, token=TOKEN, plan_workers=1)
    with live_server(settings) as base, httpx.Client(base_url=base, headers=AUTH,
                                                     timeout=30.0) as c:
        area = c.post("/areas", json=small_area(rows=20, cols=20)).json()
        # Far more work than the test waits for: it is still planning when the server stops.
        long = {"area_id": area["id"], "vehicle_count": 2, "planner": "pso",
                "particles": 512, "iterations": 10_000}
        running = c.post("/plans", json=long).json()["id"]
        queued = c.post("/plans", json=long).json()["id"]
        with c.stream("GET", f"/plans/{running}/events") as stream:
            for line in stream.iter_lines():
                if line.startswith("data: ") and json.loads(line[6:])["status"] == "running":
                    break
    # A graceful stop already marked both; a crash leaves a row as it was, so put one back.
    engine = create_engine(url)
    with engine.begin() as conn:
        conn.execute(text("UPDATE plans SET status = 'running', error = NULL, "
                          "finished_at = NULL WHERE id = :i"), {"i": queued})
    engine.dispose()
    with live_server(settings) as base, httpx.Client(base_url=base, headers=AUTH,
                                                     timeout=30.0) as c:
        for pid in (running, queued):
            plan = c.get(f"/plans/{pid}").json()
            assert (plan["status"], plan["error"]) == ("failed", STOPPED_WHILE_PLANNING)
            r = c.get(f"/plans/{pid}/plan.json")
            assert r.status_code == 409
        assert c.get("/health").json() == {"status": "ok", "plans_active": 0}
