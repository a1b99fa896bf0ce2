"""What the routes do, apart from HTTP: build, check and store records, and read plans back."""

from __future__ import annotations

import datetime as dt
import json
import math
import threading
from typing import Any

import numpy as np
from fastapi import HTTPException, status
from sqlalchemy import func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from api.db import AreaRecord, PlanRecord, PlanVehicle, VehicleRecord, ZoneRecord
from api.geometry import local_to_lat_lon, origin_of, zone_to_local
from api.schemas import (
    AreaCreate,
    AreaPublic,
    AreaSummary,
    GeoJsonFeature,
    GeoJsonPolygon,
    MissionItemPublic,
    PlanCreate,
    PlanPublic,
    VehicleCreate,
    VehicleMissionPublic,
    VehiclePublic,
    VehicleState,
    ZoneLocal,
    ZonePublic,
)
from api.telemetry import VehicleAccess
from planner.area import Constraints
from planner.area_doc import area_from_doc
from planner.plan import Plan


def not_found(kind: str, ident: object) -> HTTPException:
    """A 404 naming what was looked for."""
    return HTTPException(status.HTTP_404_NOT_FOUND, detail=f"{kind} {ident} not found")


def conflict(message: str) -> HTTPException:
    """A 409 with a message."""
    return HTTPException(status.HTTP_409_CONFLICT, detail=message)


def _utc(value: dt.datetime | None) -> dt.datetime | None:
    # SQLite hands back naive datetimes; they were written as UTC.
    if value is not None and value.tzinfo is None:
        return value.replace(tzinfo=dt.UTC)
    return value


# --- areas ---

def get_area(session: Session, area_id: int) -> AreaRecord:
    """The stored area, or 404."""
    area = session.get(AreaRecord, area_id)
    if area is None:
        raise not_found("area", area_id)
    return area


def planner_document(area: AreaRecord, extra_zones: list[dict[str, Any]] = ()) -> dict[str, Any]:
    """The planner's area document: the stored document plus the zones rows."""
    zones = [{"name": z.name, "polygon_m": z.polygon_m} for z in area.zones]
    return {**area.document, "zones": zones + list(extra_zones)}


def _free_zone_name(taken: set[str]) -> str:
    k = 1
    while f"zone-{k}" in taken:
        k += 1
    return f"zone-{k}"


def create_area(session: Session, body: AreaCreate) -> AreaRecord:
    """Check an area with the planner's own rules and store it; AreaError names a bad field."""
    document = body.model_dump(mode="json", exclude_none=True, exclude={"zones", "name"})
    origin = origin_of(document)
    zones: list[dict[str, Any]] = []
    for k, zone in enumerate(body.zones):
        name, polygon_m = zone_to_local(zone, origin, k)
        zones.append({"name": name or _free_zone_name({z["name"] for z in zones}),
                      "polygon_m": [list(p) for p in polygon_m]})
    area_from_doc({**document, "zones": zones})
    record = AreaRecord(name=body.name or "", document=document,
                        zones=[ZoneRecord(name=z["name"], polygon_m=z["polygon_m"])
                               for z in zones])
    session.add(record)
    session.flush()
    if not record.name:
        record.name = f"area-{record.id}"
    session.commit()
    return record


def add_zone(session: Session, area: AreaRecord,
             zone: ZoneLocal | GeoJsonPolygon | GeoJsonFeature) -> ZoneRecord:
    """Check the area with one more zone and store the zone."""
    name, polygon_m = zone_to_local(zone, origin_of(area.document), len(area.zones))
    name = name or _free_zone_name({z.name for z in area.zones})
    candidate = {"name": name, "polygon_m": [list(p) for p in polygon_m]}
    area_from_doc(planner_document(area, [candidate]))
    record = ZoneRecord(area_id=area.id, name=name, polygon_m=candidate["polygon_m"])
    session.add(record)
    session.commit()
    return record


