"""Shared helpers of the API tests: a service on a database, a small area, waiting for plans."""

from __future__ import annotations

import asyncio
import contextlib
import socket
import threading
import time
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

import httpx
import uvicorn
from fastapi import FastAPI

from api.app import create_app
from api.settings import Settings
from api.telemetry import TelemetryHub
from mavlink_bridge.link import LinkError
from mavlink_bridge.upload import VehicleStartReport, VehicleUploadReport

TOKEN = "test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
# Limits on every wait, so a broken service fails the test instead of hanging it.
PLAN_TIMEOUT_S = 240.0
SERVER_START_TIMEOUT_S = 20.0
SMALL_PSO = {"planner": "pso", "particles": 16, "iterations": 20, "waypoints": 6}


OFFLINE = "offline: this test opens no vehicle links"


async def _no_link(url: str, _key: bytes | None) -> Any:
    raise LinkError(f"{url}: {OFFLINE}")


async def _no_upload(_plan: Any, targets: Any, **_kw: Any) -> list[VehicleUploadReport]:
    return [VehicleUploadReport(t.vehicle_id, t.url, t.sysid, False, 0, 0, 0, 0, 0.0, OFFLINE)
            for t in targets]


async def _no_start(targets: Any, **_kw: Any) -> list[VehicleStartReport]:
    return [VehicleStartReport(t.vehicle_id, t.url, t.sysid, False, 0.0, OFFLINE)
            for t in targets]


def offline_hub() -> TelemetryHub:
    """A telemetry hub that opens no sockets: links, uploads and starts all fail at once."""
    return TelemetryHub(opener=_no_link, uploader=_no_upload, starter=_no_start)


def small_area(**changes: Any) -> dict[str, Any]:
    """A 6 x 6 area of 50 m cells with one square zone, anchored near Zurich."""
    doc: dict[str, Any] = {
        "name": "field",
        "rows": 6, "cols": 6, "cell_size_m": 50.0,
        "origin": {"lat": 47.397742, "lon": 8.545594, "alt_amsl_m": 488.0},
        "base_station_m": [150.0, 0.0],
        "constraints": {"alt_max_m": 75.0, "sensor_radius_m": 40.0},
        "terrain": {"shekel": {"peak_m": 10.0, "resolution_m": 10.0}},
        "zones": [{"name": "tower", "polygon_m": [[200, 200], [250, 200], [250, 250],
                                                   [200, 250]]}],
    }
    doc.update(changes)
    return doc


@contextlib.asynccontextmanager
async def service(database_url: str, *, token: str | None = TOKEN, workers: int = 2,
                  raise_app_exceptions: bool = True,
                  announce: Any = None, hub_factory: Any = offline_hub
                  ) -> AsyncIterator[tuple[Any, httpx.AsyncClient]]:
    """The app started on a database, with an in-process client that sends the token."""
    app = create_app(Settings(database_url=database_url, token=token, plan_workers=workers),
                     announce=announce, hub_factory=hub_factory)
    async with app.router.lifespan_context(app):
        # Unexpected errors are raised into the test rather than turned into a 500 reply,
        # so a test passing shows none happened.
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=raise_app_exceptions)
        headers = {"Authorization": f"Bearer {app.state.token}"}
        async with httpx.AsyncClient(transport=transport, base_url="http://gcs.test",
                                     headers=headers, timeout=30.0) as client:
            yield app, client


async def wait_plan(client: httpx.AsyncClient, plan_id: int,
                    timeout_s: float = PLAN_TIMEOUT_S) -> dict[str, Any]:
    """Poll a plan until it is done or failed; fails the test after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while True:
        r = await client.get(f"/plans/{plan_id}")
        assert r.status_code == 200, r.text
        body = r.json()
        if body["status"] in ("done", "failed"):
            return body
        if time.monotonic() > deadline:
            raise AssertionError(f"plan {plan_id} still {body['status']} after {timeout_s} s")
        await asyncio.sleep(0.05)


def wait_plan_sync(client: httpx.Client, plan_id: int,
                   timeout_s: float = PLAN_TIMEOUT_S) -> dict[str, Any]:
    """wait_plan for a blocking client."""
    deadline = time.monotonic() + timeout_s
    while True:
        r = client.get(f"/plans/{plan_id}")
        assert r.status_code == 200, r.text
        body = r.json()
        if body["status"] in ("done", "failed"):
            return body
        if time.monotonic() > deadline:
            raise AssertionError(f"plan {plan_id} still {body['status']} after {timeout_s} s")
        time.sleep(0.05)


@contextlib.contextmanager
def live_server(settings: Settings, hub_factory: Any = offline_hub,
                configure: Callable[[FastAPI], None] | None = None) -> Iterator[str]:
    """A uvicorn server on a free loopback port in a thread, stopped on exit even on failure.

    `configure` may add routes (stand-ins for a test) to the app before it starts.
    """
    # IPPROTO_TCP named explicitly: asyncio sets TCP_NODELAY on accepted connections only
    # when the listener says so, and without it each keep-alive reply waits ~40 ms for the
    # client's delayed ACK.
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    app = create_app(settings, hub_factory=hub_factory)
    if configure is not None:
        configure(app)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on",
                                           timeout_graceful_shutdown=2))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + SERVER_START_TIMEOUT_S
        while not server.started:
            if not thread.is_alive():
                raise AssertionError("the server stopped while starting")
            if time.monotonic() > deadline:
                raise AssertionError("the server did not start in time")
            time.sleep(0.02)
        yield f"http://127.0.0.1:{port}"
    finally:
        server.should_exit = True
        thread.join(timeout=30)
        sock.close()
        assert not thread.is_alive(), "the server did not stop"
