"""Vehicle-side mission transfer (MISSION, FENCE, RALLY) as a state machine without I/O.

Messages in and out are pymavlink message objects; time is passed in by the caller, so every
retry and timeout can be driven by a fake clock. The ArduPilot flavour reproduces what
ArduCopter does on the wire (old MISSION_REQUEST, non-atomic writes, seq 0 reserved for home,
download normalisation); the PX4 flavour asks with MISSION_REQUEST_INT and replaces a list
only once the whole upload has arrived.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from enum import StrEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

MISSION = mavlink2.MAV_MISSION_TYPE_MISSION
FENCE = mavlink2.MAV_MISSION_TYPE_FENCE
RALLY = mavlink2.MAV_MISSION_TYPE_RALLY
ALL = mavlink2.MAV_MISSION_TYPE_ALL
LIST_TYPES = (MISSION, FENCE, RALLY)

REREQUEST_S = 1.0  # ArduPilot's wp_recv_timeout_ms
UPLOAD_TIMEOUT_S = 8.0  # ArduPilot's upload_timeout_ms
DEFAULT_CAPACITY = 2000

# Frames whose x/y are latitude/longitude (1e7 integers on MISSION_ITEM_INT).
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
SUPPORTED_FRAMES = GLOBAL_FRAMES | {2}
# ArduPilot stores one altitude frame per item and reports the non-INT twin.
_FRAME_TWIN = {5: 0, 6: 3, 11: 10}
# Which of param1..4 ArduCopter keeps per command, and whether it keeps a position.
_KEPT_PARAMS: dict[int, tuple[tuple[int, ...], bool]] = {
    mavlink2.MAV_CMD_NAV_WAYPOINT: ((1,), True),
    mavlink2.MAV_CMD_NAV_LOITER_UNLIM: ((), True),
    mavlink2.MAV_CMD_NAV_LOITER_TIME: ((1,), True),
    mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH: ((), False),
    mavlink2.MAV_CMD_NAV_LAND: ((1,), True),
    mavlink2.MAV_CMD_NAV_TAKEOFF: ((1,), True),
    mavlink2.MAV_CMD_DO_CHANGE_SPEED: ((1, 2, 3), False),
}
# These commands keep their param1 in a uint16 on ArduPilot, so fractions are lost.
_UINT16_PARAM1 = frozenset({mavlink2.MAV_CMD_NAV_WAYPOINT, mavlink2.MAV_CMD_NAV_TAKEOFF,
                            mavlink2.MAV_CMD_NAV_LAND, mavlink2.MAV_CMD_NAV_LOITER_TIME})


class Flavour(StrEnum):
    """Which autopilot's behaviour the mock reproduces."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"


@dataclass(frozen=True)
class Item:
    """One stored mission item in MISSION_ITEM_INT units (x/y are 1e7 degrees in global frames)."""

    seq: int
    frame: int
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    autocontinue: int = 1
    mission_type: int = MISSION

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (meaningful in global frames)."""
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (meaningful in global frames)."""
        return self.y / 1e7


def item_from_message(msg: mavlink2.MAVLink_message) -> Item:
    """Build an Item from a MISSION_ITEM_INT or a float MISSION_ITEM."""
    x, y = msg.x, msg.y
    if msg.get_type() == "MISSION_ITEM":
        if msg.frame in GLOBAL_FRAMES:
            x, y = round(msg.x * 1e7), round(msg.y * 1e7)
        else:
            x, y = int(msg.x), int(msg.y)
    return Item(seq=msg.seq, frame=msg.frame, command=msg.command, param1=msg.param1,
                param2=msg.param2, param3=msg.param3, param4=msg.param4, x=int(x), y=int(y),
                z=msg.z, current=msg.current, autocontinue=msg.autocontinue,
                mission_type=msg.mission_type)


def ardupilot_normalised(item: Item) -> Item:
    """The item as ArduCopter would hand it back on download."""
    if item.mission_type != MISSION:
        return item
    frame = _FRAME_TWIN.get(item.frame, item.frame)
    params = [item.param1, item.param2, item.param3, item.param4]
    x, y, z = item.x, item.y, round(item.z * 100.0) / 100.0  # altitude kept in cm
    kept = _KEPT_PARAMS.get(item.command)
    if kept is not None:
        params = [p if i + 1 in kept[0] else 0.0 for i, p in enumerate(params)]
        if not kept[1]:
            x, y, z = 0, 0, 0.0
    if item.command in _UINT16_PARAM1:
        params[0] = float(int(min(max(params[0], 0.0), 65535.0)))
    return replace(item, frame=frame, param1=params[0], param2=params[1], param3=params[2],
                   param4=params[3], x=x, y=y, z=z, current=0)


@dataclass
class _Upload:
    """The state of one upload in progress."""

    mission_type: int
    count: int
    partner: tuple[int, int]
    next_seq: int
    last_rx_s: float
    last_request_s: float
    staged: list[Item]


