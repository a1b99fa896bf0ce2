"""The paper's dynamic fitness (equations 3-24), vectorised over a swarm of candidate sorties.

Every term is its own function of arrays with a leading particle axis, so each can be
checked against a value worked by hand and the whole swarm is scored in array operations.
Higher fitness is better: F = -w1 EC - w2 FRE + w3 SAI + (AC + RAC + TAC + OAC + CRC + CA).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.terrain import Terrain


@dataclass(frozen=True)
class FitnessWeights:
    """Objective weights (equation 4), the penalty P per violated constraint, model constants."""

    # The paper leaves w1 open; 5 makes a leg's length weigh against the cells it gains, which
    # keeps sweeps on the lanes (benchmarks/planner_quality.py: makespan within 0.77-0.89 of
    # the lawnmower's on both paper scenarios, seeds 1-5, against 0.86-1.48 with w1 = 1).
    energy: float = 5.0
    risk: float = 1.0
    importance: float = 3.0
    # Larger than the objective's whole range [-(w1 + w2), w3], so any violation ranks a
    # path below every legal one.
    penalty: float = -10.0
    power_w: float = 20.0
    altitude_risk_eta: float = 1.0
    phi_environment: float = 1.0
    phi_altitude: float = 1.0


def segment_lengths_m(paths_m: np.ndarray) -> np.ndarray:
    """3-D length of each segment (equation 8); paths (P, W, 3) -> (P, W - 1)."""
    return np.linalg.norm(np.diff(paths_m, axis=1), axis=-1)


def energy_consumption(paths_m: np.ndarray, power_w: float, speed_mps: float,
                       d_max_m: float) -> np.ndarray:
    """F_EC of equations (5)-(10): energy of the path over the energy of all-diagonal legs."""
    legs = segment_lengths_m(paths_m)
    energy = np.sum(power_w * legs / speed_mps, axis=1)
    max_energy = legs.shape[1] * power_w * d_max_m / speed_mps
    return energy / max_energy


def flight_risk(paths_m: np.ndarray, waypoint_risk: np.ndarray, w: FitnessWeights,
                z_max_m: float, max_risk: float) -> np.ndarray:
    """F_FRE of equations (11)-(14): environmental risk of each leg plus its altitude change."""
    environmental = waypoint_risk[:, :-1] + waypoint_risk[:, 1:]
    altitude = w.altitude_risk_eta * np.abs(np.diff(paths_m[..., 2], axis=1))
    per_leg = w.phi_environment * environmental + w.phi_altitude * altitude
    max_fre = per_leg.shape[1] * (w.phi_altitude * z_max_m + w.phi_environment * 2 * max_risk)
    return per_leg.sum(axis=1) / max_fre


def surveillance_importance(gained_value: np.ndarray, n_waypoints: int, cells_per_leg: int,
                            v_max: float) -> np.ndarray:
    """F_SAI of equations (15)-(17): value of the cells newly surveyed over N_w * N_i * v_max."""
    return gained_value / (n_waypoints * cells_per_leg * v_max)


def turn_violations(paths_m: np.ndarray, max_turn_deg: float,
                    heading_in: np.ndarray | None = None) -> np.ndarray:
    """TAC count (equation 21): turns above the limit, skipping zero-length legs."""
    seg = np.diff(paths_m, axis=1)
    if heading_in is not None:
        seg = np.concatenate([np.broadcast_to(heading_in, (seg.shape[0], 1, 3)), seg], axis=1)
    norm = np.linalg.norm(seg, axis=-1)
    moving = norm > 1e-6
    unit = np.where(moving[..., None], seg / np.maximum(norm, 1e-12)[..., None], 0.0)
    # Carry the last real direction forward over zero-length legs.
    index = np.where(moving, np.arange(seg.shape[1])[None, :], -1)
    last = np.maximum.accumulate(index, axis=1)
    prev = np.concatenate([np.full((seg.shape[0], 1), -1), last[:, :-1]], axis=1)
    rows = np.arange(seg.shape[0])[:, None]
    prev_unit = unit[rows, np.maximum(prev, 0)]
    cos = np.sum(prev_unit * unit, axis=-1)
    counted = moving & (prev >= 0)
    return np.sum(counted & (cos < np.cos(np.radians(max_turn_deg)) - 1e-9), axis=1)


def operational_violations(paths_m: np.ndarray, width_m: float, height_m: float,
                           alt_min_m: float, alt_max_m: float) -> np.ndarray:
    """OAC count (equation 22): waypoints outside the area or its altitude bounds."""
    x, y, z = paths_m[..., 0], paths_m[..., 1], paths_m[..., 2]
    outside = ((x < -1e-6) | (x > width_m + 1e-6) | (y < -1e-6) | (y > height_m + 1e-6)
               | (z < alt_min_m - 1e-6) | (z > alt_max_m + 1e-6))
    return outside.sum(axis=1)


def terrain_violations(samples_m: np.ndarray, terrain: Terrain, clearance_m: float) -> np.ndarray:
    """AC count (equation 19) along whole legs: legs with a sample below terrain + clearance.

    samples (P, legs, K, 3).
    """
    # Only samples below the highest ground plus clearance can be too low: look up the
    # terrain for those alone.
    suspect = samples_m[..., 2] < terrain.max_height_m + clearance_m
    low = np.zeros(suspect.shape, dtype=bool)
    if suspect.any():
        pts = samples_m[suspect]
        ground = terrain.height_at(pts[:, 0], pts[:, 1])
        low[suspect] = pts[:, 2] < ground + clearance_m - 1e-6
    return np.any(low, axis=2).sum(axis=1)


def raster_hits(samples_m: np.ndarray, raster: np.ndarray, resolution_m: float) -> np.ndarray:
    """Legs with a sample on a True raster pixel, counted per particle (RAC, CRC).

    samples (P, legs, K, >=2); raster[j, i] covers x in [i r, (i+1) r), y in [j r, (j+1) r).
    """
    i = np.clip((samples_m[..., 0] / resolution_m).astype(np.intp), 0, raster.shape[1] - 1)
    j = np.clip((samples_m[..., 1] / resolution_m).astype(np.intp), 0, raster.shape[0] - 1)
    return np.any(raster[j, i], axis=2).sum(axis=1)


def separation_violations(samples_m: np.ndarray, sample_times_s: np.ndarray,
                          others: list[tuple[np.ndarray, np.ndarray]],
                          min_separation_m: float) -> np.ndarray:
    """CA count (equation 24) in time: samples closer than d_min to another vehicle then.

    Each other vehicle is (times_s (k,), points_m (k, 3)), airborne from its first to its
    last time.
    """
    count = np.zeros(samples_m.shape[0], dtype=np.int64)
    flat_t = sample_times_s.reshape(samples_m.shape[0], -1)
    flat_p = samples_m.reshape(samples_m.shape[0], -1, 3)
    limit2 = min_separation_m * min_separation_m
    for times, points in others:
        airborne = (flat_t >= times[0]) & (flat_t <= times[-1])
        if not airborne.any():
            continue
        d2 = np.zeros(flat_t.shape)
        for d in range(3):
            d2 += (flat_p[..., d] - np.interp(flat_t, times, points[:, d])) ** 2
        count += (airborne & (d2 < limit2)).sum(axis=1)
    return count


def dynamic_fitness(energy: np.ndarray, risk: np.ndarray, importance: np.ndarray,
                    violations: np.ndarray, w: FitnessWeights) -> np.ndarray:
    """Equations (3), (4) and (18): the weighted objective plus P per violated constraint."""
    objective = -w.energy * energy - w.risk * risk + w.importance * importance
    return objective + w.penalty * violations
