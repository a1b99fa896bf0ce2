"""The lawnmower (boustrophedon) baseline: parallel lanes along x, split among the vehicles.

This is the survey a user would otherwise draw by hand (QGroundControl's survey pattern):
lanes spaced so each covers a band of rows, flown in alternating directions, skirting the
restricted zones, with the whole sweep cut into one contiguous stretch per vehicle so the
longest flight (including the transit from and back to each vehicle's pad) is as short as the
cut points allow.

Every leg is axis-aligned and no leg reverses the one before it, so each turn is 0 or 90
degrees; altitude is constant per vehicle, so 3-D turns equal the horizontal ones.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry import LineString

from planner.area import Area, AreaError
from planner.bresenham import path_coverage
from planner.plan import Plan, VehiclePlan

# Lanes and skirts keep this far from a zone's boundary, so rounding never puts them inside.
ZONE_MARGIN_M = 1.0
# Connector legs are checked against the zones grown by half the margin: a skirt running on
# the margin line is clear of that, a leg cutting into a zone is not.
_KEEPOUT_M = ZONE_MARGIN_M / 2
_EPS_M = 1e-6
# A small cost per turn makes the router prefer the straighter of two equally long routes.
_TURN_COST_M = 1e-3
_DIRS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])


@dataclass(frozen=True)
class _World:
    """The geometry every connector needs: bounds, grown zones and their corner coordinates."""

    width_m: float
    height_m: float
    step_m: float
    lane_block: shapely.Geometry | None
    keepout: shapely.Geometry | None
    zone_xs_m: tuple[float, ...]
    zone_ys_m: tuple[float, ...]


@dataclass(frozen=True)
class _Item:
    """A stretch the sweep must fly: points (k, 2), which segments are lane (cuttable), heading."""

    points_m: np.ndarray
    lane_segment: np.ndarray
    heading: int
    band_row: int


@dataclass(frozen=True)
class _Route:
    """The whole sweep as one polyline, with its arc length and the lane segments marked."""

    points_m: np.ndarray
    lane_segment: np.ndarray
    arc_m: np.ndarray


def plan_lawnmower(area: Area, vehicles: int, *, cruise_alt_m: float | None = None) -> Plan:
    """Plan boustrophedon sweeps covering every required cell, split among `vehicles` UAVs."""
    if not isinstance(vehicles, (int, np.integer)) or vehicles < 1:
        raise AreaError(f"vehicles must be a positive whole number, got {vehicles!r}")
    c = area.constraints
    world = _world(area)
    pads = _pads(area, int(vehicles))
    if world.keepout is not None:
        inside = shapely.intersects(world.keepout, shapely.points(pads))
        if inside.any():
            raise AreaError(f"take-off pad {pads[int(np.argmax(inside))].tolist()} lies in a "
                            "restricted zone; move base_station_m away from the zones")
    alts = _altitudes(area, int(vehicles), cruise_alt_m)

    required = area.required_cells()
    items = _lane_items(area, world, required)
    route = _build_route(items, world)
    for _ in range(area.rows * area.cols):
        missing = required & ~path_coverage(route.points_m, area.rows, area.cols,
                                            area.cell_size_m, c.sensor_radius_m)
        if not missing.any():
            break
        items = _add_excursion(area, world, items, missing)
        route = _build_route(items, world)

    flights = _split(route, pads, world)
    plans = _schedule(area, flights, alts)
    covered = np.zeros_like(required)
    for v in plans:
        covered |= path_coverage(v.path_m, area.rows, area.cols, area.cell_size_m,
                                 c.sensor_radius_m)
    plan = Plan(area, plans, "lawnmower")
    plan.metrics = {
        "coverage": float((covered & required).sum() / required.sum()),
        "length_m": {v.id: v.length_m() for v in plans},
        "makespan_s": plan.makespan_s(),
    }
    return plan


def lane_spacing_rows(cell_size_m: float, sensor_radius_m: float) -> int:
    """Rows one lane covers: the most whose centres all lie within the radius of its centre line."""
    return int(math.floor(2.0 * sensor_radius_m / cell_size_m + 1e-9)) + 1


# --------------------------------------------------------------------------- set-up


def _world(area: Area) -> _World:
    union = area.zone_union()
    if union is None:
        return _World(area.width_m, area.height_m, area.cell_size_m / 2, None, None, (), ())
    # Mitred joins keep a rectangle a rectangle, so skirts stay axis-aligned.
    block = union.buffer(ZONE_MARGIN_M, join_style="mitre")
    keepout = union.buffer(_KEEPOUT_M, join_style="mitre")
    shapely.prepare(keepout)
    corners = shapely.get_coordinates(block)
    xs = tuple(sorted({float(x) for x in corners[:, 0] if 0 <= x <= area.width_m}))
    ys = tuple(sorted({float(y) for y in corners[:, 1] if 0 <= y <= area.height_m}))
    return _World(area.width_m, area.height_m, area.cell_size_m / 2, block, keepout, xs, ys)


def _pads(area: Area, n: int) -> np.ndarray:
    """Take-off/landing pads in a row along x centred on the base, shifted to fit the area."""
    bx, by = area.base_station_m
    spacing = 2.0 * area.constraints.min_separation_m
    xs = bx + (np.arange(n) - (n - 1) / 2) * spacing
    if xs[0] < 0:
        xs = xs - xs[0]
    if xs[-1] > area.width_m:
        xs = xs - (xs[-1] - area.width_m)
    xs = np.clip(xs, 0.0, area.width_m)
    return np.stack([xs, np.full(n, by)], axis=1)


def _altitudes(area: Area, n: int, cruise_alt_m: float | None) -> np.ndarray:
    """Cruise altitude of each vehicle: layers min_separation_m apart from the lowest safe one."""
    c = area.constraints
    ground = area.terrain.max_height_m + c.terrain_clearance_m
    if cruise_alt_m is None:
        base = min(max(c.alt_min_m, ground + 1.0), c.alt_max_m)
    else:
        base = float(cruise_alt_m)
        if not (np.isfinite(base) and c.alt_min_m <= base <= c.alt_max_m and base >= ground):
            raise AreaError(f"cruise_alt_m {cruise_alt_m!r} must lie in {c.alt_min_m:g}.."
                            f"{c.alt_max_m:g} m and at least {ground:g} m (terrain plus clearance)")
    if c.min_separation_m > 0:
        layers = int(math.floor((c.alt_max_m - base) / c.min_separation_m + 1e-9)) + 1
    else:
        layers = n
    layers = max(1, min(layers, n))
    return base + (np.arange(n) % layers) * c.min_separation_m


# --------------------------------------------------------------------------- lanes


def _lane_items(area: Area, world: _World, required: np.ndarray) -> list[_Item]:
    """One item per band holding a required cell, in boustrophedon order (bottom to top)."""
    c = area.constraints
    m = lane_spacing_rows(area.cell_size_m, c.sensor_radius_m)
    cell = area.cell_size_m
    items: list[_Item] = []
    for first in range(0, area.rows, m):
        last = min(first + m, area.rows)
        cols = np.flatnonzero(required[first:last].any(axis=0))
        if len(cols) == 0:
            continue
        y = (first + last) / 2 * cell
        x0, x1 = (cols[0] + 0.5) * cell, (cols[-1] + 0.5) * cell
        if x1 - x0 < _EPS_M:
            # A one-cell band still needs a heading; a short stub inside that cell gives it one.
            x0, x1 = x0 - cell / 4, x1 + cell / 4
        heading = 0 if len(items) % 2 == 0 else 2
        item = _lane(x0, x1, y, heading, first, world)
        if item is not None:
            items.append(item)
    return items


def _lane(x0: float, x1: float, y: float, heading: int, band_row: int,
          world: _World) -> _Item | None:
    """The lane y from x0 to x1 flown along `heading`, zones cut out and skirted."""
    pieces = _free_pieces(x0, x1, y, world)
    if not pieces:
        return None
    if heading == 2:
        pieces = [(b, a) for a, b in reversed(pieces)]
    pts: list[np.ndarray] = [np.array([pieces[0][0], y])]
    flags: list[bool] = []
    for k, (a, b) in enumerate(pieces):
        if k:
            gap = _connect(pts[-1], heading, np.array([a, y]), heading, world)
            pts.extend(gap[1:])
            flags.extend([False] * (len(gap) - 1))
        pts.append(np.array([b, y]))
        flags.append(True)
    return _Item(np.array(pts), np.array(flags), heading, band_row)


def _free_pieces(x0: float, x1: float, y: float, world: _World) -> list[tuple[float, float]]:
    """Parts of the horizontal segment (x0..x1, y) outside the grown zones, left to right."""
    if world.lane_block is None:
        return [(x0, x1)]
    free = LineString([(x0, y), (x1, y)]).difference(world.lane_block)
    pieces = []
    for g in shapely.get_parts(free):
        xs = shapely.get_coordinates(g)[:, 0]
        if len(xs) >= 2 and xs.max() - xs.min() > _EPS_M:
            pieces.append((float(xs.min()), float(xs.max())))
    return sorted(pieces)


def _add_excursion(area: Area, world: _World, items: list[_Item],
                   missing: np.ndarray) -> list[_Item]:
    """Insert one short lane that covers the first uncovered cell, after the lane of its band."""
    r, col = (int(v) for v in np.argwhere(missing)[0])
    cell = area.cell_size_m
    radius = area.constraints.sensor_radius_m
    centre = np.array([(col + 0.5) * cell, (r + 0.5) * cell])
    after = max((k for k, it in enumerate(items) if it.band_row <= r), default=-1)
    heading = items[after].heading if after >= 0 else 0
    half = min(cell / 2, radius / 2)
    for dy in (0.0, 0.25, -0.25, 0.5, -0.5, 0.75, -0.75):
        y = float(np.clip(centre[1] + dy * radius, 0.0, area.height_m))
        x0 = max(0.0, centre[0] - half)
        x1 = min(area.width_m, centre[0] + half)
        for a, b in _free_pieces(x0, x1, y, world):
            near_x = float(np.clip(centre[0], a, b))
            if b - a >= 2 * ZONE_MARGIN_M and math.hypot(near_x - centre[0],
                                                         y - centre[1]) < radius - _EPS_M:
                ends = [a, b] if heading == 0 else [b, a]
                stub = _Item(np.array([[ends[0], y], [ends[1], y]]), np.array([True]),
                             heading, r)
                return items[:after + 1] + [stub] + items[after + 1:]
    raise AreaError(f"cell (row {r}, col {col}) cannot be reached by a lane that stays out of "
                    "the restricted zones")


def _build_route(items: list[_Item], world: _World) -> _Route:
    """Join the items in order with zone-avoiding connectors into one polyline."""
    if not items:
        raise AreaError("no lane can be laid outside the restricted zones")
    pts: list[np.ndarray] = list(items[0].points_m)
    flags: list[bool] = list(items[0].lane_segment)
    for item in items[1:]:
        link = _connect(pts[-1], _heading_of(pts[-2], pts[-1]), item.points_m[0],
                        item.heading, world)
        pts.extend(link[1:])
        flags.extend([False] * (len(link) - 1))
        pts.extend(item.points_m[1:])
        flags.extend(item.lane_segment)
    points = np.array(pts)
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return _Route(points, np.array(flags, dtype=bool), np.concatenate([[0.0], np.cumsum(seg)]))


def _heading_of(a: np.ndarray, b: np.ndarray) -> int:
    """Index into _DIRS of the axis direction from a to b."""
    return int(np.argmax(_DIRS @ (b - a)))


# --------------------------------------------------------------------------- connectors


def _connect(p: np.ndarray, d_in: int | None, q: np.ndarray, d_out: int | None,
             world: _World) -> np.ndarray:
    """Axis-aligned legs from p to q, out of zones and the area's outside, turns <= 90 degrees.

    `d_in` is the heading arriving at p (the first leg must not reverse it), `d_out` the heading
    leaving q (the last leg must not oppose it); None means free. Tries the few obvious shapes
    first and falls back to a shortest-path search on the grid of zone corner coordinates.
    """
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    if np.abs(p - q).max() < _EPS_M:
        if d_in is None or d_out is None or d_in != (d_out + 2) % 4:
            return np.array([p])
    for cand in _candidates(p, q, world):
        if _valid(cand, d_in, d_out, world):
            return cand
    found = _grid_route(p, d_in, q, d_out, world)
    if found is None:
        raise AreaError(f"no zone-free route from ({p[0]:.1f}, {p[1]:.1f}) to "
                        f"({q[0]:.1f}, {q[1]:.1f})")
    return found


def _candidates(p: np.ndarray, q: np.ndarray, world: _World) -> list[np.ndarray]:
    """Simple two- and three-leg shapes from p to q, shortest first."""
    h = world.step_m
    xs = {p[0], q[0], (p[0] + q[0]) / 2, *world.zone_xs_m}
    ys = {p[1], q[1], (p[1] + q[1]) / 2, p[1] + h, p[1] - h, q[1] + h, q[1] - h,
          *world.zone_ys_m}
    cands = [_simplify(np.array([p, [x, p[1]], [x, q[1]], q])) for x in xs]
    cands += [_simplify(np.array([p, [p[0], y], [q[0], y], q])) for y in ys]
    cands.sort(key=lambda c: float(np.abs(np.diff(c, axis=0)).sum()))
    return cands


def _simplify(pts: np.ndarray) -> np.ndarray:
    """Drop repeated points and the middle of straight runs (a reversal is kept, and refused)."""
    keep = [pts[0]]
    for pt in pts[1:]:
        if np.abs(pt - keep[-1]).max() < _EPS_M:
            continue
        if len(keep) >= 2:
            u = keep[-1] - keep[-2]
            v = pt - keep[-1]
            if abs(u[0] * v[1] - u[1] * v[0]) < _EPS_M * (np.abs(u).sum() + np.abs(v).sum()) \
                    and float(u @ v) > 0:
                keep[-1] = pt
                continue
        keep.append(pt)
    return np.array(keep)


def _valid(pts: np.ndarray, d_in: int | None, d_out: int | None, world: _World) -> bool:
    """Whether a connector keeps the turn limit, the area bounds and out of every zone."""
    if (pts[:, 0].min() < -_EPS_M or pts[:, 0].max() > world.width_m + _EPS_M
            or pts[:, 1].min() < -_EPS_M or pts[:, 1].max() > world.height_m + _EPS_M):
        return False
    if len(pts) < 2:
        return True
    d = np.diff(pts, axis=0)
    if (np.abs(d).min(axis=1) > _EPS_M).any():
        return False
    dots = np.einsum("ij,ij->i", d[:-1], d[1:])
    if (dots < -_EPS_M).any():
        return False
    if d_in is not None and float(_DIRS[d_in] @ d[0]) < -_EPS_M:
        return False
    if d_out is not None and float(_DIRS[d_out] @ d[-1]) < -_EPS_M:
        return False
    if world.keepout is not None and shapely.intersects(world.keepout, LineString(pts)):
        return False
    return True


def _grid_route(p: np.ndarray, d_in: int | None, q: np.ndarray, d_out: int | None,
                world: _World) -> np.ndarray | None:
    """Shortest axis-aligned route on the grid through p, q and the zone corners; no reversals."""
    h = world.step_m
    xs = np.unique(np.clip([p[0], q[0], 0.0, world.width_m, p[0] + h, p[0] - h, q[0] + h,
                            q[0] - h, *world.zone_xs_m], 0.0, world.width_m))
    ys = np.unique(np.clip([p[1], q[1], 0.0, world.height_m, p[1] + h, p[1] - h, q[1] + h,
                            q[1] - h, *world.zone_ys_m], 0.0, world.height_m))
    nx, ny = len(xs), len(ys)
    # open_h[i, j]: leg (xs[i], ys[j]) -> (xs[i+1], ys[j]) is clear; open_v likewise upwards.
    hx = np.stack([np.stack(np.meshgrid(xs[:-1], ys, indexing="ij"), -1),
                   np.stack(np.meshgrid(xs[1:], ys, indexing="ij"), -1)], axis=2)
    vx = np.stack([np.stack(np.meshgrid(xs, ys[:-1], indexing="ij"), -1),
                   np.stack(np.meshgrid(xs, ys[1:], indexing="ij"), -1)], axis=2)
    open_h = np.ones((nx - 1, ny), dtype=bool)
    open_v = np.ones((nx, ny - 1), dtype=bool)
    if world.keepout is not None:
        open_h = ~shapely.intersects(world.keepout, shapely.linestrings(
            hx.reshape(-1, 2, 2))).reshape(nx - 1, ny)
        open_v = ~shapely.intersects(world.keepout, shapely.linestrings(
            vx.reshape(-1, 2, 2))).reshape(nx, ny - 1)
    start = (int(np.searchsorted(xs, p[0])), int(np.searchsorted(ys, p[1])))
    goal = (int(np.searchsorted(xs, q[0])), int(np.searchsorted(ys, q[1])))
    steps = ((1, 0), (0, 1), (-1, 0), (0, -1))
    first = -1 if d_in is None else d_in
    dist: dict[tuple[int, int, int], float] = {(start[0], start[1], first): 0.0}
    back: dict[tuple[int, int, int], tuple[int, int, int]] = {}
    heap = [(0.0, start[0], start[1], first)]
    while heap:
        cost, i, j, d = heapq.heappop(heap)
        if cost > dist.get((i, j, d), math.inf):
            continue
        if (i, j) == goal and (d_out is None or d < 0 or d != (d_out + 2) % 4):
            node = (i, j, d)
            path = [(i, j)]
            while node in back:
                node = back[node]
                path.append(node[:2])
            return _simplify(np.array([[xs[a], ys[b]] for a, b in reversed(path)]))
        for nd, (di, dj) in enumerate(steps):
            if d >= 0 and nd == (d + 2) % 4:
                continue
            ni, nj = i + di, j + dj
            if not (0 <= ni < nx and 0 <= nj < ny):
                continue
            if di and not open_h[min(i, ni), j]:
                continue
            if dj and not open_v[i, min(j, nj)]:
                continue
            step = abs(xs[ni] - xs[i]) + abs(ys[nj] - ys[j])
            nc = cost + step + (_TURN_COST_M if d >= 0 and nd != d else 0.0)
            key = (ni, nj, nd)
            if nc < dist.get(key, math.inf):
                dist[key] = nc
                back[key] = (i, j, d)
                heapq.heappush(heap, (nc, ni, nj, nd))
    return None


# --------------------------------------------------------------------------- split


@dataclass(frozen=True)
class _Flight:
    """One vehicle's horizontal path (k, 2), pad to pad, with its transit legs' lengths."""

    points_m: np.ndarray
    head_m: float
    tail_m: float

    @property
    def length_m(self) -> float:
        """Horizontal length of the whole flight."""
        return float(np.linalg.norm(np.diff(self.points_m, axis=0), axis=1).sum())


def _split(route: _Route, pads: np.ndarray, world: _World) -> list[_Flight]:
    """Cut the sweep into len(pads) contiguous stretches minimising the longest pad-to-pad flight.

    Cuts fall inside lane segments (roughly a cell apart), where the heading is known on both
    sides. For given transit costs the best cuts come from a binary search on the longest
    flight, each vehicle greedily taking the longest stretch that fits (optimal here, since a
    transit changes no faster than the stretch it replaces). Transit is first estimated as the
    axis-aligned distance plus a detour around any zone standing on the straight way; the
    connectors actually flown then correct the estimate at the cuts chosen, a few rounds, and
    the best real split is kept.
    """
    n = len(pads)
    arc = route.arc_m
    cuts = [0.0]
    for k in np.flatnonzero(route.lane_segment):
        length = arc[k + 1] - arc[k]
        parts = max(2, int(math.ceil(length / (2 * world.step_m))))
        cuts.extend(arc[k] + length * np.arange(1, parts) / parts)
    cuts.append(float(arc[-1]))
    s = np.unique(np.array(cuts))
    at = _point_at(route, s)
    estimate = np.abs(at[None, :, :] - pads[:, None, :]).sum(axis=2) + _detour_m(at, pads, world)
    t_in, t_out = estimate.copy(), estimate.copy()  # (vehicles, cuts)

    best_flights: list[_Flight] = []
    best_cost = math.inf
    for _ in range(4):
        bounds = _cut(s, t_in, t_out) + [len(s) - 1]
        flights, cost = [], 0.0
        for v in range(n):
            a, b = bounds[v], bounds[v + 1]
            flight = _fly(route, s[a], s[b], pads[v], world)
            flights.append(flight)
            cost = max(cost, flight.length_m)
            if b > a:
                t_in[v, a], t_out[v, b] = flight.head_m, flight.tail_m
        if cost < best_cost - 1e-6:
            best_flights, best_cost = flights, cost
    return best_flights


def _cut(s: np.ndarray, t_in: np.ndarray, t_out: np.ndarray) -> list[int]:
    """First cut index of each vehicle minimising the longest t_in + stretch + t_out."""
    n = len(t_in)

    def assign(limit: float) -> list[int] | None:
        starts = [0]
        for v in range(n - 1):
            c = starts[-1]
            fits = np.flatnonzero(t_in[v, c] + s[c:] - s[c] + t_out[v, c:] <= limit)
            if len(fits) == 0:
                return None
            starts.append(c + int(fits[-1]))
        c = starts[-1]
        if t_in[n - 1, c] + s[-1] - s[c] + t_out[n - 1, -1] > limit:
            return None
        return starts

    lo, hi = 0.0, float(t_in[0, 0] + s[-1] + t_out[0, -1])
    best = assign(hi)
    for _ in range(60):
        if hi - lo < 0.5:
            break
        mid = (lo + hi) / 2
        got = assign(mid)
        if got is None:
            lo = mid
        else:
            hi, best = mid, got
    assert best is not None
    return best


def _detour_m(at: np.ndarray, pads: np.ndarray, world: _World) -> np.ndarray:
    """Extra transit to step the straight climb from the pads' row to each point around zones."""
    if world.lane_block is None:
        return np.zeros(len(at))
    boxes = shapely.bounds(shapely.get_parts(world.lane_block))  # (zones, 4)
    y_pad = float(pads[0, 1])
    lo_y = np.minimum(at[:, 1], y_pad)[:, None]
    hi_y = np.maximum(at[:, 1], y_pad)[:, None]
    x = at[:, 0][:, None]
    blocks = ((boxes[None, :, 1] < hi_y) & (boxes[None, :, 3] > lo_y)
              & (boxes[None, :, 0] < x) & (boxes[None, :, 2] > x))
    side = np.minimum(x - boxes[None, :, 0], boxes[None, :, 2] - x)
    return np.where(blocks, 2.0 * side, 0.0).max(axis=1)


