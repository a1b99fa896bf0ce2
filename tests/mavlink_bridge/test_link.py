"""Links: connection strings, errors, GCS heartbeat, discovery, subscriptions and signing."""

from __future__ import annotations

import asyncio
import socket
import sys
import time
from collections.abc import Coroutine
from typing import Any, TypeVar

import pytest

from mavlink_bridge.codec import Codec
from mavlink_bridge.link import (
    MAV_AUTOPILOT_INVALID,
    MAV_TYPE_GCS,
    LinkError,
    LinkTimeout,
    LinkUrl,
    open_link,
    parse_url,
    run_transfer,
)
from mavlink_bridge.messages import Heartbeat, MissionAck, MissionCount
from mavlink_bridge.mission import MissionItem, MissionType
from mavlink_bridge.transfer import MissionTimeout, UploadTransfer
from sitl_mock.fleet import Fleet

T = TypeVar("T")
KEY = bytes(range(32))


def run(coro: Coroutine[Any, Any, T], timeout_s: float = 20.0) -> T:
    """Run a coroutine on a fresh loop with an overall timeout so no test can hang."""
    async def bounded() -> T:
        return await asyncio.wait_for(coro, timeout_s)
    return asyncio.run(bounded())


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A port nobody listens on right now."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


# --- connection strings ---

@pytest.mark.parametrize(("url", "expected"), [
    ("udpin:127.0.0.1:14550", LinkUrl("udpin", "127.0.0.1", 14550)),
    ("udp:0.0.0.0:14550", LinkUrl("udpin", "0.0.0.0", 14550)),
    ("udpin::14550", LinkUrl("udpin", "0.0.0.0", 14550)),
    ("udpout:10.0.0.2:14555", LinkUrl("udpout", "10.0.0.2", 14555)),
    ("tcp:127.0.0.1:5760", LinkUrl("tcp", "127.0.0.1", 5760)),
    ("TCP://localhost:5762", LinkUrl("tcp", "localhost", 5762)),
    ("tcp:[::1]:5760", LinkUrl("tcp", "::1", 5760)),
    ("serial:/dev/ttyUSB0:921600", LinkUrl("serial", device="/dev/ttyUSB0", baud=921600)),
    ("serial:///dev/ttyACM0:115200", LinkUrl("serial", device="/dev/ttyACM0", baud=115200)),
    ("/dev/ttyAMA0", LinkUrl("serial", device="/dev/ttyAMA0", baud=57600)),
    ("/dev/ttyUSB1,115200", LinkUrl("serial", device="/dev/ttyUSB1", baud=115200)),
])
def test_parse_url_accepts_mavutil_and_mavsdk_spellings(url: str, expected: LinkUrl) -> None:
    assert parse_url(url) == expected


@pytest.mark.parametrize(("url", "fragment"), [
    ("", "empty"),
    ("127.0.0.1:5760", "unknown scheme"),
    ("tcp5760", "expected"),
    ("ftp:host:21", "unknown scheme 'ftp'"),
    ("tcp:127.0.0.1", "missing :PORT"),
    ("tcp::5760", "missing host"),
    ("tcp:127.0.0.1:http", "port 'http' is not a number"),
    ("udpout:127.0.0.1:70000", "port 70000 outside 1..65535"),
    ("tcp:127.0.0.1:0", "port 0 outside 1..65535"),
    ("serial:/dev/ttyUSB0:fast", "baud rate 'fast' is not a number"),
    ("tcp:[::1", "expected [IPV6]:PORT"),
])
def test_parse_url_names_what_is_wrong(url: str, fragment: str) -> None:
    with pytest.raises(LinkError) as info:
        parse_url(url)
    assert fragment in str(info.value)


def test_url_prints_back_in_canonical_form() -> None:
    assert str(parse_url("tcp://127.0.0.1:5760")) == "tcp:127.0.0.1:5760"
    assert str(parse_url("/dev/ttyUSB0")) == "serial:/dev/ttyUSB0:57600"
    assert str(parse_url("tcp:[::1]:5760")) == "tcp:[::1]:5760"


@pytest.mark.socket
def test_refused_tcp_connection_is_a_clear_link_error() -> None:
    port = free_port()
    with pytest.raises(LinkError) as info:
        run(open_link(f"tcp:127.0.0.1:{port}"))
    assert str(info.value) == (f"tcp:127.0.0.1:{port}: connection refused "
                               "(is the vehicle listening?)")


