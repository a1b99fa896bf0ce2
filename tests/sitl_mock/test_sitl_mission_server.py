"""The vehicle-side mission machine, driven with a fake clock and no sockets."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_mock.mission_server import (
    FENCE,
    MISSION,
    RALLY,
    Flavour,
    Item,
    MissionServer,
    ardupilot_normalised,
)

GCS = (255, 190)
_enc = mavlink2.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
_dec = mavlink2.MAVLink(None)
LAT, LON = -35.3632620, 149.1652370


def wire(msg: Any, src: tuple[int, int] = GCS) -> Any:
    """The message as the vehicle would decode it from a GCS's bytes."""
    _enc.srcSystem, _enc.srcComponent = src
    (decoded,) = _dec.parse_buffer(msg.pack(_enc))
    return decoded


def count(n: int, mtype: int = MISSION) -> Any:
    """MISSION_COUNT from the GCS."""
    return wire(mavlink2.MAVLink_mission_count_message(1, 1, n, mtype))


def item(seq: int, command: int = 16, *, frame: int = 6, lat: float = LAT, lon: float = LON,
         alt: float = 20.0, params: tuple[float, float, float, float] = (0, 0, 0, 0),
         mtype: int = MISSION, current: int = 0) -> Any:
    """MISSION_ITEM_INT from the GCS."""
    return wire(mavlink2.MAVLink_mission_item_int_message(
        1, 1, seq, frame, command, current, 1, *params, round(lat * 1e7), round(lon * 1e7), alt,
        mtype))


def kinds(msgs: list[Any]) -> list[tuple[str, int]]:
    """(type, seq or result) of each reply, enough to read a transfer at a glance."""
    out = []
    for m in msgs:
        t = m.get_type()
        value = m.type if t == "MISSION_ACK" else getattr(m, "seq", getattr(m, "count", -1))
        out.append((t, value))
    return out


def upload(server: MissionServer, items: list[Any], now_s: float = 0.0,
           mtype: int = MISSION) -> list[Any]:
    """Send a count and every item at once; return all the replies."""
    replies = server.on_message(count(len(items), mtype), now_s)
    for it in items:
        replies += server.on_message(it, now_s)
    return replies


def download(server: MissionServer, mtype: int = MISSION) -> list[Any]:
    """Download a list as a GCS would, ending with its ACK."""
    (c,) = server.on_message(wire(mavlink2.MAVLink_mission_request_list_message(1, 1, mtype)), 0)
    assert c.get_type() == "MISSION_COUNT" and c.target_system == GCS[0]
    got = []
    for s in range(c.count):
        (m,) = server.on_message(
            wire(mavlink2.MAVLink_mission_request_int_message(1, 1, s, mtype)), 0)
        got.append(m)
    assert server.on_message(wire(mavlink2.MAVLink_mission_ack_message(1, 1, 0, mtype)), 0) == []
    return got


def test_ardupilot_upload_asks_with_old_request_one_at_a_time_then_accepts() -> None:
    s = MissionServer(1)
    replies = upload(s, [item(0), item(1), item(2)])
    assert kinds(replies) == [("MISSION_REQUEST", 0), ("MISSION_REQUEST", 1),
                              ("MISSION_REQUEST", 2), ("MISSION_ACK", 0)]
    assert all(r.target_system == 255 and r.target_component == 190 for r in replies)


def test_px4_asks_with_request_int() -> None:
    s = MissionServer(1, flavour=Flavour.PX4)
    replies = upload(s, [item(0), item(1)])
    assert kinds(replies) == [("MISSION_REQUEST_INT", 0), ("MISSION_REQUEST_INT", 1),
                              ("MISSION_ACK", 0)]


