"""An area described as a plain document (the `--area` file and the API's body)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.area import MAX_CELLS, Area, AreaError, Constraints, Origin, Zone
from planner.terrain import Terrain


def _number(doc: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    if key not in doc:
        if default is None:
            raise AreaError(f"{where}.{key} is missing")
        return default
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise AreaError(f"{where}.{key} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise AreaError(f"{where}.{key} must be finite, got {value!r}")
    return float(value)


def _count(doc: dict[str, Any], key: str, where: str) -> int:
    value = doc.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise AreaError(f"{where}.{key} must be a positive whole number, got {value!r}")
    return value


def area_from_doc(doc: Any) -> tuple[Area, int | None]:
    """Build an Area (and the fleet size, when given) from a JSON-like document.

    Every refusal is an AreaError whose message names the offending field.
    """
    if not isinstance(doc, dict):
        raise AreaError("the area document must be a JSON object")
    rows = _count(doc, "rows", "area")
    cols = _count(doc, "cols", "area")
    if rows * cols > MAX_CELLS:
        raise AreaError(f"area.rows x area.cols = {rows * cols} exceeds the limit of {MAX_CELLS}")
    cell = _number(doc, "cell_size_m", "area")
    if cell <= 0:
        raise AreaError(f"area.cell_size_m must be positive, got {cell}")
    o = doc.get("origin", {})
    if not isinstance(o, dict):
        raise AreaError("area.origin must be an object with lat, lon, alt_amsl_m")
    origin = Origin(_number(o, "lat", "origin", 0.0), _number(o, "lon", "origin", 0.0),
                    _number(o, "alt_amsl_m", "origin", 0.0))
    if not (-90 <= origin.lat_deg <= 90 and -180 <= origin.lon_deg <= 180):
        raise AreaError(f"origin lat/lon out of range: {origin.lat_deg}, {origin.lon_deg}")
    cd = doc.get("constraints", {})
    if not isinstance(cd, dict):
        raise AreaError("area.constraints must be an object")
    unknown = set(cd) - set(Constraints.__dataclass_fields__)
    if unknown:
        raise AreaError(f"constraints has unknown fields: {', '.join(sorted(unknown))}")
    defaults = Constraints()
    constraints = Constraints(**{k: _number(cd, k, "constraints", getattr(defaults, k))
                                 for k in Constraints.__dataclass_fields__})
    width, height = cols * cell, rows * cell
    td = doc.get("terrain", {"shekel": {"peak_m": 0.0}})
    if not isinstance(td, dict):
        raise AreaError("area.terrain must be an object")
    if "elevation_m" in td:
        try:
            grid = np.asarray(td["elevation_m"], dtype=float)
        except (TypeError, ValueError):
            raise AreaError("terrain.elevation_m must be a 2-D list of numbers") from None
        if grid.size > 4 * MAX_CELLS * 16:
            raise AreaError("terrain.elevation_m is too large")
        try:
            terrain = Terrain(_number(td, "resolution_m", "terrain"), grid)
        except ValueError as exc:
            raise AreaError(str(exc)) from None
    else:
        sd = td.get("shekel", {})
        if not isinstance(sd, dict):
            raise AreaError("terrain.shekel must be an object")
        peak = _number(sd, "peak_m", "terrain.shekel", 0.0)
        if peak < 0:
            raise AreaError(f"terrain.shekel.peak_m must not be negative, got {peak}")
        res = _number(sd, "resolution_m", "terrain.shekel", min(cell / 5.0, 25.0))
        if res <= 0 or (width / res + 1) * (height / res + 1) > 4 * MAX_CELLS * 16:
            raise AreaError(f"terrain.shekel.resolution_m {res} is not usable for this area")
        terrain = Terrain.shekel(width, height, peak, res)
    zones = []
    zd = doc.get("zones", [])
    if not isinstance(zd, list):
        raise AreaError("area.zones must be a list")
    for k, z in enumerate(zd):
        if not isinstance(z, dict) or not isinstance(z.get("polygon_m"), list):
            raise AreaError(f"zones[{k}] must be an object with polygon_m: [[x, y], ...]")
        pts = []
        for m, p in enumerate(z["polygon_m"]):
            if (not isinstance(p, (list, tuple)) or len(p) != 2
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                               for v in p)):
                raise AreaError(f"zones[{k}].polygon_m[{m}] must be [x, y]")
            pts.append((float(p[0]), float(p[1])))
        zones.append(Zone(str(z.get("name", f"zone-{k + 1}")), tuple(pts)))
    base = doc.get("base_station_m", [width / 2.0, 0.0])
    if (not isinstance(base, (list, tuple)) or len(base) != 2
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in base)):
        raise AreaError("area.base_station_m must be [x, y]")
    area = Area(rows, cols, cell, terrain, tuple(zones), (float(base[0]), float(base[1])),
                origin, constraints)
    vehicles = doc.get("vehicles")
    if vehicles is not None and (isinstance(vehicles, bool) or not isinstance(vehicles, int)
                                 or not 1 <= vehicles <= 64):
        raise AreaError(f"area.vehicles must be a whole number 1..64, got {vehicles!r}")
    return area, vehicles
