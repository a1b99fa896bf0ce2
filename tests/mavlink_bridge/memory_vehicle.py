"""An in-memory vehicle-side mission server and a lossy channel, for transfer tests.

The vehicle follows ArduPilot's MissionItemProtocol where it matters to the GCS side: it asks
with the legacy MISSION_REQUEST one item at a time, re-requests every 1 s, gives up after 8 s
with OPERATION_CANCELLED, answers a duplicate or out-of-order item with INVALID_SEQUENCE and
carries on, and answers an over-long MISSION_COUNT with NO_SPACE followed by a STATUSTEXT.
"""

from __future__ import annotations

import heapq
import random
from collections.abc import Iterable
from dataclasses import dataclass, field

from mavlink_bridge.messages import (
    Address,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemMessage,
    MissionMessage,
    MissionRequest,
    MissionRequestList,
    MissionResult,
    MissionSetCurrent,
    StatusText,
)
from mavlink_bridge.mission import MissionItem, MissionType
from mavlink_bridge.transfer import Transfer

GCS_SYSID = 255
GCS_COMPID = 190
VEHICLE_SYSID = 1
VEHICLE_COMPID = 1
GCS_TO_VEHICLE = Address(GCS_SYSID, GCS_COMPID, VEHICLE_SYSID, VEHICLE_COMPID)

MAV_SEVERITY_WARNING = 4


@dataclass
class _Upload:
    """An upload the vehicle is receiving."""

    mission_type: MissionType
    count: int
    reply: Address
    items: list[MissionItem] = field(default_factory=list)
    last_receive_s: float = 0.0
    last_request_s: float = 0.0


@dataclass
class MemoryVehicle:
    """A vehicle's mission server with lists in memory; messages in, messages out."""

    sysid: int = VEHICLE_SYSID
    compid: int = VEHICLE_COMPID
    legacy_requests: bool = True
    # ArduPilot answers a repeat of the last item after completion with INVALID_SEQUENCE;
    # a friendlier vehicle repeats its ACCEPTED so a GCS that lost it can finish.
    reack_completed: bool = True
    max_items: int | None = None
    request_interval_s: float = 1.0
    upload_timeout_s: float = 8.0
    lists: dict[MissionType, list[MissionItem]] = field(
        default_factory=lambda: {t: [] for t in MissionType})
    current_seq: int = 0
    upload: _Upload | None = None
    completed: dict[MissionType, int] = field(default_factory=dict)
    received: list[MissionMessage] = field(default_factory=list)

    def on_message(self, msg: MissionMessage, now_s: float) -> list[MissionMessage]:
        """Answer one message addressed to this vehicle."""
        if msg.address.target_system not in (0, self.sysid):
            return []
        self.received.append(msg)
        reply = msg.address.reply()
        if isinstance(msg, MissionCount):
            return self._on_count(msg, reply, now_s)
        if isinstance(msg, MissionItemMessage):
            return self._on_item(msg.item, reply, now_s)
        if isinstance(msg, MissionRequestList):
            if self.upload is not None:
                return [MissionAck(reply, MissionResult.DENIED, msg.mission_type)]
            return [MissionCount(reply, len(self.lists[msg.mission_type]), msg.mission_type)]
        if isinstance(msg, MissionRequest):
            return self._on_request(msg, reply)
        if isinstance(msg, MissionClearAll):
            if self.upload is not None:
                return [MissionAck(reply, MissionResult.ERROR, msg.mission_type)]
            self.lists[msg.mission_type] = []
            return [MissionAck(reply, MissionResult.ACCEPTED, msg.mission_type)]
        if isinstance(msg, MissionSetCurrent):
            return self._on_set_current(msg.seq, reply)
        if isinstance(msg, MissionAck):
            up = self.upload
            if (up is not None and msg.mission_type == up.mission_type
                    and msg.result == MissionResult.OPERATION_CANCELLED):
                self.upload = None
        return []

    def on_tick(self, now_s: float) -> list[MissionMessage]:
        """Re-request an unanswered item; cancel an upload after long silence."""
        up = self.upload
        if up is None:
            return []
        if now_s - up.last_receive_s > self.upload_timeout_s:
            self.upload = None
            return [MissionAck(up.reply, MissionResult.OPERATION_CANCELLED, up.mission_type)]
        if now_s - up.last_request_s >= self.request_interval_s:
            return [self._request_next(now_s)]
        return []

    def _on_count(self, msg: MissionCount, reply: Address, now_s: float) -> list[MissionMessage]:
        if self.max_items is not None and msg.count > self.max_items:
            return [MissionAck(reply, MissionResult.NO_SPACE, msg.mission_type),
                    StatusText(reply, MAV_SEVERITY_WARNING,
                               f"Only {self.max_items} items are supported")]
        if msg.count == 0:
            self.lists[msg.mission_type] = []
            self.upload = None
            return [MissionAck(reply, MissionResult.ACCEPTED, msg.mission_type)]
        # A repeated COUNT from the same GCS restarts its upload, as on ArduPilot.
        self.upload = _Upload(msg.mission_type, msg.count, reply, last_receive_s=now_s)
        return [self._request_next(now_s)]

    def _request_next(self, now_s: float) -> MissionRequest:
        up = self.upload
        assert up is not None
        up.last_request_s = now_s
        return MissionRequest(up.reply, len(up.items), up.mission_type,
                              legacy=self.legacy_requests)

    def _on_item(self, item: MissionItem, reply: Address, now_s: float) -> list[MissionMessage]:
        up = self.upload
        if up is None or item.mission_type != up.mission_type:
            done = self.completed.get(item.mission_type)
            if self.reack_completed and done is not None and item.seq == done - 1:
                return [MissionAck(reply, MissionResult.ACCEPTED, item.mission_type)]
            return [MissionAck(reply, MissionResult.INVALID_SEQUENCE, item.mission_type)]
        if item.seq != len(up.items):
            return [MissionAck(reply, MissionResult.INVALID_SEQUENCE, up.mission_type)]
        up.items.append(item)
        up.last_receive_s = now_s
        if len(up.items) < up.count:
            return [self._request_next(now_s)]
        self.lists[up.mission_type] = up.items
        self.completed[up.mission_type] = up.count
        self.upload = None
        return [MissionAck(reply, MissionResult.ACCEPTED, up.mission_type)]

    def _on_request(self, msg: MissionRequest, reply: Address) -> list[MissionMessage]:
        if self.upload is not None:
            return [MissionAck(reply, MissionResult.DENIED, msg.mission_type)]
        items = self.lists[msg.mission_type]
        if not 0 <= msg.seq < len(items):
            return [MissionAck(reply, MissionResult.INVALID_SEQUENCE, msg.mission_type)]
        return [MissionItemMessage(reply, items[msg.seq])]

    def _on_set_current(self, seq: int, reply: Address) -> list[MissionMessage]:
        mission = self.lists[MissionType.MISSION]
        if not 0 <= seq < len(mission):
            return [StatusText(reply, MAV_SEVERITY_WARNING, "Mission seq out of range")]
        self.current_seq = seq
        return [MissionCurrent(reply, seq, total=max(len(mission) - 1, 0), mission_state=2)]


