"""Mission-protocol messages as plain values; only `codec` turns them into MAVLink bytes.

Each message carries the system/component ids of its sender and target so one link can
carry transfers with several vehicles at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from mavlink_bridge.mission import MissionItem, MissionType


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT, the outcome a MISSION_ACK reports."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


@dataclass(frozen=True)
class Address:
    """Who sends a message and to whom (MAVLink system and component ids)."""

    source_system: int
    source_component: int
    target_system: int
    target_component: int

    def reply(self) -> Address:
        """The address of an answer to this message."""
        return Address(self.target_system, self.target_component,
                       self.source_system, self.source_component)


@dataclass(frozen=True)
class MissionCount:
    """MISSION_COUNT: a list of `count` items follows (upload) or exists (download reply)."""

    address: Address
    count: int
    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True)
class MissionRequestList:
    """MISSION_REQUEST_LIST: the GCS asks for a download."""

    address: Address
    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True)
class MissionRequest:
    """MISSION_REQUEST_INT (or the older MISSION_REQUEST when `legacy`): send item `seq`."""

    address: Address
    seq: int
    mission_type: MissionType = MissionType.MISSION
    legacy: bool = False


@dataclass(frozen=True)
class MissionItemMessage:
    """MISSION_ITEM_INT carrying one item."""

    address: Address
    item: MissionItem


@dataclass(frozen=True)
class MissionAck:
    """MISSION_ACK: the end (or, for INVALID_SEQUENCE from ArduPilot, a hiccup) of a transfer."""

    address: Address
    result: MissionResult
    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True)
class MissionClearAll:
    """MISSION_CLEAR_ALL: delete the list of this type."""

    address: Address
    mission_type: MissionType = MissionType.MISSION


@dataclass(frozen=True)
class MissionSetCurrent:
    """MISSION_SET_CURRENT: make item `seq` the next to fly."""

    address: Address
    seq: int


@dataclass(frozen=True)
class MissionCurrent:
    """MISSION_CURRENT: the vehicle's active item, list size (without home) and state."""

    address: Address
    seq: int
    total: int = 0
    mission_state: int = 0


@dataclass(frozen=True)
class StatusText:
    """STATUSTEXT: a line of text from the vehicle with its MAV_SEVERITY."""

    address: Address
    severity: int
    text: str


MissionMessage = (MissionCount | MissionRequestList | MissionRequest | MissionItemMessage
                  | MissionAck | MissionClearAll | MissionSetCurrent | MissionCurrent | StatusText)
