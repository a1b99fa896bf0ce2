"""An independent judge of a plan, read from its `gcs.plan/1` document alone.

Nothing here imports the rest of `planner`: the verifier parses the document itself and checks
every constraint geometrically and exactly (coverage by distance to the flown polyline, terrain
clearance along whole segments, separation at every instant), so a planner bug cannot hide
behind a shared helper.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import shapely
from shapely.geometry import Polygon

SCHEMA = "gcs.plan/1"
TOL_M = 1e-6
TOL_DEG = 1e-6
VIOLATION_KINDS = ("coverage", "zone", "area", "terrain", "altitude", "turn", "separation")
CONSTRAINT_FIELDS = ("alt_min_m", "alt_max_m", "terrain_clearance_m", "sensor_radius_m",
                     "min_separation_m", "max_turn_deg", "speed_mps")
# Segments shorter than this carry no direction (a repeated waypoint) and are skipped in turns.
_MIN_SEGMENT_M = 1e-9
# Bound on candidate (piece, cell) pairs held in memory at once by the coverage pass.
_CANDIDATE_CHUNK = 2_000_000


class PlanDocumentError(ValueError):
    """A plan document that is malformed; the message names the offending field."""


@dataclass(frozen=True)
class Violation:
    """One broken rule: kind is one of VIOLATION_KINDS; vehicle is an id, "a,b" for a pair."""

    kind: str
    vehicle: str | None
    detail: str


@dataclass(frozen=True)
class VehicleStats:
    """What one vehicle's flight measures."""

    id: str
    start_time_s: float
    end_time_s: float
    length_2d_m: float
    length_3d_m: float
    flight_time_2d_s: float
    flight_time_s: float
    max_turn_deg: float
    min_terrain_clearance_m: float


@dataclass(frozen=True)
class VerificationReport:
    """The verdict on one plan and the figures it was reached from."""

    ok: bool
    coverage: float
    required_cells: int
    uncovered_cells: tuple[tuple[int, int], ...]
    violations: tuple[Violation, ...]
    vehicles: tuple[VehicleStats, ...]
    makespan_s: float
    min_separation_m: float
    min_terrain_clearance_m: float
    max_turn_deg: float
    weighted_mean_first_coverage_s: float
    mean_first_coverage_s: float

    def count(self, kind: str) -> int:
        """Number of violations of one kind."""
        return sum(1 for v in self.violations if v.kind == kind)

    def to_dict(self) -> dict[str, Any]:
        """The report as JSON-safe data; infinities and NaN become None."""
        return _json_safe(asdict(self))

    def summary_lines(self) -> list[str]:
        """A human verdict line, then one line per violated kind with its count and an example."""
        verdict = "VERIFIED" if self.ok else "FAILED"
        n = len(self.violations)
        lines = [f"{verdict}: coverage {100.0 * self.coverage:.1f} % of {self.required_cells} "
                 f"required cells, {n} violation{'' if n == 1 else 's'}"]
        for kind in VIOLATION_KINDS:
            found = [v for v in self.violations if v.kind == kind]
            if found:
                lines.append(f"  {kind}: {len(found)} (first: {found[0].detail})")
        return lines


@dataclass(frozen=True)
class ZoneDoc:
    """A restricted polygon as read from the document."""

    name: str
    polygon_m: np.ndarray


@dataclass(frozen=True)
class VehicleDoc:
    """One vehicle's flight as read from the document."""

    id: str
    start_time_s: float
    path_m: np.ndarray
    sortie_starts: tuple[int, ...]


@dataclass(frozen=True)
class PlanDocument:
    """The fields of a `gcs.plan/1` document the verifier judges, parsed and checked."""

    rows: int
    cols: int
    cell_size_m: float
    alt_min_m: float
    alt_max_m: float
    terrain_clearance_m: float
    sensor_radius_m: float
    min_separation_m: float
    max_turn_deg: float
    speed_mps: float
    terrain_resolution_m: float
    elevation_m: np.ndarray
    zones: tuple[ZoneDoc, ...]
    vehicles: tuple[VehicleDoc, ...]
    base_station_m: tuple[float, float]

    @property
    def width_m(self) -> float:
        """Extent of the area along x."""
        return self.cols * self.cell_size_m

    @property
    def height_m(self) -> float:
        """Extent of the area along y."""
        return self.rows * self.cell_size_m