class MissionServer:
    """The vehicle's side of the MAVLink mission protocol, for all three list types."""

    def __init__(self, sysid: int, compid: int = 1, *, flavour: Flavour | str = Flavour.ARDUPILOT,
                 capacity: int | Mapping[int, int] = DEFAULT_CAPACITY, boot_s: float = 0.0,
                 boot_delay_s: float = 0.0,
                 upload_denied: Callable[[int], bool] | None = None) -> None:
        self.sysid = sysid
        self.compid = compid
        self.flavour = Flavour(flavour)
        if isinstance(capacity, int):
            self._capacity = {t: capacity for t in LIST_TYPES}
        else:
            self._capacity = {t: int(capacity.get(t, DEFAULT_CAPACITY)) for t in LIST_TYPES}
        self._ready_s = boot_s + boot_delay_s
        self._upload_denied = upload_denied or (lambda _mission_type: False)
        self._lists: dict[int, list[Item]] = {t: [] for t in LIST_TYPES}
        self._home: tuple[int, int, float] | None = None
        self._upload: _Upload | None = None
        # Remembered so a GCS that missed the final ACK and repeats the last item gets it again.
        self._last_done: tuple[int, tuple[int, int], int] | None = None
        self.changes = 0  # bumped every time a list's content changes
        if self.flavour is Flavour.ARDUPILOT:
            self._lists[MISSION].append(self._home_item())

    # --- state for the vehicle and for tests -------------------------------------------------
    @property
    def receiving(self) -> bool:
        """Whether an upload is in progress."""
        return self._upload is not None

    @property
    def has_home_slot(self) -> bool:
        """Whether seq 0 of MISSION is reserved for home (ArduPilot)."""
        return self.flavour is Flavour.ARDUPILOT

    def set_home(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
        """Set home, which ArduPilot reports as MISSION item 0."""
        self._home = (round(lat_deg * 1e7), round(lon_deg * 1e7), alt_amsl_m)
        if self.has_home_slot:
            self._lists[MISSION][0] = self._home_item()

    def items(self, mission_type: int = MISSION) -> tuple[Item, ...]:
        """The stored list, exactly as a download would return it."""
        return tuple(self._download_item(mission_type, s)
                     for s in range(len(self._lists[mission_type])))

    def flight_items(self) -> tuple[Item, ...]:
        """The MISSION items to fly, without the home slot."""
        start = 1 if self.has_home_slot else 0
        return tuple(self._lists[MISSION][start:])

    def mission_total(self) -> int:
        """MISSION_CURRENT.total: the number of items without home."""
        return len(self.flight_items())

    # --- protocol ------------------------------------------------------------------------------
    def on_message(self, msg: mavlink2.MAVLink_message, now_s: float) -> list:
        """Handle one incoming message; return the replies."""
        kind = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.sysid):
            return []
        handler = self._handlers.get(kind)
        if handler is None:
            return []
        return handler(self, msg, now_s)

    def on_tick(self, now_s: float) -> list:
        """Advance timers: re-request an unanswered item, cancel a stalled upload."""
        up = self._upload
        if up is None:
            return []
        if now_s - up.last_rx_s >= UPLOAD_TIMEOUT_S:
            self._upload = None
            return [self._ack(up.partner, mavlink2.MAV_MISSION_OPERATION_CANCELLED,
                              up.mission_type)]
        if now_s - up.last_request_s >= REREQUEST_S:
            up.last_request_s = now_s
            return [self._request(up)]
        return []

    def _on_count(self, msg: mavlink2.MAVLink_message, now_s: float) -> list:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = msg.mission_type
        if mtype not in LIST_TYPES:
            return [self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mtype)]
        if self._upload is not None:
            if self._upload.partner != partner:
                return [self._ack(partner, mavlink2.MAV_MISSION_DENIED, mtype)]
            self._upload = None  # the same GCS starting over
        if self._upload_denied(mtype):
            return [self._ack(partner, mavlink2.MAV_MISSION_DENIED, mtype)]
        capacity = self._capacity[mtype] if now_s >= self._ready_s else 0
        if msg.count > capacity:
            text = f"Only {capacity} items are supported"
            return [mavlink2.MAVLink_statustext_message(mavlink2.MAV_SEVERITY_WARNING,
                                                        text.encode()),
                    self._ack(partner, mavlink2.MAV_MISSION_NO_SPACE, mtype)]
        self._last_done = None
        if self.flavour is Flavour.ARDUPILOT:
            keep = max(msg.count, 1) if mtype == MISSION else msg.count
            del self._lists[mtype][keep:]
            self.changes += 1
        if msg.count == 0:
            if self.flavour is Flavour.PX4:
                self._lists[mtype] = []
                self.changes += 1
            return [self._ack(partner, mavlink2.MAV_MISSION_ACCEPTED, mtype)]
        self._upload = _Upload(mission_type=mtype, count=msg.count, partner=partner, next_seq=0,
                               last_rx_s=now_s, last_request_s=now_s, staged=[])
        return [self._request(self._upload)]

    def _on_item(self, msg: mavlink2.MAVLink_message, now_s: float) -> list:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        up = self._upload
        if up is None or up.partner != partner or msg.mission_type != up.mission_type:
            done = self._last_done
            if done is not None and done == (msg.mission_type, partner, msg.seq):
                return [self._ack(partner, mavlink2.MAV_MISSION_ACCEPTED, msg.mission_type)]
            return []
        if msg.seq != up.next_seq:
            return [self._ack(partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE, up.mission_type)]
        item = item_from_message(msg)
        if item.frame not in SUPPORTED_FRAMES:
            self._upload = None
            return [self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED_FRAME, up.mission_type)]
        self._store(up, item)
        up.last_rx_s = now_s
        up.next_seq += 1
        if up.next_seq < up.count:
            up.last_request_s = now_s
            return [self._request(up)]
        self._upload = None
        if self.flavour is Flavour.PX4:
            self._lists[up.mission_type] = up.staged
            self.changes += 1
        self._last_done = (up.mission_type, partner, up.count - 1)
        return [self._ack(partner, mavlink2.MAV_MISSION_ACCEPTED, up.mission_type)]

    def _store(self, up: _Upload, item: Item) -> None:
        item = replace(item, mission_type=up.mission_type)
        if self.flavour is Flavour.PX4:
            up.staged.append(item)
            return
        target = self._lists[up.mission_type]
        if up.mission_type == MISSION and item.seq == 0:
            return  # ArduPilot never lets an upload overwrite home
        if item.seq < len(target):
            target[item.seq] = item
        else:
            target.append(item)
        self.changes += 1

    def _on_ack(self, msg: mavlink2.MAVLink_message, now_s: float) -> list:
        up = self._upload
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if up is not None and up.partner == partner and msg.mission_type == up.mission_type:
            self._upload = None  # the GCS gave up on its upload
        return []

    def _on_request_list(self, msg: mavlink2.MAVLink_message, now_s: float) -> list:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = msg.mission_type
        if mtype not in LIST_TYPES:
            return [self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mtype)]
        return [mavlink2.MAVLink_mission_count_message(partner[0], partner[1],
                                                       len(self._lists[mtype]), mtype)]

    def _on_request(self, msg: mavlink2.MAVLink_message, now_s: float) -> list:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = msg.mission_type
        if mtype not in LIST_TYPES:
            return [self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mtype)]
        if msg.seq >= len(self._lists[mtype]):
            return [self._ack(partner, mavlink2.MAV_MISSION_INVALID_SEQUENCE, mtype)]
        it = self._download_item(mtype, msg.seq)
        return [mavlink2.MAVLink_mission_item_int_message(
            partner[0], partner[1], it.seq, it.frame, it.command, it.current, it.autocontinue,
            it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype)]

    def _on_clear_all(self, msg: mavlink2.MAVLink_message, now_s: float) -> list:
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = msg.mission_type
        types = LIST_TYPES if mtype == ALL else (mtype,)
        if any(t not in LIST_TYPES for t in types):
            return [self._ack(partner, mavlink2.MAV_MISSION_UNSUPPORTED, mtype)]
        if any(self._upload_denied(t) for t in types):
            return [self._ack(partner, mavlink2.MAV_MISSION_DENIED, mtype)]
        for t in types:
            keep = 1 if t == MISSION and self.has_home_slot else 0
            del self._lists[t][keep:]
        self.changes += 1
        return [self._ack(partner, mavlink2.MAV_MISSION_ACCEPTED, mtype)]

    _handlers: dict[str, Callable[[MissionServer, mavlink2.MAVLink_message, float], list]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_ACK": _on_ack,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_CLEAR_ALL": _on_clear_all,
    }

    # --- helpers ---------------------------------------------------------------------------
    def _home_item(self) -> Item:
        lat, lon, alt = self._home if self._home is not None else (0, 0, 0.0)
        return Item(seq=0, frame=mavlink2.MAV_FRAME_GLOBAL, command=mavlink2.MAV_CMD_NAV_WAYPOINT,
                    x=lat, y=lon, z=alt)

    def _download_item(self, mission_type: int, seq: int) -> Item:
        item = self._lists[mission_type][seq]
        if self.flavour is Flavour.ARDUPILOT:
            return ardupilot_normalised(item)
        return replace(item, current=0)

    def _request(self, up: _Upload) -> mavlink2.MAVLink_message:
        if self.flavour is Flavour.ARDUPILOT:
            return mavlink2.MAVLink_mission_request_message(up.partner[0], up.partner[1],
                                                            up.next_seq, up.mission_type)
        return mavlink2.MAVLink_mission_request_int_message(up.partner[0], up.partner[1],
                                                            up.next_seq, up.mission_type)

    def _ack(self, partner: tuple[int, int], result: int,
             mission_type: int) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_mission_ack_message(partner[0], partner[1], result, mission_type)
