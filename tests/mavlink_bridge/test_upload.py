"""Transfers, commands and fleet uploads against the mock autopilot over loopback sockets."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Coroutine
from dataclasses import replace
from typing import Any, TypeVar

import pytest

from mavlink_bridge.codec import Codec
from mavlink_bridge.convert import mission_for_vehicle
from mavlink_bridge.link import open_link
from mavlink_bridge.messages import (
    CommandLong,
    CommandResult,
    MissionCount,
    MissionCurrent,
    MissionResult,
)
from mavlink_bridge.mission import Command, Frame, MissionItem, MissionType
from mavlink_bridge.transfer import MissionError, MissionTimeout
from mavlink_bridge.upload import (
    VehicleTarget,
    compare_items,
    start_missions,
    upload_plan,
)
from mavlink_bridge.vehicle import (
    CommandError,
    CommandTimeout,
    VehicleClient,
    mode_name,
    px4_custom_mode,
)
from planner.plan import Plan
from sitl_mock.fleet import Fleet
from sitl_mock.link import Faults

T = TypeVar("T")
LAT0, LON0 = -35.363262, 149.165237


def run(coro: Coroutine[Any, Any, T], timeout_s: float = 30.0) -> T:
    """Run a coroutine on a fresh loop with an overall timeout so no test can hang."""
    async def bounded() -> T:
        return await asyncio.wait_for(coro, timeout_s)
    return asyncio.run(bounded())


def plan_doc(vehicles: int = 4, points: int = 10, zones: bool = True) -> dict[str, Any]:
    """A small gcs.plan/1 document over flat ground, `points` waypoints per vehicle."""
    vs = []
    for v in range(vehicles):
        path = [[10.0 + (7.0 * k) % 900.0, 10.0 + 100.0 * v + k % 50, 30.0 + k % 5]
                for k in range(points)]
        vs.append({"id": f"uav{v + 1}", "start_time_s": 0.0, "path_m": path})
    return {
        "schema": "gcs.plan/1",
        "origin": {"lat": LAT0, "lon": LON0, "alt_amsl_m": 584.0},
        "area": {"rows": 20, "cols": 20, "cell_size_m": 50.0},
        "constraints": {"alt_min_m": 0, "alt_max_m": 75, "terrain_clearance_m": 5,
                        "sensor_radius_m": 40, "min_separation_m": 10, "max_turn_deg": 90,
                        "speed_mps": 10},
        "terrain": {"resolution_m": 1000.0, "elevation_m": [[0.0, 0.0], [0.0, 0.0]]},
        "restricted": ([{"name": "z1", "polygon_m": [[100, 100], [200, 100], [200, 200],
                                                     [100, 200]]}] if zones else []),
        "vehicles": vs,
    }


def waypoints(n: int, mission_type: MissionType = MissionType.MISSION) -> list[MissionItem]:
    """n items of a list type, seq 0 a home slot for MISSION."""
    if mission_type == MissionType.FENCE:
        return [MissionItem(k, Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, Frame.GLOBAL,
                            param1=float(n), x_lat_deg=LAT0 + 1e-3 * math.cos(k),
                            y_lon_deg=LON0 + 1e-3 * math.sin(k), mission_type=mission_type)
                for k in range(n)]
    if mission_type == MissionType.RALLY:
        return [MissionItem(k, Command.NAV_RALLY_POINT, Frame.GLOBAL_RELATIVE_ALT_INT,
                            x_lat_deg=LAT0 + 1e-4 * k, y_lon_deg=LON0, z_m=30.0 + k,
                            mission_type=mission_type) for k in range(n)]
    return [MissionItem(k, Command.NAV_WAYPOINT, Frame.GLOBAL_RELATIVE_ALT_INT,
                        x_lat_deg=LAT0 + 1e-5 * k, y_lon_deg=LON0 - 1.234567e-5 * k,
                        z_m=20.0 + 0.01 * (k % 300)) for k in range(n)]


# --- meaning-level comparison (no sockets) ---

def test_compare_accepts_ardupilot_normalisation() -> None:
    up = waypoints(4)
    up[1] = replace(up[1], param2=2.0)  # acceptance radius ArduCopter drops
    down = [replace(it, frame=Frame.GLOBAL_RELATIVE_ALT, param2=0.0) for it in up]
    down[0] = replace(down[0], frame=Frame.GLOBAL, x_lat_deg=0.0, y_lon_deg=0.0)  # home
    down[2] = replace(down[2], x_lat_deg=down[2].x_lat_deg + 0.9e-7, z_m=down[2].z_m + 0.009)
    assert compare_items(MissionType.MISSION, up, down) is None


@pytest.mark.parametrize(("change", "message"), [
    ({"x_lat_deg": LAT0 + 2e-5 + 2e-7}, "MISSION seq 2: x_lat_deg uploaded"),
    ({"z_m": 20.02 + 0.02}, "MISSION seq 2: z_m uploaded 20.02, downloaded 20.04"),
    ({"frame": Frame.GLOBAL}, "MISSION seq 2: frame uploaded 6, downloaded 0"),
    ({"command": Command.NAV_LAND}, "MISSION seq 2: command uploaded 16, downloaded 21"),
    ({"param1": 5.0}, "MISSION seq 2: param1 uploaded 0.0, downloaded 5.0"),
])
def test_compare_names_seq_and_field(change: dict[str, Any], message: str) -> None:
    up = waypoints(4)
    down = list(up)
    down[2] = replace(down[2], **change)
    problem = compare_items(MissionType.MISSION, up, down)
    assert problem is not None and problem.startswith(message), problem


def test_compare_needed_param_may_not_be_dropped_and_counts_must_match() -> None:
    fence = waypoints(3, MissionType.FENCE)
    dropped = [replace(fence[0], param1=0.0), *fence[1:]]
    assert compare_items(MissionType.FENCE, fence, dropped) == (
        "FENCE seq 0: param1 uploaded 3.0, downloaded 0.0")
    assert compare_items(MissionType.RALLY, waypoints(2, MissionType.RALLY), []) == (
        "RALLY: the vehicle holds 0 items, 2 were uploaded")
    # Seq 0 is only ignored for MISSION.
    moved = [replace(fence[0], x_lat_deg=0.0), *fence[1:]]
    assert compare_items(MissionType.FENCE, fence, moved) is not None


def test_mode_names_for_both_autopilots() -> None:
    assert mode_name(3, 3) == "AUTO" and mode_name(3, 6) == "RTL" and mode_name(3, 99) is None
    assert mode_name(12, px4_custom_mode(4, 4)) == "AUTO"
    assert px4_custom_mode(4, 4) == 0x04040000


# --- transfers over sockets ---

@pytest.mark.socket
@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_mission_fence_rally_round_trip(transport: str) -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, transport=transport) as fleet:
            url = fleet.urls[0] if transport == "tcp" else fleet.urls[0].replace("udp:",
                                                                                  "udpout:")
            async with await open_link(url) as link:
                await link.wait_for_vehicle(1, 3.0)
                v = VehicleClient(link, 1, timeout_s=0.3)
                for mtype, n in ((MissionType.MISSION, 12), (MissionType.FENCE, 5),
                                 (MissionType.RALLY, 3)):
                    items = waypoints(n, mtype)
                    seen: list[tuple[int, int]] = []
                    stats = await v.upload(mtype, items,
                                           progress=lambda d, t, s=seen: s.append((d, t)))
                    assert stats.retries == 0
                    assert seen[-1] == (n, n)
                    got = await v.download(mtype)
                    assert len(got) == n
                    assert compare_items(mtype, items, got) is None
                stored = fleet.state(1)
                assert len(stored.mission) == 12 and len(stored.fence) == 5
                assert stored.rally[2].z == 32.0
                # ArduPilot's download rewrites frame 6 as its twin 3.
                assert stored.mission[5].frame == 3
                await v.clear(MissionType.FENCE)
                assert await v.download(MissionType.FENCE) == ()
                await v.set_current(3)
                assert fleet.state(1).mission_seq == 3
                v.close()
    run(scenario())


@pytest.mark.socket
def test_thousand_item_mission_round_trip() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0) as fleet:
            async with await open_link(fleet.urls[0]) as link:
                await link.wait_for_vehicle(1, 3.0)
                v = VehicleClient(link, 1, timeout_s=0.5)
                items = waypoints(1000)
                await v.upload(MissionType.MISSION, items)
                got = await v.download(MissionType.MISSION)
                assert len(got) == 1000
                assert compare_items(MissionType.MISSION, items, got) is None
                assert round(got[999].x_lat_deg * 1e7) == round((LAT0 + 999e-5) * 1e7)
    run(scenario())


@pytest.mark.socket
def test_each_mission_result_the_mock_sends_is_a_typed_error() -> None:
    async def scenario() -> None:
        async with Fleet(2, 0, capacity=5, boot_delay_s=0.0) as fleet:
            async with await open_link(fleet.urls[0]) as link:
                await link.wait_for_vehicle(1, 3.0)
                v = VehicleClient(link, 1, timeout_s=0.3, retries=3)
                # NO_SPACE, explained by the vehicle's STATUSTEXT.
                with pytest.raises(MissionError) as info:
                    await v.upload(MissionType.MISSION, waypoints(6))
                assert info.value.result == MissionResult.NO_SPACE
                assert "Only 5 items are supported" in str(info.value)
                # UNSUPPORTED_FRAME mid-upload (frame 1, LOCAL_NED).
                bad = waypoints(4)
                bad[2] = replace(bad[2], frame=1, x_lat_deg=1.0, y_lon_deg=1.0)
                with pytest.raises(MissionError) as info:
                    await v.upload(MissionType.MISSION, bad)
                assert info.value.result == MissionResult.UNSUPPORTED_FRAME
                assert type(info.value) is MissionError
                # DENIED: ArduPilot refuses a new mission while flying one in AUTO.
                await v.upload(MissionType.MISSION, waypoints(3))
                await v.arm()
                await v.set_mode("AUTO")
                with pytest.raises(MissionError) as info:
                    await v.upload(MissionType.MISSION, waypoints(3))
                assert info.value.result == MissionResult.DENIED
                # DENIED: another ground station is mid-upload to the same vehicle.
                other = await open_link(fleet.urls[1], system_id=254)
                try:
                    await other.wait_for_vehicle(2, 3.0)
                    other.send(MissionCount(other.address(2, 1), 3, MissionType.FENCE))
                    await asyncio.sleep(0.1)
                    async with await open_link(fleet.urls[1]) as link2:
                        await link2.wait_for_vehicle(2, 3.0)
                        v2 = VehicleClient(link2, 2, timeout_s=0.3, retries=3)
                        with pytest.raises(MissionError) as info:
                            await v2.upload(MissionType.FENCE, waypoints(3, MissionType.FENCE))
                        assert info.value.result == MissionResult.DENIED
                finally:
                    await other.close()
    run(scenario())


@pytest.mark.socket
def test_no_space_right_after_boot_then_retry_succeeds() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, boot_delay_s=1.0) as fleet:
            async with await open_link(fleet.urls[0]) as link:
                v = VehicleClient(link, 1, timeout_s=0.3)
                with pytest.raises(MissionError) as info:
                    await v.upload(MissionType.MISSION, waypoints(3))
                assert info.value.result == MissionResult.NO_SPACE
                assert "Only 0 items are supported" in str(info.value)
                await asyncio.sleep(1.0)
                await v.upload(MissionType.MISSION, waypoints(3))
                assert len(fleet.state(1).mission) == 3
    run(scenario())


@pytest.mark.socket
def test_silent_vehicle_times_out_after_the_given_retries() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, faults=Faults(silent_after_items=3)) as fleet:
            async with await open_link(fleet.urls[0]) as link:
                await link.wait_for_vehicle(1, 3.0)
                v = VehicleClient(link, 1, timeout_s=0.05, retries=4)
                with pytest.raises(MissionTimeout) as info:
                    await v.upload(MissionType.MISSION, waypoints(10))
                assert str(info.value) == ("MISSION transfer failed: ERROR (no MISSION_REQUEST "
                                           "after item 3 after 4 retries)")
                assert v.retries_total == 4
    run(scenario())


# --- commands ---

@pytest.mark.socket
def test_commands_with_acks_and_telemetry() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, time_scale=5.0) as fleet:
            async with await open_link(fleet.urls[0]) as link:
                await link.wait_for_vehicle(1, 3.0)
                v = VehicleClient(link, 1, timeout_s=0.3)
                with pytest.raises(CommandError) as info:
                    await v.start_mission()  # no mission, not armed
                assert info.value.result == CommandResult.FAILED and info.value.command == 300
                with pytest.raises(CommandError) as info:
                    await v.return_to_launch()  # no home before arming
                assert info.value.result == CommandResult.FAILED
                with pytest.raises(ValueError, match="unknown ArduCopter mode 'warp'"):
                    await v.set_mode("warp")
                await v.upload(MissionType.MISSION, [
                    MissionItem(0, 16, Frame.GLOBAL),
                    MissionItem(1, Command.NAV_TAKEOFF, x_lat_deg=LAT0, y_lon_deg=LON0, z_m=5),
                    MissionItem(2, 16, x_lat_deg=LAT0 + 1e-4, y_lon_deg=LON0, z_m=5)])
                await v.set_mode("GUIDED")
                await v.arm()
                await v.set_mode("AUTO")
                progress = v.mission_progress()
                await v.start_mission()
                first = await asyncio.wait_for(progress.__anext__(), 3.0)
                assert isinstance(first, MissionCurrent) and first.total == 2
                await progress.aclose()
                s = await v.wait_for(lambda s: s.mode == "AUTO" and s.armed is True, 3.0)
                assert s.position is not None and s.battery_pct is not None
                assert s.mission_total == 2 and s.heartbeat_age_s is not None
                positions = v.positions()
                p = await asyncio.wait_for(positions.__anext__(), 3.0)
                assert abs(p.lat_deg - LAT0) < 1e-3
                await positions.aclose()
                beats = v.heartbeats()
                hb = await asyncio.wait_for(beats.__anext__(), 3.0)
                assert hb.armed
                await beats.aclose()
                batt = v.battery()
                assert (await asyncio.wait_for(batt.__anext__(), 3.0)) is not None
                await batt.aclose()
                assert len(link._subs) == 0
                await v.return_to_launch()
                assert fleet.state(1).mode == "RTL"
    run(scenario())


@pytest.mark.socket
def test_px4_modes_are_main_and_sub_modes() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, flavour="px4") as fleet:
            async with await open_link(fleet.urls[0]) as link:
                await link.wait_for_vehicle(1, 3.0)
                v = VehicleClient(link, 1)
                await v.set_mode("MISSION")
                assert fleet.state(1).custom_mode == px4_custom_mode(4, 4)
                await v.set_mode("LAND")
                assert fleet.state(1).mode == "LAND"
    run(scenario())


@pytest.mark.socket
def test_unanswered_command_is_resent_with_rising_confirmation() -> None:
    async def scenario() -> list[CommandLong]:
        decoder = Codec(1, 1)
        got: list[CommandLong] = []

        async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            try:
                while data := await reader.read(4096):
                    got.extend(m for m in decoder.decode(data) if isinstance(m, CommandLong))
            finally:
                writer.close()

        server = await asyncio.start_server(client, "127.0.0.1", 0)
        try:
            port = server.sockets[0].getsockname()[1]
            async with await open_link(f"tcp:127.0.0.1:{port}") as link:
                v = VehicleClient(link, 7, command_timeout_s=0.05, command_retries=2)
                with pytest.raises(CommandTimeout, match="no COMMAND_ACK from sysid 7 after 2"):
                    await v.arm()
                await asyncio.sleep(0.05)
        finally:
            server.close()
            await server.wait_closed()
        return got

    got = run(scenario())
    assert [(c.command, c.param1, c.confirmation) for c in got] == [
        (400, 1.0, 0), (400, 1.0, 1), (400, 1.0, 2)]
    assert got[0].address.target_system == 7


# --- whole plans ---

@pytest.mark.socket
def test_upload_plan_to_four_vehicles_at_once_then_start() -> None:
    plan = Plan.from_json(plan_doc(4, 20))

    async def scenario() -> None:
        async with Fleet(4, 0) as fleet:
            targets = [VehicleTarget(f"uav{k}", fleet.urls[k - 1], k) for k in range(1, 5)]
            events: list[tuple[str, str, int, int]] = []
            reports = await upload_plan(plan, targets, progress=lambda *e: events.append(e))
            assert [r.ok for r in reports] == [True] * 4, reports
            for k, r in enumerate(reports, start=1):
                vm = mission_for_vehicle(plan, k - 1)
                assert (r.vehicle_id, r.sysid, r.mission_items, r.fence_items,
                        r.rally_items, r.error) == (f"uav{k}", k, 24, 8, 1, None)
                assert r.retries == 0
                state = fleet.state(k)
                assert len(state.mission) == 24 and len(state.fence) == 8
                assert state.mission[4].x == round(vm.mission[4].x_lat_deg * 1e7)
            assert ("uav3", "upload mission", 24, 24) in events
            assert ("uav2", "verify rally", 1, 1) in events
            started = await start_missions(targets)
            assert [s.ok for s in started] == [True] * 4, started
            for k in range(1, 5):
                assert fleet.state(k).armed and fleet.state(k).mode == "AUTO"
    run(scenario())


@pytest.mark.socket
def test_vehicles_sharing_one_url_are_told_apart_by_sysid() -> None:
    plan = Plan.from_json(plan_doc(2, 5))

    async def scenario() -> None:
        async with Fleet(2, 0, shared_port=True) as fleet:
            url = fleet.urls[0]
            reports = await upload_plan(plan, [VehicleTarget("uav1", url, 2),
                                               VehicleTarget("uav2", url, 1)])
            assert [r.ok for r in reports] == [True, True], reports
            want = mission_for_vehicle(plan, 0).mission[3]
            assert fleet.state(2).mission[3].x == round(want.x_lat_deg * 1e7)
            other = mission_for_vehicle(plan, 1).mission[3]
            assert fleet.state(1).mission[3].x == round(other.x_lat_deg * 1e7)
    run(scenario())


@pytest.mark.socket
def test_twenty_percent_loss_both_ways_completes_with_retries() -> None:
    plan = Plan.from_json(plan_doc(2, 2, zones=False))

    async def scenario() -> None:
        async with Fleet(2, 0, faults=Faults(loss=0.2, seed=7)) as fleet:
            targets = [VehicleTarget(f"uav{k}", fleet.urls[k - 1], k) for k in (1, 2)]
            reports = await upload_plan(plan, targets, discover_timeout_s=6.0)
            assert [r.ok for r in reports] == [True, True], reports
            assert all(r.retries > 0 for r in reports), reports
            for k in (1, 2):
                assert len(fleet.state(k).mission) == 6 and len(fleet.state(k).fence) == 4
            lost = sum(s.incoming.lost + s.outgoing.lost for s in fleet.servers)
            assert lost > 0
    run(scenario(), timeout_s=40.0)


@pytest.mark.socket
def test_silent_unknown_and_refused_vehicles_fail_clearly_without_hanging() -> None:
    plan = Plan.from_json(plan_doc(4, 3))

    async def scenario() -> None:
        async with Fleet(2, 0, faults=Faults(silent_after_items=2)) as fleet:
            refused = "tcp:127.0.0.1:1"
            targets = [VehicleTarget("uav1", fleet.urls[0], 1),
                       VehicleTarget("uav2", fleet.urls[1], 9),
                       VehicleTarget("uav3", refused, 1),
                       VehicleTarget("uav9", fleet.urls[1], 2)]
            reports = await upload_plan(plan, targets, timeout_s=0.05, retries=2, attempts=2,
                                        discover_timeout_s=1.5)
            assert [r.ok for r in reports] == [False] * 4
            # The second attempt finds the vehicle silent from its first message.
            assert reports[0].error == ("MISSION transfer failed: ERROR (no MISSION_REQUEST "
                                        "for item 0 after 2 retries)")
            assert reports[0].retries == 2 + 1 + 2  # two resends, a new attempt, two more
            assert reports[0].elapsed_s < 2.5  # discovery (1 Hz heartbeat) included
            assert reports[1].error == (f"{fleet.urls[1]}: no HEARTBEAT from sysid 9 within "
                                        "1.5 s")
            assert reports[2].error == ("tcp:127.0.0.1:1: connection refused "
                                        "(is the vehicle listening?)")
            assert reports[3].error == "no vehicle 'uav9' in the plan"
    run(scenario())


# --- the `gcs upload` command (wiring only; the logic is above) ---

def test_connect_arguments_map_onto_plan_vehicles() -> None:
    from gcs.upload_cmd import UsageError, parse_targets

    ids = ["uav1", "uav2", "uav3", "uav4"]
    got = parse_targets(["tcp:127.0.0.1:5760", "uav4=udpin:0.0.0.0:14550",
                         "tcp://127.0.0.1:5760", "tcp:127.0.0.1:5761#7"], None, ids, None)
    assert [(t.vehicle_id, t.url, t.sysid) for t in got] == [
        ("uav1", "tcp:127.0.0.1:5760", 1), ("uav2", "tcp:127.0.0.1:5760", 2),
        ("uav3", "tcp:127.0.0.1:5761", 7), ("uav4", "udpin:0.0.0.0:14550", 1)]
    got = parse_targets(["tcp:127.0.0.1:5760", "tcp:127.0.0.1:5760"], [3, 4], ids, None)
    assert [t.sysid for t in got] == [3, 4]
    for connects, message in ((["uav7=tcp:127.0.0.1:1"], "no vehicle 'uav7' in the plan"),
                              (["tcp:127.0.0.1"], "missing :PORT"),
                              (["tcp:127.0.0.1:1#x"], "sysid 'x' is not a number"),
                              (["tcp:127.0.0.1:1#1", "tcp:127.0.0.1:1#1"],
                               "two vehicles on tcp:127.0.0.1:1 with sysid 1"),
                              (["tcp:h:1"] * 5, "5 unnamed --connect but only 4 vehicles")):
        with pytest.raises(UsageError, match=message):
            parse_targets(connects, None, ids, None)


def _cli(argv: list[str]) -> tuple[int, str, str]:
    import argparse
    import io

    from gcs import upload_cmd

    parser = argparse.ArgumentParser(prog="gcs upload")
    upload_cmd.add_arguments(parser)
    out, err = io.StringIO(), io.StringIO()
    status = upload_cmd.run(parser.parse_args(argv), out, err)
    return status, out.getvalue(), err.getvalue()


def test_cli_bad_plan_and_bad_url_are_one_line_and_exit_2(tmp_path: Any) -> None:
    import json

    status, out, err = _cli(["--plan", str(tmp_path / "none.json"), "--connect", "tcp:h:1"])
    assert status == 2 and out == ""
    assert err == (f"gcs upload: error: cannot read {tmp_path / 'none.json'}: "
                   "No such file or directory\n")
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_doc(1, 3)))
    status, _, err = _cli(["--plan", str(path), "--connect", "bogus:1"])
    assert status == 2 and err.count("\n") == 1 and "unknown scheme 'bogus'" in err
    status, _, err = _cli(["--plan", str(path), "--connect", "tcp:h:1", "--signing-key", "abc"])
    assert (status, err) == (2, "gcs upload: error: --signing-key must be hex digits\n")


@pytest.mark.socket
def test_cli_uploads_to_the_mock_and_prints_the_table(tmp_path: Any) -> None:
    import json
    import threading

    path = tmp_path / "plan.json"
    path.write_text(json.dumps(plan_doc(2, 4)))
    loop = asyncio.new_event_loop()
    thread = threading.Thread(target=loop.run_forever, daemon=True)
    thread.start()
    fleet = Fleet(2, 0, shared_port=True)
    try:
        asyncio.run_coroutine_threadsafe(fleet.start(), loop).result(5.0)
        url = fleet.urls[0]
        status, out, err = _cli(["--plan", str(path), "--connect", url, "--connect",
                                 f"{url}#2", "--timeout-s", "0.5"])
        assert status == 0, (out, err)
        lines = out.splitlines()
        assert lines[0].split() == ["vehicle", "url", "sysid", "items", "retries", "time",
                                    "result"]
        assert lines[2].split()[:4] == ["uav1", url, "1", "8/8/1"]
        assert lines[3].split()[:4] == ["uav2", url, "2", "8/8/1"]
        assert lines[2].endswith("OK") and lines[3].endswith("OK")
        assert lines[-1] == "2 of 2 vehicles verified (items = mission/fence/rally)"
        status, out, _ = _cli(["--plan", str(path), "--connect", f"{url}#5",
                               "--discover-timeout-s", "1.2"])
        assert status == 1
        assert f"FAILED: {url}: no HEARTBEAT from sysid 5 within 1.2 s" in out
    finally:
        asyncio.run_coroutine_threadsafe(fleet.stop(), loop).result(5.0)
        loop.call_soon_threadsafe(loop.stop)
        thread.join(5.0)
        loop.close()


@pytest.mark.socket
@pytest.mark.parametrize("seed", [11])
def test_start_missions_under_twenty_percent_loss_starts_every_vehicle(seed: int) -> None:
    plan = Plan.from_json(plan_doc(4, 3, zones=False))

    async def scenario() -> None:
        async with Fleet(4, 0, faults=Faults(loss=0.2, seed=seed)) as fleet:
            targets = [VehicleTarget(f"uav{k}", fleet.urls[k - 1], k) for k in range(1, 5)]
            reports = await upload_plan(plan, targets, discover_timeout_s=6.0)
            assert [r.ok for r in reports] == [True] * 4, reports
            started = await start_missions(targets, discover_timeout_s=6.0)
            assert [s.ok for s in started] == [True] * 4, started
            for k in range(1, 5):
                state = fleet.state(k)
                assert state.armed and state.mode == "AUTO" and state.mission_state == 3
    run(scenario(), timeout_s=60.0)


@pytest.mark.socket
def test_commands_already_in_effect_are_not_sent_again() -> None:
    plan = Plan.from_json(plan_doc(1, 3, zones=False))

    async def scenario() -> None:
        async with Fleet(1, 0) as fleet:
            target = VehicleTarget("uav1", fleet.urls[0], 1)
            assert [r.ok for r in await upload_plan(plan, [target])] == [True]
            assert [s.ok for s in await start_missions([target])] == [True]
            before = dict(fleet.endpoint(1).received)
            # Armed, in AUTO, mission active: a second start changes nothing on the wire.
            assert [s.ok for s in await start_missions([target])] == [True]
            assert fleet.endpoint(1).received.get("COMMAND_LONG") == before["COMMAND_LONG"]
    run(scenario())
