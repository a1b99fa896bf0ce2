"""Tests for planner.fitness: every term against a value worked by hand on a tiny swarm."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.fitness import (
    FitnessWeights,
    dynamic_fitness,
    energy_consumption,
    flight_risk,
    operational_violations,
    raster_hits,
    segment_lengths_m,
    separation_violations,
    surveillance_importance,
    terrain_violations,
    turn_violations,
)
from planner.terrain import Terrain

# Two particles, four waypoints each.
# Particle 0: a 30-40-50 leg, a 12 m climb, then a 3-D leg with (0, -40, -9): 41 m.
# Particle 1: two 3-4-5 legs with a zero-length leg between them.
SWARM = np.array([
    [[0.0, 0.0, 10.0], [30.0, 40.0, 10.0], [30.0, 40.0, 22.0], [30.0, 0.0, 13.0]],
    [[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 4.0, 0.0], [6.0, 8.0, 0.0]],
])


def _path(*points: tuple[float, ...]) -> np.ndarray:
    """One particle's path (1, W, 3) from (x, y) or (x, y, z) points."""
    return np.array([[(*p, 0.0) if len(p) == 2 else p for p in points]], dtype=float)


def _heading(deg: float, length: float = 10.0) -> tuple[float, float]:
    return length * math.cos(math.radians(deg)), length * math.sin(math.radians(deg))


# --- segment lengths and energy (equations 5-10) ---------------------------------------------

def test_segment_lengths_are_3d_leg_lengths():
    # sqrt(30^2 + 40^2) = 50; 22 - 10 = 12; sqrt(40^2 + 9^2) = sqrt(1681) = 41.
    expected = np.array([[50.0, 12.0, 41.0], [5.0, 0.0, 5.0]])
    np.testing.assert_allclose(segment_lengths_m(SWARM), expected, rtol=0, atol=1e-12)
    assert segment_lengths_m(SWARM).shape == (2, 3)


def test_energy_consumption_matches_equations_5_to_10():
    # EC_i = P_w d_i / v; maxEC = (N_w - 1) P_w d_max / v = 3 * 20 * 100 / 10 = 600.
    # Particle 0: 20 * (50 + 12 + 41) / 10 = 206 -> 206 / 600.
    # Particle 1: 20 * (5 + 0 + 5) / 10 = 20 -> 20 / 600.
    got = energy_consumption(SWARM, power_w=20.0, speed_mps=10.0, d_max_m=100.0)
    np.testing.assert_allclose(got, [206.0 / 600.0, 20.0 / 600.0], rtol=1e-12)


def test_energy_does_not_depend_on_power_or_speed():
    # P_w and v cancel between the sum and maxEC.
    a = energy_consumption(SWARM, 20.0, 10.0, 100.0)
    b = energy_consumption(SWARM, 3.0, 2.5, 100.0)
    np.testing.assert_allclose(a, b, rtol=1e-12)


def test_energy_of_all_diagonal_legs_is_one():
    # Three legs each of length d_max -> sum equals maxEC.
    d = math.sqrt(3) * 10.0
    path = _path((0, 0, 0), (10, 10, 10), (0, 0, 0), (10, 10, 10))
    assert energy_consumption(path, 20.0, 10.0, d)[0] == pytest.approx(1.0, rel=1e-12)


# --- flight risk (equations 11-14) -----------------------------------------------------------

def test_flight_risk_matches_equations_11_to_14():
    w = FitnessWeights(altitude_risk_eta=2.0, phi_environment=0.5, phi_altitude=1.5)
    risk = np.array([[1.0, 2.0, 3.0, 4.0], [5.0, 5.0, 5.0, 5.0]])
    # Particle 0: r_er per leg = 1+2, 2+3, 3+4 = 3, 5, 7; |dz| = 0, 12, 9;
    #   FRE_i = 0.5 r_er + 1.5 * 2 |dz| = 1.5, 2.5 + 36 = 38.5, 3.5 + 27 = 30.5; sum 70.5.
    # Particle 1: r_er = 10 on each leg, flat: 3 * 0.5 * 10 = 15.
    # maxFRE = (N_w - 1) [phi_har Z + phi_er 2 max_r] = 3 * (1.5 * 75 + 0.5 * 2 * 5) = 352.5.
    got = flight_risk(SWARM, risk, w, z_max_m=75.0, max_risk=5.0)
    np.testing.assert_allclose(got, [70.5 / 352.5, 15.0 / 352.5], rtol=1e-12)
    assert got[0] == pytest.approx(0.2)


