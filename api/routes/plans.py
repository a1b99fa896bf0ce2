"""Planning jobs and everything a done plan yields: plan.json, verification, missions, figures."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException, Query, Request, Response, status
from fastapi.responses import JSONResponse, PlainTextResponse, StreamingResponse
from sqlalchemy import Engine
from sqlalchemy.orm import Session
from starlette.concurrency import run_in_threadpool

from api import services
from api.db import PlanRecord
from api.deps import (
    QUERY_TOKEN_DESCRIPTION,
    HubDep,
    RunnerDep,
    SessionDep,
    accepts_query_token,
)
from api.schemas import (
    PlanAccepted,
    PlanCreate,
    PlanProgress,
    PlanPublic,
    StartResult,
    UploadRequest,
    UploadResult,
    VehicleMissionPublic,
    VehicleStartPublic,
    VehicleUploadPublic,
)

router = APIRouter(prefix="/plans", tags=["plans"])

# How often the event stream looks at the plan row, and how often it sends a keep-alive.
EVENT_POLL_S = 0.2
KEEPALIVE_S = 15.0
PNG = {200: {"content": {"image/png": {}}, "description": "a PNG figure"}}


@router.post("", response_model=PlanAccepted, status_code=status.HTTP_202_ACCEPTED)
def create_plan(body: PlanCreate, session: SessionDep, runner: RunnerDep,
                response: Response) -> PlanAccepted:
    """Queue a planning job; answers at once with its id, planning runs in a worker process."""
    plan = services.create_plan(session, body)
    runner.submit(plan.id, plan.area_document, plan.params)
    response.headers["Location"] = f"/plans/{plan.id}"
    return PlanAccepted(id=plan.id, status=plan.status, url=f"/plans/{plan.id}",
                        events_url=f"/plans/{plan.id}/events")


@router.get("", response_model=list[PlanPublic])
def list_plans(session: SessionDep) -> list[PlanPublic]:
    """Every stored plan job."""
    return [services.plan_public(p) for p in services.list_plans(session)]


@router.get("/{plan_id}", response_model=PlanPublic)
def get_plan(plan_id: int, session: SessionDep) -> PlanPublic:
    """A plan job's status, progress 0..1, error and, when done, metrics."""
    return services.plan_public(services.get_plan(session, plan_id))


@router.delete("/{plan_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_plan(plan_id: int, session: SessionDep, runner: RunnerDep) -> Response:
    """Delete a plan job (a running one is abandoned) and its results."""
    plan = services.get_plan(session, plan_id)
    runner.forget(plan_id)
    services.delete_plan(session, plan)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


def _snapshot(engine: Engine, plan_id: int) -> dict[str, Any] | None:
    with Session(engine) as session:
        plan = session.get(PlanRecord, plan_id)
        if plan is None:
            return None
        return {"id": plan.id, "status": plan.status, "progress": plan.progress,
                "label": plan.progress_label, "error": plan.error}


def _event(kind: str, data: dict[str, Any]) -> str:
    return f"event: {kind}\ndata: {json.dumps(data)}\n\n"


@router.get("/{plan_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
def plan_events(plan_id: int, session: SessionDep, request: Request) -> StreamingResponse:
    """Server-Sent Events: a `progress` event per change, then `done` or `failed`, then the end."""
    services.get_plan(session, plan_id)
    engine: Engine = request.app.state.engine

    async def stream() -> AsyncIterator[str]:
        last: dict[str, Any] | None = None
        quiet_s = 0.0
        while True:
            state = await run_in_threadpool(_snapshot, engine, plan_id)
            if state is None:
                yield _event("deleted", {"id": plan_id})
                return
            if state["status"] in ("done", "failed"):
                yield _event(state["status"], state)
                return
            if state != last:
                yield _event("progress", state)
                last, quiet_s = state, 0.0
            elif quiet_s >= KEEPALIVE_S:
                yield ": keep-alive\n\n"
                quiet_s = 0.0
            if await request.is_disconnected():
                return
            await asyncio.sleep(EVENT_POLL_S)
            quiet_s += EVENT_POLL_S

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})


@router.get("/{plan_id}/plan.json", responses={200: {"content": {"application/json": {}}}})
@accepts_query_token
def plan_json(plan_id: int, session: SessionDep,
              token: Annotated[str | None, Query(description=QUERY_TOKEN_DESCRIPTION)] = None
              ) -> Response:
    """The plan document (schema gcs.plan/1); the token may also come as `?token=`."""
    plan = services.done_plan(session, plan_id)
    return Response(plan.plan_json, media_type="application/json")


@router.get("/{plan_id}/verification")
def verification(plan_id: int, session: SessionDep) -> JSONResponse:
    """The independent verifier's report on the plan."""
    return JSONResponse(services.done_plan(session, plan_id).verification)


@router.get("/{plan_id}/missions", response_model=list[VehicleMissionPublic])
def missions(plan_id: int, session: SessionDep) -> list[VehicleMissionPublic]:
    """Each plan vehicle's MAVLink mission, geofence and rally items."""
    return services.missions_public(services.done_plan(session, plan_id))


