"""Time-parametrised separation between vehicles flying their paths at constant speed."""

from __future__ import annotations

import numpy as np


def track_times_s(path_m: np.ndarray, start_time_s: float, speed_mps: float) -> np.ndarray:
    """When each point of a path is reached, flying it at `speed_mps` from `start_time_s`."""
    legs = np.linalg.norm(np.diff(path_m, axis=0), axis=1)
    return start_time_s + np.concatenate([[0.0], np.cumsum(legs)]) / speed_mps


def min_distance_m(times_a: np.ndarray, path_a: np.ndarray, times_b: np.ndarray,
                   path_b: np.ndarray) -> tuple[float, float]:
    """Exact least 3-D distance (and when) while both tracks are airborne; inf if never."""
    t0 = max(times_a[0], times_b[0])
    t1 = min(times_a[-1], times_b[-1])
    if t1 < t0:
        return float("inf"), float("nan")
    ts = np.concatenate([times_a, times_b, [t0, t1]])
    ts = np.unique(ts[(ts >= t0) & (ts <= t1)])

    def at(times: np.ndarray, path: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(ts, times, path[:, d]) for d in range(3)], axis=1)

    rel = at(times_a, path_a) - at(times_b, path_b)
    if len(ts) == 1:
        return float(np.linalg.norm(rel[0])), float(ts[0])
    d0, d1 = rel[:-1], rel[1:]
    dd = d1 - d0
    denom = np.sum(dd * dd, axis=1)
    s = np.where(denom > 0, np.clip(-np.sum(d0 * dd, axis=1) / np.maximum(denom, 1e-12), 0, 1),
                 0.0)
    closest = d0 + s[:, None] * dd
    dist = np.linalg.norm(closest, axis=1)
    k = int(np.argmin(dist))
    return float(dist[k]), float(ts[k] + s[k] * (ts[k + 1] - ts[k]))


def stagger_starts(paths_m: list[np.ndarray], start_times_s: list[float], speed_mps: float,
                   min_separation_m: float, step_s: float | None = None,
                   max_steps: int = 200) -> list[float]:
    """Delay later vehicles' starts until every pair keeps `min_separation_m` at all times."""
    starts = list(start_times_s)
    step = step_s if step_s is not None else max(1.0, 2.0 * min_separation_m / speed_mps)
    for k in range(1, len(paths_m)):
        for _ in range(max_steps):
            times_k = track_times_s(paths_m[k], starts[k], speed_mps)
            clash = any(
                min_distance_m(track_times_s(paths_m[j], starts[j], speed_mps), paths_m[j],
                               times_k, paths_m[k])[0] < min_separation_m + 1e-6
                for j in range(k))
            if not clash:
                break
            starts[k] += step
    return starts
