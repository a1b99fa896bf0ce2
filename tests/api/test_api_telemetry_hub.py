"""The telemetry hub on its own: a vehicle that appears later is found by the reconnecting
link, a lost link is reopened, and forgetting the last vehicle on a URL closes its link."""

from __future__ import annotations

import asyncio
import socket
import time

import pytest

from api.telemetry import TelemetryHub, VehicleAccess
from sitl_mock.fleet import Fleet

pytestmark = [pytest.mark.socket, pytest.mark.anyio]
WAIT_S = 20.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _until(hub: TelemetryHub, vehicle_id: int, connected: bool) -> dict:
    deadline = time.monotonic() + WAIT_S
    while True:
        state = hub.state(vehicle_id)
        if state["connected"] is connected:
            return state
        assert time.monotonic() < deadline, state
        await asyncio.sleep(0.05)


async def test_links_open_late_reopen_after_loss_and_close_when_forgotten() -> None:
    port = _free_port()
    hub = TelemetryHub()
    await hub.start()
    try:
        hub.ensure(VehicleAccess(7, f"tcp:127.0.0.1:{port}", 1))
        await asyncio.sleep(0.8)  # refused at least once: the link task is backing off
        assert hub.state(7)["connected"] is False
        async with Fleet(1, port):
            state = await _until(hub, 7, True)
            assert (state["mode"], state["armed"]) == ("STABILIZE", False)
            assert state["heartbeat_age_s"] is not None and state["lat_deg"] is not None
        await _until(hub, 7, False)
        async with Fleet(1, port):
            await _until(hub, 7, True)
            hub.forget(7)
            assert hub.state(7)["connected"] is False and hub.states() == []
    finally:
        await hub.close()