def delete_zone(session: Session, area: AreaRecord, zone_id: int) -> None:
    """Remove one zone of an area, or 404."""
    zone = session.get(ZoneRecord, zone_id)
    if zone is None or zone.area_id != area.id:
        raise not_found(f"zone of area {area.id}", zone_id)
    session.delete(zone)
    session.commit()


def delete_area(session: Session, area: AreaRecord) -> None:
    """Remove an area and its zones; refused while plans of it are stored."""
    plans = session.scalars(select(PlanRecord.id).where(PlanRecord.area_id == area.id)).all()
    if plans:
        raise conflict(f"area {area.id} has plans {', '.join(map(str, plans))}; "
                       "delete them first")
    session.delete(area)
    session.commit()


def zone_public(zone: ZoneRecord, area: AreaRecord) -> ZonePublic:
    """The API shape of a zone."""
    return ZonePublic(id=zone.id, name=zone.name,
                      polygon_m=[(float(p[0]), float(p[1])) for p in zone.polygon_m],
                      polygon_deg=local_to_lat_lon(zone.polygon_m, origin_of(area.document)))


def area_public(area: AreaRecord) -> AreaPublic:
    """The API shape of an area, with planner defaults filled in."""
    d = area.document
    width_m, height_m = d["cols"] * d["cell_size_m"], d["rows"] * d["cell_size_m"]
    constraints = {**vars(Constraints()), **d.get("constraints", {})}
    base = d.get("base_station_m", [width_m / 2.0, 0.0])
    o = origin_of(d)
    return AreaPublic(
        id=area.id, name=area.name, rows=d["rows"], cols=d["cols"],
        cell_size_m=d["cell_size_m"], width_m=width_m, height_m=height_m,
        origin={"lat": o.lat_deg, "lon": o.lon_deg, "alt_amsl_m": o.alt_amsl_m},
        base_station_m=(float(base[0]), float(base[1])), constraints=constraints,
        terrain=d.get("terrain", {"shekel": {"peak_m": 0.0}}), vehicles=d.get("vehicles"),
        zones=[zone_public(z, area) for z in area.zones], created_at=_utc(area.created_at))


def list_areas(session: Session) -> list[AreaSummary]:
    """Every stored area, oldest first."""
    counts = dict(session.execute(
        select(ZoneRecord.area_id, func.count(ZoneRecord.id)).group_by(ZoneRecord.area_id)).all())
    return [AreaSummary(id=a.id, name=a.name, rows=a.document["rows"], cols=a.document["cols"],
                        cell_size_m=a.document["cell_size_m"], zone_count=counts.get(a.id, 0),
                        created_at=_utc(a.created_at))
            for a in session.scalars(select(AreaRecord).order_by(AreaRecord.id))]


# --- vehicles ---

def get_vehicle(session: Session, vehicle_id: int) -> VehicleRecord:
    """The registered vehicle, or 404."""
    vehicle = session.get(VehicleRecord, vehicle_id)
    if vehicle is None:
        raise not_found("vehicle", vehicle_id)
    return vehicle


def create_vehicle(session: Session, body: VehicleCreate) -> VehicleRecord:
    """Register a vehicle; names are unique."""
    record = VehicleRecord(name=body.name, url=body.url, sysid=body.sysid,
                           signing_key_hex=body.signing_key)
    session.add(record)
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        raise conflict(f"a vehicle named {body.name!r} is already registered") from None
    return record


def delete_vehicle(session: Session, vehicle: VehicleRecord) -> None:
    """Unregister a vehicle; refused while a stored plan assigns it."""
    plans = session.scalars(select(PlanVehicle.plan_id)
                            .where(PlanVehicle.vehicle_id == vehicle.id).distinct()).all()
    if plans:
        raise conflict(f"vehicle {vehicle.id} is assigned in plans "
                       f"{', '.join(map(str, sorted(plans)))}; delete them first")
    session.delete(vehicle)
    session.commit()