def test_flight_risk_counts_descents_like_climbs():
    w = FitnessWeights()
    up = _path((0, 0, 0), (1, 0, 10))
    down = _path((0, 0, 10), (1, 0, 0))
    zero = np.zeros((1, 2))
    # |dz| = 10 either way; maxFRE = 1 * (1 * 75 + 1 * 2 * 5) = 85.
    assert flight_risk(up, zero, w, 75.0, 5.0)[0] == pytest.approx(10.0 / 85.0)
    assert flight_risk(down, zero, w, 75.0, 5.0)[0] == pytest.approx(10.0 / 85.0)


# --- surveillance importance (equations 15-17) -----------------------------------------------

def test_surveillance_importance_normalises_by_equation_17():
    # maxSAI = N_w * N_i * v_max = 4 * 5 * 10 = 200.
    got = surveillance_importance(np.array([0.0, 50.0, 200.0]), 4, 5, 10.0)
    np.testing.assert_allclose(got, [0.0, 0.25, 1.0], rtol=1e-12)


# --- turning angle (equation 21) -------------------------------------------------------------

def test_right_angle_turn_is_allowed_at_90():
    assert turn_violations(_path((0, 0), (10, 0), (10, 10)), 90.0).tolist() == [0]


def test_91_degree_turn_violates_at_90():
    x, y = _heading(91.0)
    assert turn_violations(_path((0, 0), (10, 0), (10 + x, y)), 90.0).tolist() == [1]


def test_89_degree_turn_violates_only_a_tighter_limit():
    x, y = _heading(89.0)
    path = _path((0, 0), (10, 0), (10 + x, y))
    assert turn_violations(path, 90.0).tolist() == [0]
    assert turn_violations(path, 88.0).tolist() == [1]


def test_each_offending_vertex_counts_once():
    # A zig-zag of 120-degree turns: (0,0)->(10,0) then heading 120, then heading 240 (=-120).
    x1, y1 = _heading(120.0)
    x2, y2 = _heading(240.0)
    path = _path((0, 0), (10, 0), (10 + x1, y1), (10 + x1 + x2, y1 + y2))
    assert turn_violations(path, 90.0).tolist() == [2]
    assert turn_violations(path, 120.0 + 1e-3).tolist() == [0]


def test_zero_length_leg_is_skipped_and_the_last_heading_carried():
    # East, a hover (zero leg), then west: a 180-degree reversal across the hover.
    reverse = _path((0, 0), (10, 0), (10, 0), (0, 0))
    assert turn_violations(reverse, 90.0).tolist() == [1]
    # East, hover, north: 90 degrees, allowed.
    right = _path((0, 0), (10, 0), (10, 0), (10, 10))
    assert turn_violations(right, 90.0).tolist() == [0]
    # Only hovering: nothing to count.
    hover = _path((5, 5), (5, 5), (5, 5))
    assert turn_violations(hover, 10.0).tolist() == [0]


def test_leading_zero_leg_is_not_a_turn():
    path = _path((0, 0), (0, 0), (10, 0), (10, 10))
    assert turn_violations(path, 90.0).tolist() == [0]


def test_heading_in_counts_the_turn_at_the_first_waypoint():
    path = _path((0, 0), (-10, 0))
    assert turn_violations(path, 90.0).tolist() == [0]
    assert turn_violations(path, 90.0, np.array([1.0, 0.0, 0.0])).tolist() == [1]
    assert turn_violations(path, 90.0, np.array([0.0, 1.0, 0.0])).tolist() == [0]
    # Arriving heading west: no turn at all.
    assert turn_violations(path, 1.0, np.array([-3.0, 0.0, 0.0])).tolist() == [0]


