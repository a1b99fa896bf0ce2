"""Algorithm 3: one planner agent per vehicle, exchanging only plan and coverage messages.

An agent owns its copy of the coverage map and its own PSO. It learns what the others do
only from messages, so agents can run in one process or in separate ones alike.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely

from planner.area import Area, sai_levels
from planner.bresenham import path_coverage
from planner.lattice import (
    SurveyLattice,
    limit_turns,
    route_m,
    segment_hits_zones,
    turn_angles_deg,
)
from planner.separation import track_times_s
from planner.sortie import SortieProblem, SortieSettings, solve_sortie

# How far a route around a zone keeps from its corners.
ROUTE_MARGIN_M = 2.0
ZONE_MARGIN_M = 1.0


@dataclass(frozen=True)
class PositionMessage:
    """A vehicle's whole planned track so far, as it would broadcast it over the link."""

    vehicle_id: str
    sortie: int
    times_s: np.ndarray
    path_m: np.ndarray
    finished: bool = False


@dataclass(frozen=True)
class CoverageMessage:
    """The cells (flat indices) a vehicle's latest sortie surveys."""

    vehicle_id: str
    sortie: int
    cells: np.ndarray


Message = PositionMessage | CoverageMessage


@dataclass(frozen=True)
class AgentSetup:
    """What an agent is given at the start: its identity, its share, and the shared map."""

    vehicle_id: str
    index: int
    area: Area
    lattice: SurveyLattice
    owner: np.ndarray
    cell_values: np.ndarray
    cell_risk: np.ndarray
    zone_raster: np.ndarray
    zone_raster_m: float
    pad_m: tuple[float, float]
    altitude_m: float
    start_time_s: float
    seed: int
    settings: SortieSettings = field(default_factory=SortieSettings)
    max_sorties: int = 200