def vehicle_public(vehicle: VehicleRecord, state: dict[str, Any]) -> VehiclePublic:
    """The API shape of a vehicle with its live state: whether it signs, never its key."""
    return VehiclePublic(id=vehicle.id, name=vehicle.name, url=vehicle.url, sysid=vehicle.sysid,
                         signing=vehicle.signing_key_hex is not None,
                         created_at=_utc(vehicle.created_at), state=VehicleState(**state))


def vehicle_access(vehicle: VehicleRecord) -> VehicleAccess:
    """How the hub reaches a registered vehicle (its key stays on the server)."""
    key = None if vehicle.signing_key_hex is None else bytes.fromhex(vehicle.signing_key_hex)
    return VehicleAccess(vehicle.id, vehicle.url, vehicle.sysid, key)


# --- plans ---

def get_plan(session: Session, plan_id: int) -> PlanRecord:
    """The stored plan job, or 404."""
    plan = session.get(PlanRecord, plan_id)
    if plan is None:
        raise not_found("plan", plan_id)
    return plan


def create_plan(session: Session, body: PlanCreate) -> PlanRecord:
    """Check a planning request and store it as a queued job."""
    from planner.pso_planner import PlannerSettings

    area = get_area(session, body.area_id)
    if body.vehicle_ids is not None:
        missing = [v for v in body.vehicle_ids if session.get(VehicleRecord, v) is None]
        if missing:
            raise HTTPException(status.HTTP_404_NOT_FOUND,
                                detail=f"vehicle_ids: vehicles {missing} not found")
        count = len(body.vehicle_ids)
    else:
        count = body.vehicle_count or area.document.get("vehicles") or 4
    if body.planner == "pso":
        # Refuse bad settings now rather than as a failed job later.
        PlannerSettings.build(body.particles, body.iterations, body.variant, body.waypoints,
                              False, **body.weights)
    params = body.model_dump(exclude={"area_id", "vehicle_ids", "vehicle_count"})
    params["vehicle_count"] = count
    document = planner_document(area)
    record = PlanRecord(area_id=area.id, params=params, area_document=document,
                        vehicles=[PlanVehicle(position=k, vehicle_id=v)
                                  for k, v in enumerate(body.vehicle_ids or [])])
    session.add(record)
    session.commit()
    return record


# Metrics of done plans by id: a plan.json never changes once written, and parsing all of
# it (terrain grid included) on every status read would dominate GET /plans/{id}.
_METRICS_CACHE_SIZE = 1024
_metrics_cache: dict[tuple[int, int], dict[str, Any] | None] = {}
_metrics_lock = threading.Lock()


def _metrics_of(plan: PlanRecord) -> dict[str, Any] | None:
    assert plan.plan_json is not None
    key = (plan.id, hash(plan.plan_json))
    with _metrics_lock:
        if key in _metrics_cache:
            return _metrics_cache[key]
    metrics = json.loads(plan.plan_json).get("metrics")
    with _metrics_lock:
        if len(_metrics_cache) >= _METRICS_CACHE_SIZE:
            _metrics_cache.clear()
        _metrics_cache[key] = metrics
    return metrics


def plan_public(plan: PlanRecord) -> PlanPublic:
    """The API shape of a plan job."""
    metrics = None if plan.plan_json is None else _metrics_of(plan)
    verified = None if plan.verification is None else bool(plan.verification.get("ok"))
    return PlanPublic(
        id=plan.id, area_id=plan.area_id, status=plan.status, progress=plan.progress,
        progress_label=plan.progress_label, error=plan.error, planner=plan.params["planner"],
        vehicle_count=plan.params["vehicle_count"],
        vehicle_ids=[v.vehicle_id for v in plan.vehicles], params=plan.params, metrics=metrics,
        verified=verified, created_at=_utc(plan.created_at), started_at=_utc(plan.started_at),
        finished_at=_utc(plan.finished_at))


def done_plan(session: Session, plan_id: int) -> PlanRecord:
    """The plan job if it is done; 404 if unknown, 409 while queued, running or failed."""
    plan = get_plan(session, plan_id)
    if plan.status == "failed":
        raise conflict(f"plan {plan_id} failed ({plan.error}); it has no results")
    if plan.status != "done" or plan.plan_json is None:
        raise conflict(f"plan {plan_id} is {plan.status} ({100 * plan.progress:.0f} %); "
                       "its results are ready when status is done")
    return plan


