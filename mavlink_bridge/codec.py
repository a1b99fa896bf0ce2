"""MAVLink 2 bytes <-> our message values; the only module of the bridge that imports pymavlink.

Degrees become 1e7 integers (and metres millimetres, m/s cm/s) here and nowhere else.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from mavlink_bridge.messages import (
    Address,
    BatteryStatus,
    CommandAck,
    CommandLong,
    CommandResult,
    GlobalPositionInt,
    Heartbeat,
    Message,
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
from mavlink_bridge.mission import MissionItem, MissionType

SIGNING_KEY_BYTES = 32
# Signing timestamps count 10 us ticks since 2015-01-01 00:00 UTC (the MAVLink 2 epoch).
_SIGNING_EPOCH_UNIX_S = 1420070400
_TICKS_PER_S = 100_000

# Frames whose x/y are latitude/longitude: MISSION_ITEM_INT carries them as degrees * 1e7.
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
# Local and body frames: MISSION_ITEM_INT carries x/y as metres * 1e4 (MAVLink spec).
LOCAL_FRAMES = frozenset({1, 4, 7, 8, 9, 12, 20, 21})
_DEG_SCALE = 1e7
_LOCAL_SCALE = 1e4
_INT32_MAX = 2**31 - 1
_UINT16_UNKNOWN = 65535
_INT16_UNKNOWN = 32767
_STATUSTEXT_BYTES = 50
# A BATTERY_STATUS cell field holds at most 65534 mV; bigger packs spill into further cells.
_CELL_MAX_MV = 65534


class CodecError(ValueError):
    """A message value that cannot be put on the wire (a field out of its MAVLink range)."""


def _mission_type(value: int) -> MissionType | int:
    try:
        return MissionType(value)
    except ValueError:
        return value


def _mission_result(value: int) -> MissionResult | int:
    try:
        return MissionResult(value)
    except ValueError:
        return value


def _command_result(value: int) -> CommandResult | int:
    try:
        return CommandResult(value)
    except ValueError:
        return value


def _xy_to_wire(value: float, frame: int, field: str) -> int:
    """x/y of a MISSION_ITEM_INT: scaled by frame, then checked against int32."""
    if frame in GLOBAL_FRAMES:
        scaled = value * _DEG_SCALE
    elif frame in LOCAL_FRAMES:
        scaled = value * _LOCAL_SCALE
    else:
        # MAV_FRAME_MISSION and friends: x/y are plain param5/param6 (ArduPilot, MAVSDK agree).
        scaled = value
    if not math.isfinite(scaled) or abs(round(scaled)) > _INT32_MAX:
        raise CodecError(f"MissionItem.{field} = {value!r} does not fit MISSION_ITEM_INT "
                         f"in frame {frame}")
    return int(round(scaled))


def _xy_from_wire(value: int, frame: int) -> float:
    if frame in GLOBAL_FRAMES:
        return value / _DEG_SCALE
    if frame in LOCAL_FRAMES:
        return value / _LOCAL_SCALE
    return float(value)


def _unknown_if(value: int, unknown: int, scale: float) -> float | None:
    return None if value == unknown else value * scale


def _or(value: float | None, unknown: int, scale: float) -> int:
    return unknown if value is None else int(round(value * scale))


class Codec:
    """Encodes our message values as MAVLink 2 packets and decodes a byte stream back.

    One codec serves one end of one link: `decode` keeps partial packets between calls, and
    with a `signing_key` every outgoing packet is signed and every incoming packet must carry
    a good signature with an advancing timestamp (pymavlink's `MAVLink.signing` does the
    arithmetic). The packet header's sender is each message's `address.source_*`;
    `system_id` / `component_id` are who this end is, used by `address()`.
    """

    def __init__(self, system_id: int = 255, component_id: int = 190,
                 signing_key: bytes | None = None, link_id: int = 0,
                 *, initial_timestamp: int | None = None) -> None:
        if signing_key is not None and len(signing_key) != SIGNING_KEY_BYTES:
            raise ValueError(f"signing_key must be {SIGNING_KEY_BYTES} bytes, "
                             f"got {len(signing_key)}")
        if not 0 <= link_id <= 255:
            raise ValueError(f"link_id must be 0..255, got {link_id}")
        self.system_id = system_id
        self.component_id = component_id
        self._mav = mavlink.MAVLink(None, system_id, component_id)
        # Bad bytes must not raise out of the parser: they become BAD_DATA and we count them.
        self._mav.robust_parsing = True
        self._seq: dict[tuple[int, int], int] = {}
        self.rejected_unsigned = 0
        self.rejected_bad_signature = 0
        self.bad_packets = 0
        self.signed = signing_key is not None
        if signing_key is not None:
            s = self._mav.signing
            s.secret_key = bytes(signing_key)
            s.sign_outgoing = True
            s.link_id = link_id
            s.allow_unsigned_callback = None
            if initial_timestamp is None:
                # Wall clock, as mavutil.setup_signing does: a receiver refuses a new stream
                # whose timestamps lag its own by more than a minute.
                now_s = max(time.time(), _SIGNING_EPOCH_UNIX_S)
                initial_timestamp = int((now_s - _SIGNING_EPOCH_UNIX_S) * _TICKS_PER_S)
            s.timestamp = initial_timestamp

    @property
    def signing_timestamp(self) -> int:
        """The timestamp (10 us ticks since 2015) the next signed packet will carry."""
        return int(self._mav.signing.timestamp)

    def address(self, target_system: int, target_component: int = 0) -> Address:
        """An address from this end to the given target."""
        return Address(self.system_id, self.component_id, target_system, target_component)

    # --- encoding ---

    def encode(self, msg: Message) -> bytes:
        """One MAVLink 2 packet (signed when the codec has a key) carrying `msg`."""
        builder = _ENCODERS.get(type(msg))
        if builder is None:
            raise CodecError(f"cannot encode {type(msg).__name__}")
        wire = builder(self._mav, msg)
        a = msg.address
        key = (a.source_system, a.source_component)
        mav = self._mav
        mav.srcSystem, mav.srcComponent = key
        mav.seq = self._seq.get(key, 0)
        try:
            packet = wire.pack(mav)
        except Exception as exc:  # struct.error and friends: a field outside its wire type
            raise CodecError(f"cannot encode {msg!r}: {exc}") from exc
        # Sequence numbers count per sender so a receiver's loss statistics stay meaningful.
        self._seq[key] = (mav.seq + 1) % 256
        return packet

    # --- decoding ---

    def decode(self, data: bytes) -> list[Message]:
        """Feed any chunk of the stream; returns the messages it completed, in order.

        Corrupt packets, and (when signing) unsigned or badly signed ones, are dropped and
        counted; valid messages we have no type for come back as `OtherMessage`.
        """
        out: list[Message] = []
        mav = self._mav
        chunk: bytes = data
        while True:
            bad_before = mav.signing.badsig_count
            wire = mav.parse_char(chunk)
            chunk = b""
            if wire is None:
                return out
            if wire.get_type() == "BAD_DATA":
                if mav.signing.badsig_count > bad_before:
                    self.rejected_bad_signature += 1
                elif self.signed and "signature" in str(getattr(wire, "reason", "")).lower():
                    self.rejected_unsigned += 1
                else:
                    self.bad_packets += 1
                continue
            value = self._to_value(wire)
            if value is not None:
                out.append(value)

    def _to_value(self, wire: Any) -> Message | None:
        header = wire.get_header()
        target_system = getattr(wire, "target_system", 0)
        target_component = getattr(wire, "target_component", 0)
        address = Address(header.srcSystem, header.srcComponent, target_system,
                          target_component)
        name = wire.get_type()
        builder = _DECODERS.get(name)
        if builder is None:
            return OtherMessage(address, name)
        return builder(address, wire)


# --- value -> pymavlink message ---

def _enc_mission_item(mav: Any, m: MissionItemMessage) -> Any:
    it = m.item
    a = m.address
    return mav.mission_item_int_encode(
        a.target_system, a.target_component, it.seq, int(it.frame), int(it.command),
        it.current, it.autocontinue, it.param1, it.param2, it.param3, it.param4,
        _xy_to_wire(it.x_lat_deg, it.frame, "x_lat_deg"),
        _xy_to_wire(it.y_lon_deg, it.frame, "y_lon_deg"), it.z_m, int(it.mission_type))


def _enc_request(mav: Any, m: MissionRequest) -> Any:
    a = m.address
    encode = mav.mission_request_encode if m.legacy else mav.mission_request_int_encode
    return encode(a.target_system, a.target_component, m.seq, int(m.mission_type))


def _enc_statustext(mav: Any, m: StatusText) -> Any:
    # One STATUSTEXT holds 50 bytes; longer text would need chunking, which no caller sends.
    text = m.text.encode("ascii", errors="replace")[:_STATUSTEXT_BYTES]
    return mav.statustext_encode(m.severity, text)


def _enc_global_position(mav: Any, m: GlobalPositionInt) -> Any:
    return mav.global_position_int_encode(
        m.time_boot_ms, int(round(m.lat_deg * _DEG_SCALE)), int(round(m.lon_deg * _DEG_SCALE)),
        int(round(m.alt_amsl_m * 1000)), int(round(m.relative_alt_m * 1000)),
        int(round(m.vx_mps * 100)), int(round(m.vy_mps * 100)), int(round(m.vz_mps * 100)),
        _UINT16_UNKNOWN if m.heading_deg is None else int(round(m.heading_deg * 100)) % 36000)


def _enc_sys_status(mav: Any, m: SysStatus) -> Any:
    return mav.sys_status_encode(
        0, 0, 0, 0, _or(m.voltage_v, _UINT16_UNKNOWN, 1000), _or(m.current_a, -1, 100),
        -1 if m.battery_remaining_pct is None else m.battery_remaining_pct, 0, 0, 0, 0, 0, 0)


def _enc_battery_status(mav: Any, m: BatteryStatus) -> Any:
    cells = [_UINT16_UNKNOWN] * 10
    if m.voltage_v is not None:
        remaining_mv = int(round(m.voltage_v * 1000))
        for k in range(10):
            cells[k] = min(remaining_mv, _CELL_MAX_MV)
            remaining_mv -= cells[k]
            if remaining_mv <= 0:
                break
    return mav.battery_status_encode(
        m.battery_id, 0, 0, _or(m.temperature_c, _INT16_UNKNOWN, 100), cells,
        _or(m.current_a, -1, 100), _or(m.consumed_mah, -1, 1), -1,
        -1 if m.remaining_pct is None else m.remaining_pct)


_ENCODERS: dict[type, Callable[[Any, Any], Any]] = {
    MissionItemMessage: _enc_mission_item,
    MissionRequest: _enc_request,
    MissionCount: lambda mav, m: mav.mission_count_encode(
        m.address.target_system, m.address.target_component, m.count, int(m.mission_type)),
    MissionRequestList: lambda mav, m: mav.mission_request_list_encode(
        m.address.target_system, m.address.target_component, int(m.mission_type)),
    MissionAck: lambda mav, m: mav.mission_ack_encode(
        m.address.target_system, m.address.target_component, int(m.result),
        int(m.mission_type)),
    MissionClearAll: lambda mav, m: mav.mission_clear_all_encode(
        m.address.target_system, m.address.target_component, int(m.mission_type)),
    MissionSetCurrent: lambda mav, m: mav.mission_set_current_encode(
        m.address.target_system, m.address.target_component, m.seq),
    MissionCurrent: lambda mav, m: mav.mission_current_encode(m.seq, m.total, m.mission_state),
    StatusText: _enc_statustext,
    Heartbeat: lambda mav, m: mav.heartbeat_encode(
        m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status, m.mavlink_version),
    CommandLong: lambda mav, m: mav.command_long_encode(
        m.address.target_system, m.address.target_component, int(m.command), m.confirmation,
        m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7),
    CommandAck: lambda mav, m: mav.command_ack_encode(
        int(m.command), int(m.result), 0, 0, m.address.target_system,
        m.address.target_component),
    GlobalPositionInt: _enc_global_position,
    MissionItemReached: lambda mav, m: mav.mission_item_reached_encode(m.seq),
    SysStatus: _enc_sys_status,
    BatteryStatus: _enc_battery_status,
    SetMode: lambda mav, m: mav.set_mode_encode(m.address.target_system, m.base_mode,
                                                m.custom_mode),
}


# --- pymavlink message -> value ---

def _dec_item_int(a: Address, w: Any) -> MissionItemMessage:
    return MissionItemMessage(a, MissionItem(
        seq=w.seq, command=w.command, frame=w.frame, param1=w.param1, param2=w.param2,
        param3=w.param3, param4=w.param4, x_lat_deg=_xy_from_wire(w.x, w.frame),
        y_lon_deg=_xy_from_wire(w.y, w.frame), z_m=w.z, autocontinue=w.autocontinue,
        current=w.current, mission_type=_mission_type(w.mission_type)))


def _dec_item_float(a: Address, w: Any) -> MissionItemMessage:
    # The old MISSION_ITEM already carries degrees (or metres) as floats.
    return MissionItemMessage(a, MissionItem(
        seq=w.seq, command=w.command, frame=w.frame, param1=w.param1, param2=w.param2,
        param3=w.param3, param4=w.param4, x_lat_deg=float(w.x), y_lon_deg=float(w.y), z_m=w.z,
        autocontinue=w.autocontinue, current=w.current,
        mission_type=_mission_type(w.mission_type)))


def _dec_global_position(a: Address, w: Any) -> GlobalPositionInt:
    return GlobalPositionInt(
        a, w.time_boot_ms, w.lat / _DEG_SCALE, w.lon / _DEG_SCALE, w.alt / 1000.0,
        w.relative_alt / 1000.0, w.vx / 100.0, w.vy / 100.0, w.vz / 100.0,
        _unknown_if(w.hdg, _UINT16_UNKNOWN, 0.01))


def _dec_sys_status(a: Address, w: Any) -> SysStatus:
    return SysStatus(a, _unknown_if(w.voltage_battery, _UINT16_UNKNOWN, 0.001),
                     _unknown_if(w.current_battery, -1, 0.01),
                     None if w.battery_remaining == -1 else w.battery_remaining)


def _dec_battery_status(a: Address, w: Any) -> BatteryStatus:
    cells = [v for v in list(w.voltages) + list(getattr(w, "voltages_ext", []))
             if v not in (_UINT16_UNKNOWN, 0)]
    return BatteryStatus(
        a, w.id, sum(cells) / 1000.0 if cells else None, _unknown_if(w.current_battery, -1, 0.01),
        _unknown_if(w.current_consumed, -1, 1.0),
        None if w.battery_remaining == -1 else w.battery_remaining,
        _unknown_if(w.temperature, _INT16_UNKNOWN, 0.01))


_DECODERS: dict[str, Callable[[Address, Any], Message]] = {
    "MISSION_ITEM_INT": _dec_item_int,
    "MISSION_ITEM": _dec_item_float,
    "MISSION_REQUEST_INT": lambda a, w: MissionRequest(a, w.seq, _mission_type(w.mission_type)),
    "MISSION_REQUEST": lambda a, w: MissionRequest(a, w.seq, _mission_type(w.mission_type),
                                                   legacy=True),
    "MISSION_COUNT": lambda a, w: MissionCount(a, w.count, _mission_type(w.mission_type)),
    "MISSION_REQUEST_LIST": lambda a, w: MissionRequestList(a, _mission_type(w.mission_type)),
    "MISSION_ACK": lambda a, w: MissionAck(a, _mission_result(w.type),
                                           _mission_type(w.mission_type)),
    "MISSION_CLEAR_ALL": lambda a, w: MissionClearAll(a, _mission_type(w.mission_type)),
    "MISSION_SET_CURRENT": lambda a, w: MissionSetCurrent(a, w.seq),
    "MISSION_CURRENT": lambda a, w: MissionCurrent(a, w.seq, w.total, w.mission_state),
    "STATUSTEXT": lambda a, w: StatusText(a, w.severity, w.text),
    "HEARTBEAT": lambda a, w: Heartbeat(a, w.type, w.autopilot, w.base_mode, w.custom_mode,
                                        w.system_status, w.mavlink_version),
    "COMMAND_LONG": lambda a, w: CommandLong(a, w.command, w.param1, w.param2, w.param3,
                                             w.param4, w.param5, w.param6, w.param7,
                                             w.confirmation),
    "COMMAND_ACK": lambda a, w: CommandAck(a, w.command, _command_result(w.result)),
    "GLOBAL_POSITION_INT": _dec_global_position,
    "MISSION_ITEM_REACHED": lambda a, w: MissionItemReached(a, w.seq),
    "SYS_STATUS": _dec_sys_status,
    "BATTERY_STATUS": _dec_battery_status,
    "SET_MODE": lambda a, w: SetMode(a, w.base_mode, w.custom_mode),
}
