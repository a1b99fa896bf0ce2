"""A planned path in the local frame -> MAVLink mission, fence and rally items, and back.

The local frame is the plan's: x east, y north, z up, metres, anchored at the area origin
(south-west corner, AMSL altitude). Horizontal positions go through pymap3d's ENU <->
geodetic on the WGS84 ellipsoid, with the tangent plane at the origin as the local plane.
Heights are not taken from the ellipsoid: local z is a height above the origin's AMSL level
(terrain heights in plan.json mean exactly that), so AMSL altitude is origin altitude + z.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymap3d

from mavlink_bridge.mission import Command, Frame, MissionItem, MissionType
from planner.area import Origin
from planner.plan import Plan

# DO_CHANGE_SPEED param1: which speed to set (1 = ground speed).
SPEED_TYPE_GROUND = 1.0
# DO_CHANGE_SPEED param3: throttle in percent, -1 leaves it unchanged.
THROTTLE_UNCHANGED = -1.0
# Iterations that put a geodetic point back on the local tangent plane; two reach < 1 um
# over 100 km, one more costs nothing.
_PLANE_ITERATIONS = 3

RELATIVE_FRAMES = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})
AMSL_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_INT})


class ConversionError(ValueError):
    """A plan or list of items that cannot be converted; the message says which part."""


@dataclass(frozen=True)
class VehicleMission:
    """The three lists one vehicle gets: mission (seq 0 = home), geofence and rally points."""

    vehicle_id: str
    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    rally: tuple[MissionItem, ...]


def local_to_geodetic(x_m: np.ndarray | float, y_m: np.ndarray | float,
                      origin: Origin) -> tuple[np.ndarray, np.ndarray]:
    """Latitude and longitude (degrees) of local plane points (x east, y north)."""
    lat, lon, _ = pymap3d.enu2geodetic(np.asarray(x_m, float), np.asarray(y_m, float), 0.0,
                                       origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    return np.asarray(lat, float), np.asarray(lon, float)


def geodetic_to_local(lat_deg: np.ndarray | float, lon_deg: np.ndarray | float,
                      origin: Origin) -> tuple[np.ndarray, np.ndarray]:
    """Local plane x (east) and y (north), metres, of geodetic points: inverse of the above."""
    lat = np.asarray(lat_deg, float)
    lon = np.asarray(lon_deg, float)
    # The local plane lies below the ellipsoid surface away from the origin (by d^2 / 2R),
    # so search the ellipsoidal height at which this lat/lon sits on the plane (u = 0).
    h = np.full(np.broadcast(lat, lon).shape, origin.alt_amsl_m)
    for _ in range(_PLANE_ITERATIONS):
        e, n, u = pymap3d.geodetic2enu(lat, lon, h, origin.lat_deg, origin.lon_deg,
                                       origin.alt_amsl_m)
        h = h - u
    return np.asarray(e, float), np.asarray(n, float)


def mission_for_vehicle(plan: Plan, index: int, *, altitude_frame: str = "relative",
                        acceptance_radius_m: float = 2.0, end: str = "land") -> VehicleMission:
    """The mission, fence and rally lists for vehicle `index` of `plan`.

    Mission: seq 0 home on the ground at the take-off site, 1 take-off to the first cruise
    altitude, 2 ground speed, then one waypoint per path point, then land at the landing
    site (or return to launch when `end="rtl"`).

    `altitude_frame="relative"` (frame 6, altitude above home) is what ArduPilot and PX4
    fly by default and survives a home set slightly off the planned take-off altitude,
    since every altitude moves with home. `"amsl"` (frame 5) pins each waypoint to the
    plan's absolute height, so terrain clearance holds even if home is wrong, but only
    if the origin altitude is a true AMSL altitude.
    """
    if altitude_frame not in ("relative", "amsl"):
        raise ConversionError(
            f"altitude_frame must be 'relative' or 'amsl', got {altitude_frame!r}")
    if end not in ("land", "rtl"):
        raise ConversionError(f"end must be 'land' or 'rtl', got {end!r}")
    if not (np.isfinite(acceptance_radius_m) and acceptance_radius_m >= 0):
        raise ConversionError(f"acceptance_radius_m must be >= 0, got {acceptance_radius_m!r}")
    if not 0 <= index < len(plan.vehicles):
        raise ConversionError(f"vehicle index {index} outside 0..{len(plan.vehicles) - 1}")
    vehicle = plan.vehicles[index]
    path = np.asarray(vehicle.path_m, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3 or len(path) < 1:
        raise ConversionError(f"vehicles[{index}].path_m must be a non-empty (n, 3) array")
    if not np.all(np.isfinite(path)):
        raise ConversionError(f"vehicles[{index}].path_m contains NaN or infinite values")

    area = plan.area
    origin = area.origin
    ground_m = area.terrain.height_at(path[[0, -1], 0], path[[0, -1], 1])
    home_z_m = float(ground_m[0])
    landing_ground_z_m = float(ground_m[1])
    if altitude_frame == "relative":
        frame = Frame.GLOBAL_RELATIVE_ALT_INT
        z_offset_m = -home_z_m
    else:
        frame = Frame.GLOBAL_INT
        z_offset_m = origin.alt_amsl_m

    lat, lon = local_to_geodetic(path[:, 0], path[:, 1], origin)
    lat0, lon0 = float(lat[0]), float(lon[0])
    items: list[MissionItem] = [
        # ArduPilot overwrites seq 0 with its own home but expects the slot; frame GLOBAL
        # with the AMSL ground altitude is how it reports home back.
        MissionItem(0, Command.NAV_WAYPOINT, Frame.GLOBAL, x_lat_deg=lat0, y_lon_deg=lon0,
                    z_m=origin.alt_amsl_m + home_z_m),
        MissionItem(1, Command.NAV_TAKEOFF, frame, x_lat_deg=lat0, y_lon_deg=lon0,
                    z_m=float(path[0, 2]) + z_offset_m),
        MissionItem(2, Command.DO_CHANGE_SPEED, Frame.MISSION, param1=SPEED_TYPE_GROUND,
                    param2=float(area.constraints.speed_mps), param3=THROTTLE_UNCHANGED),
    ]
    for k in range(len(path)):
        items.append(MissionItem(len(items), Command.NAV_WAYPOINT, frame,
                                 param2=float(acceptance_radius_m), x_lat_deg=float(lat[k]),
                                 y_lon_deg=float(lon[k]), z_m=float(path[k, 2]) + z_offset_m))
    if end == "land":
        items.append(MissionItem(len(items), Command.NAV_LAND, frame, x_lat_deg=float(lat[-1]),
                                 y_lon_deg=float(lon[-1]), z_m=landing_ground_z_m + z_offset_m))
    else:
        # RTL has no position; MAV_FRAME_MISSION says its x/y/z mean nothing.
        items.append(MissionItem(len(items), Command.NAV_RETURN_TO_LAUNCH, Frame.MISSION))

    return VehicleMission(vehicle.id, tuple(items), _fence_items(plan),
                          _rally_items(plan, float(path[0, 2]), home_z_m))


def _fence_items(plan: Plan) -> tuple[MissionItem, ...]:
    """The area rectangle as an inclusion polygon, each restricted zone as an exclusion one."""
    area = plan.area
    w, h = area.width_m, area.height_m
    polygons: list[tuple[int, Sequence[tuple[float, float]]]] = [
        (Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h)))]
    polygons += [(Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION, z.polygon_m) for z in area.zones]
    items: list[MissionItem] = []
    for command, vertices in polygons:
        pts = _open_ring(np.asarray(vertices, dtype=float))
        lat, lon = local_to_geodetic(pts[:, 0], pts[:, 1], area.origin)
        for k in range(len(pts)):
            # ArduPilot accepts any global frame for fence vertices and ignores z; PX4 wants
            # GLOBAL or GLOBAL_INT; QGroundControl writes GLOBAL. GLOBAL suits all three.
            items.append(MissionItem(len(items), command, Frame.GLOBAL, param1=float(len(pts)),
                                     x_lat_deg=float(lat[k]), y_lon_deg=float(lon[k]),
                                     mission_type=MissionType.FENCE))
    return tuple(items)


def _open_ring(pts: np.ndarray) -> np.ndarray:
    """Vertices without a repeated closing vertex: fences close themselves."""
    if len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        return pts[:-1]
    return pts


def _rally_items(plan: Plan, cruise_z_m: float, home_z_m: float) -> tuple[MissionItem, ...]:
    """One rally point above the ground base station, at cruise height or clearance above it."""
    area = plan.area
    bx, by = area.base_station_m
    lat, lon = local_to_geodetic(bx, by, area.origin)
    ground_z_m = float(area.terrain.height_at(bx, by))
    z_m = max(cruise_z_m, ground_z_m + area.constraints.terrain_clearance_m)
    # ArduPilot stores rally altitude only relative to home, in whole metres (int16), and
    # refuses other frames with UNSUPPORTED_FRAME; round up so clearance is never lost.
    return (MissionItem(0, Command.NAV_RALLY_POINT, Frame.GLOBAL_RELATIVE_ALT_INT,
                        x_lat_deg=float(lat), y_lon_deg=float(lon),
                        z_m=float(np.ceil(z_m - home_z_m - 1e-9)),
                        mission_type=MissionType.RALLY),)


def mission_to_path(items: Sequence[MissionItem], origin: Origin,
                    home_local_z_m: float) -> np.ndarray:
    """The local (n, 3) path of a mission's waypoints (seq 0, the home slot, excluded).

    Relative-altitude items are lifted by `home_local_z_m`, the local z of home.
    """
    rows: list[tuple[float, float, float]] = []
    for item in items:
        if item.seq == 0 or int(item.command) != Command.NAV_WAYPOINT:
            continue
        if item.frame in RELATIVE_FRAMES:
            z_m = item.z_m + home_local_z_m
        elif item.frame in AMSL_FRAMES:
            z_m = item.z_m - origin.alt_amsl_m
        else:
            raise ConversionError(f"item seq {item.seq}: frame {int(item.frame)} is not a "
                                  "relative or AMSL global frame")
        rows.append((item.x_lat_deg, item.y_lon_deg, z_m))
    if not rows:
        return np.zeros((0, 3))
    arr = np.asarray(rows, dtype=float)
    x, y = geodetic_to_local(arr[:, 0], arr[:, 1], origin)
    return np.column_stack([x, y, arr[:, 2]])


def fence_to_polygons(items: Sequence[MissionItem]) -> list[tuple[bool, list[tuple[float, float]]]]:
    """Fence polygon items back to (is_inclusion, [(lat_deg, lon_deg), ...]) per polygon."""
    kinds = {Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION: True,
             Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION: False}
    polygons: list[tuple[bool, list[tuple[float, float]]]] = []
    k = 0
    while k < len(items):
        first = items[k]
        if int(first.command) not in kinds:
            raise ConversionError(f"fence item seq {first.seq}: command {int(first.command)} "
                                  "is not a polygon vertex")
        count = int(first.param1)
        if count < 3 or count != first.param1:
            raise ConversionError(f"fence item seq {first.seq}: param1 (vertex count) "
                                  f"{first.param1!r} must be a whole number >= 3")
        group = items[k:k + count]
        if len(group) < count or any(
                int(it.command) != int(first.command) or it.param1 != first.param1
                for it in group):
            raise ConversionError(f"fence polygon starting at seq {first.seq} promises {count} "
                                  "vertices of the same kind but the items disagree")
        polygons.append((kinds[int(first.command)],
                         [(it.x_lat_deg, it.y_lon_deg) for it in group]))
        k += count
    return polygons
