"""The survey lattice: the points a coverage path threads, and how the area is shared out.

A lane flown along a lattice line surveys a band of `block` rows (or columns) of cells,
because every cell centre in the band lies within the sensor radius of the line. Visiting
every lattice node therefore surveys every cell, the idea behind spanning-tree coverage.
Snapping PSO waypoints to the lattice keeps the swarm from wasting swath on half-lanes.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import shapely

from planner.area import Area


@dataclass(frozen=True)
class SurveyLattice:
    """Lattice nodes at offset + k * spacing on both axes, and the cells each node surveys."""

    spacing_m: float
    offset_m: float
    block: int
    node_x_m: np.ndarray
    node_y_m: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        """Number of node rows (along y) and node columns (along x)."""
        return len(self.node_y_m), len(self.node_x_m)

    def node_xy_m(self) -> np.ndarray:
        """All node positions, shape (node_rows, node_cols, 2)."""
        xx, yy = np.meshgrid(self.node_x_m, self.node_y_m)
        return np.stack([xx, yy], axis=-1)

    def snap_m(self, xy_m: np.ndarray) -> np.ndarray:
        """Nearest lattice node of each point (..., 2)."""
        xy = np.asarray(xy_m, dtype=float)
        i = np.clip(np.rint((xy[..., 0] - self.offset_m) / self.spacing_m), 0,
                    len(self.node_x_m) - 1)
        j = np.clip(np.rint((xy[..., 1] - self.offset_m) / self.spacing_m), 0,
                    len(self.node_y_m) - 1)
        # Index the node arrays: the last node may be pulled inside the area.
        return np.stack([self.node_x_m[i.astype(np.intp)], self.node_y_m[j.astype(np.intp)]],
                        axis=-1)


def survey_lattice(area: Area) -> SurveyLattice:
    """The coarsest lattice whose node blocks are fully surveyed from the node."""
    cell = area.cell_size_m
    r = area.constraints.sensor_radius_m
    block = 1
    # A block of b x b cells is surveyed from its centre when its corner cell centre,
    # (b - 1) / 2 cells away on both axes, is within the sensor radius.
    while np.hypot(*(np.array([block, block]) * cell / 2.0)) <= r + 1e-9:
        block += 1
    spacing = block * cell
    offset = spacing / 2.0
    nx = int(np.ceil(area.cols / block))
    ny = int(np.ceil(area.rows / block))
    xs = np.minimum(offset + np.arange(nx) * spacing, area.width_m - cell / 2.0)
    ys = np.minimum(offset + np.arange(ny) * spacing, area.height_m - cell / 2.0)
    if block == 1:
        xs = (np.arange(area.cols) + 0.5) * cell
        ys = (np.arange(area.rows) + 0.5) * cell
    return SurveyLattice(spacing, offset if block > 1 else cell / 2.0, block, xs, ys)


def partition_cells(area: Area, vehicles: int, required: np.ndarray) -> np.ndarray:
    """Share the required cells among vehicles as pie slices around the centre.

    Every slice reaches the area's edge, so each vehicle can survey its part of the
    high-importance edge ring first. Slice sizes balance each vehicle's estimated flight:
    the lanes its cells need plus the transit from the base station and back, so slices
    far from the base get fewer cells. Returns an int (rows, cols) of owner index, -1
    where nothing is required.
    """
    owner = np.full((area.rows, area.cols), -1, dtype=np.int32)
    centres = area.cell_centres_m()
    cx, cy = area.width_m / 2.0, area.height_m / 2.0
    bx, by = area.base_station_m
    # Start the angular sweep opposite the base station, so a slice never wraps around it.
    start = np.arctan2(by - cy, bx - cx) + np.pi
    angle = np.mod(np.arctan2(centres[..., 1] - cy, centres[..., 0] - cx) - start, 2 * np.pi)
    flat = np.flatnonzero(required.ravel())
    order = flat[np.argsort(angle.ravel()[flat], kind="stable")]
    if len(order) <= vehicles:
        for k, cell in enumerate(order):
            owner.ravel()[cell] = k
        return owner
    xy = centres.reshape(-1, 2)[order]
    block = survey_lattice(area).block
    lane_per_cell_m = area.cell_size_m / block
    to_base = np.hypot(xy[:, 0] - bx, xy[:, 1] - by)
    cum_x = np.concatenate([[0.0], np.cumsum(xy[:, 0])])
    cum_y = np.concatenate([[0.0], np.cumsum(xy[:, 1])])

    def cost(i: int, j: int) -> float:
        n = j - i
        mx = (cum_x[j] - cum_x[i]) / n
        my = (cum_y[j] - cum_y[i]) / n
        # Out to the slice's nearest cell, home from its centroid (where a sweep that
        # works from the rim inwards tends to end).
        return n * lane_per_cell_m + float(to_base[i:j].min()) + float(np.hypot(mx - bx, my - by))

    def cuts_for(limit: float) -> list[int] | None:
        cuts = [0]
        while cuts[-1] < len(order):
            i = cuts[-1]
            lo, hi = i + 1, len(order)
            if cost(i, lo) > limit:
                return None
            while lo < hi:
                mid = (lo + hi + 1) // 2
                if cost(i, mid) <= limit:
                    lo = mid
                else:
                    hi = mid - 1
            cuts.append(lo)
            if len(cuts) - 1 > vehicles:
                return None
        return cuts

    lo_t, hi_t = 0.0, cost(0, len(order)) + 1.0
    best = None
    for _ in range(60):
        mid = (lo_t + hi_t) / 2
        cuts = cuts_for(mid)
        if cuts is None:
            lo_t = mid
        else:
            best, hi_t = cuts, mid
    if best is None or len(best) - 1 < vehicles:
        chunks = np.array_split(order, vehicles)
    else:
        chunks = [order[best[k]:best[k + 1]] for k in range(vehicles)]
    for k, chunk in enumerate(chunks):
        owner.ravel()[chunk] = k
    return owner


def segment_hits_zones(a_m: np.ndarray, b_m: np.ndarray, zones: shapely.Geometry | None,
                       ) -> np.ndarray:
    """Whether each horizontal segment a->b (arrays (..., 2)) enters a zone's interior."""
    a = np.asarray(a_m, dtype=float).reshape(-1, 2)
    b = np.asarray(b_m, dtype=float).reshape(-1, 2)
    if zones is None:
        return np.zeros(len(a), dtype=bool)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    same = np.all(np.abs(a - b) < 1e-9, axis=1)
    if same.any():
        lines[same] = shapely.points(a[same])
    return shapely.intersects(zones, lines) & ~shapely.touches(zones, lines)


