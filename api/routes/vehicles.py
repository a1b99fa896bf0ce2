"""Registered vehicles: connection, system id, signing (the key is never returned)."""

from __future__ import annotations

from fastapi import APIRouter, Response, status

from api import services
from api.deps import SessionDep
from api.schemas import VehicleCreate, VehiclePublic

router = APIRouter(prefix="/vehicles", tags=["vehicles"])


@router.post("", response_model=VehiclePublic, status_code=status.HTTP_201_CREATED)
def create_vehicle(body: VehicleCreate, session: SessionDep) -> VehiclePublic:
    """Register a vehicle."""
    return services.vehicle_public(services.create_vehicle(session, body))


@router.get("", response_model=list[VehiclePublic])
def list_vehicles(session: SessionDep) -> list[VehiclePublic]:
    """Every registered vehicle."""
    return [services.vehicle_public(v) for v in services.list_vehicles(session)]


@router.get("/{vehicle_id}", response_model=VehiclePublic)
def get_vehicle(vehicle_id: int, session: SessionDep) -> VehiclePublic:
    """One registered vehicle."""
    return services.vehicle_public(services.get_vehicle(session, vehicle_id))


@router.delete("/{vehicle_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_vehicle(vehicle_id: int, session: SessionDep) -> Response:
    """Unregister a vehicle (refused while a stored plan assigns it)."""
    services.delete_vehicle(session, services.get_vehicle(session, vehicle_id))
    return Response(status_code=status.HTTP_204_NO_CONTENT)