def test_serial_without_pyserial_says_what_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "serial", None)  # makes `import serial` fail
    with pytest.raises(LinkError) as info:
        run(open_link("/dev/ttyUSB0:57600"))
    assert str(info.value) == ("serial:/dev/ttyUSB0:57600: serial links need pyserial "
                               "(pip install pyserial)")


def test_bad_signing_key_length_is_a_link_error() -> None:
    with pytest.raises(LinkError, match="signing_key must be 32 bytes"):
        run(open_link("udpin:127.0.0.1:0", signing_key=b"short"))


@pytest.mark.socket
def test_udpin_port_in_use_is_a_link_error() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LinkError, match=f"udpin:127.0.0.1:{port}: "):
            run(open_link(f"udpin:127.0.0.1:{port}"))


# --- heartbeat ---

@pytest.mark.socket
def test_gcs_heartbeat_goes_out_at_1_hz() -> None:
    async def scenario() -> tuple[list[Heartbeat], list[float]]:
        decoder = Codec(1, 1)
        beats: list[Heartbeat] = []
        times: list[float] = []

        async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            try:
                while data := await reader.read(4096):
                    for m in decoder.decode(data):
                        if isinstance(m, Heartbeat):
                            beats.append(m)
                            times.append(time.monotonic())
            finally:
                writer.close()

        server = await asyncio.start_server(client, "127.0.0.1", 0)
        try:
            port = server.sockets[0].getsockname()[1]
            link = await open_link(f"tcp:127.0.0.1:{port}", system_id=250, component_id=191)
            try:
                await asyncio.sleep(2.2)
                assert link.stats.heartbeats_sent == 3
            finally:
                await link.close()
            await asyncio.sleep(0.05)
        finally:
            server.close()
            await server.wait_closed()
        return beats, times

    beats, times = run(scenario())
    # Beats at 0, 1 and 2 s: three in 2.2 s, one second apart.
    assert len(beats) == 3
    gaps = [b - a for a, b in zip(times, times[1:], strict=False)]
    assert all(0.8 < g < 1.2 for g in gaps), gaps
    hb = beats[0]
    assert (hb.type, hb.autopilot) == (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID)
    assert (hb.address.source_system, hb.address.source_component) == (250, 191)


# --- discovery and subscriptions ---

@pytest.mark.socket
def test_discovers_several_sysids_on_one_shared_port() -> None:
    async def scenario() -> None:
        async with Fleet(3, 0, shared_port=True) as fleet:
            assert len(set(fleet.urls)) == 1
            async with await open_link(fleet.urls[0]) as link:
                for sysid in (3, 1, 2):
                    heard = await link.wait_for_vehicle(sysid, timeout_s=3.0)
                    assert heard.sysid == sysid and heard.compid == 1
                    assert heard.heartbeat.autopilot == 3  # ArduPilot flavour
                assert [v.sysid for v in link.vehicles()] == [1, 2, 3]
                with pytest.raises(LinkTimeout, match="no HEARTBEAT from sysid 9 within 0.3 s"):
                    await link.wait_for_vehicle(9, timeout_s=0.3)
    run(scenario())


@pytest.mark.socket
def test_udpout_to_udpin_hears_the_other_side_and_subscriptions_close() -> None:
    async def scenario() -> None:
        listener = await open_link("udpin:127.0.0.1:0", system_id=200)
        try:
            host, port = listener.local_address or ("", 0)
            sub = listener.subscribe(Heartbeat)
            async with await open_link(f"udpout:{host}:{port}", system_id=201) as sender:
                hb = await sub.get(timeout_s=2.0)
                assert hb.address.source_system == 201
                # Another ground station is heard but is not a vehicle.
                assert (201, 190) in listener.heard
                assert listener.vehicles() == []
                # The listener answers whoever spoke last.
                got = sender.subscribe(Heartbeat)
                assert (await got.get(timeout_s=2.0)).address.source_system == 200
                got.close()
            sub.close()
            assert sub not in listener._subs
        finally:
            await listener.close()
        with pytest.raises(LinkError):
            listener.send(MissionCount(listener.address(1, 1), 0))
    run(scenario())