def test_turn_violations_are_per_particle():
    x, y = _heading(150.0)
    swarm = np.concatenate([_path((0, 0), (10, 0), (10, 10)),
                            _path((0, 0), (10, 0), (10 + x, y))])
    assert turn_violations(swarm, 90.0).tolist() == [0, 1]


def test_climb_turn_is_measured_in_3d():
    # East then straight up: 90 degrees in 3-D.
    path = _path((0, 0, 0), (10, 0, 0), (10, 0, 10))
    assert turn_violations(path, 90.0).tolist() == [0]
    assert turn_violations(path, 89.0).tolist() == [1]


# --- operational area (equation 22) ----------------------------------------------------------

def test_operational_violations_count_waypoints_out_of_the_box():
    paths = np.array([
        # On the bounds exactly: all inside.
        [[0, 0, 0], [100, 100, 75], [100, 0, 0], [0, 100, 75]],
        # x too big, y negative, z above, z below: four violations.
        [[100.1, 50, 10], [50, -0.5, 10], [50, 50, 75.1], [50, 50, 4.9]],
    ], dtype=float)
    got = operational_violations(paths, 100.0, 100.0, 5.0, 75.0)
    # Particle 0: z = 0 is below alt_min 5 twice -> 2.
    assert got.tolist() == [2, 4]
    assert operational_violations(paths, 100.0, 100.0, 0.0, 75.0).tolist() == [0, 3]


# --- aerial constraint (equation 19) along legs ----------------------------------------------

def _bump_terrain() -> Terrain:
    # 10 m samples; a 20 m bump at (10, 10), zero everywhere else.
    grid = np.zeros((3, 3))
    grid[1, 1] = 20.0
    return Terrain(10.0, grid)


def test_terrain_bump_between_waypoints_is_found_by_the_midpoint_sample():
    terrain = _bump_terrain()
    a, b = np.array([0.0, 10.0, 10.0]), np.array([20.0, 10.0, 10.0])
    ends_only = np.stack([a, b])[None, None]             # (1, 1, 2, 3)
    with_mid = np.stack([a, (a + b) / 2, b])[None, None]  # (1, 1, 3, 3)
    # Both ends are over ground 0: 10 >= 0 + 5. The middle is over 20: 10 < 25.
    assert terrain_violations(ends_only, terrain, 5.0).tolist() == [0]
    assert terrain_violations(with_mid, terrain, 5.0).tolist() == [1]


def test_terrain_violation_uses_bilinear_height_and_counts_legs():
    terrain = _bump_terrain()
    # At (5, 10) the ground is 0.5 * 0 + 0.5 * 20 = 10: z = 15 is exactly clear, 14.9 is not.
    clear = np.array([[5.0, 10.0, 15.0], [0.0, 0.0, 15.0]])
    low = np.array([[5.0, 10.0, 14.9], [0.0, 0.0, 15.0]])
    samples = np.stack([clear, low, low])[None]  # one particle, three legs of 2 samples
    assert terrain_violations(samples, terrain, 5.0).tolist() == [2]
    # Two low samples on one leg still count as one leg.
    both_low = np.stack([low, low[::-1]])[None, :1]
    assert terrain_violations(both_low, terrain, 5.0).tolist() == [1]


# --- raster hits (RAC, CRC) ------------------------------------------------------------------

def test_raster_hits_count_legs_on_true_pixels():
    raster = np.zeros((2, 2), dtype=bool)
    raster[1, 0] = True  # x in [0, 10), y in [10, 20)
    legs = np.array([
        [[5.0, 15.0], [15.0, 15.0]],   # starts on the pixel: hit
        [[15.0, 5.0], [15.0, 15.0]],   # never on it
        [[10.0, 15.0], [15.0, 19.0]],  # x = 10 belongs to column 1: no hit
        [[-5.0, 25.0], [30.0, 30.0]],  # clamped to the edge pixel (0, 1): hit
    ])
    assert raster_hits(legs[None], raster, 10.0).tolist() == [2]
    assert raster_hits(legs[None, 1:3], raster, 10.0).tolist() == [0]


