"""Particle Swarm Optimisation (equation 27), vectorised over the whole swarm.

The objective takes an array of positions with a leading particle axis, shape
(particles, dims), and returns one fitness per particle; higher is better, as in the paper.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

Objective = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class PsoSettings:
    """Swarm size, iteration budget and the coefficients of equation (27).

    The defaults are the paper's mPSO (Table 3); `conventional()` gives Clerc's constants.
    """

    particles: int = 64
    iterations: int = 100
    inertia: float = 0.8
    cognitive: float = 2.0
    social: float = 2.0
    # Velocity is clamped to this fraction of each dimension's range: without it the
    # mPSO coefficients (w + (c1 + c2) / 2 > 1) let velocities grow without bound.
    max_velocity_fraction: float = 0.2
    # Stop early when the global best has not improved for this many iterations (0 = never).
    patience: int = 0

    @classmethod
    def mpso(cls, particles: int = 64, iterations: int = 100, patience: int = 0) -> PsoSettings:
        """The paper's modified PSO: inertia 0.8, c1 = c2 = 2.0."""
        return cls(particles, iterations, 0.8, 2.0, 2.0, patience=patience)

    @classmethod
    def conventional(cls, particles: int = 64, iterations: int = 100,
                     patience: int = 0) -> PsoSettings:
        """Conventional PSO: inertia 0.7298, c1 = c2 = 1.496."""
        return cls(particles, iterations, 0.7298, 1.496, 1.496, patience=patience)

    def __post_init__(self) -> None:
        if self.particles < 2:
            raise ValueError(f"particles must be at least 2, got {self.particles}")
        if self.iterations < 1:
            raise ValueError(f"iterations must be at least 1, got {self.iterations}")
        for name in ("inertia", "cognitive", "social", "max_velocity_fraction"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) < 0:
                raise ValueError(f"{name} must be a non-negative number")


@dataclass(frozen=True)
class PsoResult:
    """The best position found, its fitness, and the global best after each iteration."""

    best_position: np.ndarray
    best_fitness: float
    history: np.ndarray
    iterations_run: int
    evaluations: int = field(default=0)


def optimise(objective: Objective, lower: np.ndarray, upper: np.ndarray,
             settings: PsoSettings, rng: np.random.Generator,
             seeds: np.ndarray | None = None) -> PsoResult:
    """Maximise `objective` inside the box [lower, upper] with a seeded, deterministic swarm.

    `seeds` (k, dims) replace the first k random particles, so the result is never worse
    than the best seed. Positions leaving the box are put back on its face and the
    offending velocity component is zeroed (absorbing walls).
    """
    lower = np.asarray(lower, dtype=float)
    upper = np.asarray(upper, dtype=float)
    if lower.shape != upper.shape or lower.ndim != 1 or np.any(upper < lower):
        raise ValueError("lower and upper must be 1-D bounds of equal shape with upper >= lower")
    span = upper - lower
    dims = lower.size
    n = settings.particles
    position = lower + rng.random((n, dims)) * span
    if seeds is not None and len(seeds):
        seeds = np.clip(np.atleast_2d(np.asarray(seeds, dtype=float)), lower, upper)[:n]
        position[: len(seeds)] = seeds
    v_max = settings.max_velocity_fraction * span
    velocity = (rng.random((n, dims)) * 2 - 1) * v_max
    fitness = np.asarray(objective(position), dtype=float)
    evaluations = n
    best_position = position.copy()
    best_fitness = fitness.copy()
    g = int(np.argmax(best_fitness))
    g_position = best_position[g].copy()
    g_fitness = float(best_fitness[g])
    history = [g_fitness]
    stale = 0
    iterations_run = 0
    for _ in range(settings.iterations):
        iterations_run += 1
        r1 = rng.random((n, dims))
        r2 = rng.random((n, dims))
        velocity = (settings.inertia * velocity
                    + settings.cognitive * r1 * (best_position - position)
                    + settings.social * r2 * (g_position - position))
        np.clip(velocity, -v_max, v_max, out=velocity)
        position = position + velocity
        outside = (position < lower) | (position > upper)
        velocity[outside] = 0.0
        np.clip(position, lower, upper, out=position)
        fitness = np.asarray(objective(position), dtype=float)
        evaluations += n
        improved = fitness > best_fitness
        best_position[improved] = position[improved]
        best_fitness[improved] = fitness[improved]
        g = int(np.argmax(best_fitness))
        if best_fitness[g] > g_fitness:
            g_fitness = float(best_fitness[g])
            g_position = best_position[g].copy()
            stale = 0
        else:
            stale += 1
        history.append(g_fitness)
        if settings.patience and stale >= settings.patience:
            break
    return PsoResult(g_position, g_fitness, np.asarray(history), iterations_run, evaluations)
