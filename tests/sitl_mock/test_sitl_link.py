"""Link faults, transports and signing, driven by a raw pymavlink GCS over loopback sockets."""

from __future__ import annotations

import asyncio
import random

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from sitl_raw_gcs import FleetThread, item_int

from sitl_mock.fleet import Fleet
from sitl_mock.link import Faults, FaultyPipe

pytestmark = pytest.mark.socket
LAT, LON = -35.363262, 149.165237
KEY = bytes(range(32))


# --- the fault pipe on its own ---------------------------------------------------------------
def _through(faults: Faults, packets: list[str], settle_s: float = 0.0) -> list[str]:
    """What comes out of a fault pipe, `settle_s` after pushing `packets`."""
    async def run() -> list[str]:
        got: list[str] = []
        pipe = FaultyPipe(faults, random.Random(faults.seed), got.append)
        for p in packets:
            pipe.push(p)
        await asyncio.sleep(settle_s)
        pipe.close()
        return got
    return asyncio.run(run())


def test_pipe_duplicates_and_reorders_exactly_as_configured() -> None:
    assert _through(Faults(duplicate=1.0), list("abc")) == list("aabbcc")
    # Hold one packet and send it after the next.
    assert _through(Faults(reorder=1.0), list("abcd")) == list("badc")
    assert _through(Faults(loss=1.0), list("abcd")) == []


def test_pipe_loss_is_seeded_and_close_to_its_probability() -> None:
    packets = [str(i) for i in range(2000)]
    first = _through(Faults(loss=0.2, seed=7), packets)
    assert _through(Faults(loss=0.2, seed=7), packets) == first
    assert 1500 < len(first) < 1700
    assert first == sorted(first, key=int)  # loss alone never reorders


def test_pipe_held_packet_goes_out_alone_and_delay_applies() -> None:
    assert _through(Faults(reorder=1.0), ["a"], settle_s=0.0) == []
    assert _through(Faults(reorder=1.0), ["a"], settle_s=0.35) == ["a"]
    assert _through(Faults(delay_ms=100), ["a", "b"], settle_s=0.0) == []
    assert _through(Faults(delay_ms=100), ["a", "b"], settle_s=0.25) == ["a", "b"]


def test_faults_reject_bad_probabilities() -> None:
    with pytest.raises(ValueError, match="loss"):
        Faults(loss=1.5)
    with pytest.raises(ValueError, match="delay_ms"):
        Faults(delay_ms=-1)


# --- over sockets ------------------------------------------------------------------------------
def _mission(n: int) -> list:
    """A home slot and n - 1 waypoints."""
    return [item_int(0, 16, LAT, LON, 0)] + [
        item_int(i, 16, LAT + i * 1e-4, LON, 10.0 + i) for i in range(1, n)]


