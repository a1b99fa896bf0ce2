"""Interop with MAVSDK 4.1: its MissionRaw client and its MissionRawServer vehicle side."""

from __future__ import annotations

import asyncio
import socket
import threading
from collections.abc import Iterator
from typing import Any

import mavsdk
import pytest
from mavsdk.plugins.mission_raw import MissionRaw
from mavsdk.plugins.mission_raw_server import MissionRawServer
from test_upload import LAT0, plan_doc, run, waypoints

from mavlink_bridge.convert import mission_for_vehicle
from mavlink_bridge.link import open_link
from mavlink_bridge.mission import MissionType
from mavlink_bridge.upload import VehicleTarget, compare_items, upload_plan
from mavlink_bridge.vehicle import VehicleClient
from planner.plan import Plan
from sitl_mock.fleet import Fleet


def free_port() -> int:
    """A TCP port nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def ground_station() -> Iterator[Any]:
    """A MAVSDK instance configured as a ground station, destroyed after the test."""
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        yield sdk
    finally:
        sdk.destroy()


@pytest.mark.socket
def test_mavsdk_downloads_what_the_bridge_uploaded(ground_station: Any) -> None:
    plan = Plan.from_json(plan_doc(1, 30))
    vm = mission_for_vehicle(plan, 0)

    async def scenario() -> list[Any]:
        async with Fleet(1, 0) as fleet:
            reports = await upload_plan(plan, [VehicleTarget("uav1", fleet.urls[0], 1)])
            assert reports[0].ok, reports
            url = "tcpout://" + fleet.urls[0].removeprefix("tcp:")
            assert ground_station.add_any_connection(url) == mavsdk.ConnectionResult.SUCCESS

            # MAVSDK blocks; the mock runs on this loop, so MAVSDK gets a thread.
            def download() -> list[Any]:
                system = ground_station.first_autopilot(5.0)
                assert system is not None
                return list(MissionRaw(system).download_mission())

            return await asyncio.to_thread(download)

    got = run(scenario())
    assert len(got) == len(vm.mission) == 34
    for ours, theirs in zip(vm.mission[1:], got[1:], strict=True):
        assert theirs.seq == ours.seq and theirs.command == int(ours.command)
        assert theirs.x == round(ours.x_lat_deg * 1e7)
        assert theirs.y == round(ours.y_lon_deg * 1e7)
        assert abs(theirs.z - ours.z_m) <= 0.01
        # ArduPilot hands frame 6 back as its twin 3.
        assert theirs.frame == {6: 3}.get(int(ours.frame), int(ours.frame))


@pytest.mark.socket
def test_bridge_uploads_to_mavsdk_mission_raw_server() -> None:
    port = free_port()
    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.AUTOPILOT))
    received: list[Any] = []
    done = threading.Event()
    try:
        assert sdk.add_any_connection(f"tcpin://127.0.0.1:{port}") == (
            mavsdk.ConnectionResult.SUCCESS)
        server = MissionRawServer(sdk.server_component())

        def on_mission(result: Any, plan: Any, _user: Any) -> None:
            received.extend(plan.mission_items)
            done.set()

        server.subscribe_incoming_mission(on_mission)
        items = waypoints(200)

        async def scenario() -> None:
            async with await open_link(f"tcp:127.0.0.1:{port}") as link:
                heard = await link.wait_for_vehicle(timeout_s=5.0)
                v = VehicleClient(link, heard.sysid, heard.compid, timeout_s=0.5)
                await v.upload(MissionType.MISSION, items)
                assert await asyncio.to_thread(done.wait, 5.0)
                # And read back through MAVSDK's server side, which keeps what it got.
                back = await v.download(MissionType.MISSION)
                assert compare_items(MissionType.MISSION, items, back) is None
                assert back[5].frame == 6  # no ArduPilot rewriting here

        run(scenario())
    finally:
        sdk.destroy()
    assert len(received) == 200
    for ours, theirs in zip(items, received, strict=True):
        assert (theirs.seq, theirs.command, theirs.frame) == (ours.seq, 16, 6)
        assert theirs.x == round(ours.x_lat_deg * 1e7)
        assert theirs.y == round(ours.y_lon_deg * 1e7)
        assert theirs.z == pytest.approx(ours.z_m, abs=1e-4)
    assert received[0].x == round(LAT0 * 1e7)