def route_m(a_m: np.ndarray, b_m: np.ndarray, zones: shapely.Geometry | None,
            width_m: float, height_m: float, margin_m: float) -> np.ndarray:
    """The shortest zone-free horizontal route from a to b, over the zones' grown corners.

    Returns the points after `a` up to and including `b`, shape (k, 2). The route bends
    only at corners of the zones grown by `margin_m` (a visibility graph), so it is the
    shortest one that keeps that margin at the corners.
    """
    a = np.asarray(a_m, dtype=float)[:2]
    b = np.asarray(b_m, dtype=float)[:2]
    if not segment_hits_zones(a, b, zones)[0]:
        return b[None, :]
    grown = shapely.buffer(zones, margin_m, join_style="mitre")
    polys = list(getattr(grown, "geoms", [grown]))
    corners = np.concatenate([np.asarray(p.exterior.coords)[:-1] for p in polys])
    inside = ((corners[:, 0] >= 0) & (corners[:, 0] <= width_m)
              & (corners[:, 1] >= 0) & (corners[:, 1] <= height_m))
    nodes = np.concatenate([a[None], b[None], corners[inside]])
    n = len(nodes)
    i, j = np.triu_indices(n, k=1)
    blocked = segment_hits_zones(nodes[i], nodes[j], zones)
    length = np.hypot(*(nodes[i] - nodes[j]).T)
    graph: dict[int, list[tuple[int, float]]] = {k: [] for k in range(n)}
    for u, v, d, bad in zip(i, j, length, blocked, strict=True):
        if not bad:
            graph[int(u)].append((int(v), float(d)))
            graph[int(v)].append((int(u), float(d)))
    dist = {0: 0.0}
    prev: dict[int, int] = {}
    heap = [(0.0, 0)]
    while heap:
        d, u = heapq.heappop(heap)
        if u == 1:
            break
        if d > dist.get(u, np.inf):
            continue
        for v, w in graph[u]:
            if d + w < dist.get(v, np.inf):
                dist[v] = d + w
                prev[v] = u
                heapq.heappush(heap, (d + w, v))
    if 1 not in dist:
        return b[None, :]
    chain = [1]
    while chain[-1] != 0:
        chain.append(prev[chain[-1]])
    return nodes[list(reversed(chain))[1:]]


