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


# --- Vehicle state, commands and telemetry (non-mission messages the bridge needs) ---


class CommandResult(IntEnum):
    """MAV_RESULT, the outcome a COMMAND_ACK reports."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8
    COMMAND_UNSUPPORTED_MAV_FRAME = 9


# MAV_MODE_FLAG_SAFETY_ARMED: the one base_mode bit that says motors may spin.
MODE_FLAG_SAFETY_ARMED = 128
# MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: custom_mode carries the autopilot's own mode number.
MODE_FLAG_CUSTOM_MODE_ENABLED = 1


@dataclass(frozen=True)
class Heartbeat:
    """HEARTBEAT: who the sender is (MAV_TYPE, MAV_AUTOPILOT) and its mode and state."""

    address: Address
    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int
    mavlink_version: int = 3

    @property
    def armed(self) -> bool:
        """Whether the vehicle reports its motors armed."""
        return bool(self.base_mode & MODE_FLAG_SAFETY_ARMED)


@dataclass(frozen=True)
class CommandLong:
    """COMMAND_LONG: a MAV_CMD with its seven float parameters."""

    address: Address
    command: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    param5: float = 0.0
    param6: float = 0.0
    param7: float = 0.0
    confirmation: int = 0


@dataclass(frozen=True)
class CommandAck:
    """COMMAND_ACK: the vehicle's answer to a command."""

    address: Address
    command: int
    result: CommandResult | int


@dataclass(frozen=True)
class GlobalPositionInt:
    """GLOBAL_POSITION_INT: the fused position, velocity (NED) and heading.

    `heading_deg` is None when the vehicle does not know it.
    """

    address: Address
    time_boot_ms: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float
    vx_mps: float = 0.0
    vy_mps: float = 0.0
    vz_mps: float = 0.0
    heading_deg: float | None = None


@dataclass(frozen=True)
class MissionItemReached:
    """MISSION_ITEM_REACHED: the vehicle has reached (or completed) item `seq`."""

    address: Address
    seq: int


@dataclass(frozen=True)
class SysStatus:
    """SYS_STATUS, the battery part; None where the vehicle reports 'unknown'."""

    address: Address
    voltage_v: float | None
    current_a: float | None = None
    battery_remaining_pct: int | None = None


@dataclass(frozen=True)
class BatteryStatus:
    """BATTERY_STATUS for one battery; None where the vehicle reports 'unknown'."""

    address: Address
    battery_id: int
    voltage_v: float | None
    current_a: float | None = None
    consumed_mah: float | None = None
    remaining_pct: int | None = None
    temperature_c: float | None = None


@dataclass(frozen=True)
class SetMode:
    """SET_MODE: switch the target system to a base/custom mode (target component unused)."""

    address: Address
    base_mode: int
    custom_mode: int


@dataclass(frozen=True)
class OtherMessage:
    """Any valid MAVLink message we have no value type for, kept only by name."""

    address: Address
    name: str


VehicleMessage = (Heartbeat | CommandLong | CommandAck | GlobalPositionInt | MissionItemReached
                  | SysStatus | BatteryStatus | SetMode)

Message = MissionMessage | VehicleMessage | OtherMessage
