"""Tests for planner.pso: convergence, determinism, bounds, seeds, history and settings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.pso import PsoSettings, optimise

LOWER = np.array([-10.0, -10.0])
UPPER = np.array([10.0, 10.0])


def bowl(x: np.ndarray) -> np.ndarray:
    """-(x - 3)^2 - (y + 1)^2: maximum 0 at (3, -1)."""
    return -(x[:, 0] - 3.0) ** 2 - (x[:, 1] + 1.0) ** 2


class Recorder:
    """Wraps an objective and keeps every swarm it is asked to score."""

    def __init__(self, objective):
        self.objective = objective
        self.calls: list[np.ndarray] = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        self.calls.append(np.array(x, copy=True))
        return self.objective(x)


def test_settings_presets_are_the_papers():
    m = PsoSettings.mpso()
    c = PsoSettings.conventional()
    assert (m.inertia, m.cognitive, m.social) == (0.8, 2.0, 2.0)
    assert (c.inertia, c.cognitive, c.social) == (0.7298, 1.496, 1.496)
    assert PsoSettings() == PsoSettings.mpso()
    assert PsoSettings.conventional(32, 7, patience=3).particles == 32
    assert PsoSettings.conventional(32, 7, patience=3).iterations == 7
    assert PsoSettings.mpso(patience=4).patience == 4


@pytest.mark.parametrize("kwargs, field", [
    ({"particles": 1}, "particles"),
    ({"particles": 0}, "particles"),
    ({"iterations": 0}, "iterations"),
    ({"inertia": -0.1}, "inertia"),
    ({"cognitive": float("nan")}, "cognitive"),
    ({"social": float("inf")}, "social"),
    ({"max_velocity_fraction": -1.0}, "max_velocity_fraction"),
])
def test_invalid_settings_raise(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PsoSettings(**kwargs)


@pytest.mark.parametrize("lower, upper", [
    (np.array([0.0, 0.0]), np.array([1.0])),          # shapes differ
    (np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]])),  # not 1-D
    (np.array([0.0, 2.0]), np.array([1.0, 1.0])),      # upper < lower
])
def test_invalid_bounds_raise(lower, upper):
    with pytest.raises(ValueError, match="bounds"):
        optimise(bowl, lower, upper, PsoSettings(particles=4, iterations=2),
                 np.random.default_rng(0))


@pytest.mark.parametrize("preset", [PsoSettings.mpso, PsoSettings.conventional])
def test_finds_the_maximum_of_a_bowl(preset):
    result = optimise(bowl, LOWER, UPPER, preset(particles=40, iterations=100),
                      np.random.default_rng(1))
    np.testing.assert_allclose(result.best_position, [3.0, -1.0], atol=0.05)
    assert -0.005 <= result.best_fitness <= 0.0
    assert result.best_fitness == pytest.approx(float(bowl(result.best_position[None])[0]))


def test_finds_an_optimum_on_the_box_face():
    # Maximum of -(x - 3)^2 - (y + 1)^2 restricted to x, y in [5, 6] is at the corner (5, 5).
    result = optimise(bowl, np.array([5.0, 5.0]), np.array([6.0, 6.0]),
                      PsoSettings(particles=16, iterations=60), np.random.default_rng(2))
    np.testing.assert_allclose(result.best_position, [5.0, 5.0], atol=1e-6)
    # -(2^2) - (6^2) = -40
    assert result.best_fitness == pytest.approx(-40.0, abs=1e-5)


def test_same_seed_gives_identical_result_and_history():
    s = PsoSettings(particles=12, iterations=30)
    a = optimise(bowl, LOWER, UPPER, s, np.random.default_rng(7))
    b = optimise(bowl, LOWER, UPPER, s, np.random.default_rng(7))
    assert np.array_equal(a.best_position, b.best_position)
    assert a.best_fitness == b.best_fitness
    assert np.array_equal(a.history, b.history)
    assert a.iterations_run == b.iterations_run and a.evaluations == b.evaluations


def test_different_seed_gives_a_different_trajectory():
    s = PsoSettings(particles=12, iterations=10)
    ra, rb = Recorder(bowl), Recorder(bowl)
    optimise(ra, LOWER, UPPER, s, np.random.default_rng(7))
    optimise(rb, LOWER, UPPER, s, np.random.default_rng(8))
    assert not np.array_equal(ra.calls[0], rb.calls[0])
    assert not np.array_equal(ra.calls[-1], rb.calls[-1])


def test_objective_is_called_once_per_iteration_with_the_whole_swarm():
    rec = Recorder(bowl)
    s = PsoSettings(particles=9, iterations=13)
    result = optimise(rec, np.zeros(3), np.ones(3), s, np.random.default_rng(0))
    # Once for the initial swarm, once per iteration.
    assert len(rec.calls) == 1 + 13
    assert all(c.shape == (9, 3) for c in rec.calls)
    assert result.evaluations == 9 * 14
    assert result.iterations_run == 13
    assert len(result.history) == 14


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1),
       lo=st.lists(st.floats(-100, 100), min_size=3, max_size=3),
       span=st.lists(st.floats(0, 50), min_size=3, max_size=3),
       conventional=st.booleans())
def test_never_leaves_the_bounds(seed, lo, span, conventional):
    lower = np.array(lo)
    upper = lower + np.array(span)
    rec = Recorder(lambda x: -np.sum((x - 1e3) ** 2, axis=1))  # pulls hard past the box
    preset = PsoSettings.conventional if conventional else PsoSettings.mpso
    result = optimise(rec, lower, upper, preset(particles=8, iterations=15),
                      np.random.default_rng(seed))
    for swarm in rec.calls:
        assert np.all(swarm >= lower) and np.all(swarm <= upper)
    assert np.all(result.best_position >= lower) and np.all(result.best_position <= upper)


def test_zero_width_dimension_stays_fixed():
    rec = Recorder(bowl)
    optimise(rec, np.array([-5.0, 2.0]), np.array([5.0, 2.0]),
             PsoSettings(particles=6, iterations=10), np.random.default_rng(3))
    assert all(np.all(c[:, 1] == 2.0) for c in rec.calls)


def test_seed_at_the_optimum_is_kept_from_iteration_zero():
    rec = Recorder(bowl)
    result = optimise(rec, LOWER, UPPER, PsoSettings(particles=10, iterations=20),
                      np.random.default_rng(5), seeds=np.array([[3.0, -1.0]]))
    assert np.array_equal(rec.calls[0][0], [3.0, -1.0])
    assert result.history[0] == 0.0
    assert np.all(result.history == 0.0)
    assert result.best_fitness == 0.0
    assert np.array_equal(result.best_position, [3.0, -1.0])


def test_seeds_replace_the_first_particles_and_are_clipped():
    rec = Recorder(bowl)
    seeds = np.array([[1.0, 1.0], [50.0, -50.0]])
    optimise(rec, LOWER, UPPER, PsoSettings(particles=5, iterations=1),
             np.random.default_rng(0), seeds=seeds)
    np.testing.assert_array_equal(rec.calls[0][:2], [[1.0, 1.0], [10.0, -10.0]])


def test_result_is_never_worse_than_the_best_seed():
    # bowl(2, 0) = -1 - 1 = -2; bowl(-4, 4) = -49 - 25 = -74.
    seeds = np.array([[-4.0, 4.0], [2.0, 0.0]])
    result = optimise(bowl, LOWER, UPPER, PsoSettings(particles=4, iterations=1),
                      np.random.default_rng(11), seeds=seeds)
    assert result.history[0] >= -2.0
    assert result.best_fitness >= -2.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), particles=st.integers(2, 20))
def test_history_is_non_decreasing_and_ends_at_best(seed, particles):
    def bumpy(x):
        return np.sin(3 * x[:, 0]) * np.cos(2 * x[:, 1]) - 0.01 * np.sum(x**2, axis=1)

    result = optimise(bumpy, LOWER, UPPER, PsoSettings(particles=particles, iterations=20),
                      np.random.default_rng(seed))
    assert np.all(np.diff(result.history) >= 0)
    assert result.history[-1] == result.best_fitness
    assert result.best_fitness == pytest.approx(float(bumpy(result.best_position[None])[0]))


def test_patience_stops_early_on_a_flat_objective():
    rec = Recorder(lambda x: np.zeros(len(x)))
    result = optimise(rec, LOWER, UPPER, PsoSettings(particles=6, iterations=100, patience=5),
                      np.random.default_rng(0))
    # Nothing ever beats the initial best, so the 5th stale iteration ends the run.
    assert result.iterations_run == 5
    assert len(result.history) == 6
    assert len(rec.calls) == 6
    assert result.evaluations == 36


def test_patience_zero_runs_every_iteration():
    result = optimise(lambda x: np.zeros(len(x)), LOWER, UPPER,
                      PsoSettings(particles=4, iterations=17, patience=0),
                      np.random.default_rng(0))
    assert result.iterations_run == 17
    assert len(result.history) == 18