class PlannerAgent:
    """One vehicle's planner: sortie after sortie until its share is surveyed, then home."""

    def __init__(self, setup: AgentSetup) -> None:
        self.setup = setup
        a = setup.area
        self.rng = np.random.default_rng(setup.seed)
        self.values = np.array(setup.cell_values, dtype=float).ravel()
        self.levels = sai_levels(a.rows, a.cols).ravel()
        self.own = setup.owner.ravel() == setup.index
        dilated = _dilate(setup.owner == setup.index, setup.lattice.block)
        self.outside_range = ~dilated
        zones = a.zone_union()
        # Plan against zones grown by a metre so no leg grazes a zone's edge or corner.
        self.zones = None if zones is None else zones.buffer(ZONE_MARGIN_M, join_style="mitre")
        self.path: list[np.ndarray] = [np.array([*setup.pad_m, setup.altitude_m])]
        self.sortie_starts: list[int] = []
        self.others: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.history: list[dict[str, object]] = []
        self.finished = False
        self.sortie = 0
        self.evaluations = 0
        node_xy = setup.lattice.node_xy_m()
        self.node_xy = node_xy.reshape(-1, 2)
        self.node_free = ~_points_in_raster(self.node_xy, setup.zone_raster, setup.zone_raster_m)
        self.node_cells = _node_cells(a, setup.lattice)

    # Messages ---------------------------------------------------------------------------
    def receive(self, message: Message) -> None:
        """Take in another vehicle's broadcast."""
        if message.vehicle_id == self.setup.vehicle_id:
            return
        if isinstance(message, CoverageMessage):
            self.values[message.cells] = 0.0
        else:
            self.others[message.vehicle_id] = (message.times_s, message.path_m)

    def _broadcast(self, cells: np.ndarray) -> list[Message]:
        path = np.asarray(self.path)
        times = track_times_s(path, self.setup.start_time_s, self.setup.area.constraints.speed_mps)
        return [PositionMessage(self.setup.vehicle_id, self.sortie, times, path, self.finished),
                CoverageMessage(self.setup.vehicle_id, self.sortie, cells)]

    # Planning ---------------------------------------------------------------------------
    @property
    def position_m(self) -> np.ndarray:
        """Where the vehicle is at the end of its plan so far."""
        return self.path[-1]

    def _heading(self) -> np.ndarray | None:
        for k in range(len(self.path) - 1, 0, -1):
            d = self.path[k] - self.path[k - 1]
            if np.linalg.norm(d) > 1e-6:
                return d
        return None

    def _time_now_s(self) -> float:
        path = np.asarray(self.path)
        return float(track_times_s(path, self.setup.start_time_s,
                                   self.setup.area.constraints.speed_mps)[-1])

    def _append(self, points: np.ndarray) -> np.ndarray:
        """Fly on through `points` (k, 3), keeping turns legal; return the cells surveyed."""
        a = self.setup.area
        c = a.constraints
        before = len(self.path)
        tail = np.asarray(self.path[-2:] if len(self.path) > 1 else self.path[-1:])
        points = np.asarray(points, dtype=float)
        extended = np.concatenate([tail, points])
        repaired = limit_turns(extended, c.max_turn_deg, self.zones, a.width_m, a.height_m,
                               self.setup.lattice.spacing_m / 2.0)
        if np.any(turn_angles_deg(repaired) > c.max_turn_deg + 1e-9):
            # Altitude changes at a right-angle corner tilt the 3-D turn past the limit:
            # fly this stretch level, at the current altitude if the ground allows.
            level = repaired.copy()
            level[len(tail):, 2] = self.position_m[2]
            if not self._clears_terrain(level[len(tail) - 1:]):
                level[len(tail):, 2] = self.setup.altitude_m
            repaired = level
        for p in repaired[len(tail):]:
            if np.linalg.norm(p - self.path[-1]) > 1e-6:
                self.path.append(np.asarray(p, dtype=float))
        flown = np.asarray(self.path[max(0, before - 1):])
        covered = path_coverage(flown, a.rows, a.cols, a.cell_size_m, c.sensor_radius_m).ravel()
        cells = np.flatnonzero(covered & (self.values > 0))
        self.values[cells] = 0.0
        return cells

    def _clears_terrain(self, path_m: np.ndarray) -> bool:
        """Whether a polyline keeps the terrain clearance along every leg (sampled densely)."""
        a = self.setup.area
        step = min(a.terrain.resolution_m / 4.0, a.cell_size_m / 4.0)
        for p, q in zip(path_m[:-1], path_m[1:], strict=True):
            n = int(np.ceil(np.linalg.norm(q[:2] - p[:2]) / step)) + 2
            t = np.linspace(0.0, 1.0, n)[:, None]
            pts = p + (q - p) * t
            ground = a.terrain.height_at(pts[:, 0], pts[:, 1])
            if np.any(pts[:, 2] < ground + a.constraints.terrain_clearance_m + 1e-6):
                return False
        return True

    def _route(self, target_xy: np.ndarray) -> np.ndarray:
        a = self.setup.area
        pts = route_m(self.position_m[:2], target_xy, self.zones, a.width_m, a.height_m,
                      ROUTE_MARGIN_M)
        # Stay at the current altitude when the ground allows: a level route keeps its
        # corners' 3-D turns equal to the horizontal ones.
        route = np.column_stack([pts, np.full(len(pts), self.position_m[2])])
        if not self._clears_terrain(np.concatenate([self.position_m[None, :], route])):
            route[:, 2] = self.setup.altitude_m
        return route

    def step(self) -> list[Message]:
        """Plan the next sortie (or the flight home) and return the messages to broadcast."""
        if self.finished:
            return []
        a = self.setup.area
        remaining = self.own & (self.values > 0)
        if not remaining.any() or self.sortie >= self.setup.max_sorties:
            home = self._route(np.asarray(self.setup.pad_m, dtype=float))
            cells = self._append(home)
            self.finished = True
            return self._broadcast(cells)
        self.sortie += 1
        self.sortie_starts.append(len(self.path) - 1)
        node_gain = self._node_gain(remaining)
        snap = bool(np.any(node_gain > 0))
        targets_xy, target_level = self._targets(node_gain, remaining, snap)
        top = target_level == target_level.max()
        dist = np.linalg.norm(targets_xy - self.position_m[:2], axis=1)
        nearest = int(np.argmin(np.where(top, dist, np.inf)))
        cells_transit = np.zeros(0, dtype=np.intp)
        step_m = self.setup.lattice.spacing_m if snap else a.cell_size_m
        if dist[nearest] > step_m + 1e-6 or self.sortie == 1:
            cells_transit = self._append(self._route(targets_xy[nearest]))
            node_gain = self._node_gain(self.own & (self.values > 0))
            if not (self.own & (self.values > 0)).any():
                return self._broadcast(cells_transit)
        problem = self.sortie_problem(node_gain, snap)
        seeds = self._seeds(problem, node_gain, snap)
        result = solve_sortie(problem, seeds, self.rng)
        self.evaluations += result.evaluations
        self.history.append({"sortie": self.sortie, **result.history})
        waypoints = self._useful_prefix(problem.start_m, result.waypoints_m)
        if len(waypoints) == 0:
            # The swarm found nothing worth flying (e.g. every target behind a zone):
            # fly straight to the nearest remaining target instead.
            left = self.own & (self.values > 0)
            gain = self._node_gain(left)
            remaining_xy, _ = self._targets(gain, left, bool(np.any(gain > 0)))
            if not len(remaining_xy):
                return self._broadcast(cells_transit)
            d = np.linalg.norm(remaining_xy - self.position_m[:2], axis=1)
            waypoints = self._route(remaining_xy[int(np.argmin(d))])
        cells = self._append(self._zone_safe(waypoints))
        return self._broadcast(np.concatenate([cells_transit, cells]))

    def sortie_problem(self, node_gain: np.ndarray, snap: bool) -> SortieProblem:
        """The PSO problem of a sortie starting where the plan so far ends."""
        s = self.setup
        return SortieProblem(
            area=s.area, lattice=s.lattice, settings=s.settings,
            start_m=self.position_m.copy(), start_time_s=self._time_now_s(),
            heading_in=self._heading(), cell_values=np.where(self.own, self.values, 0.0),
            cell_risk=s.cell_risk, outside_range=self.outside_range,
            zone_raster=s.zone_raster, zone_raster_m=s.zone_raster_m,
            others=list(self.others.values()), altitude_m=s.altitude_m, snap=snap,
            node_value=node_gain)

    def remaining_node_gain(self) -> np.ndarray:
        """Remaining own value per lattice node, as the next sortie would see it."""
        return self._node_gain(self.own & (self.values > 0))

    def _zone_safe(self, waypoints: np.ndarray) -> np.ndarray:
        """Replace any leg that would cut a zone by a route around it."""
        out: list[np.ndarray] = []
        prev = self.position_m
        for w in waypoints:
            if segment_hits_zones(prev[:2], w[:2], self.zones)[0]:
                a = self.setup.area
                detour = route_m(prev[:2], w[:2], self.zones, a.width_m, a.height_m,
                                 ROUTE_MARGIN_M)
                out.extend(np.column_stack([detour, np.full(len(detour), w[2])]))
            else:
                out.append(w)
            prev = w
        return np.asarray(out)

    def _useful_prefix(self, start_m: np.ndarray, waypoints_m: np.ndarray) -> np.ndarray:
        """Drop standing-still steps and the legs after the last one that surveys anything new."""
        a = self.setup.area
        c = a.constraints
        pts = [start_m]
        for w in waypoints_m:
            if np.linalg.norm(w[:2] - pts[-1][:2]) > 1e-6:
                pts.append(w)
        if len(pts) == 1:
            return np.zeros((0, 3))
        values = np.where(self.own, self.values, 0.0) > 0
        seen = np.zeros(values.shape, dtype=bool)
        last_useful = 0
        for k in range(1, len(pts)):
            cov = path_coverage(np.asarray(pts[k - 1:k + 1]), a.rows, a.cols, a.cell_size_m,
                                c.sensor_radius_m).ravel()
            new = cov & values & ~seen
            seen |= cov
            if new.any():
                last_useful = k
        return np.asarray(pts[1:last_useful + 1])

    def _node_gain(self, remaining: np.ndarray) -> np.ndarray:
        """Remaining own value in each lattice node's block (0 for nodes inside zones)."""
        value = np.where(remaining, self.values, 0.0)
        gain = np.array([value[cells].sum() for cells in self.node_cells])
        return np.where(self.node_free, gain, 0.0)

    def _targets(self, node_gain: np.ndarray, remaining: np.ndarray,
                 snap: bool) -> tuple[np.ndarray, np.ndarray]:
        """Points still worth visiting and their importance level."""
        if snap:
            idx = np.flatnonzero(node_gain > 0)
            level = np.array([self.levels[self.node_cells[k]][remaining[self.node_cells[k]]].max()
                              for k in idx])
            return self.node_xy[idx], level
        idx = np.flatnonzero(remaining)
        a = self.setup.area
        centres = a.cell_centres_m().reshape(-1, 2)[idx]
        return centres, self.levels[idx]

    def _seeds(self, problem: SortieProblem, node_gain: np.ndarray, snap: bool) -> list[np.ndarray]:
        """Greedy candidate sorties that start the swarm (the PSO keeps the best it finds)."""
        seeds = []
        for prefer_left in (True, False):
            walk = greedy_walk(self, problem, node_gain, snap, prefer_left)
            if len(walk):
                seeds.append(walk)
        return seeds

    def vehicle_track(self) -> np.ndarray:
        """The whole planned path so far."""
        return np.asarray(self.path)


