"""Codec: MAVLink 2 bytes <-> message values, stream parsing, 1e7 quantisation, signing."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge.codec import Codec, CodecError
from mavlink_bridge.messages import (
    Address,
    BatteryStatus,
    CommandAck,
    CommandLong,
    CommandResult,
    GlobalPositionInt,
    Heartbeat,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemMessage,
    MissionItemReached,
    MissionRequest,
    MissionRequestList,
    MissionResult,
    MissionSetCurrent,
    OtherMessage,
    SetMode,
    StatusText,
    SysStatus,
)
from mavlink_bridge.mission import Command, Frame, MissionItem, MissionType

GCS_TO_VEHICLE = Address(255, 190, 1, 1)
VEHICLE_BROADCAST = Address(1, 1, 0, 0)
KEY = bytes(range(32))

# Values chosen exactly representable as float32 so equality after the wire is exact.
ROUND_TRIP = [
    MissionCount(GCS_TO_VEHICLE, 42, MissionType.FENCE),
    MissionRequestList(GCS_TO_VEHICLE, MissionType.RALLY),
    MissionRequest(GCS_TO_VEHICLE, 7),
    MissionRequest(GCS_TO_VEHICLE, 7, MissionType.FENCE, legacy=True),
    MissionItemMessage(GCS_TO_VEHICLE, MissionItem(
        3, Command.NAV_WAYPOINT, Frame.GLOBAL_RELATIVE_ALT_INT, 0.0, 2.0, 0.0, 0.0,
        47.397742, 8.545594, 30.5)),
    MissionItemMessage(GCS_TO_VEHICLE, MissionItem(
        2, Command.DO_CHANGE_SPEED, Frame.MISSION, 1.0, 10.0, -1.0, 0.0, 0.0, 0.0, 0.0)),
    MissionItemMessage(GCS_TO_VEHICLE, MissionItem(
        0, Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION, Frame.GLOBAL, 4.0, 0.0, 0.0, 0.0,
        -33.8688197, 151.2092955, 0.0, autocontinue=0, current=1,
        mission_type=MissionType.FENCE)),
    MissionAck(GCS_TO_VEHICLE, MissionResult.INVALID_SEQUENCE, MissionType.MISSION),
    MissionClearAll(GCS_TO_VEHICLE, MissionType.FENCE),
    MissionSetCurrent(GCS_TO_VEHICLE, 5),
    MissionCurrent(VEHICLE_BROADCAST, 4, 17, 3),
    StatusText(VEHICLE_BROADCAST, 4, "Only 0 items are supported"),
    Heartbeat(VEHICLE_BROADCAST, 2, 3, 128 | 89, 3, 4, 3),
    CommandLong(GCS_TO_VEHICLE, 400, 1.0, 21196.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1),
    CommandAck(Address(1, 1, 255, 190), 400, CommandResult.TEMPORARILY_REJECTED),
    GlobalPositionInt(VEHICLE_BROADCAST, 123456, 47.3977421, -122.0312345, 512.345, 24.5,
                      1.25, -2.5, 0.75, 359.99),
    GlobalPositionInt(VEHICLE_BROADCAST, 1, 0.0, 0.0, 0.0, 0.0, heading_deg=None),
    MissionItemReached(VEHICLE_BROADCAST, 9),
    SysStatus(VEHICLE_BROADCAST, 12.6, 3.25, 80),
    SysStatus(VEHICLE_BROADCAST, None, None, None),
    BatteryStatus(VEHICLE_BROADCAST, 1, 70.2, 5.5, 100.0, 50, 25.5),
    BatteryStatus(VEHICLE_BROADCAST, 0, None),
    SetMode(Address(255, 190, 1, 0), 1, 3),
]


@pytest.mark.parametrize("msg", ROUND_TRIP, ids=lambda m: type(m).__name__)
def test_encode_then_decode_gives_the_same_value(msg: object) -> None:
    sender = Codec()
    receiver = Codec(1, 1)
    assert receiver.decode(sender.encode(msg)) == [msg]
    assert receiver.bad_packets == 0


def test_stream_split_into_any_chunks_keeps_partial_packets() -> None:
    sender = Codec()
    stream = b"".join(sender.encode(m) for m in ROUND_TRIP)
    for chunk_size in (1, 3, 7, 64, len(stream)):
        receiver = Codec(1, 1)
        decoded = []
        for start in range(0, len(stream), chunk_size):
            decoded += receiver.decode(stream[start:start + chunk_size])
        assert decoded == ROUND_TRIP


def test_garbage_between_packets_is_skipped_and_counted() -> None:
    sender = Codec()
    hb = Heartbeat(VEHICLE_BROADCAST, 2, 3, 0, 0, 3)
    packet = sender.encode(hb)
    corrupt = bytearray(sender.encode(hb))
    corrupt[-1] ^= 0xFF  # break the CRC
    receiver = Codec(1, 1)
    got = receiver.decode(b"\x00\x11junk" + packet + bytes(corrupt) + packet)
    assert got == [hb, hb]
    assert receiver.bad_packets == 2  # the junk prefix and the bad CRC


def test_heartbeat_armed_is_bit_128_of_base_mode() -> None:
    assert Heartbeat(VEHICLE_BROADCAST, 2, 3, 128 | 1, 0, 4).armed
    assert not Heartbeat(VEHICLE_BROADCAST, 2, 3, 127, 0, 4).armed


def _wire(packet: bytes) -> mavlink.MAVLink_message:
    mav = mavlink.MAVLink(None)
    msgs = mav.parse_buffer(packet)
    assert msgs is not None and len(msgs) == 1
    return msgs[0]


def test_mission_item_int_carries_global_degrees_as_1e7_integers() -> None:
    item = MissionItem(1, Command.NAV_WAYPOINT, Frame.GLOBAL_INT, x_lat_deg=47.39774216,
                       y_lon_deg=-8.54559449, z_m=500.0)
    wire = _wire(Codec().encode(MissionItemMessage(GCS_TO_VEHICLE, item)))
    assert wire.get_type() == "MISSION_ITEM_INT"
    assert (wire.x, wire.y) == (473977422, -85455945)
    back = Codec().decode(Codec().encode(MissionItemMessage(GCS_TO_VEHICLE, item)))[0]
    assert back.item.x_lat_deg == 47.3977422
    assert abs(back.item.x_lat_deg - item.x_lat_deg) <= 0.5e-7


def test_mission_frame_keeps_x_y_as_plain_numbers() -> None:
    item = MissionItem(2, Command.DO_CHANGE_SPEED, Frame.MISSION, 1.0, 10.0, -1.0,
                       x_lat_deg=5.0, y_lon_deg=-3.0)
    wire = _wire(Codec().encode(MissionItemMessage(GCS_TO_VEHICLE, item)))
    assert (wire.x, wire.y, wire.frame) == (5, -3, 2)


def test_local_frame_x_y_are_metres_times_1e4() -> None:
    item = MissionItem(1, Command.NAV_WAYPOINT, 1, x_lat_deg=12.3456, y_lon_deg=-0.5)
    packet = Codec().encode(MissionItemMessage(GCS_TO_VEHICLE, item))
    wire = _wire(packet)
    assert (wire.x, wire.y) == (123456, -5000)
    assert Codec().decode(packet)[0].item == item


def test_latitude_out_of_int32_range_is_refused() -> None:
    item = MissionItem(1, Command.NAV_WAYPOINT, Frame.GLOBAL_INT, x_lat_deg=215.0)
    with pytest.raises(CodecError, match="x_lat_deg"):
        Codec().encode(MissionItemMessage(GCS_TO_VEHICLE, item))


def test_legacy_float_mission_item_and_request_decode() -> None:
    mav = mavlink.MAVLink(None, 1, 1)
    item = mav.mission_item_encode(255, 190, 4, 3, 16, 0, 1, 0.0, 2.0, 0.0, 0.0,
                                   47.25, 8.5, 25.0, 0).pack(mav)
    request = mav.mission_request_encode(255, 190, 4, 1).pack(mav)
    got = Codec().decode(item + request)
    assert got == [
        MissionItemMessage(Address(1, 1, 255, 190), MissionItem(
            4, 16, 3, 0.0, 2.0, 0.0, 0.0, 47.25, 8.5, 25.0)),
        MissionRequest(Address(1, 1, 255, 190), 4, MissionType.FENCE, legacy=True),
    ]


def test_legacy_request_encodes_as_mission_request() -> None:
    codec = Codec()
    assert _wire(codec.encode(MissionRequest(GCS_TO_VEHICLE, 1, legacy=True))).get_type() \
        == "MISSION_REQUEST"
    assert _wire(codec.encode(MissionRequest(GCS_TO_VEHICLE, 1))).get_type() \
        == "MISSION_REQUEST_INT"


def test_unknown_to_us_message_comes_back_as_other_message() -> None:
    mav = mavlink.MAVLink(None, 3, 1)
    packet = mav.attitude_encode(10, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0).pack(mav)
    assert Codec().decode(packet) == [OtherMessage(Address(3, 1, 0, 0), "ATTITUDE")]


def test_units_on_the_wire() -> None:
    msg = GlobalPositionInt(VEHICLE_BROADCAST, 5, 1.0, 2.0, 100.25, 10.5, 1.0, 2.0, -3.0, 90.0)
    wire = _wire(Codec().encode(msg))
    assert (wire.lat, wire.lon, wire.alt, wire.relative_alt) == (10000000, 20000000, 100250,
                                                                10500)
    assert (wire.vx, wire.vy, wire.vz, wire.hdg) == (100, 200, -300, 9000)
    status = _wire(Codec().encode(SysStatus(VEHICLE_BROADCAST, None, None, None)))
    assert (status.voltage_battery, status.current_battery, status.battery_remaining) \
        == (65535, -1, -1)


def test_sequence_numbers_advance_per_sender() -> None:
    codec = Codec()
    seqs = [_wire(codec.encode(MissionItemReached(VEHICLE_BROADCAST, k))).get_seq()
            for k in range(3)]
    other = _wire(codec.encode(MissionItemReached(Address(2, 1, 0, 0), 0))).get_seq()
    assert seqs == [0, 1, 2]
    assert other == 0


def test_status_text_longer_than_50_bytes_is_cut_to_fit() -> None:
    msg = StatusText(VEHICLE_BROADCAST, 6, "x" * 80)
    assert Codec().decode(Codec().encode(msg)) == [StatusText(VEHICLE_BROADCAST, 6, "x" * 50)]


@settings(max_examples=200, deadline=None)
@given(lat=st.floats(-90, 90), lon=st.floats(-180, 180),
       alt=st.floats(-500, 10000, width=32), frame=st.sampled_from([0, 3, 5, 6, 10, 11]))
def test_global_item_quantisation_is_within_half_a_1e7_step(lat: float, lon: float,
                                                            alt: float, frame: int) -> None:
    item = MissionItem(1, Command.NAV_WAYPOINT, frame, x_lat_deg=lat, y_lon_deg=lon, z_m=alt)
    back = Codec().decode(Codec().encode(MissionItemMessage(GCS_TO_VEHICLE, item)))[0].item
    assert abs(back.x_lat_deg - lat) <= 0.5e-7 + 1e-12
    assert abs(back.y_lon_deg - lon) <= 0.5e-7 + 1e-12
    assert back.z_m == alt
    assert back.frame == frame


# --- signing ---

def _timestamp(packet: bytes) -> int:
    """The 48-bit signing timestamp of a signed MAVLink 2 packet."""
    low, high = struct.unpack("<IH", packet[-12:-6])
    return low + (high << 32)


def test_signed_codecs_with_the_same_key_talk() -> None:
    gcs = Codec(signing_key=KEY, link_id=1)
    vehicle = Codec(1, 1, signing_key=KEY)
    msgs = [MissionCount(GCS_TO_VEHICLE, 3), MissionRequestList(GCS_TO_VEHICLE)]
    packets = [gcs.encode(m) for m in msgs]
    for p in packets:
        assert p[2] & mavlink.MAVLINK_IFLAG_SIGNED
        assert p[-13] == 1  # link id
    assert vehicle.decode(b"".join(packets)) == msgs
    reply = MissionAck(GCS_TO_VEHICLE.reply(), MissionResult.ACCEPTED)
    assert gcs.decode(vehicle.encode(reply)) == [reply]
    assert (vehicle.rejected_unsigned, vehicle.rejected_bad_signature) == (0, 0)


def test_signing_timestamps_advance_with_every_packet() -> None:
    gcs = Codec(signing_key=KEY, initial_timestamp=1000)
    stamps = [_timestamp(gcs.encode(MissionSetCurrent(GCS_TO_VEHICLE, k))) for k in range(4)]
    assert stamps == [1000, 1001, 1002, 1003]
    assert gcs.signing_timestamp == 1004


def test_default_signing_timestamp_follows_the_wall_clock_since_2015() -> None:
    import time
    expected = (time.time() - 1420070400) * 100_000
    assert abs(Codec(signing_key=KEY).signing_timestamp - expected) < 100_000 * 60


def test_wrong_key_is_refused_and_counted() -> None:
    gcs = Codec(signing_key=KEY)
    vehicle = Codec(1, 1, signing_key=bytes(32))
    assert vehicle.decode(gcs.encode(MissionCount(GCS_TO_VEHICLE, 3))) == []
    assert (vehicle.rejected_bad_signature, vehicle.rejected_unsigned) == (1, 0)


def test_unsigned_packet_is_refused_by_a_signing_codec() -> None:
    vehicle = Codec(1, 1, signing_key=KEY)
    packets = Codec().encode(MissionCount(GCS_TO_VEHICLE, 3)) * 2
    assert vehicle.decode(packets) == []
    assert (vehicle.rejected_unsigned, vehicle.rejected_bad_signature) == (2, 0)


def test_tampered_signed_packet_is_refused() -> None:
    gcs = Codec(signing_key=KEY)
    packet = bytearray(gcs.encode(MissionCount(GCS_TO_VEHICLE, 3)))
    packet[-1] ^= 0x01  # flip a signature bit; the CRC still matches
    vehicle = Codec(1, 1, signing_key=KEY)
    assert vehicle.decode(bytes(packet)) == []
    assert vehicle.rejected_bad_signature == 1


def test_replayed_signed_packet_is_refused() -> None:
    gcs = Codec(signing_key=KEY)
    packet = gcs.encode(MissionClearAll(GCS_TO_VEHICLE))
    vehicle = Codec(1, 1, signing_key=KEY)
    assert vehicle.decode(packet) == [MissionClearAll(GCS_TO_VEHICLE)]
    assert vehicle.decode(packet) == []  # same timestamp again: a replay
    assert vehicle.rejected_bad_signature == 1


def test_a_codec_without_a_key_accepts_signed_packets() -> None:
    msg = MissionCount(GCS_TO_VEHICLE, 3)
    assert Codec(1, 1).decode(Codec(signing_key=KEY).encode(msg)) == [msg]


def test_signing_key_must_be_32_bytes() -> None:
    with pytest.raises(ValueError, match="32 bytes"):
        Codec(signing_key=b"short")


def test_nan_params_survive_the_wire() -> None:
    item = MissionItem(1, Command.NAV_WAYPOINT, param4=math.nan, x_lat_deg=1.0)
    back = Codec().decode(Codec().encode(MissionItemMessage(GCS_TO_VEHICLE, item)))[0].item
    assert math.isnan(back.param4)