def plan_document(plan: PlanRecord) -> dict[str, Any]:
    """The stored plan.json of a done plan."""
    assert plan.plan_json is not None
    return json.loads(plan.plan_json)


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _items(items: tuple[Any, ...]) -> list[MissionItemPublic]:
    return [MissionItemPublic(
        seq=it.seq, command=int(it.command), frame=int(it.frame),
        param1=_finite_or_none(it.param1), param2=_finite_or_none(it.param2),
        param3=_finite_or_none(it.param3), param4=_finite_or_none(it.param4),
        x_lat_deg=it.x_lat_deg, y_lon_deg=it.y_lon_deg, z_m=it.z_m,
        autocontinue=it.autocontinue, mission_type=int(it.mission_type)) for it in items]


def vehicle_missions(plan: PlanRecord) -> list[Any]:
    """Mission, fence and rally lists of every plan vehicle (mavlink_bridge VehicleMission)."""
    from mavlink_bridge.convert import mission_for_vehicle

    model = Plan.from_json(plan_document(plan))
    return [mission_for_vehicle(model, k) for k in range(len(model.vehicles))]


def missions_public(plan: PlanRecord) -> list[VehicleMissionPublic]:
    """Every plan vehicle's mission items as the API shows them."""
    return [VehicleMissionPublic(vehicle_id=m.vehicle_id, mission=_items(m.mission),
                                 fence=_items(m.fence), rally=_items(m.rally))
            for m in vehicle_missions(plan)]


def one_mission(plan: PlanRecord, vehicle: str) -> tuple[Plan, Any]:
    """The plan model and one vehicle's mission, the vehicle named by its plan id (uav1)."""
    from mavlink_bridge.convert import mission_for_vehicle

    model = Plan.from_json(plan_document(plan))
    ids = [v.id for v in model.vehicles]
    if vehicle not in ids:
        raise HTTPException(status.HTTP_404_NOT_FOUND,
                            detail=f"plan {plan.id} has no vehicle {vehicle!r}; "
                                   f"its vehicles are {', '.join(ids)}")
    return model, mission_for_vehicle(model, ids.index(vehicle))


def qgc_plan(plan: PlanRecord, vehicle: str) -> dict[str, Any]:
    """The QGroundControl .plan document of one plan vehicle."""
    from mavlink_bridge.files import export_qgc_plan

    model, mission = one_mission(plan, vehicle)
    home = mission.mission[0]
    return export_qgc_plan(mission, (home.x_lat_deg, home.y_lon_deg, home.z_m),
                           model.constraints.speed_mps)


def waypoints_text(plan: PlanRecord, vehicle: str) -> str:
    """The Mission Planner .waypoints text of one plan vehicle."""
    from mavlink_bridge.files import export_waypoints

    _, mission = one_mission(plan, vehicle)
    return export_waypoints(mission.mission)


def _ring_lon_lat(points_m: list[Any], origin: Any) -> list[list[float]]:
    ring = [[lon, lat] for lat, lon in local_to_lat_lon(points_m, origin)]
    return ring + ring[:1]