class LossyChannel:
    """One direction of a link: drops, duplicates and delays (hence reorders) messages."""

    def __init__(self, rng: random.Random, *, drop: float = 0.2, duplicate: float = 0.1,
                 reorder: float = 0.1, min_delay_s: float = 0.01,
                 max_delay_s: float = 0.08, reorder_delay_s: float = 0.6) -> None:
        self.rng = rng
        self.drop = drop
        self.duplicate = duplicate
        self.reorder = reorder
        self.min_delay_s = min_delay_s
        self.max_delay_s = max_delay_s
        self.reorder_delay_s = reorder_delay_s
        self._queue: list[tuple[float, int, MissionMessage]] = []
        self._order = 0
        self.sent = 0
        self.dropped = 0
        self.duplicated = 0

    def send(self, msgs: Iterable[MissionMessage], now_s: float) -> None:
        """Put messages on the wire at `now_s`."""
        for msg in msgs:
            self.sent += 1
            copies = 2 if self.rng.random() < self.duplicate else 1
            self.duplicated += copies - 1
            for _ in range(copies):
                if self.rng.random() < self.drop:
                    self.dropped += 1
                    continue
                delay_s = self.rng.uniform(self.min_delay_s, self.max_delay_s)
                if self.rng.random() < self.reorder:
                    delay_s += self.rng.uniform(0.0, self.reorder_delay_s)
                self._order += 1
                heapq.heappush(self._queue, (now_s + delay_s, self._order, msg))

    def receive(self, now_s: float) -> list[MissionMessage]:
        """Everything due by `now_s`, in arrival order."""
        due = []
        while self._queue and self._queue[0][0] <= now_s:
            due.append(heapq.heappop(self._queue)[2])
        return due


@dataclass
class Link:
    """Both directions between the GCS and one vehicle, and a clock counted in ticks."""

    vehicle: MemoryVehicle
    up: LossyChannel
    down: LossyChannel
    tick_s: float = 0.05
    ticks: int = 0

    @property
    def now_s(self) -> float:
        """The simulated time."""
        return self.ticks * self.tick_s

    def run(self, transfer: Transfer, max_ticks: int) -> int:
        """Drive one transfer to its end; returns the ticks it took."""
        first = self.ticks
        self.up.send(transfer.start(self.now_s), self.now_s)
        while not transfer.done:
            if self.ticks - first >= max_ticks:
                raise AssertionError(f"transfer not done after {max_ticks} ticks")
            self.ticks += 1
            now_s = self.now_s
            for msg in self.up.receive(now_s):
                self.down.send(self.vehicle.on_message(msg, now_s), now_s)
            self.down.send(self.vehicle.on_tick(now_s), now_s)
            for msg in self.down.receive(now_s):
                self.up.send(transfer.on_message(msg, now_s), now_s)
            self.up.send(transfer.on_tick(now_s), now_s)
        return self.ticks - first


def lossy_link(seed: int, *, drop: float = 0.2, duplicate: float = 0.1,
               reorder: float = 0.1, vehicle: MemoryVehicle | None = None) -> Link:
    """A link with the same faults both ways, reproducible from `seed`."""
    rng = random.Random(seed)
    return Link(vehicle or MemoryVehicle(),
                LossyChannel(rng, drop=drop, duplicate=duplicate, reorder=reorder),
                LossyChannel(rng, drop=drop, duplicate=duplicate, reorder=reorder))
