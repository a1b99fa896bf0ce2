"""Operational areas and their restricted zones."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Response, status

from api import services
from api.deps import SessionDep
from api.schemas import AreaCreate, AreaPublic, AreaSummary, ZoneCreate, ZonePublic

router = APIRouter(prefix="/areas", tags=["areas"])


@router.post("", response_model=AreaPublic, status_code=status.HTTP_201_CREATED)
def create_area(body: AreaCreate, session: SessionDep) -> AreaPublic:
    """Store an area after checking it as the planner will; zones in metres, lat/lon or GeoJSON."""
    return services.area_public(services.create_area(session, body))


@router.get("", response_model=list[AreaSummary])
def list_areas(session: SessionDep) -> list[AreaSummary]:
    """Every stored area."""
    return services.list_areas(session)


@router.get("/{area_id}", response_model=AreaPublic)
def get_area(area_id: int, session: SessionDep) -> AreaPublic:
    """One area with its zones."""
    return services.area_public(services.get_area(session, area_id))


@router.delete("/{area_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_area(area_id: int, session: SessionDep) -> Response:
    """Delete an area and its zones (refused while plans of it are stored)."""
    services.delete_area(session, services.get_area(session, area_id))
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post("/{area_id}/zones", response_model=ZonePublic, status_code=status.HTTP_201_CREATED)
def add_zone(area_id: int, zone: Annotated[ZoneCreate, Body()], session: SessionDep) -> ZonePublic:
    """Add a restricted zone after checking the area with it."""
    area = services.get_area(session, area_id)
    return services.zone_public(services.add_zone(session, area, zone), area)


@router.delete("/{area_id}/zones/{zone_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_zone(area_id: int, zone_id: int, session: SessionDep) -> Response:
    """Remove a restricted zone."""
    services.delete_zone(session, services.get_area(session, area_id), zone_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
