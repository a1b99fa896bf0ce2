"""Mission files other tools read: QGroundControl `.plan` JSON and Mission Planner `.waypoints`.

Both formats carry degrees and metres as plain decimals; nothing here quantises to 1e7.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from mavlink_bridge.convert import VehicleMission, fence_to_polygons
from mavlink_bridge.mission import Command, Frame, MissionItem, MissionType

WPL_HEADER = "QGC WPL 110"
FIRMWARE_TYPES = {"ardupilot": 3, "px4": 12}  # MAV_AUTOPILOT values QGC stores
VEHICLE_TYPE_QUADROTOR = 2  # MAV_TYPE_QUADROTOR
# QGC's AltitudeMode: 1 relative to home, 2 AMSL, 4 terrain frame.
_ALTITUDE_MODES = {Frame.GLOBAL_RELATIVE_ALT: 1, Frame.GLOBAL_RELATIVE_ALT_INT: 1,
                   Frame.GLOBAL: 2, Frame.GLOBAL_INT: 2,
                   Frame.GLOBAL_TERRAIN_ALT: 4, Frame.GLOBAL_TERRAIN_ALT_INT: 4}
_WPL_FIELDS = ("index", "current", "frame", "command", "param1", "param2", "param3", "param4",
               "latitude", "longitude", "altitude", "autocontinue")


class MissionFileError(ValueError):
    """A mission file that cannot be read; the message names the line or field."""


# --- QGroundControl .plan ---

def _json_number(value: float) -> float | None:
    """QGC writes NaN parameters (e.g. 'keep yaw') as null, since JSON has no NaN."""
    return None if math.isnan(value) else float(value)


def export_qgc_plan(mission: VehicleMission, home: tuple[float, float, float],
                    cruise_speed_mps: float, firmware: str = "ardupilot") -> dict[str, Any]:
    """The QGroundControl plan document (fileType "Plan", version 1) for one vehicle.

    `home` is (lat_deg, lon_deg, alt_amsl_m). Seq 0 (home) goes to `plannedHomePosition`
    rather than the item list, as QGC does. Frames are written as the mission has them
    (QGC itself writes the non-INT twins; both load), with a matching AltitudeMode.
    """
    if firmware not in FIRMWARE_TYPES:
        raise MissionFileError(f"firmware must be one of {sorted(FIRMWARE_TYPES)}, "
                               f"got {firmware!r}")
    items = []
    for k, it in enumerate(it for it in mission.mission if it.seq != 0):
        for name in ("x_lat_deg", "y_lon_deg", "z_m"):
            if not math.isfinite(getattr(it, name)):
                raise MissionFileError(f"mission item seq {it.seq}: {name} is not finite")
        entry: dict[str, Any] = {
            "autoContinue": bool(it.autocontinue),
            "command": int(it.command),
            "doJumpId": k + 1,
            "frame": int(it.frame),
            "params": [_json_number(p) for p in (it.param1, it.param2, it.param3, it.param4)]
            + [it.x_lat_deg, it.y_lon_deg, it.z_m],
            "type": "SimpleItem",
        }
        mode = _ALTITUDE_MODES.get(it.frame)
        if mode is not None:
            entry["AMSLAltAboveTerrain"] = None
            entry["Altitude"] = it.z_m
            entry["AltitudeMode"] = mode
        items.append(entry)
    polygons = [{"inclusion": inclusion, "polygon": [[lat, lon] for lat, lon in vertices],
                 "version": 1}
                for inclusion, vertices in fence_to_polygons(mission.fence)]
    rally = [[it.x_lat_deg, it.y_lon_deg, it.z_m] for it in mission.rally]
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_TYPES[firmware],
            "vehicleType": VEHICLE_TYPE_QUADROTOR,
            "cruiseSpeed": cruise_speed_mps,
            "hoverSpeed": cruise_speed_mps,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [float(home[0]), float(home[1]), float(home[2])],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": polygons},
        "rallyPoints": {"version": 2, "points": rally},
    }


def _field(doc: Any, key: str, where: str, kind: type | tuple[type, ...]) -> Any:
    if not isinstance(doc, dict) or key not in doc:
        raise MissionFileError(f"{where}.{key} is missing")
    value = doc[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and bool not in _kinds(kind)):
        raise MissionFileError(f"{where}.{key} has the wrong type: {value!r}")
    return value


def _kinds(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def _number(value: Any, where: str, allow_null: bool = False) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MissionFileError(f"{where} must be a number, got {value!r}")
    return float(value)


def _version(doc: Any, where: str, expected: int) -> None:
    version = _field(doc, "version", where, int)
    if version != expected:
        raise MissionFileError(f"{where}.version is {version}, only {expected} is supported")


def import_qgc_plan(doc: dict[str, Any], vehicle_id: str = "") -> VehicleMission:
    """Read a QGroundControl plan document back into mission, fence and rally items.

    Seq 0 is rebuilt from `plannedHomePosition` (frame GLOBAL, AMSL).
    """
    if _field(doc, "fileType", "plan", str) != "Plan":
        raise MissionFileError(f"plan.fileType must be 'Plan', got {doc['fileType']!r}")
    _version(doc, "plan", 1)
    mission = _field(doc, "mission", "plan", dict)
    _version(mission, "mission", 2)
    home = _field(mission, "plannedHomePosition", "mission", list)
    if len(home) != 3:
        raise MissionFileError("mission.plannedHomePosition must be [lat, lon, alt]")
    lat, lon, alt = (_number(v, f"mission.plannedHomePosition[{k}]") for k, v in enumerate(home))
    items = [MissionItem(0, Command.NAV_WAYPOINT, Frame.GLOBAL, x_lat_deg=lat, y_lon_deg=lon,
                         z_m=alt)]
    for k, entry in enumerate(_field(mission, "items", "mission", list)):
        where = f"mission.items[{k}]"
        kind = _field(entry, "type", where, str)
        if kind != "SimpleItem":
            raise MissionFileError(f"{where}.type {kind!r} is not supported (only SimpleItem)")
        params = _field(entry, "params", where, list)
        if len(params) != 7:
            raise MissionFileError(f"{where}.params must hold 7 values, got {len(params)}")
        p = [_number(v, f"{where}.params[{j}]", allow_null=True) for j, v in enumerate(params)]
        items.append(MissionItem(
            len(items), _field(entry, "command", where, int), _field(entry, "frame", where, int),
            p[0], p[1], p[2], p[3], _zero_if_nan(p[4]), _zero_if_nan(p[5]), _zero_if_nan(p[6]),
            autocontinue=int(_field(entry, "autoContinue", where, bool))))

    fence: list[MissionItem] = []
    geofence = doc.get("geoFence", {"version": 2, "polygons": [], "circles": []})
    _version(geofence, "geoFence", 2)
    if geofence.get("circles"):
        raise MissionFileError("geoFence.circles are not supported")
    for k, polygon in enumerate(geofence.get("polygons", [])):
        where = f"geoFence.polygons[{k}]"
        inclusion = polygon.get("inclusion", True) if isinstance(polygon, dict) else True
        vertices = _field(polygon, "polygon", where, list)
        if len(vertices) < 3:
            raise MissionFileError(f"{where}.polygon needs at least 3 vertices")
        command = (Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION if inclusion
                   else Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        for j, vertex in enumerate(vertices):
            if not isinstance(vertex, list) or len(vertex) != 2:
                raise MissionFileError(f"{where}.polygon[{j}] must be [lat, lon]")
            fence.append(MissionItem(len(fence), command, Frame.GLOBAL,
                                     param1=float(len(vertices)),
                                     x_lat_deg=_number(vertex[0], f"{where}.polygon[{j}][0]"),
                                     y_lon_deg=_number(vertex[1], f"{where}.polygon[{j}][1]"),
                                     mission_type=MissionType.FENCE))
    rally: list[MissionItem] = []
    rally_doc = doc.get("rallyPoints", {"version": 2, "points": []})
    _version(rally_doc, "rallyPoints", 2)
    for k, point in enumerate(_field(rally_doc, "points", "rallyPoints", list)):
        if not isinstance(point, list) or len(point) != 3:
            raise MissionFileError(f"rallyPoints.points[{k}] must be [lat, lon, alt]")
        r_lat, r_lon, r_alt = (_number(v, f"rallyPoints.points[{k}][{j}]")
                               for j, v in enumerate(point))
        # QGC's rally altitude is relative to home, as ArduPilot stores it.
        rally.append(MissionItem(len(rally), Command.NAV_RALLY_POINT,
                                 Frame.GLOBAL_RELATIVE_ALT_INT, x_lat_deg=r_lat,
                                 y_lon_deg=r_lon, z_m=r_alt, mission_type=MissionType.RALLY))
    return VehicleMission(vehicle_id, tuple(items), tuple(fence), tuple(rally))


def _zero_if_nan(value: float) -> float:
    """Positions QGC leaves null (items without a coordinate) are zeros on the wire."""
    return 0.0 if math.isnan(value) else value


# --- Mission Planner .waypoints ---

def _wpl_number(value: float) -> str:
    # repr round-trips a double exactly; "NaN" is the spelling .NET and strtod both read.
    if math.isnan(value):
        return "NaN"
    if math.isinf(value):
        raise MissionFileError(f"cannot write the infinite value {value!r}")
    return repr(float(value))


def export_waypoints(items: Sequence[MissionItem]) -> str:
    """The Mission Planner `QGC WPL 110` text of a mission (line 0 is home, seq 0)."""
    lines = [WPL_HEADER]
    for k, it in enumerate(items):
        if it.seq != k:
            raise MissionFileError(f"items[{k}] has seq {it.seq}; a .waypoints file needs 0..n-1")
        fields = [str(k), str(int(it.current)), str(int(it.frame)), str(int(it.command))]
        fields += [_wpl_number(v) for v in (it.param1, it.param2, it.param3, it.param4,
                                           it.x_lat_deg, it.y_lon_deg, it.z_m)]
        fields.append(str(int(it.autocontinue)))
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def _wpl_int(text: str, line_no: int, name: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise MissionFileError(f"line {line_no}: {name} {text!r} is not a whole number") from None


def _wpl_float(text: str, line_no: int, name: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise MissionFileError(f"line {line_no}: {name} {text!r} is not a number") from None


def import_waypoints(text: str) -> tuple[MissionItem, ...]:
    """Mission items from a Mission Planner `QGC WPL 110` file (line 0 becomes seq 0, home)."""
    lines = text.splitlines()
    if not lines or lines[0].strip() != WPL_HEADER:
        raise MissionFileError(f"line 1: expected the header {WPL_HEADER!r}")
    items: list[MissionItem] = []
    for line_no, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        fields = line.strip().split("\t")
        if len(fields) != len(_WPL_FIELDS):
            raise MissionFileError(f"line {line_no}: expected {len(_WPL_FIELDS)} tab-separated "
                                   f"fields, got {len(fields)}")
        index = _wpl_int(fields[0], line_no, "index")
        if index != len(items):
            raise MissionFileError(f"line {line_no}: index {index}, expected {len(items)}")
        ints = [_wpl_int(fields[j], line_no, _WPL_FIELDS[j]) for j in (1, 2, 3, 11)]
        floats = [_wpl_float(fields[j], line_no, _WPL_FIELDS[j]) for j in range(4, 11)]
        current, frame, command, autocontinue = ints
        items.append(MissionItem(index, command, frame, *floats, autocontinue=autocontinue,
                                 current=current))
    return tuple(items)

