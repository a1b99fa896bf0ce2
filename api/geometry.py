"""Zones given in lat/lon or GeoJSON, turned into the planner's local metres (and back)."""

from __future__ import annotations

from typing import Any

from api.schemas import GeoJsonFeature, GeoJsonPolygon, ZoneLocal
from mavlink_bridge.convert import geodetic_to_local, local_to_geodetic
from planner.area import AreaError, Origin


def _open_ring(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    # GeoJSON rings repeat the first position at the end; the planner's polygons do not.
    if len(points) > 1 and points[0] == points[-1]:
        return points[:-1]
    return points


def _deg_to_m(lat_lon_deg: list[tuple[float, float]], origin: Origin,
              where: str) -> list[tuple[float, float]]:
    for k, (lat, lon) in enumerate(lat_lon_deg):
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise AreaError(f"{where}[{k}] = [{lat}, {lon}] is not a latitude/longitude")
    lats = [p[0] for p in lat_lon_deg]
    lons = [p[1] for p in lat_lon_deg]
    x, y = geodetic_to_local(lats, lons, origin)
    return [(round(float(a), 3), round(float(b), 3)) for a, b in zip(x, y, strict=True)]


def zone_to_local(zone: ZoneLocal | GeoJsonPolygon | GeoJsonFeature, origin: Origin,
                  index: int) -> tuple[str | None, list[tuple[float, float]]]:
    """A zone's name (if given) and its polygon in local metres about the area origin."""
    where = f"zones[{index}]"
    if isinstance(zone, ZoneLocal):
        if zone.polygon_m is not None:
            return zone.name, [(float(x), float(y)) for x, y in zone.polygon_m]
        assert zone.polygon_deg is not None
        return zone.name, _deg_to_m(_open_ring(list(zone.polygon_deg)), origin,
                                    f"{where}.polygon_deg")
    if isinstance(zone, GeoJsonFeature):
        props = zone.properties or {}
        name = props.get("name") if isinstance(props.get("name"), str) else None
        geometry, where = zone.geometry, f"{where}.geometry.coordinates[0]"
    else:
        name, geometry, where = zone.name, zone, f"{where}.coordinates[0]"
    # GeoJSON positions are [lon, lat(, alt)].
    ring = _open_ring([(float(p[1]), float(p[0])) for p in geometry.coordinates[0]])
    return name, _deg_to_m(ring, origin, where)


def local_to_lat_lon(points_m: list[Any], origin: Origin) -> list[tuple[float, float]]:
    """[lat, lon] degrees of local [x, y] points."""
    if not points_m:
        return []
    lat, lon = local_to_geodetic([p[0] for p in points_m], [p[1] for p in points_m], origin)
    return [(float(a), float(b)) for a, b in zip(lat, lon, strict=True)]


def origin_of(document: dict[str, Any]) -> Origin:
    """The geodetic origin of an area document."""
    o = document.get("origin", {})
    return Origin(float(o.get("lat", 0.0)), float(o.get("lon", 0.0)),
                  float(o.get("alt_amsl_m", 0.0)))