@router.get("/{plan_id}/missions/{vehicle}.plan")
def qgc_plan(plan_id: int, vehicle: str, session: SessionDep) -> JSONResponse:
    """One vehicle's QGroundControl .plan file."""
    doc = services.qgc_plan(services.done_plan(session, plan_id), vehicle)
    return JSONResponse(doc, headers={
        "Content-Disposition": f'attachment; filename="{vehicle}.plan"'})


@router.get("/{plan_id}/missions/{vehicle}.waypoints", response_class=PlainTextResponse)
def waypoints(plan_id: int, vehicle: str, session: SessionDep) -> PlainTextResponse:
    """One vehicle's Mission Planner .waypoints file (QGC WPL 110)."""
    text = services.waypoints_text(services.done_plan(session, plan_id), vehicle)
    return PlainTextResponse(text, headers={
        "Content-Disposition": f'attachment; filename="{vehicle}.waypoints"'})


@router.get("/{plan_id}/paths.geojson", responses={200: {"content": {"application/geo+json": {}}}})
def paths_geojson(plan_id: int, session: SessionDep) -> JSONResponse:
    """Paths (LineString per vehicle, lon/lat), the area and its zones (Polygons) as GeoJSON."""
    doc = services.paths_geojson(services.done_plan(session, plan_id))
    return JSONResponse(doc, media_type="application/geo+json")


@router.get("/{plan_id}/figures/paths_2d.png", response_class=Response, responses=PNG)
def paths_2d(plan_id: int, session: SessionDep) -> Response:
    """Top view of the paths over the cell importance, with zones."""
    from gcs.figures import paths_2d_png

    doc = services.plan_document(services.done_plan(session, plan_id))
    return Response(paths_2d_png(doc), media_type="image/png")


@router.get("/{plan_id}/figures/paths_3d.png", response_class=Response, responses=PNG)
def paths_3d(plan_id: int, session: SessionDep) -> Response:
    """3-D view of the paths over the terrain."""
    from gcs.figures import paths_3d_png

    doc = services.plan_document(services.done_plan(session, plan_id))
    return Response(paths_3d_png(doc), media_type="image/png")


@router.get("/{plan_id}/figures/convergence.png", response_class=Response, responses=PNG)
def convergence(plan_id: int, session: SessionDep) -> Response:
    """PSO fitness and its terms per iteration (PSO plans only)."""
    from gcs.figures import convergence_png

    plan = services.done_plan(session, plan_id)
    if not plan.history:
        raise HTTPException(status.HTTP_404_NOT_FOUND,
                            detail=f"plan {plan_id} was made by the {plan.params['planner']} "
                                   "planner, which records no convergence history")
    return Response(convergence_png(plan.history), media_type="image/png")


@router.post("/{plan_id}/upload", response_model=UploadResult)
async def upload(plan_id: int, session: SessionDep, hub: HubDep,
                 body: Annotated[UploadRequest | None, Body()] = None) -> UploadResult:
    """Upload and verify every plan vehicle's mission, fence and rally on its vehicle.

    Without a body the plan's own vehicles get them in order; a vehicle that fails is
    reported with ok=false and the reason.
    """
    model, assignments = await run_in_threadpool(
        services.upload_assignments, session, plan_id, None if body is None else body.vehicle_ids)
    reports = await hub.upload(plan_id, model, assignments)
    vehicles = [VehicleUploadPublic(
        vehicle_id=access.vehicle_id, plan_vehicle=name, ok=r.ok, mission_items=r.mission_items,
        fence_items=r.fence_items, rally_items=r.rally_items, retries=r.retries,
        elapsed_s=round(r.elapsed_s, 3), error=r.error)
        for (access, name), r in zip(assignments, reports, strict=True)]
    return UploadResult(plan_id=plan_id, ok=all(v.ok for v in vehicles), vehicles=vehicles)


@router.post("/{plan_id}/start", response_model=StartResult)
async def start(plan_id: int, session: SessionDep, hub: HubDep) -> StartResult:
    """Arm and start every vehicle the plan was uploaded to; progress counts from now."""
    assignments = await run_in_threadpool(services.start_assignments, session, plan_id,
                                          hub.uploaded(plan_id))
    reports = await hub.start_missions(assignments)
    vehicles = [VehicleStartPublic(vehicle_id=access.vehicle_id, ok=r.ok, error=r.error)
                for (access, _), r in zip(assignments, reports, strict=True)]
    return StartResult(ok=all(v.ok for v in vehicles), vehicles=vehicles)


@router.get("/{plan_id}/progress", response_model=PlanProgress)
def progress(plan_id: int, session: SessionDep, hub: HubDep) -> PlanProgress:
    """Mission progress of each uploaded vehicle and the fraction of required cells covered."""
    doc, required = services.progress_inputs(session, plan_id)
    return PlanProgress(**hub.progress(plan_id, doc, required))
