"""Terrain: the paper's Shekel-foxhole landscape (equation 1) in metres, or any elevation grid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Canonical Shekel foxhole centres and widths (first two dimensions of the m = 10 table).
SHEKEL_ETA = np.array(
    [[4, 4], [1, 1], [8, 8], [6, 6], [3, 7], [2, 9], [5, 5], [8, 1], [6, 2], [7, 3.6]],
    dtype=float,
)
SHEKEL_GAMMA = np.array([0.1, 0.2, 0.2, 0.4, 0.4, 0.6, 0.3, 0.7, 0.5, 0.5])


def shekel_foxhole(u: np.ndarray, v: np.ndarray, eta: np.ndarray = SHEKEL_ETA,
                   gamma: np.ndarray = SHEKEL_GAMMA) -> np.ndarray:
    """Equation (1): F = sum_a 0.1 / (sum_b (x_b - eta_ab)^2 + gamma_a) on the 0..10 domain."""
    u = np.asarray(u, dtype=float)[..., None]
    v = np.asarray(v, dtype=float)[..., None]
    squared = (u - eta[:, 0]) ** 2 + (v - eta[:, 1]) ** 2
    return np.sum(0.1 / (squared + gamma), axis=-1)


@dataclass(frozen=True)
class Terrain:
    """Ground height (local z, metres) sampled on a regular grid; bilinear in between.

    `elevation_m[j, i]` is the height at x = i * resolution_m, y = j * resolution_m.
    """

    resolution_m: float
    elevation_m: np.ndarray

    def __post_init__(self) -> None:
        grid = np.asarray(self.elevation_m, dtype=float)
        if grid.ndim != 2 or grid.shape[0] < 2 or grid.shape[1] < 2:
            raise ValueError("terrain.elevation_m must be a 2-D grid of at least 2x2 samples")
        if not np.all(np.isfinite(grid)):
            raise ValueError("terrain.elevation_m contains NaN or infinite heights")
        if not (np.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise ValueError("terrain.resolution_m must be a positive number")
        grid.setflags(write=False)
        object.__setattr__(self, "elevation_m", grid)

    @property
    def extent_m(self) -> tuple[float, float]:
        """Width and height (x, y) the samples span."""
        rows, cols = self.elevation_m.shape
        return (cols - 1) * self.resolution_m, (rows - 1) * self.resolution_m

    @property
    def max_height_m(self) -> float:
        """Highest sample (bilinear interpolation never exceeds it)."""
        return float(self.elevation_m.max())

    def height_at(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Bilinear ground height at local (x, y); points outside are clamped to the edge."""
        grid = self.elevation_m
        rows, cols = grid.shape
        fx = np.clip(np.asarray(x_m, dtype=float) / self.resolution_m, 0.0, cols - 1)
        fy = np.clip(np.asarray(y_m, dtype=float) / self.resolution_m, 0.0, rows - 1)
        i0 = np.minimum(np.floor(fx).astype(np.intp), cols - 2)
        j0 = np.minimum(np.floor(fy).astype(np.intp), rows - 2)
        tx = fx - i0
        ty = fy - j0
        h00 = grid[j0, i0]
        h10 = grid[j0, i0 + 1]
        h01 = grid[j0 + 1, i0]
        h11 = grid[j0 + 1, i0 + 1]
        return (h00 * (1 - tx) * (1 - ty) + h10 * tx * (1 - ty)
                + h01 * (1 - tx) * ty + h11 * tx * ty)

    @classmethod
    def flat(cls, width_m: float, height_m: float, resolution_m: float = 10.0) -> Terrain:
        """Level ground at z = 0 over the given extent."""
        cols = int(np.ceil(width_m / resolution_m)) + 1
        rows = int(np.ceil(height_m / resolution_m)) + 1
        return cls(resolution_m, np.zeros((rows, cols)))

    @classmethod
    def shekel(cls, width_m: float, height_m: float, peak_m: float,
               resolution_m: float = 10.0, eta: np.ndarray = SHEKEL_ETA,
               gamma: np.ndarray = SHEKEL_GAMMA) -> Terrain:
        """Equation (1) mapped onto the area (domain 0..10 on each axis) and scaled to `peak_m`."""
        cols = int(np.ceil(width_m / resolution_m)) + 1
        rows = int(np.ceil(height_m / resolution_m)) + 1
        u = np.arange(cols) * resolution_m / width_m * 10.0
        v = np.arange(rows) * resolution_m / height_m * 10.0
        uu, vv = np.meshgrid(u, v)
        raw = shekel_foxhole(uu, vv, np.asarray(eta, float), np.asarray(gamma, float))
        return cls(resolution_m, raw / raw.max() * peak_m)