def greedy_walk(agent: PlannerAgent, problem: SortieProblem, node_gain: np.ndarray, snap: bool,
                prefer_left: bool) -> np.ndarray:
    """A boundary-hugging walk over the highest-importance targets (Warnsdorff's rule).

    Moving to the candidate with the fewest onward targets sweeps a region from its rim
    inwards without stranding single targets, and taking the most important level first
    surveys the edge ring before the middle and the centre.
    """
    settings = problem.settings
    lattice = problem.lattice
    remaining = agent.own & (agent.values > 0)
    targets_xy, level = agent._targets(node_gain, remaining, snap)
    if not len(targets_xy):
        return np.zeros((0, 3))
    step = lattice.spacing_m if snap else agent.setup.area.cell_size_m
    alive = np.ones(len(targets_xy), dtype=bool)
    pos = problem.start_m[:2].copy()
    heading = problem.heading_in[:2] if problem.heading_in is not None else None
    moves: list[np.ndarray] = []
    key = {tuple(np.round(p, 3)): k for k, p in enumerate(targets_xy)}
    here = key.get(tuple(np.round(pos, 3)))
    if here is not None:
        alive[here] = False
    dirs = [np.array(d, float) for d in ((1, 0), (0, 1), (-1, 0), (0, -1))]
    budget = settings.waypoints * settings.leg_lanes
    while alive.any() and len(moves) < budget:
        top = level[alive].max()
        options = []
        for d in dirs:
            nxt = pos + d * step
            k = key.get(tuple(np.round(nxt, 3)))
            if k is None or not alive[k] or level[k] != top:
                continue
            if heading is not None and np.dot(d, heading) < -1e-9:
                continue
            onward = 0
            for e in dirs:
                m = key.get(tuple(np.round(nxt + e * step, 3)))
                if m is not None and alive[m] and m != k:
                    onward += 1
            straight = heading is not None and np.dot(d, heading) > 1e-9
            cross = 0.0 if heading is None else heading[0] * d[1] - heading[1] * d[0]
            side = cross if prefer_left else -cross
            options.append((onward, not straight, -side, k, nxt, d))
        if options:
            options.sort(key=lambda o: o[:3])
            _, _, _, k, nxt, d = options[0]
        else:
            # No neighbour left to sweep: end the seed here. The agent flies the jump to
            # the next target as a transit, where turns are repaired, so seeds stay legal.
            break
        alive[k] = False
        moves.append(nxt.copy())
        heading = d / max(np.linalg.norm(d), 1e-9)
        pos = nxt
    return _compress(problem.start_m[:2], np.asarray(moves), settings.waypoints,
                     settings.leg_lanes * step, problem.altitude_m)