def test_download_normalises_like_arducopter_and_keeps_home_at_seq_0() -> None:
    s = MissionServer(1)
    sent = [item(0, alt=99.0),  # home slot: ignored
            item(1, 22, lat=0, lon=0, alt=15.0, params=(3, 7, 7, 45)),
            item(2, 16, alt=20.004, params=(2.7, 5.0, 1.0, 90.0), current=1),
            item(3, 178, frame=2, lat=0, lon=0, alt=0, params=(1, 8.5, -1, 4)),
            item(4, 16, frame=3, lat=LAT + 0.001, alt=30.0),
            item(5, 16, frame=5, lat=LAT + 0.002, alt=614.0),
            item(6, 21, alt=0.0, params=(0, 0, 0, 180))]
    assert kinds(upload(s, sent))[-1] == ("MISSION_ACK", mavlink2.MAV_MISSION_ACCEPTED)
    got = download(s)
    assert [(m.seq, m.frame, m.command) for m in got] == [
        (0, 0, 16), (1, 3, 22), (2, 3, 16), (3, 2, 178), (4, 3, 16), (5, 0, 16), (6, 3, 21)]
    home = got[0]
    assert (home.x, home.y, home.z, home.param1) == (0, 0, 0.0, 0.0)  # no home yet
    # Take-off keeps only its pitch; a copter waypoint its whole-second hold time.
    assert (got[1].param1, got[1].param2, got[1].param3, got[1].param4) == (3.0, 0, 0, 0)
    assert (got[2].param1, got[2].param2, got[2].param3, got[2].param4) == (2.0, 0, 0, 0)
    assert got[2].current == 0
    assert got[2].z == pytest.approx(20.0, abs=1e-6)  # altitude stored in whole centimetres
    assert (got[2].x, got[2].y) == (round(LAT * 1e7), round(LON * 1e7))
    assert (got[3].param1, got[3].param2, got[3].param3, got[3].param4) == (1.0, 8.5, -1.0, 0)
    assert got[6].param4 == 0.0
    s.set_home(LAT, LON, 584.25)
    home = download(s)[0]
    assert (home.frame, home.x, home.y, home.z) == (0, round(LAT * 1e7), round(LON * 1e7), 584.25)


def test_mission_item_float_is_accepted_and_stored_as_int() -> None:
    s = MissionServer(1)
    s.on_message(count(2), 0)
    s.on_message(item(0), 0)
    msg = wire(mavlink2.MAVLink_mission_item_message(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0,
                                                     LAT, LON, 12.5))
    assert kinds(s.on_message(msg, 0)) == [("MISSION_ACK", 0)]
    stored = s.items()[1]
    # MISSION_ITEM carries float32 degrees: about 0.5 m of resolution is all it has.
    f32 = (round(float(np.float32(LAT)) * 1e7), round(float(np.float32(LON)) * 1e7))
    assert (stored.x, stored.y, stored.z) == (*f32, 12.5)
    assert f32 != (round(LAT * 1e7), round(LON * 1e7))


def test_duplicate_and_out_of_order_items_get_invalid_sequence_and_transfer_goes_on() -> None:
    s = MissionServer(1)
    assert kinds(s.on_message(count(3), 0)) == [("MISSION_REQUEST", 0)]
    assert kinds(s.on_message(item(0), 0)) == [("MISSION_REQUEST", 1)]
    assert kinds(s.on_message(item(0), 0)) == [("MISSION_ACK", 13)]  # duplicate
    assert kinds(s.on_message(item(2), 0)) == [("MISSION_ACK", 13)]  # ahead of the request
    assert s.receiving
    assert kinds(s.on_message(item(1), 0)) == [("MISSION_REQUEST", 2)]
    assert kinds(s.on_message(item(2), 0)) == [("MISSION_ACK", 0)]
    assert not s.receiving
    assert len(s.items()) == 3