# --------------------------------------------------------------------------- parsing


def _number(value: Any, where: str, *, positive: bool = False,
            non_negative: bool = False) -> float:
    # bool is an int in Python, but `true` for a coordinate is a broken document.
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise PlanDocumentError(f"{where} is not a number: {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise PlanDocumentError(f"{where} is not finite: {value!r}")
    if positive and out <= 0:
        raise PlanDocumentError(f"{where} must be positive, got {out!r}")
    if non_negative and out < 0:
        raise PlanDocumentError(f"{where} must not be negative, got {out!r}")
    return out


def _whole(value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise PlanDocumentError(f"{where} must be a positive whole number, got {value!r}")
    return int(value)


def _section(doc: dict[str, Any], key: str) -> dict[str, Any]:
    if key not in doc:
        raise PlanDocumentError(f"{key} is missing")
    value = doc[key]
    if not isinstance(value, dict):
        raise PlanDocumentError(f"{key} is not an object")
    return value


def _field(section: dict[str, Any], key: str, where: str) -> Any:
    if key not in section:
        raise PlanDocumentError(f"{where} is missing")
    return section[key]


def _points(value: Any, where: str, dims: int) -> np.ndarray:
    shape = "[x, y, z]" if dims == 3 else "[x, y]"
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise PlanDocumentError(f"{where} is not a list of {shape}")
    out = np.empty((len(value), dims))
    for k, p in enumerate(value):
        if (not isinstance(p, (list, tuple)) or len(p) != dims
                or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in p)):
            raise PlanDocumentError(f"{where}[{k}] is not {shape}")
        out[k] = p
        if not np.all(np.isfinite(out[k])):
            raise PlanDocumentError(f"{where}[{k}] is not finite")
    return out


def parse_document(doc: Any) -> PlanDocument:
    """Check a `gcs.plan/1` document and read the fields the verifier needs."""
    if not isinstance(doc, dict):
        raise PlanDocumentError("the plan document is not a JSON object")
    if doc.get("schema") != SCHEMA:
        raise PlanDocumentError(f"schema must be {SCHEMA!r}, got {doc.get('schema')!r}")
    area = _section(doc, "area")
    rows = _whole(_field(area, "rows", "area.rows"), "area.rows")
    cols = _whole(_field(area, "cols", "area.cols"), "area.cols")
    cell = _number(_field(area, "cell_size_m", "area.cell_size_m"), "area.cell_size_m",
                   positive=True)

    cons = _section(doc, "constraints")
    c = {k: _number(_field(cons, k, f"constraints.{k}"), f"constraints.{k}")
         for k in CONSTRAINT_FIELDS}
    for k in ("sensor_radius_m", "speed_mps", "max_turn_deg"):
        if c[k] <= 0:
            raise PlanDocumentError(f"constraints.{k} must be positive, got {c[k]!r}")
    for k in ("terrain_clearance_m", "min_separation_m"):
        if c[k] < 0:
            raise PlanDocumentError(f"constraints.{k} must not be negative, got {c[k]!r}")
    if c["alt_max_m"] < c["alt_min_m"]:
        raise PlanDocumentError("constraints.alt_max_m is below constraints.alt_min_m")

    terrain = _section(doc, "terrain")
    res = _number(_field(terrain, "resolution_m", "terrain.resolution_m"),
                  "terrain.resolution_m", positive=True)
    grid_raw = _field(terrain, "elevation_m", "terrain.elevation_m")
    if not isinstance(grid_raw, (list, tuple)) or not grid_raw:
        raise PlanDocumentError("terrain.elevation_m is not a non-empty list of rows")
    width = None
    for j, row in enumerate(grid_raw):
        if not isinstance(row, (list, tuple)) or not row:
            raise PlanDocumentError(f"terrain.elevation_m[{j}] is not a non-empty list")
        if width is None:
            width = len(row)
        elif len(row) != width:
            raise PlanDocumentError(
                f"terrain.elevation_m[{j}] has {len(row)} samples, row 0 has {width}")
        for i, h in enumerate(row):
            _number(h, f"terrain.elevation_m[{j}][{i}]")
    elevation = np.asarray(grid_raw, dtype=float)

    zones_raw = doc.get("restricted", [])
    if not isinstance(zones_raw, list):
        raise PlanDocumentError("restricted is not a list")
    zones = []
    for k, z in enumerate(zones_raw):
        if not isinstance(z, dict):
            raise PlanDocumentError(f"restricted[{k}] is not an object")
        name = str(z.get("name", f"zone-{k + 1}"))
        poly = _points(_field(z, "polygon_m", f"restricted[{k}].polygon_m"),
                       f"restricted[{k}].polygon_m", 2)
        if len(poly) < 3:
            raise PlanDocumentError(f"restricted[{k}].polygon_m needs at least 3 points")
        if not Polygon(poly).is_valid or Polygon(poly).area <= 0:
            raise PlanDocumentError(f"restricted[{k}].polygon_m is not a simple polygon")
        zones.append(ZoneDoc(name, poly))

    vehicles_raw = _field(doc, "vehicles", "vehicles")
    if not isinstance(vehicles_raw, list):
        raise PlanDocumentError("vehicles is not a list")
    vehicles: list[VehicleDoc] = []
    seen: dict[str, int] = {}
    for k, v in enumerate(vehicles_raw):
        if not isinstance(v, dict):
            raise PlanDocumentError(f"vehicles[{k}] is not an object")
        vid = _field(v, "id", f"vehicles[{k}].id")
        if not isinstance(vid, str) or not vid:
            raise PlanDocumentError(f"vehicles[{k}].id is not a non-empty string")
        if vid in seen:
            raise PlanDocumentError(f"vehicles[{k}].id {vid!r} repeats vehicles[{seen[vid]}]")
        seen[vid] = k
        start = _number(v.get("start_time_s", 0.0), f"vehicles[{k}].start_time_s")
        path = _points(_field(v, "path_m", f"vehicles[{k}].path_m"), f"vehicles[{k}].path_m", 3)
        if len(path) == 0:
            raise PlanDocumentError(f"vehicles[{k}].path_m is empty")
        starts_raw = v.get("sortie_starts", [0])
        if not isinstance(starts_raw, list) or any(
                isinstance(i, bool) or not isinstance(i, int) for i in starts_raw):
            raise PlanDocumentError(f"vehicles[{k}].sortie_starts is not a list of indices")
        vehicles.append(VehicleDoc(vid, start, path, tuple(starts_raw)))

    base_raw = doc.get("base_station_m", [0.0, 0.0])
    if not isinstance(base_raw, (list, tuple)) or len(base_raw) != 2:
        raise PlanDocumentError("base_station_m is not [x, y]")
    base = (_number(base_raw[0], "base_station_m[0]"), _number(base_raw[1], "base_station_m[1]"))

    return PlanDocument(rows, cols, cell, c["alt_min_m"], c["alt_max_m"],
                        c["terrain_clearance_m"], c["sensor_radius_m"], c["min_separation_m"],
                        c["max_turn_deg"], c["speed_mps"], res, elevation, tuple(zones),
                        tuple(vehicles), base)


# --------------------------------------------------------------------------- cells


def _sai_levels(rows: int, cols: int) -> np.ndarray:
    # The same ring rule as the planner's area model, restated so the verifier stands alone.
    r = np.arange(rows)[:, None]
    c = np.arange(cols)[None, :]
    depth = np.minimum(np.minimum(r, rows - 1 - r), np.minimum(c, cols - 1 - c))
    half = max(1, (min(rows, cols) + 1) // 2)
    ring = math.ceil(half / 3)
    return np.where(depth < ring, 3, np.where(depth < 2 * ring, 2, 1)).astype(np.int8)


def _cell_centres(p: PlanDocument) -> tuple[np.ndarray, np.ndarray]:
    xs = (np.arange(p.cols) + 0.5) * p.cell_size_m
    ys = (np.arange(p.rows) + 0.5) * p.cell_size_m
    return np.meshgrid(xs, ys)


def required_cells(doc: dict[str, Any] | PlanDocument) -> np.ndarray:
    """Boolean (rows, cols): cells whose centre is outside every restricted polygon."""
    p = doc if isinstance(doc, PlanDocument) else parse_document(doc)
    mask = np.ones((p.rows, p.cols), dtype=bool)
    if p.zones:
        xx, yy = _cell_centres(p)
        centres = shapely.points(xx.ravel(), yy.ravel())
        for z in p.zones:
            # intersects counts a centre on the boundary as inside, as the model says.
            mask &= ~shapely.intersects(Polygon(z.polygon_m), centres).reshape(p.rows, p.cols)
    return mask


def _vertex_times(p: PlanDocument, v: VehicleDoc) -> np.ndarray:
    seg = np.linalg.norm(np.diff(v.path_m, axis=0), axis=1)
    return v.start_time_s + np.concatenate([[0.0], np.cumsum(seg)]) / p.speed_mps


def _track_pieces(p: PlanDocument) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every vehicle's horizontal track as short pieces (a, b, t_a, t_b).

    Long segments are cut into pieces no longer than a few cells so the bounding box of each
    piece holds a bounded number of candidate cells; cutting leaves the covered set and the
    timing unchanged.
    """
    starts, ends, ta, tb = [], [], [], []
    max_piece = 2.0 * max(p.cell_size_m, p.sensor_radius_m)
    for v in p.vehicles:
        xy = v.path_m[:, :2]
        t = _vertex_times(p, v)
        if len(xy) == 1:
            starts.append(xy)
            ends.append(xy)
            ta.append(t)
            tb.append(t)
            continue
        a, b = xy[:-1], xy[1:]
        n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / max_piece)).astype(np.intp)
        seg = np.repeat(np.arange(len(a)), n)
        k = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        f0 = (k / n[seg])[:, None]
        f1 = ((k + 1) / n[seg])[:, None]
        d = (b - a)[seg]
        dt = (t[1:] - t[:-1])[seg]
        starts.append(a[seg] + f0 * d)
        ends.append(a[seg] + f1 * d)
        ta.append(t[:-1][seg] + f0[:, 0] * dt)
        tb.append(t[:-1][seg] + f1[:, 0] * dt)
    if not starts:
        empty = np.empty((0, 2))
        return empty, empty, np.empty(0), np.empty(0)
    return (np.concatenate(starts), np.concatenate(ends), np.concatenate(ta),
            np.concatenate(tb))


def _first_times(p: PlanDocument) -> np.ndarray:
    """Earliest time each cell centre comes within the sensor radius; inf if never."""
    rows, cols, cell = p.rows, p.cols, p.cell_size_m
    radius = p.sensor_radius_m + TOL_M
    best = np.full(rows * cols, np.inf)
    a, b, ta, tb = _track_pieces(p)
    if len(a) == 0:
        return best.reshape(rows, cols)
    lo = np.minimum(a, b) - radius
    hi = np.maximum(a, b) + radius
    c0 = np.clip(np.ceil(lo[:, 0] / cell - 0.5), 0, cols).astype(np.intp)
    c1 = np.clip(np.floor(hi[:, 0] / cell - 0.5), -1, cols - 1).astype(np.intp)
    r0 = np.clip(np.ceil(lo[:, 1] / cell - 0.5), 0, rows).astype(np.intp)
    r1 = np.clip(np.floor(hi[:, 1] / cell - 0.5), -1, rows - 1).astype(np.intp)
    nc = np.maximum(0, c1 - c0 + 1)
    counts = nc * np.maximum(0, r1 - r0 + 1)
    # Walk the pieces in chunks so the candidate arrays stay a bounded size.
    cum = np.cumsum(counts)
    begin = 0
    while begin < len(a):
        base = cum[begin - 1] if begin else 0
        end = int(np.searchsorted(cum, base + _CANDIDATE_CHUNK, side="right"))
        end = max(end, begin + 1)
        sl = slice(begin, end)
        cnt = counts[sl]
        piece = np.repeat(np.arange(begin, end), cnt)
        local = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        col = c0[piece] + local % nc[piece]
        row = r0[piece] + local // nc[piece]
        centre = np.stack([(col + 0.5) * cell, (row + 0.5) * cell], axis=1)
        t = _entry_times(a[piece], b[piece], ta[piece], tb[piece], centre, p.sensor_radius_m)
        hit = np.isfinite(t)
        np.minimum.at(best, row[hit] * cols + col[hit], t[hit])
        begin = end
    return best.reshape(rows, cols)


def _entry_times(a: np.ndarray, b: np.ndarray, ta: np.ndarray, tb: np.ndarray,
                 centre: np.ndarray, radius_m: float) -> np.ndarray:
    """Earliest time on each piece a->b (timed ta->tb) within `radius_m` of `centre`; inf if none.

    A centre counts as sensed within TOL_M beyond the radius; its time is still the exact entry
    into the radius, or the closest approach when the track only grazes the tolerance band.
    """
    d = b - a
    w = a - centre
    qa = np.einsum("ij,ij->i", d, d)
    qb = np.einsum("ij,ij->i", w, d)
    ww = np.einsum("ij,ij->i", w, w)
    with np.errstate(divide="ignore", invalid="ignore"):
        u_closest = np.where(qa > 0, np.clip(-qb / qa, 0.0, 1.0), 0.0)
    gap = w + u_closest[:, None] * d
    hit = np.einsum("ij,ij->i", gap, gap) <= (radius_m + TOL_M) ** 2
    qc = ww - radius_m * radius_m
    disc = qb * qb - qa * qc
    with np.errstate(divide="ignore", invalid="ignore"):
        # Smaller root of qa u^2 + 2 qb u + qc in the cancellation-free form; meaningful when
        # the piece moves toward the centre (qb < 0) from outside (qc > 0).
        u_entry = qc / (-qb + np.sqrt(np.maximum(disc, 0.0)))
    entering = (qc > 0) & (qb < 0) & (disc >= 0) & (u_entry <= 1.0)
    u = np.where(qc <= 0, 0.0, np.where(entering, u_entry, u_closest))
    return np.where(hit, ta + u * (tb - ta), np.inf)


def first_coverage_times(doc: dict[str, Any]) -> np.ndarray:
    """(rows, cols) earliest time any vehicle senses each cell; NaN if never or not required."""
    p = parse_document(doc)
    t = _first_times(p)
    t[~required_cells(p) | ~np.isfinite(t)] = np.nan
    return t


# --------------------------------------------------------------------------- per-vehicle checks


def _ground_m(p: PlanDocument, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    grid = p.elevation_m
    rows, cols = grid.shape
    fx = np.clip(x / p.terrain_resolution_m, 0.0, cols - 1)
    fy = np.clip(y / p.terrain_resolution_m, 0.0, rows - 1)
    i0 = np.clip(np.floor(fx).astype(np.intp), 0, max(cols - 2, 0))
    j0 = np.clip(np.floor(fy).astype(np.intp), 0, max(rows - 2, 0))
    i1 = np.minimum(i0 + 1, cols - 1)
    j1 = np.minimum(j0 + 1, rows - 1)
    tx = fx - i0
    ty = fy - j0
    return (grid[j0, i0] * (1 - tx) * (1 - ty) + grid[j0, i1] * tx * (1 - ty)
            + grid[j1, i0] * (1 - tx) * ty + grid[j1, i1] * tx * ty)


def _grid_crossings(f0: np.ndarray, f1: np.ndarray, top: int) -> tuple[np.ndarray, np.ndarray]:
    """(segment index, s) where f(s) = f0 + s (f1 - f0) crosses an integer in [0, top]."""
    moving = f0 != f1
    lo = np.ceil(np.clip(np.minimum(f0, f1), 0, top))
    hi = np.floor(np.clip(np.maximum(f0, f1), 0, top))
    n = np.where(moving, np.maximum(0, hi - lo + 1), 0).astype(np.intp)
    seg = np.repeat(np.arange(len(f0)), n)
    k = lo[seg] + (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n))
    s = (k - f0[seg]) / (f1[seg] - f0[seg])
    return seg, np.clip(s, 0.0, 1.0)


def _clearance(p: PlanDocument, path: np.ndarray) -> tuple[float, np.ndarray]:
    """Least height above ground along the whole polyline, and where it occurs (x, y, z).

    Bilinear ground along a straight segment is quadratic between the crossings of terrain
    grid lines, so each piece's minimum is at an end or at the quadratic's vertex.
    """
    if len(path) == 1:
        gap = path[0, 2] - _ground_m(p, path[:1, 0], path[:1, 1])[0]
        return float(gap), path[0]
    a, b = path[:-1], path[1:]
    res = p.terrain_resolution_m
    rows, cols = p.elevation_m.shape
    sx_seg, sx = _grid_crossings(a[:, 0] / res, b[:, 0] / res, cols - 1)
    sy_seg, sy = _grid_crossings(a[:, 1] / res, b[:, 1] / res, rows - 1)
    m = len(a)
    seg = np.concatenate([np.arange(m), np.arange(m), sx_seg, sy_seg])
    s = np.concatenate([np.zeros(m), np.ones(m), sx, sy])
    order = np.lexsort((s, seg))
    seg, s = seg[order], s[order]
    same = seg[1:] == seg[:-1]
    pseg, s0, s1 = seg[:-1][same], s[:-1][same], s[1:][same]

    def gap_at(k: np.ndarray, u: np.ndarray) -> np.ndarray:
        q = a[k] + u[:, None] * (b[k] - a[k])
        return q[:, 2] - _ground_m(p, q[:, 0], q[:, 1])

    g0 = gap_at(pseg, s0)
    g1 = gap_at(pseg, s1)
    gm = gap_at(pseg, 0.5 * (s0 + s1))
    # Fit gap(v) = qa v^2 + qb v + g0 on v in [0, 1] through the three samples (exact: the gap
    # is quadratic on a piece); a convex piece may dip below both ends at its vertex.
    qa = 2.0 * (g0 + g1 - 2.0 * gm)
    qb = g1 - g0 - qa
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(qa > 1e-12, -qb / (2.0 * qa), 0.0)
    inner = (v > 0) & (v < 1)
    gv = np.full(len(pseg), np.inf)
    if inner.any():
        gv[inner] = gap_at(pseg[inner], s0[inner] + v[inner] * (s1[inner] - s0[inner]))
    cand = np.stack([g0, g1, gv])
    s_cand = np.stack([s0, s1, s0 + v * (s1 - s0)])
    flat = int(np.argmin(cand))
    which, idx = divmod(flat, len(pseg))
    k = pseg[idx]
    where = a[k] + s_cand[which, idx] * (b[k] - a[k])
    return float(cand[which, idx]), where


def _turns_deg(path: np.ndarray) -> np.ndarray:
    d = np.diff(path, axis=0)
    d = d[np.linalg.norm(d, axis=1) > _MIN_SEGMENT_M]
    if len(d) < 2:
        return np.zeros(0)
    cross = np.linalg.norm(np.cross(d[:-1], d[1:]), axis=1)
    dot = np.einsum("ij,ij->i", d[:-1], d[1:])
    return np.degrees(np.arctan2(cross, dot))


def _check_vehicle(p: PlanDocument, v: VehicleDoc, zones: list[Polygon],
                   out: list[Violation]) -> VehicleStats:
    path = v.path_m
    seg3 = np.linalg.norm(np.diff(path, axis=0), axis=1)
    seg2 = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
    len3, len2 = float(seg3.sum()), float(seg2.sum())

    outside = ((path[:, 0] < -TOL_M) | (path[:, 0] > p.width_m + TOL_M)
               | (path[:, 1] < -TOL_M) | (path[:, 1] > p.height_m + TOL_M))
    if outside.any():
        k = int(np.argmax(outside))
        out.append(Violation("area", v.id,
                             f"{v.id}: {int(outside.sum())} point(s) outside the "
                             f"{p.width_m:g} x {p.height_m:g} m area, first path_m[{k}] at "
                             f"({path[k, 0]:.1f}, {path[k, 1]:.1f})"))

    # z is linear between points, so the points bound it everywhere.
    low = path[:, 2] < p.alt_min_m - TOL_M
    high = path[:, 2] > p.alt_max_m + TOL_M
    if (low | high).any():
        k = int(np.argmax(low | high))
        out.append(Violation("altitude", v.id,
                             f"{v.id}: {int((low | high).sum())} point(s) outside "
                             f"{p.alt_min_m:g}..{p.alt_max_m:g} m, first path_m[{k}] at "
                             f"z = {path[k, 2]:.2f} m"))

    clearance, where = _clearance(p, path)
    if clearance < p.terrain_clearance_m - TOL_M:
        out.append(Violation("terrain", v.id,
                             f"{v.id}: {clearance:.2f} m above ground at ({where[0]:.1f}, "
                             f"{where[1]:.1f}, {where[2]:.1f}), needs "
                             f"{p.terrain_clearance_m:g} m"))

    turns = _turns_deg(path)
    max_turn = float(turns.max()) if len(turns) else 0.0
    sharp = turns > p.max_turn_deg + TOL_DEG
    if sharp.any():
        out.append(Violation("turn", v.id,
                             f"{v.id}: {int(sharp.sum())} turn(s) above {p.max_turn_deg:g} deg, "
                             f"sharpest {max_turn:.2f} deg"))

    # Segment by segment: the polyline meets a zone's interior exactly when one of its
    # segments does, or (for a path that never moves horizontally) one of its points does.
    moving = seg2 > _MIN_SEGMENT_M
    segments = shapely.linestrings(np.stack([path[:-1, :2], path[1:, :2]], axis=1)[moving])
    points = shapely.points(path[:, :2])
    for zone, poly in zip(p.zones, zones, strict=True):
        enters = shapely.intersects(poly, segments) & ~shapely.touches(poly, segments)
        inside_points = shapely.contains_properly(poly, points)
        if enters.any() or inside_points.any():
            inside_m = float(shapely.length(shapely.intersection(segments[enters], poly)).sum())
            out.append(Violation("zone", v.id,
                                 f"{v.id} enters {zone.name} for {inside_m:.1f} m"))

    end = v.start_time_s + len3 / p.speed_mps
    return VehicleStats(v.id, v.start_time_s, end, len2, len3, len2 / p.speed_mps,
                        len3 / p.speed_mps, max_turn, clearance)


# --------------------------------------------------------------------------- separation


def _timed_track(p: PlanDocument, v: VehicleDoc) -> tuple[np.ndarray, np.ndarray]:
    # A repeated waypoint takes no time; dropping it keeps the time axis strictly increasing.
    path = v.path_m
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1)
                           > _MIN_SEGMENT_M])
    path = path[keep]
    return _vertex_times(p, VehicleDoc(v.id, v.start_time_s, path, ())), path


def _position(t: np.ndarray, times: np.ndarray, path: np.ndarray) -> np.ndarray:
    return np.stack([np.interp(t, times, path[:, k]) for k in range(3)], axis=1)


def _pair_closest(ta: np.ndarray, pa: np.ndarray, tb: np.ndarray,
                  pb: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Per interval of common flight: the closest approach (time, distance); None if disjoint."""
    lo = max(ta[0], tb[0])
    hi = min(ta[-1], tb[-1])
    if lo > hi:
        return None
    t = np.concatenate([[lo, hi], ta[(ta > lo) & (ta < hi)], tb[(tb > lo) & (tb < hi)]])
    t = np.unique(t)
    rel = _position(t, ta, pa) - _position(t, tb, pb)
    if len(t) == 1:
        return t, np.linalg.norm(rel, axis=1)
    d0 = rel[:-1]
    vel = rel[1:] - rel[:-1]
    vv = np.einsum("ij,ij->i", vel, vel)
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(vv > 0, -np.einsum("ij,ij->i", d0, vel) / vv, 0.0)
    u = np.clip(u, 0.0, 1.0)
    dist = np.linalg.norm(d0 + u[:, None] * vel, axis=1)
    return t[:-1] + u * (t[1:] - t[:-1]), dist


def _separation(p: PlanDocument, out: list[Violation]) -> float:
    tracks = [_timed_track(p, v) for v in p.vehicles]
    least = math.inf
    need = p.min_separation_m - TOL_M
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            found = _pair_closest(*tracks[i], *tracks[j])
            if found is None:
                continue
            when, dist = found
            k = int(np.argmin(dist))
            least = min(least, float(dist[k]))
            close = dist < need
            if close.any():
                # Adjacent close intervals are one encounter.
                encounters = int(close[0]) + int(np.count_nonzero(close[1:] & ~close[:-1]))
                a, b = p.vehicles[i].id, p.vehicles[j].id
                out.append(Violation("separation", f"{a},{b}",
                                     f"{a} and {b} {dist[k]:.2f} m apart at t = {when[k]:.2f} s "
                                     f"(min {p.min_separation_m:g} m; {encounters} "
                                     f"encounter{'' if encounters == 1 else 's'})"))
    return least


# --------------------------------------------------------------------------- entry points


def verify_document(p: PlanDocument) -> VerificationReport:
    """Judge an already parsed plan document."""
    violations: list[Violation] = []
    required = required_cells(p)
    first = _first_times(p)
    covered = required & np.isfinite(first)
    n_required = int(required.sum())
    coverage = float(covered.sum()) / n_required if n_required else 1.0
    uncovered = tuple((int(r), int(c)) for r, c in np.argwhere(required & ~covered))
    if uncovered:
        shown = ", ".join(f"({r}, {c})" for r, c in uncovered[:5])
        more = "" if len(uncovered) <= 5 else ", ..."
        violations.append(Violation("coverage", None,
                                    f"{len(uncovered)} of {n_required} required cells never "
                                    f"sensed: {shown}{more}"))

    zones = [Polygon(z.polygon_m) for z in p.zones]
    stats = tuple(_check_vehicle(p, v, zones, violations) for v in p.vehicles)
    min_sep = _separation(p, violations)

    levels = _sai_levels(p.rows, p.cols)[covered].astype(float)
    times = first[covered]
    weighted = float(np.sum(levels * times) / np.sum(levels)) if len(times) else math.nan
    mean = float(times.mean()) if len(times) else math.nan
    order = {k: n for n, k in enumerate(VIOLATION_KINDS)}
    violations.sort(key=lambda v: order[v.kind])
    return VerificationReport(
        ok=not violations and coverage >= 1.0 - 1e-9,
        coverage=coverage,
        required_cells=n_required,
        uncovered_cells=uncovered,
        violations=tuple(violations),
        vehicles=stats,
        makespan_s=max((s.end_time_s for s in stats), default=0.0),
        min_separation_m=min_sep,
        min_terrain_clearance_m=min((s.min_terrain_clearance_m for s in stats),
                                    default=math.inf),
        max_turn_deg=max((s.max_turn_deg for s in stats), default=0.0),
        weighted_mean_first_coverage_s=weighted,
        mean_first_coverage_s=mean,
    )


def verify_plan(doc: dict[str, Any]) -> VerificationReport:
    """Judge a plan from its `gcs.plan/1` document alone."""
    return verify_document(parse_document(doc))


def verify_file(path: str | os.PathLike[str]) -> VerificationReport:
    """Judge the plan stored in a plan.json file."""
    with open(path, encoding="utf-8") as f:
        try:
            doc = json.load(f)
        except json.JSONDecodeError as exc:
            raise PlanDocumentError(f"{os.fspath(path)} is not valid JSON: {exc}") from exc
    return verify_plan(doc)


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value