# --- collision avoidance (equation 24), resolved in time --------------------------------------

OTHER = (np.array([0.0, 10.0]), np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0]]))


def test_separation_violation_needs_the_same_place_at_the_same_time():
    # The other vehicle is at (10 t, 0, 10) for t in [0, 10].
    samples = np.array([[[[50.0, 0.0, 10.0],     # t = 5: other at x = 50 -> 0 m
                          [50.0, 5.0, 10.0],     # t = 5: 5 m < 10
                          [50.0, 0.0, 10.0],     # t = 8: other at x = 80 -> 30 m
                          [100.0, 0.0, 10.0]]]])  # t = 12: other has landed
    times = np.array([[[5.0, 5.0, 8.0, 12.0]]])
    assert separation_violations(samples, times, [OTHER], 10.0).tolist() == [2]


def test_separation_at_exactly_d_min_is_no_violation():
    samples = np.array([[[[50.0, 10.0, 10.0], [50.0, 0.0, 19.999]]]])
    times = np.array([[[5.0, 5.0]]])
    # 10 m apart horizontally: not < 10; 9.999 m apart vertically: < 10.
    assert separation_violations(samples, times, [OTHER], 10.0).tolist() == [1]


def test_separation_counts_each_other_vehicle_and_each_particle():
    second = (np.array([4.0, 6.0]), np.array([[50.0, 0.0, 10.0], [50.0, 0.0, 10.0]]))
    samples = np.array([[[[50.0, 0.0, 10.0]]], [[[0.0, 90.0, 10.0]]]])
    times = np.array([[[5.0]], [[5.0]]])
    # Particle 0 meets both at t = 5; particle 1 is 90 m from both.
    assert separation_violations(samples, times, [OTHER, second], 10.0).tolist() == [2, 0]
    assert separation_violations(samples, times, [], 10.0).tolist() == [0, 0]


def test_separation_with_disjoint_windows_is_clear():
    samples = np.array([[[[0.0, 0.0, 10.0], [100.0, 0.0, 10.0]]]])
    times = np.array([[[20.0, 30.0]]])
    assert separation_violations(samples, times, [OTHER], 10.0).tolist() == [0]


# --- dynamic fitness (equations 3, 4, 18) ----------------------------------------------------

def test_dynamic_fitness_is_weighted_objective_plus_penalty():
    w = FitnessWeights(energy=1.0, penalty=-5.0)  # w1 = w2 = 1, w3 = 3, P = -5
    got = dynamic_fitness(np.array([0.3, 0.0]), np.array([0.2, 0.0]), np.array([0.5, 1.0]),
                          np.array([2, 0]), w)
    # -0.3 - 0.2 + 3 * 0.5 + 2 * (-5) = -9.0; 3 * 1 = 3.
    np.testing.assert_allclose(got, [-9.0, 3.0], rtol=1e-12)


def test_default_weights():
    w = FitnessWeights()
    assert (w.energy, w.risk, w.importance, w.penalty) == (5.0, 1.0, 3.0, -10.0)


def test_dynamic_fitness_honours_custom_weights():
    w = FitnessWeights(energy=2.0, risk=0.5, importance=1.0, penalty=-100.0)
    got = dynamic_fitness(np.array([0.25]), np.array([0.5]), np.array([0.75]), np.array([1]), w)
    # -2 * 0.25 - 0.5 * 0.5 + 0.75 - 100 = -100.0
    assert got[0] == pytest.approx(-100.0)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 5), st.floats(0, 1), st.floats(0, 1), st.floats(0, 1))
def test_any_violation_costs_more_than_the_whole_objective_range(n, ec, fre, sai):
    # The objective spans [-(5 + 1), 3]; one violation at P = -10 puts a path below every
    # clean one.
    w = FitnessWeights()
    f = dynamic_fitness(np.array([ec]), np.array([fre]), np.array([sai]), np.array([n]), w)[0]
    if n:
        assert f < -6.0
    else:
        assert -6.0 <= f <= 3.0