def test_unsupported_frame_stops_and_leaves_a_mixed_mission() -> None:
    s = MissionServer(1)
    old = [item(i, alt=10.0 + i) for i in range(5)]
    assert kinds(upload(s, old))[-1] == ("MISSION_ACK", 0)
    new = [item(0), item(1, alt=51.0), item(2, alt=52.0), item(3, frame=1, alt=53.0),
           item(4, alt=54.0)]
    replies = upload(s, new)
    assert kinds(replies) == [("MISSION_REQUEST", 0), ("MISSION_REQUEST", 1),
                              ("MISSION_REQUEST", 2), ("MISSION_REQUEST", 3),
                              ("MISSION_ACK", mavlink2.MAV_MISSION_UNSUPPORTED_FRAME)]
    assert not s.receiving
    assert [it.z for it in s.items()[1:]] == [51.0, 52.0, 13.0, 14.0]


def test_px4_upload_is_atomic() -> None:
    s = MissionServer(1, flavour=Flavour.PX4)
    upload(s, [item(i, alt=10.0 + i) for i in range(3)])
    replies = upload(s, [item(0, alt=50.0), item(1, frame=1), item(2)])
    assert kinds(replies)[-1] == ("MISSION_ACK", mavlink2.MAV_MISSION_UNSUPPORTED_FRAME)
    assert [it.z for it in s.items()] == [10.0, 11.0, 12.0]


def test_over_capacity_is_no_space_with_the_limit_in_a_statustext() -> None:
    s = MissionServer(1, capacity={MISSION: 10, FENCE: 4, RALLY: 2})
    replies = s.on_message(count(11), 0)
    assert [r.get_type() for r in replies] == ["STATUSTEXT", "MISSION_ACK"]
    assert replies[0].text == "Only 10 items are supported"
    assert replies[1].type == mavlink2.MAV_MISSION_NO_SPACE
    assert kinds(s.on_message(count(3, RALLY), 0))[-1] == ("MISSION_ACK", 4)
    assert kinds(s.on_message(count(10), 0)) == [("MISSION_REQUEST", 0)]


def test_boot_delay_answers_no_space_with_only_0_items_then_works() -> None:
    s = MissionServer(1, boot_s=100.0, boot_delay_s=3.0)
    replies = s.on_message(count(2), 102.9)
    assert [r.get_type() for r in replies] == ["STATUSTEXT", "MISSION_ACK"]
    assert replies[0].text == "Only 0 items are supported"
    assert replies[0].severity == mavlink2.MAV_SEVERITY_WARNING
    assert replies[1].type == mavlink2.MAV_MISSION_NO_SPACE
    assert kinds(s.on_message(count(2), 103.0)) == [("MISSION_REQUEST", 0)]


