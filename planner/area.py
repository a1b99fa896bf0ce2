"""The operational area: cell grid, restricted zones, base station, cell importance (SAI)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon

from planner.terrain import Terrain

# Bytes a plan may spend per cell per particle before we refuse the request as too large.
MAX_CELLS = 250_000


class AreaError(ValueError):
    """An area, zone or request that cannot be planned, with a message naming the field."""


@dataclass(frozen=True)
class Origin:
    """Geodetic anchor of the local frame: the area's south-west corner."""

    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_amsl_m: float = 0.0


@dataclass(frozen=True)
class Zone:
    """A restricted polygon in local metres that no vehicle may enter."""

    name: str
    polygon_m: tuple[tuple[float, float], ...]

    @classmethod
    def rectangle(cls, name: str, x0_m: float, y0_m: float, x1_m: float, y1_m: float) -> Zone:
        """An axis-aligned rectangle, the paper's zone shape."""
        return cls(name, ((x0_m, y0_m), (x1_m, y0_m), (x1_m, y1_m), (x0_m, y1_m)))

    def shape(self) -> Polygon:
        """The zone as a shapely polygon."""
        return Polygon(self.polygon_m)


@dataclass(frozen=True)
class Constraints:
    """Flight limits every plan must keep (the `constraints` block of plan.json)."""

    alt_min_m: float = 0.0
    alt_max_m: float = 75.0
    terrain_clearance_m: float = 5.0
    sensor_radius_m: float = 40.0
    min_separation_m: float = 10.0
    max_turn_deg: float = 90.0
    speed_mps: float = 10.0


@dataclass(frozen=True)
class Area:
    """A rows x cols grid of square cells anchored at `origin`, with zones and a base station.

    Local frame: x east, y north, metres; cell (r, c) spans
    x in [c * cell, (c + 1) * cell], y in [r * cell, (r + 1) * cell].
    """

    rows: int
    cols: int
    cell_size_m: float
    terrain: Terrain
    zones: tuple[Zone, ...] = ()
    base_station_m: tuple[float, float] = (0.0, 0.0)
    origin: Origin = field(default_factory=Origin)
    constraints: Constraints = field(default_factory=Constraints)

    def __post_init__(self) -> None:
        validate_area(self)

    @property
    def width_m(self) -> float:
        """Extent along x."""
        return self.cols * self.cell_size_m

    @property
    def height_m(self) -> float:
        """Extent along y."""
        return self.rows * self.cell_size_m

    def cell_centres_m(self) -> np.ndarray:
        """Centres of all cells, shape (rows, cols, 2) as (x, y)."""
        xs = (np.arange(self.cols) + 0.5) * self.cell_size_m
        ys = (np.arange(self.rows) + 0.5) * self.cell_size_m
        xx, yy = np.meshgrid(xs, ys)
        return np.stack([xx, yy], axis=-1)

    def restricted_cells(self) -> np.ndarray:
        """Boolean (rows, cols): cells whose centre lies inside (or on) a restricted zone."""
        mask = np.zeros((self.rows, self.cols), dtype=bool)
        if not self.zones:
            return mask
        centres = shapely.points(self.cell_centres_m().reshape(-1, 2))
        for zone in self.zones:
            mask |= shapely.intersects(zone.shape(), centres).reshape(self.rows, self.cols)
        return mask

    def required_cells(self) -> np.ndarray:
        """Boolean (rows, cols): cells a full-coverage plan must survey."""
        return ~self.restricted_cells()

    def zone_union(self) -> Polygon | None:
        """All restricted zones as one geometry, or None when there are none."""
        if not self.zones:
            return None
        return shapely.union_all([z.shape() for z in self.zones])