def paths_geojson(plan: PlanRecord) -> dict[str, Any]:
    """The plan as GeoJSON: a LineString per vehicle, the area and zones as Polygons."""
    doc = plan_document(plan)
    origin = origin_of(doc)
    a = doc["area"]
    width_m, height_m = a["cols"] * a["cell_size_m"], a["rows"] * a["cell_size_m"]
    features: list[dict[str, Any]] = [{
        "type": "Feature", "properties": {"kind": "area", "name": "operational area"},
        "geometry": {"type": "Polygon", "coordinates": [_ring_lon_lat(
            [[0, 0], [width_m, 0], [width_m, height_m], [0, height_m]], origin)]}}]
    for z in doc.get("restricted", []):
        features.append({"type": "Feature", "properties": {"kind": "zone", "name": z["name"]},
                         "geometry": {"type": "Polygon",
                                      "coordinates": [_ring_lon_lat(z["polygon_m"], origin)]}})
    lengths = doc.get("metrics", {}).get("length_m", {})
    for v in doc["vehicles"]:
        coords = [[lon, lat] for lat, lon in local_to_lat_lon(v["path_m"], origin)]
        features.append({"type": "Feature",
                         "properties": {"kind": "path", "vehicle_id": v["id"],
                                        "start_time_s": v["start_time_s"],
                                        "length_m": lengths.get(v["id"]),
                                        "alt_amsl_m": [origin.alt_amsl_m + p[2]
                                                       for p in v["path_m"]]},
                         "geometry": {"type": "LineString", "coordinates": coords}})
    return {"type": "FeatureCollection", "features": features}


def list_vehicles(session: Session) -> list[VehicleRecord]:
    """Every registered vehicle, oldest first."""
    return list(session.scalars(select(VehicleRecord).order_by(VehicleRecord.id)))


def list_plans(session: Session) -> list[PlanRecord]:
    """Every stored plan job, oldest first."""
    return list(session.scalars(select(PlanRecord).order_by(PlanRecord.id)))


def delete_plan(session: Session, plan: PlanRecord) -> None:
    """Delete a plan job and its results."""
    session.delete(plan)
    session.commit()


# --- putting plans on vehicles ---

def upload_assignments(session: Session, plan_id: int, vehicle_ids: list[int] | None
                       ) -> tuple[Plan, list[tuple[VehicleAccess, str]]]:
    """The done plan and which registered vehicle gets which plan vehicle (uav1 first).

    Without `vehicle_ids` the plan's own vehicles, in order; 409 when it has none, 422 when
    the count differs from the plan's vehicles, 404 for an unknown vehicle.
    """
    plan = done_plan(session, plan_id)
    model = Plan.from_json(plan_document(plan))
    names = [v.id for v in model.vehicles]
    if vehicle_ids is None:
        vehicle_ids = [v.vehicle_id for v in plan.vehicles]
        if not vehicle_ids:
            raise conflict(f"plan {plan_id} has no registered vehicles; send "
                           f'{{"vehicle_ids": [...]}} with {len(names)} vehicle ids')
    if len(vehicle_ids) != len(names):
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT,
                            detail=f"vehicle_ids: plan {plan_id} has {len(names)} vehicles "
                                   f"({', '.join(names)}), {len(vehicle_ids)} ids were given")
    records = {v: session.get(VehicleRecord, v) for v in vehicle_ids}
    missing = [v for v, r in records.items() if r is None]
    if missing:
        raise HTTPException(status.HTTP_404_NOT_FOUND,
                            detail=f"vehicle_ids: vehicles {missing} not found")
    return model, [(vehicle_access(records[v]), name)  # type: ignore[arg-type]
                   for v, name in zip(vehicle_ids, names, strict=True)]


def start_assignments(session: Session, plan_id: int, uploaded: list[tuple[int, str]]
                      ) -> list[tuple[VehicleAccess, str]]:
    """The vehicles a plan was uploaded to, for starting; 409 when it was uploaded to none."""
    get_plan(session, plan_id)
    found = [(session.get(VehicleRecord, vid), name) for vid, name in uploaded]
    found = [(v, name) for v, name in found if v is not None]
    if not found:
        raise conflict(f"plan {plan_id} has not been uploaded to any vehicle; "
                       f"POST /plans/{plan_id}/upload first")
    return [(vehicle_access(v), name) for v, name in found]


def progress_inputs(session: Session, plan_id: int) -> tuple[dict[str, Any], np.ndarray]:
    """A done plan's document and its required cells (outside every restricted zone)."""
    from planner.verify import required_cells

    plan = done_plan(session, plan_id)
    doc = plan_document(plan)
    return doc, required_cells(doc)
