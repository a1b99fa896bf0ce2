"""Our own mission-item model, independent of pymavlink's message classes."""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import IntEnum


class MissionType(IntEnum):
    """MAV_MISSION_TYPE: which of a vehicle's lists a transfer addresses."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


class Frame(IntEnum):
    """MAV_FRAME values a mission uses."""

    GLOBAL = 0  # AMSL altitude
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


class Command(IntEnum):
    """MAV_CMD values a mission uses."""

    NAV_WAYPOINT = 16
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_RALLY_POINT = 5100


@dataclass(frozen=True)
class MissionItem:
    """One mission item as MISSION_ITEM_INT carries it.

    For global frames `x_lat_deg` / `y_lon_deg` are degrees (the codec turns them into
    1e7 integers) and `z_m` is metres in the item's altitude frame.
    """

    seq: int
    command: int
    frame: int = Frame.GLOBAL_RELATIVE_ALT_INT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x_lat_deg: float = 0.0
    y_lon_deg: float = 0.0
    z_m: float = 0.0
    autocontinue: int = 1
    current: int = 0
    mission_type: MissionType = MissionType.MISSION

    def with_seq(self, seq: int) -> MissionItem:
        """The same item at another position in its list."""
        return replace(self, seq=seq)