def turn_angles_deg(path_m: np.ndarray) -> np.ndarray:
    """Turn at each interior vertex between successive non-zero 3-D segments."""
    seg = np.diff(np.asarray(path_m, dtype=float), axis=0)
    seg = seg[np.linalg.norm(seg, axis=1) > 1e-9]
    if len(seg) < 2:
        return np.zeros(0)
    u = seg / np.linalg.norm(seg, axis=1, keepdims=True)
    cos = np.clip(np.sum(u[:-1] * u[1:], axis=1), -1.0, 1.0)
    return np.degrees(np.arccos(cos))


def limit_turns(path_m: np.ndarray, max_turn_deg: float, zones: shapely.Geometry | None,
                width_m: float, height_m: float, lead_m: float) -> np.ndarray:
    """Insert corner points where a turn exceeds `max_turn_deg`, splitting it into legal turns.

    At an offending vertex the vehicle first carries on, turning only `max_turn_deg`, for
    `lead_m`; the rest of the turn happens at the new point. Points that would leave the
    area or enter a zone are tried at the other side and shorter leads.
    """
    path = [np.asarray(p, dtype=float) for p in path_m]
    limit = np.radians(max_turn_deg) - 1e-6
    k = 1
    guard = 0
    while k < len(path) - 1 and guard < 10 * len(path) + 100:
        guard += 1
        a, v, b = path[k - 1], path[k], path[k + 1]
        u_in = v - a
        u_out = b - v
        if np.linalg.norm(u_in[:2]) < 1e-9 or np.linalg.norm(u_out[:2]) < 1e-9:
            k += 1
            continue
        cos = np.dot(u_in, u_out) / (np.linalg.norm(u_in) * np.linalg.norm(u_out))
        if np.arccos(np.clip(cos, -1, 1)) <= limit:
            k += 1
            continue
        heading = np.arctan2(u_in[1], u_in[0])
        cross = u_in[0] * u_out[1] - u_in[1] * u_out[0]
        sides = [1.0, -1.0] if cross >= 0 else [-1.0, 1.0]
        inserted = False
        for scale in (1.0, 0.5, 0.25, 0.1, 0.04):
            for side in sides:
                turn = heading + side * (limit - 1e-3)
                w = v.copy()
                w[:2] = v[:2] + scale * lead_m * np.array([np.cos(turn), np.sin(turn)])
                if not (0 <= w[0] <= width_m and 0 <= w[1] <= height_m):
                    continue
                if segment_hits_zones(v[:2], w[:2], zones)[0] or segment_hits_zones(
                        w[:2], b[:2], zones)[0]:
                    continue
                path.insert(k + 1, w)
                inserted = True
                break
            if inserted:
                break
        k += 1
    return np.asarray(path)