def _point_at(route: _Route, s: np.ndarray) -> np.ndarray:
    """Points at arc lengths s along the route."""
    return np.stack([np.interp(s, route.arc_m, route.points_m[:, k]) for k in range(2)], axis=1)


def _fly(route: _Route, s0: float, s1: float, pad: np.ndarray, world: _World) -> _Flight:
    """Pad -> the route from arc length s0 to s1 -> pad."""
    if s1 - s0 < _EPS_M:
        return _Flight(np.array([pad]), 0.0, 0.0)
    arc = route.arc_m
    inner = np.flatnonzero((arc > s0 + _EPS_M) & (arc < s1 - _EPS_M))
    a, b = _point_at(route, np.array([s0, s1]))
    body = np.vstack([a, route.points_m[inner], b])
    body = _simplify(body)
    head = _connect(pad, None, body[0], _heading_of(body[0], body[1]), world)
    tail = _connect(body[-1], _heading_of(body[-2], body[-1]), pad, None, world)
    return _Flight(_simplify(np.vstack([head, body[1:], tail[1:]])),
                   float(np.abs(np.diff(head, axis=0)).sum()),
                   float(np.abs(np.diff(tail, axis=0)).sum()))


# --------------------------------------------------------------------------- timing


def _schedule(area: Area, flights: list[_Flight], alts: np.ndarray) -> list[VehiclePlan]:
    """Lift each flight to its layer and delay vehicles sharing a layer until they stay apart."""
    c = area.constraints
    stagger_s = 2.0 * c.min_separation_m / c.speed_mps
    plans: list[VehiclePlan] = []
    for k, (flight, alt) in enumerate(zip(flights, alts, strict=True)):
        path = np.column_stack([flight.points_m, np.full(len(flight.points_m), alt)])
        mates = [p for p in plans if abs(p.path_m[0, 2] - alt) < c.min_separation_m - _EPS_M]
        start = len(mates) * stagger_s
        for _ in range(100_000):
            if all(_closest_m(path, start, m.path_m, m.start_time_s, c.speed_mps)
                   >= c.min_separation_m for m in mates):
                break
            start += stagger_s
        else:
            raise AreaError(f"uav{k + 1} cannot be timed clear of the vehicles on its layer")
        plans.append(VehiclePlan(f"uav{k + 1}", float(start), path, (0,)))
    return plans