def test_denied_while_the_vehicle_says_so_but_fence_still_accepted() -> None:
    flying = {"auto": True}
    s = MissionServer(1, upload_denied=lambda t: t == MISSION and flying["auto"])
    assert kinds(s.on_message(count(2), 0)) == [("MISSION_ACK", mavlink2.MAV_MISSION_DENIED)]
    clear = wire(mavlink2.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert kinds(s.on_message(clear, 0)) == [("MISSION_ACK", mavlink2.MAV_MISSION_DENIED)]
    assert kinds(s.on_message(count(1, FENCE), 0)) == [("MISSION_REQUEST", 0)]
    flying["auto"] = False
    s.on_message(wire(mavlink2.MAVLink_mission_ack_message(1, 1, 15, FENCE)), 0)  # GCS cancels
    assert not s.receiving
    assert kinds(s.on_message(count(2), 0)) == [("MISSION_REQUEST", 0)]


def test_rerequests_every_second_then_cancels_after_8_s_of_silence() -> None:
    s = MissionServer(1)
    s.on_message(count(3), 10.0)
    assert kinds(s.on_message(item(0), 10.5)) == [("MISSION_REQUEST", 1)]
    assert s.on_tick(11.4) == []
    assert kinds(s.on_tick(11.5)) == [("MISSION_REQUEST", 1)]
    assert s.on_tick(12.0) == []
    assert kinds(s.on_tick(12.5)) == [("MISSION_REQUEST", 1)]
    # A duplicate is not progress: the 8 s count from the last accepted item.
    s.on_message(item(0), 15.0)
    times = [13.5, 14.5, 15.5, 16.5, 17.5]
    assert all(kinds(s.on_tick(t)) == [("MISSION_REQUEST", 1)] for t in times)
    assert s.on_tick(18.4) == []
    assert kinds(s.on_tick(18.5)) == [("MISSION_ACK", mavlink2.MAV_MISSION_OPERATION_CANCELLED)]
    assert not s.receiving
    assert s.on_tick(30.0) == []
    assert s.on_message(item(1), 30.0) == []  # a late item of a dead transfer is ignored


def test_lost_final_ack_is_repeated_when_the_last_item_comes_again() -> None:
    s = MissionServer(1)
    upload(s, [item(0), item(1)])
    assert kinds(s.on_message(item(1), 1.0)) == [("MISSION_ACK", 0)]


def test_second_gcs_is_denied_while_an_upload_is_in_progress() -> None:
    s = MissionServer(1)
    s.on_message(count(2), 0)
    other = wire(mavlink2.MAVLink_mission_count_message(1, 1, 2, 0), src=(200, 1))
    replies = s.on_message(other, 0)
    assert kinds(replies) == [("MISSION_ACK", mavlink2.MAV_MISSION_DENIED)]
    assert replies[0].target_system == 200
    assert s.receiving


@pytest.mark.parametrize("mtype,command", [(FENCE, 5001), (FENCE, 5002), (RALLY, 5100)])
def test_fence_and_rally_round_trip_as_given(mtype: int, command: int) -> None:
    s = MissionServer(1)
    sent = [item(i, command, frame=5, lat=LAT + i * 1e-4, lon=LON - i * 1e-4, alt=i * 1.5,
                 params=(4, 0, 0, 0), mtype=mtype) for i in range(4)]
    assert kinds(upload(s, sent, mtype=mtype))[-1] == ("MISSION_ACK", 0)
    got = download(s, mtype)
    fields = ("seq", "frame", "command", "param1", "param2", "x", "y", "z", "mission_type")
    assert [[getattr(m, f) for f in fields] for m in got] == [
        [getattr(m, f) for f in fields] for m in sent]
    assert len(s.items(MISSION)) == 1  # only home: lists are separate


def test_clear_all_keeps_home_and_request_past_the_end_is_an_error() -> None:
    s = MissionServer(1)
    upload(s, [item(i) for i in range(4)])
    upload(s, [item(0, 5100, mtype=RALLY)], mtype=RALLY)
    clear = wire(mavlink2.MAVLink_mission_clear_all_message(1, 1, MISSION))
    assert kinds(s.on_message(clear, 0)) == [("MISSION_ACK", 0)]
    assert [it.seq for it in s.items()] == [0]
    assert len(s.items(RALLY)) == 1
    req = wire(mavlink2.MAVLink_mission_request_int_message(1, 1, 1, MISSION))
    assert kinds(s.on_message(req, 0)) == [("MISSION_ACK", mavlink2.MAV_MISSION_INVALID_SEQUENCE)]
    assert s.mission_total() == 0


def test_old_mission_request_is_answered_with_mission_item_int() -> None:
    s = MissionServer(1)
    upload(s, [item(0), item(1)])
    (m,) = s.on_message(wire(mavlink2.MAVLink_mission_request_message(1, 1, 1, MISSION)), 0)
    assert m.get_type() == "MISSION_ITEM_INT" and m.seq == 1


def test_messages_for_another_system_are_ignored() -> None:
    s = MissionServer(1)
    assert s.on_message(wire(mavlink2.MAVLink_mission_count_message(2, 1, 3, 0)), 0) == []


def test_normalise_leaves_unknown_commands_alone() -> None:
    it = Item(seq=3, frame=6, command=31000, param1=1.5, param2=2.5, x=1, y=2, z=3.0, current=1)
    n = ardupilot_normalised(it)
    assert (n.frame, n.param1, n.param2, n.x, n.y, n.current) == (3, 1.5, 2.5, 1, 2, 0)