def validate_area(area: Area) -> None:
    """Refuse an area that cannot be planned; each message names the offending field."""
    for name in ("rows", "cols"):
        value = getattr(area, name)
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise AreaError(f"area.{name} must be a positive whole number, got {value!r}")
    if area.rows * area.cols > MAX_CELLS:
        raise AreaError(
            f"area.rows x area.cols = {area.rows * area.cols} cells exceeds the limit "
            f"of {MAX_CELLS}")
    if not (np.isfinite(area.cell_size_m) and area.cell_size_m > 0):
        raise AreaError(f"area.cell_size_m must be a positive number, got {area.cell_size_m!r}")
    c = area.constraints
    for name, value in vars(c).items():
        if not np.isfinite(value):
            raise AreaError(f"constraints.{name} must be a finite number, got {value!r}")
    for name in ("sensor_radius_m", "speed_mps", "max_turn_deg"):
        if getattr(c, name) <= 0:
            raise AreaError(f"constraints.{name} must be positive, got {getattr(c, name)!r}")
    if c.min_separation_m < 0 or c.terrain_clearance_m < 0:
        raise AreaError("constraints.min_separation_m and terrain_clearance_m must not be negative")
    if c.alt_max_m <= c.alt_min_m:
        raise AreaError(
            f"constraints.alt_max_m ({c.alt_max_m}) must be above alt_min_m ({c.alt_min_m})")
    ground_top = area.terrain.max_height_m + c.terrain_clearance_m
    if ground_top > c.alt_max_m:
        raise AreaError(
            f"terrain peak {area.terrain.max_height_m:.1f} m plus clearance "
            f"{c.terrain_clearance_m} m is above constraints.alt_max_m {c.alt_max_m} m")
    tw, th = area.terrain.extent_m
    if tw + 1e-6 < area.width_m or th + 1e-6 < area.height_m:
        raise AreaError(
            f"terrain spans {tw:.0f} x {th:.0f} m but the area is "
            f"{area.width_m:.0f} x {area.height_m:.0f} m")
    bx, by = area.base_station_m
    if not (np.isfinite(bx) and np.isfinite(by)
            and 0 <= bx <= area.width_m and 0 <= by <= area.height_m):
        raise AreaError(f"base_station_m {area.base_station_m!r} lies outside the area")
    bounds = Polygon([(0, 0), (area.width_m, 0), (area.width_m, area.height_m), (0, area.height_m)])
    for k, zone in enumerate(area.zones):
        where = f"zones[{k}] ({zone.name!r})"
        pts = np.asarray(zone.polygon_m, dtype=float)
        if pts.ndim != 2 or pts.shape[0] < 3 or pts.shape[1] != 2:
            raise AreaError(f"{where}.polygon_m needs at least three [x, y] points")
        if not np.all(np.isfinite(pts)):
            raise AreaError(f"{where}.polygon_m contains NaN or infinite coordinates")
        shape = zone.shape()
        if not shape.is_valid:
            raise AreaError(f"{where}.polygon_m is self-intersecting or degenerate")
        if shape.area <= 0:
            raise AreaError(f"{where}.polygon_m encloses no area")
        if not bounds.buffer(1e-6).contains(shape):
            raise AreaError(f"{where} extends outside the operational area")
        if shape.buffer(c.min_separation_m).intersects(shapely.Point(bx, by)):
            raise AreaError(f"{where} covers (or crowds) the ground base station at {bx}, {by}")
    if not area.required_cells().any():
        raise AreaError("restricted zones leave no free cell to survey")


def sai_levels(rows: int, cols: int) -> np.ndarray:
    """Importance level of each cell: edge ring 3, middle ring 2, centre 1.

    The rings split the distance to the nearest border into thirds of the half-width.
    """
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    depth = np.minimum(np.minimum(r, rows - 1 - r), np.minimum(c, cols - 1 - c))
    half = max(1, (min(rows, cols) + 1) // 2)
    ring = np.ceil(half / 3)
    level = np.where(depth < ring, 3, np.where(depth < 2 * ring, 2, 1))
    return level.astype(np.int8)


def initial_cell_values(levels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Initial SAI cell values in 4..10 (Table 2): levels 1, 2, 3 -> 4-6, 6-8, 8-10."""
    low = 4 + 2 * (levels.astype(float) - 1)
    return low + rng.integers(0, 3, size=levels.shape)


def environmental_risk(rows: int, cols: int, rng: np.random.Generator) -> np.ndarray:
    """Environmental risk of each cell, 1..5 (Table 2); a waypoint takes its cell's."""
    return rng.integers(1, 6, size=(rows, cols)).astype(float)