def _timeline(path: np.ndarray, start_s: float, speed_mps: float) -> np.ndarray:
    """Time at which each vertex is reached."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    return start_s + np.concatenate([[0.0], np.cumsum(seg)]) / speed_mps


def _closest_m(pa: np.ndarray, ta0: float, pb: np.ndarray, tb0: float, speed_mps: float) -> float:
    """Exact least distance between two vehicles while both are airborne (inf if never both)."""
    ta = _timeline(pa, ta0, speed_mps)
    tb = _timeline(pb, tb0, speed_mps)
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if lo > hi:
        return math.inf
    t = np.unique(np.concatenate([[lo, hi], ta[(ta > lo) & (ta < hi)], tb[(tb > lo) & (tb < hi)]]))

    def at(times: np.ndarray, tt: np.ndarray, pp: np.ndarray) -> np.ndarray:
        if len(tt) == 1:
            return np.repeat(pp[:1], len(times), axis=0)
        return np.stack([np.interp(times, tt, pp[:, k]) for k in range(3)], axis=1)

    rel = at(t, ta, pa) - at(t, tb, pb)
    if len(t) == 1:
        return float(np.linalg.norm(rel[0]))
    d0, vel = rel[:-1], np.diff(rel, axis=0)
    vv = np.einsum("ij,ij->i", vel, vel)
    u = np.clip(np.where(vv > 0, -np.einsum("ij,ij->i", d0, vel) / np.where(vv > 0, vv, 1.0),
                         0.0), 0.0, 1.0)
    return float(np.linalg.norm(d0 + u[:, None] * vel, axis=1).min())
