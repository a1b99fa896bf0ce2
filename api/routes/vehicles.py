"""Registered vehicles: connection, system id, signing (the key is never returned), live state
and starting a vehicle's mission."""

from __future__ import annotations

from fastapi import APIRouter, Response, status
from starlette.concurrency import run_in_threadpool

from api import services
from api.deps import HubDep, SessionDep
from api.schemas import StartResult, VehicleCreate, VehiclePublic, VehicleStartPublic

router = APIRouter(prefix="/vehicles", tags=["vehicles"])


@router.post("", response_model=VehiclePublic, status_code=status.HTTP_201_CREATED)
def create_vehicle(body: VehicleCreate, session: SessionDep, hub: HubDep) -> VehiclePublic:
    """Register a vehicle; the service starts listening to it at once."""
    vehicle = services.create_vehicle(session, body)
    hub.ensure(services.vehicle_access(vehicle))
    return services.vehicle_public(vehicle, hub.state(vehicle.id))


@router.get("", response_model=list[VehiclePublic])
def list_vehicles(session: SessionDep, hub: HubDep) -> list[VehiclePublic]:
    """Every registered vehicle with its live state."""
    vehicles = services.list_vehicles(session)
    for v in vehicles:
        hub.ensure(services.vehicle_access(v))
    return [services.vehicle_public(v, hub.state(v.id)) for v in vehicles]


@router.get("/{vehicle_id}", response_model=VehiclePublic)
def get_vehicle(vehicle_id: int, session: SessionDep, hub: HubDep) -> VehiclePublic:
    """One registered vehicle with its live state."""
    vehicle = services.get_vehicle(session, vehicle_id)
    hub.ensure(services.vehicle_access(vehicle))
    return services.vehicle_public(vehicle, hub.state(vehicle.id))


@router.delete("/{vehicle_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_vehicle(vehicle_id: int, session: SessionDep, hub: HubDep) -> Response:
    """Unregister a vehicle (refused while a stored plan assigns it)."""
    services.delete_vehicle(session, services.get_vehicle(session, vehicle_id))
    hub.forget(vehicle_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/{vehicle_id}/start", response_model=StartResult)
async def start_vehicle(vehicle_id: int, session: SessionDep, hub: HubDep) -> StartResult:
    """Arm the vehicle, switch it to AUTO and start the mission it holds."""
    vehicle = await run_in_threadpool(services.get_vehicle, session, vehicle_id)
    access = services.vehicle_access(vehicle)
    name = hub.plan_vehicle(vehicle_id) or vehicle.name
    [report] = await hub.start_missions([(access, name)])
    return StartResult(ok=report.ok, vehicles=[
        VehicleStartPublic(vehicle_id=vehicle_id, ok=report.ok, error=report.error)])
