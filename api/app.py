"""The FastAPI application: lifespan (database, plan workers, telemetry hub), routers, auth and
error shapes."""

from __future__ import annotations

import logging
import secrets
import sys
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import TextIO

from fastapi import Depends, FastAPI, Request, status
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from api.db import fail_interrupted_plans, open_database
from api.deps import require_token
from api.jobs import JobRunner
from api.routes import areas, health, plans, telemetry, vehicles
from api.settings import Settings
from api.telemetry import TelemetryHub
from planner.area import AreaError

log = logging.getLogger(__name__)
MAX_STORED_INT = 2**63 - 1


def create_app(settings: Settings, *, announce: TextIO | None = None,
               hub_factory: Callable[[], TelemetryHub] = TelemetryHub) -> FastAPI:
    """The service for these settings; nothing is opened until the app starts.

    With no token configured one is generated and printed once, on start, to `announce`
    (standard output by default). `hub_factory` builds the telemetry hub on start.
    """
    generated = settings.token is None
    token = settings.token or secrets.token_urlsafe(32)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = open_database(settings.database_url)
        try:
            failed = fail_interrupted_plans(engine)
            if failed:
                log.warning("plans %s were left unfinished by a stopped service; "
                            "marked failed", failed)
            runner = JobRunner(engine, settings.plan_workers)
        except BaseException:
            engine.dispose()
            raise
        hub = hub_factory()
        await hub.start()
        app.state.engine = engine
        app.state.runner = runner
        app.state.hub = hub
        if generated:
            stream = announce or sys.stdout
            print(f"gcs serve: no GCS_TOKEN set; this run's API token is {token}", file=stream,
                  flush=True)
        try:
            yield
        finally:
            await hub.close()
            runner.close()
            engine.dispose()

    app = FastAPI(title="gcs planning service", version="1.0",
                  summary="Full-coverage UAV mission planning, missions and uploads",
                  lifespan=lifespan)
    app.state.settings = settings
    app.state.token = token
    protected = [Depends(require_token)]
    app.include_router(health.router)
    app.include_router(areas.router, dependencies=protected)
    app.include_router(vehicles.router, dependencies=protected)
    app.include_router(plans.router, dependencies=protected)
    app.include_router(telemetry.router, dependencies=protected)
    _add_error_handlers(app)
    return app


def _add_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(AreaError)
    async def area_error(_request: Request, exc: AreaError) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status.HTTP_422_UNPROCESSABLE_CONTENT)

    @app.exception_handler(RequestValidationError)
    async def invalid_request(_request: Request, exc: RequestValidationError) -> JSONResponse:
        # FastAPI's default echoes each rejected input back; a rejected signing key must not be.
        errors = [{"loc": list(e.get("loc", ())), "msg": e.get("msg", ""),
                   "type": e.get("type", "")} for e in exc.errors()]
        return JSONResponse({"detail": errors}, status.HTTP_422_UNPROCESSABLE_CONTENT)

    @app.exception_handler(OverflowError)
    async def number_too_large(_request: Request, _exc: OverflowError) -> JSONResponse:
        # SQLite integers are 64-bit: an id or count beyond that matches nothing storable.
        return JSONResponse({"detail": f"a number in the request is out of range (ids and "
                                       f"counts are at most {MAX_STORED_INT})"},
                            status.HTTP_422_UNPROCESSABLE_CONTENT)

    @app.exception_handler(Exception)
    async def unexpected(request: Request, exc: Exception) -> JSONResponse:
        log.error("unexpected %s on %s %s", exc.__class__.__name__, request.method,
                  request.url.path, exc_info=exc)
        return JSONResponse({"detail": "internal server error"},
                            status.HTTP_500_INTERNAL_SERVER_ERROR)