def _compress(start_xy: np.ndarray, moves: np.ndarray, n: int, leg_max_m: float,
              altitude_m: float) -> np.ndarray:
    """Merge collinear steps into waypoints no farther apart than `leg_max_m`; keep `n`."""
    out: list[np.ndarray] = []
    prev = start_xy
    anchor = start_xy
    for k, p in enumerate(moves):
        nxt = moves[k + 1] if k + 1 < len(moves) else None
        d1 = p - prev
        keep = True
        if nxt is not None:
            d2 = nxt - p
            cross = abs(d1[0] * d2[1] - d1[1] * d2[0])
            collinear = cross < 1e-6 and np.dot(d1, d2) > 0
            if collinear and np.linalg.norm(nxt - anchor) <= leg_max_m + 1e-6:
                keep = False
        if keep:
            out.append(p)
            anchor = p
            if len(out) >= n:
                break
        prev = p
    return np.column_stack([np.asarray(out), np.full(len(out), altitude_m)])


def _dilate(mask: np.ndarray, steps: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(steps):
        grown = out.copy()
        grown[1:] |= out[:-1]
        grown[:-1] |= out[1:]
        grown[:, 1:] |= out[:, :-1]
        grown[:, :-1] |= out[:, 1:]
        out = grown
    return out


def _points_in_raster(xy: np.ndarray, raster: np.ndarray, resolution_m: float) -> np.ndarray:
    i = np.clip((xy[:, 0] / resolution_m).astype(np.intp), 0, raster.shape[1] - 1)
    j = np.clip((xy[:, 1] / resolution_m).astype(np.intp), 0, raster.shape[0] - 1)
    return raster[j, i]


def _node_cells(area: Area, lattice: SurveyLattice) -> list[np.ndarray]:
    """Flat indices of the cells each lattice node surveys from where it stands."""
    cell = area.cell_size_m
    r = area.constraints.sensor_radius_m
    nodes = lattice.node_xy_m().reshape(-1, 2)
    reach = int(np.ceil(r / cell)) + 1
    dr, dc = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1),
                         indexing="ij")
    rows = np.floor(nodes[:, 1] / cell).astype(np.intp)[:, None] + dr.ravel()
    cols = np.floor(nodes[:, 0] / cell).astype(np.intp)[:, None] + dc.ravel()
    inside = (rows >= 0) & (rows < area.rows) & (cols >= 0) & (cols < area.cols)
    dx = (cols + 0.5) * cell - nodes[:, :1]
    dy = (rows + 0.5) * cell - nodes[:, 1:]
    hit = inside & (dx * dx + dy * dy <= r * r + 1e-9)
    flat = rows * area.cols + cols
    return [np.sort(flat[k][hit[k]]) for k in range(len(nodes))]


def zone_raster(area: Area, resolution_m: float) -> np.ndarray:
    """Pixels (j, i) that touch a restricted zone, conservatively (the zone grown by a pixel)."""
    ny = int(np.ceil(area.height_m / resolution_m))
    nx = int(np.ceil(area.width_m / resolution_m))
    raster = np.zeros((ny, nx), dtype=bool)
    zones = area.zone_union()
    if zones is None:
        return raster
    xs = (np.arange(nx) + 0.5) * resolution_m
    ys = (np.arange(ny) + 0.5) * resolution_m
    xx, yy = np.meshgrid(xs, ys)
    grown = zones.buffer(resolution_m * np.sqrt(0.5) + 1e-6)
    x0, y0, x1, y1 = grown.bounds
    sel = (xx >= x0) & (xx <= x1) & (yy >= y0) & (yy <= y1)
    raster[sel] = shapely.contains_xy(grown, xx[sel], yy[sel])
    return raster
