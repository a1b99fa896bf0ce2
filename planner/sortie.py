"""One sortie (the paper's flight time) of one vehicle: a PSO over its next waypoints.

A particle holds, for each of the sortie's waypoints, a horizontal step (dx, dy) from the
previous waypoint and an altitude z. Decoding snaps each waypoint to the survey lattice
(or, in clean-up mode, leaves it free), so legs run along survey lanes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from planner import fitness as F
from planner.area import Area
from planner.lattice import SurveyLattice
from planner.pso import PsoSettings, optimise


@dataclass(frozen=True)
class SortieSettings:
    """Shape of a sortie: how many waypoints, how long a leg may be, and the objective."""

    waypoints: int = 8
    leg_lanes: int = 4
    weights: F.FitnessWeights = field(default_factory=F.FitnessWeights)
    pso: PsoSettings = field(default_factory=lambda: PsoSettings.mpso(patience=25))


@dataclass
class SortieProblem:
    """Everything one vehicle knows when it plans its next sortie."""

    area: Area
    lattice: SurveyLattice
    settings: SortieSettings
    start_m: np.ndarray
    start_time_s: float
    heading_in: np.ndarray | None
    cell_values: np.ndarray
    cell_risk: np.ndarray
    outside_range: np.ndarray
    zone_raster: np.ndarray
    zone_raster_m: float
    others: list[tuple[np.ndarray, np.ndarray]]
    altitude_m: float
    snap: bool = True
    node_value: np.ndarray | None = None

    def __post_init__(self) -> None:
        a = self.area
        c = a.constraints
        self.leg_max_m = self.settings.leg_lanes * self.lattice.spacing_m
        step = a.cell_size_m / 2.0
        self.samples_per_leg = int(np.ceil(self.leg_max_m * np.sqrt(2) / step)) + 1
        self.t = np.linspace(0.0, 1.0, self.samples_per_leg)
        reach = int(np.ceil(c.sensor_radius_m / a.cell_size_m))
        dr, dc = np.meshgrid(np.arange(-reach, reach + 1), np.arange(-reach, reach + 1),
                             indexing="ij")
        self.stencil = np.stack([dr.ravel(), dc.ravel()], axis=1)
        self.d_max_m = float(np.sqrt(a.width_m ** 2 + a.height_m ** 2 + c.alt_max_m ** 2))
        cells_along = int(np.ceil((self.leg_max_m * np.sqrt(2) + 2 * c.sensor_radius_m)
                                  / a.cell_size_m))
        self.cells_per_leg = cells_along * (2 * reach + 1)
        self.v_max = max(float(self.cell_values.max()), 1e-9)
        self.z_low = max(c.alt_min_m, c.terrain_clearance_m)
        n = self.settings.waypoints
        lo = np.tile([-self.leg_max_m, -self.leg_max_m, self.z_low], n)
        hi = np.tile([self.leg_max_m, self.leg_max_m, c.alt_max_m], n)
        self.lower, self.upper = lo, hi
        horizon_s = n * self.leg_max_m * np.sqrt(2) / c.speed_mps
        self.near_others = [track for track in self.others
                            if _can_meet(track, self.start_m, self.start_time_s, horizon_s,
                                         c.speed_mps, c.min_separation_m)]

    def decode(self, positions: np.ndarray) -> np.ndarray:
        """Particles (P, 3 W) -> paths (P, W + 1, 3) starting at the sortie's start."""
        n = self.settings.waypoints
        steps = positions.reshape(len(positions), n, 3)
        paths = np.empty((len(positions), n + 1, 3))
        paths[:, 0] = self.start_m
        a = self.area
        for k in range(n):
            xy = paths[:, k, :2] + steps[:, k, :2]
            xy[:, 0] = np.clip(xy[:, 0], 0.0, a.width_m)
            xy[:, 1] = np.clip(xy[:, 1], 0.0, a.height_m)
            if self.snap:
                moved = np.any(np.abs(steps[:, k, :2]) >= self.lattice.spacing_m / 2, axis=1)
                snapped = self.lattice.snap_m(xy)
                xy = np.where(moved[:, None], snapped, paths[:, k, :2])
            paths[:, k + 1, :2] = xy
            paths[:, k + 1, 2] = steps[:, k, 2]
        return paths

    def encode(self, waypoints_m: np.ndarray) -> np.ndarray:
        """Waypoints (W, 3) after the start -> one particle position (3 W)."""
        n = self.settings.waypoints
        wp = np.asarray(waypoints_m, dtype=float)[:n]
        if len(wp) < n:
            pad = np.repeat(wp[-1:] if len(wp) else self.start_m[None, :], n - len(wp), axis=0)
            wp = np.concatenate([wp, pad])
        prev = np.concatenate([self.start_m[None, :], wp[:-1]])
        steps = wp.copy()
        steps[:, :2] = wp[:, :2] - prev[:, :2]
        return steps.ravel()

    def samples(self, paths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points along every leg (P, W, K, 3) and the times they are flown (P, W, K)."""
        a0 = paths[:, :-1, None, :]
        b0 = paths[:, 1:, None, :]
        pts = a0 + (b0 - a0) * self.t[None, None, :, None]
        legs = F.segment_lengths_m(paths)
        before = np.concatenate([np.zeros((len(paths), 1)), np.cumsum(legs, axis=1)[:, :-1]],
                                axis=1)
        dist = before[..., None] + legs[..., None] * self.t[None, None, :]
        return pts, self.start_time_s + dist / self.area.constraints.speed_mps

    def surveyed_value(self, pts: np.ndarray) -> np.ndarray:
        """Value of the distinct cells the sampled legs survey, per particle."""
        a = self.area
        r = a.constraints.sensor_radius_m
        cell = a.cell_size_m
        flat = pts.reshape(len(pts), -1, 3)
        row = np.floor(flat[..., 1] / cell).astype(np.intp)
        col = np.floor(flat[..., 0] / cell).astype(np.intp)
        rr = row[..., None] + self.stencil[:, 0]
        cc = col[..., None] + self.stencil[:, 1]
        inside = (rr >= 0) & (rr < a.rows) & (cc >= 0) & (cc < a.cols)
        dx = (cc + 0.5) * cell - flat[..., 0, None]
        dy = (rr + 0.5) * cell - flat[..., 1, None]
        hit = inside & (dx * dx + dy * dy <= r * r + 1e-9)
        particle = np.broadcast_to(np.arange(len(pts))[:, None, None], hit.shape)
        mask = np.zeros((len(pts), a.rows * a.cols), dtype=bool)
        mask[particle[hit], (rr * a.cols + cc)[hit]] = True
        return mask.astype(float) @ self.cell_values

    def surveyed_node_value(self, paths: np.ndarray) -> np.ndarray:
        """Value of the distinct lattice nodes the legs pass, rasterised on the node grid.

        On the lattice every leg runs from node to node, so the nodes it passes (the
        Bresenham line between its end nodes, equations 28-30) and their blocks are what
        it surveys: a few lookups per leg instead of a disc test per sample.
        """
        lat = self.lattice
        ny, nx = lat.shape
        i = np.rint((paths[..., 0] - lat.offset_m) / lat.spacing_m)
        j = np.rint((paths[..., 1] - lat.offset_m) / lat.spacing_m)
        steps = self.settings.leg_lanes
        t = np.linspace(0.0, 1.0, steps + 1)
        fi = i[:, :-1, None] + (i[:, 1:, None] - i[:, :-1, None]) * t
        fj = j[:, :-1, None] + (j[:, 1:, None] - j[:, :-1, None]) * t
        ii = np.rint(fi)
        jj = np.rint(fj)
        # A node's whole block is surveyed only when the leg passes over the node itself;
        # the raster's other cells on an oblique leg are near misses and must not count.
        on_line = (np.abs(fi - ii) < 1e-9) & (np.abs(fj - jj) < 1e-9)
        ii = np.clip(ii, 0, nx - 1).astype(np.intp)
        jj = np.clip(jj, 0, ny - 1).astype(np.intp)
        # The first sortie may start off the lattice (at a pad): its first node is real,
        # the rounded start is not flown over, so skip the first leg's first point.
        mask = np.zeros((len(paths), ny * nx), dtype=bool)
        flat = (jj * nx + ii).reshape(len(paths), -1)
        rows = np.broadcast_to(np.arange(len(paths))[:, None], flat.shape)
        counted = on_line.reshape(len(paths), -1)
        counted[:, 0] = False
        mask[rows[counted], flat[counted]] = True
        return mask.astype(float) @ self.node_value

    def evaluate(self, positions: np.ndarray) -> dict[str, np.ndarray]:
        """Every fitness term for a swarm of particle positions."""
        a = self.area
        c = a.constraints
        w = self.settings.weights
        paths = self.decode(positions)
        pts, times = self.samples(paths)
        cell = a.cell_size_m
        wr = np.clip((paths[..., 1] / cell).astype(np.intp), 0, a.rows - 1)
        wc = np.clip((paths[..., 0] / cell).astype(np.intp), 0, a.cols - 1)
        waypoint_risk = self.cell_risk[wr, wc]
        ec = F.energy_consumption(paths, w.power_w, c.speed_mps, self.d_max_m)
        fre = F.flight_risk(paths, waypoint_risk, w, c.alt_max_m, 5.0)
        if self.snap and self.node_value is not None:
            gained = self.surveyed_node_value(paths)
        else:
            gained = self.surveyed_value(pts)
        sai = F.surveillance_importance(gained, self.settings.waypoints, self.cells_per_leg,
                                        self.v_max)
        ac = F.terrain_violations(pts, a.terrain, c.terrain_clearance_m)
        rac = F.raster_hits(pts, self.zone_raster, self.zone_raster_m)
        tac = F.turn_violations(paths, c.max_turn_deg, self.heading_in)
        oac = F.operational_violations(paths, a.width_m, a.height_m, c.alt_min_m, c.alt_max_m)
        crc = F.raster_hits(paths[:, 1:, None, :], self.outside_range, cell)
        ca = F.separation_violations(pts, times, self.near_others, c.min_separation_m)
        violations = ac + rac + tac + oac + crc + ca
        total = F.dynamic_fitness(ec, fre, sai, violations, w)
        return {"fitness": total, "ec": ec, "fre": fre, "sai": sai, "ac": ac, "rac": rac,
                "tac": tac, "oac": oac, "crc": crc, "ca": ca}

    def fitness(self, positions: np.ndarray) -> np.ndarray:
        """The dynamic fitness of each particle (the PSO objective)."""
        return self.evaluate(positions)["fitness"]


def _can_meet(track: tuple[np.ndarray, np.ndarray], start_m: np.ndarray, start_time_s: float,
              horizon_s: float, speed_mps: float, min_separation_m: float) -> bool:
    """Whether another vehicle's track comes within reach of this sortie at some instant.

    This vehicle is at most speed * (t - start) from its start at time t, so a stretch of
    the other track farther than that (plus the separation) from the start cannot conflict.
    """
    times, points = track
    t0, t1 = start_time_s, start_time_s + horizon_s
    if times[-1] < t0 or times[0] > t1:
        return False
    keep = (times > t0) & (times < t1)
    ts = np.concatenate([[max(t0, times[0])], times[keep], [min(t1, times[-1])]])
    xy = np.stack([np.interp(ts, times, points[:, 0]), np.interp(ts, times, points[:, 1])],
                  axis=1)
    if len(ts) == 1:
        return bool(np.hypot(*(xy[0] - start_m[:2])) <= speed_mps * (ts[0] - t0)
                    + min_separation_m)
    a, b = xy[:-1], xy[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    u = np.clip(np.sum((start_m[:2] - a) * ab, axis=1) / length2, 0.0, 1.0)
    gap = np.hypot(*(a + u[:, None] * ab - start_m[:2]).T)
    reach = speed_mps * (ts[1:] - t0) + min_separation_m
    return bool(np.any(gap <= reach))


@dataclass(frozen=True)
class SortieResult:
    """The chosen waypoints after the start, their fitness terms and the convergence history."""

    waypoints_m: np.ndarray
    terms: dict[str, float]
    history: dict[str, list[float]]
    evaluations: int


def solve_sortie(problem: SortieProblem, seeds: list[np.ndarray],
                 rng: np.random.Generator) -> SortieResult:
    """Run the sortie's PSO from the seed waypoint lists and return the best sortie."""
    seed_positions = np.array([problem.encode(s) for s in seeds]) if seeds else None
    trace: dict[str, list[float]] = {"fitness": [], "ec": [], "fre": [], "sai": []}
    best = {"fitness": -np.inf}

    def objective(positions: np.ndarray) -> np.ndarray:
        terms = problem.evaluate(positions)
        k = int(np.argmax(terms["fitness"]))
        if terms["fitness"][k] > best["fitness"]:
            best.update({name: float(v[k]) for name, v in terms.items()})
        for name in trace:
            trace[name].append(best[name])
        return terms["fitness"]

    result = optimise(objective, problem.lower, problem.upper,
                      problem.settings.pso, rng, seed_positions)
    path = problem.decode(result.best_position[None, :])[0]
    return SortieResult(path[1:], {k: v for k, v in best.items()}, trace, result.evaluations)