@pytest.mark.socket
def test_messages_generator_ends_when_link_closes_and_unsubscribes() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0) as fleet:
            link = await open_link(fleet.urls[0])
            seen = []

            async def consume() -> None:
                async for m in link.messages(Heartbeat):
                    seen.append(m)
                    if len(seen) == 1:
                        await link.close()

            await asyncio.wait_for(consume(), 5.0)
            assert len(seen) == 1 and link.closed
            assert link._subs == set()
    run(scenario())


# --- signing ---

@pytest.mark.socket
def test_signed_link_talks_to_keyed_vehicle() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, signing_key=KEY) as fleet:
            async with await open_link(fleet.urls[0], signing_key=KEY) as link:
                await link.wait_for_vehicle(1, timeout_s=3.0)
                items = [MissionItem(0, 16), MissionItem(1, 16, x_lat_deg=-35.0,
                                                         y_lon_deg=149.0, z_m=10.0)]
                t = UploadTransfer(link.address(1, 1), MissionType.MISSION, items,
                                   timeout_s=0.2, retries=3)
                await run_transfer(link, t)
                assert fleet.state(1).mission[1].x == -350000000
                assert fleet.server_of(1).rejected == 0
    run(scenario())


@pytest.mark.socket
def test_unsigned_gcs_is_refused_by_keyed_vehicle() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, signing_key=KEY) as fleet:
            async with await open_link(fleet.urls[0]) as link:
                t = UploadTransfer(link.address(1, 1), MissionType.MISSION,
                                   [MissionItem(0, 16)], timeout_s=0.05, retries=2)
                with pytest.raises(MissionTimeout, match="after 2 retries"):
                    await run_transfer(link, t)
                # Our MISSION_COUNT (first and two resends) and final ACK, all refused.
                assert fleet.server_of(1).rejected >= 4
                assert fleet.state(1).mission[1:] == ()
    run(scenario())


@pytest.mark.socket
def test_keyed_gcs_refuses_a_vehicle_signing_with_another_key() -> None:
    async def scenario() -> None:
        async with Fleet(1, 0, signing_key=bytes(32)) as fleet:
            async with await open_link(fleet.urls[0], signing_key=KEY) as link:
                with pytest.raises(LinkTimeout):
                    await link.wait_for_vehicle(1, timeout_s=1.5)
                assert link.heard == {}
                assert link.stats.rejected_bad_signature >= 1
    run(scenario())


@pytest.mark.socket
def test_run_transfer_raises_link_error_when_the_vehicle_hangs_up() -> None:
    async def scenario() -> None:
        async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            await reader.read(4096)  # the MISSION_COUNT, then hang up
            writer.close()

        server = await asyncio.start_server(client, "127.0.0.1", 0)
        try:
            port = server.sockets[0].getsockname()[1]
            async with await open_link(f"tcp:127.0.0.1:{port}",
                                       heartbeat_period_s=None) as link:
                t = UploadTransfer(link.address(1, 1), MissionType.MISSION,
                                   [MissionItem(0, 16)], timeout_s=2.0, retries=5)
                with pytest.raises(LinkError, match="connection closed by the peer"):
                    await run_transfer(link, t)
                assert t.done
        finally:
            server.close()
            await server.wait_closed()
    run(scenario())


@pytest.mark.socket
def test_cancelled_driver_tells_the_vehicle() -> None:
    async def scenario() -> None:
        decoder = Codec(1, 1)
        got: list[object] = []

        async def client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            try:
                while data := await reader.read(4096):
                    got.extend(decoder.decode(data))
            finally:
                writer.close()

        server = await asyncio.start_server(client, "127.0.0.1", 0)
        try:
            port = server.sockets[0].getsockname()[1]
            async with await open_link(f"tcp:127.0.0.1:{port}",
                                       heartbeat_period_s=None) as link:
                t = UploadTransfer(link.address(1, 1), MissionType.FENCE,
                                   [MissionItem(0, 5001)], timeout_s=5.0, retries=5)
                task = asyncio.create_task(run_transfer(link, t))
                await asyncio.sleep(0.1)
                task.cancel()
                with pytest.raises(asyncio.CancelledError):
                    await task
                await asyncio.sleep(0.1)
        finally:
            server.close()
            await server.wait_closed()
        assert [type(m) for m in got] == [MissionCount, MissionAck]
        assert got[1].result.name == "OPERATION_CANCELLED"  # type: ignore[attr-defined]
        assert got[1].mission_type == MissionType.FENCE  # type: ignore[attr-defined]
    run(scenario())