@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_upload_then_download_all_three_lists(transport: str, gcs_for) -> None:
    with FleetThread(Fleet(1, 0, transport=transport)) as ft:
        url = ft.fleet.urls[0]
        assert url.startswith(f"{transport}:127.0.0.1:")
        g = gcs_for(url)
        if transport == "udp":
            g.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))  # let it hear us
        g.expect("HEARTBEAT", lambda m: m.get_srcSystem() == 1)
        fence = [item_int(i, 5001, LAT + (i % 2) * 1e-3, LON + (i // 2) * 1e-3, 0, frame=5,
                          params=(4, 0, 0, 0), mission_type=1) for i in range(4)]
        rally = [item_int(0, 5100, LAT + 5e-4, LON + 5e-4, 30, frame=6, mission_type=2)]
        for items, mtype in ((_mission(5), 0), (fence, 1), (rally, 2)):
            result, requests = g.upload(1, items, mtype)
            assert result == mavlink2.MAV_MISSION_ACCEPTED
            assert [r.seq for r in requests] == list(range(len(items)))
            assert {r.get_type() for r in requests} == {"MISSION_REQUEST"}
            got = g.download(1, mtype)
            assert len(got) == len(items)
            for sent, back in zip(items[1:] if mtype == 0 else items,
                                  got[1:] if mtype == 0 else got, strict=True):
                twin = {6: 3, 5: 0}.get(sent.frame, sent.frame) if mtype == 0 else sent.frame
                assert (back.seq, back.command, back.frame, back.x, back.y, back.z) == (
                    sent.seq, sent.command, twin, sent.x, sent.y, sent.z)
        state = ft.state(1)
        assert [it.command for it in state.fence] == [5001] * 4
        assert [it.command for it in state.rally] == [5100]


def test_px4_flavour_heartbeat_and_request_int(gcs_for) -> None:
    with FleetThread(Fleet(1, 0, flavour="px4")) as ft:
        g = gcs_for(ft.fleet.urls[0])
        hb = g.expect("HEARTBEAT")
        assert (hb.autopilot, hb.type) == (mavlink2.MAV_AUTOPILOT_PX4, 2)
        result, requests = g.upload(1, _mission(3))
        assert result == 0 and {r.get_type() for r in requests} == {"MISSION_REQUEST_INT"}


def test_boot_delay_gives_no_space_with_statustext_then_accepts(gcs_for) -> None:
    with FleetThread(Fleet(1, 0, boot_delay_s=0.6)) as ft:
        g = gcs_for(ft.fleet.urls[0])
        g.send(mavlink2.MAVLink_mission_count_message(1, 1, 3, 0))
        text = g.expect("STATUSTEXT")
        ack = g.expect("MISSION_ACK")
        assert text.text == "Only 0 items are supported"
        assert ack.type == mavlink2.MAV_MISSION_NO_SPACE
        g.collect(0.7)
        assert g.upload(1, _mission(3))[0] == mavlink2.MAV_MISSION_ACCEPTED


def test_twenty_percent_loss_still_lets_a_patient_client_finish(gcs_for) -> None:
    faults = Faults(loss=0.2, seed=3)
    with FleetThread(Fleet(1, 0, faults=faults)) as ft:
        g = gcs_for(ft.fleet.urls[0])
        items = _mission(5)
        result, _ = g.upload(1, items, timeout_s=25.0)
        assert result == mavlink2.MAV_MISSION_ACCEPTED
        stored = ft.state(1).mission
        assert [(it.x, it.z) for it in stored[1:]] == [(m.x, m.z) for m in items[1:]]
        server = ft.fleet.server_of(1)
        assert server.incoming.lost + server.outgoing.lost > 0


def test_duplicated_packets_are_seen_and_upload_survives_them(gcs_for) -> None:
    faults = Faults(duplicate=0.5, seed=11)
    with FleetThread(Fleet(1, 0, faults=faults)) as ft:
        g = gcs_for(ft.fleet.urls[0])
        result, requests = g.upload(1, _mission(8))
        assert result == mavlink2.MAV_MISSION_ACCEPTED
        g.collect(1.0)
        seqs = [m.get_seq() for m in g.seen]
        assert any(a == b for a, b in zip(seqs, seqs[1:], strict=False))  # same packet twice
        # A duplicated request makes us send an item twice, which the vehicle calls out.
        assert ft.fleet.server_of(1).incoming.duplicated > 0
        assert len(ft.state(1).mission) == 8


def test_reordered_and_delayed_link_still_completes(gcs_for) -> None:
    faults = Faults(reorder=0.2, delay_ms=20, seed=5)
    with FleetThread(Fleet(1, 0, faults=faults)) as ft:
        g = gcs_for(ft.fleet.urls[0])
        assert g.upload(1, _mission(6), timeout_s=20.0)[0] == mavlink2.MAV_MISSION_ACCEPTED
        assert len(g.download(1, timeout_s=5.0)) == 6


def test_vehicle_goes_silent_after_n_items(gcs_for) -> None:
    with FleetThread(Fleet(1, 0, faults=Faults(silent_after_items=2))) as ft:
        g = gcs_for(ft.fleet.urls[0])
        g.expect("HEARTBEAT")
        items = _mission(5)
        g.send(mavlink2.MAVLink_mission_count_message(1, 1, 5, 0))
        for seq in range(3):
            req = g.recv_match("MISSION_REQUEST", timeout_s=2.0)
            assert req is not None and req.seq == seq
            g.send(items[seq])
        assert g.recv_match("MISSION_REQUEST", timeout_s=1.0) is None
        late = g.collect(1.3)
        assert late == []  # not even heartbeats
        endpoint = ft.call(lambda: ft.fleet.endpoint(1))
        assert endpoint.silent and endpoint.items_received == 2
        assert len(ft.state(1).mission) == 2  # home and item 1 (item 0 fell on the home slot)


def test_go_silent_stops_everything_and_resume_restores(gcs_for) -> None:
    with FleetThread(Fleet(1, 0)) as ft:
        g = gcs_for(ft.fleet.urls[0])
        g.expect("HEARTBEAT")
        ft.call(lambda: ft.fleet.go_silent(1))
        g.collect(0.1)  # what was already on its way
        g.send(mavlink2.MAVLink_mission_request_list_message(1, 1, 0))
        assert g.collect(1.2) == []
        ft.call(lambda: ft.fleet.endpoint(1).resume())
        g.expect("HEARTBEAT", timeout_s=2.0)


def test_signing_signs_output_and_refuses_unsigned_or_wrongly_signed_input(gcs_for) -> None:
    with FleetThread(Fleet(1, 0, signing_key=KEY)) as ft:
        url = ft.fleet.urls[0]
        good = gcs_for(url, signing_key=KEY)
        assert good.command(1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert good.parser.signing.goodsig_count > 0
        assert good.parser.signing.badsig_count == 0
        plain = gcs_for(url)
        plain.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0))
        assert plain.recv_match("COMMAND_ACK", timeout_s=0.6) is None
        wrong = gcs_for(url, signing_key=bytes(32))
        wrong.send(mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0))
        assert wrong.recv_match("COMMAND_ACK", timeout_s=0.6) is None
        assert ft.state(1).armed  # neither disarm got through
        assert ft.fleet.server_of(1).rejected >= 2
        # A replayed packet (same timestamp) is refused too.
        raw = mavlink2.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(
            good.mav)
        good.send_raw(raw)
        assert good.expect("COMMAND_ACK", lambda m: m.command == 400).result == 0
        assert not ft.state(1).armed
        good.command(1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        good.send_raw(raw)
        assert good.recv_match("COMMAND_ACK", lambda m: m.command == 400, 0.6) is None
        assert ft.state(1).armed
