"""Liveness and the web page: the two routes that need no token."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

from api.deps import RunnerDep
from api.page import PAGE_HTML
from api.schemas import Health

router = APIRouter(tags=["service"])


@router.get("/health", response_model=Health)
async def health(runner: RunnerDep) -> Health:
    """The service answers; how many plans it is working on."""
    return Health(status="ok", plans_active=runner.active())


@router.get("/", response_class=HTMLResponse, include_in_schema=False)
async def page() -> HTMLResponse:
    """The web page: areas, vehicles and plans, using the API with the token typed in."""
    return HTMLResponse(PAGE_HTML)
