"""Live vehicle state as Server-Sent Events."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from api import services
from api.deps import QUERY_TOKEN_DESCRIPTION, HubDep, SessionDep, accepts_query_token

router = APIRouter(prefix="/telemetry", tags=["telemetry"])

# One look at the hub per period caps each vehicle at 5 events a second; an unchanged
# vehicle is still sent once a second so its heartbeat age moves on screen.
STATE_PERIOD_S = 0.2
UNCHANGED_RESEND_S = 1.0
KEEPALIVE_S = 15.0


@router.get("/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "`state` events whose data is a TelemetryEvent"}})
@accepts_query_token
async def telemetry_events(
        request: Request, session: SessionDep, hub: HubDep,
        token: Annotated[str | None, Query(description=QUERY_TOKEN_DESCRIPTION)] = None
) -> StreamingResponse:
    """Server-Sent Events: `state` per vehicle (at most ~5 Hz), a comment every 15 s.

    The token may come as `?token=`, since a browser's EventSource cannot send headers.
    """
    vehicles = await run_in_threadpool(services.list_vehicles, session)
    for v in vehicles:
        hub.ensure(services.vehicle_access(v))

    async def stream() -> AsyncIterator[str]:
        last: dict[int, tuple[dict[str, Any], float]] = {}
        quiet_since_s = time.monotonic()
        while not await request.is_disconnected():
            now_s = time.monotonic()
            for state in hub.states():
                vid = state["vehicle_id"]
                same = {k: v for k, v in state.items() if k != "heartbeat_age_s"}
                seen = last.get(vid)
                if seen is None or seen[0] != same or now_s - seen[1] >= UNCHANGED_RESEND_S:
                    last[vid] = (same, now_s)
                    yield f"event: state\ndata: {json.dumps(state)}\n\n"
            if now_s - quiet_since_s >= KEEPALIVE_S:
                yield ": keep-alive\n\n"
                quiet_since_s = now_s
            await asyncio.sleep(STATE_PERIOD_S)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache"})
