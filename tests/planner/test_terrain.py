"""Tests for planner.terrain: equation (1), the scaled Shekel landscape, bilinear heights."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.terrain import SHEKEL_ETA, SHEKEL_GAMMA, Terrain, shekel_foxhole


def test_default_table_is_the_canonical_shekel_m10():
    assert SHEKEL_ETA.tolist() == [[4, 4], [1, 1], [8, 8], [6, 6], [3, 7], [2, 9], [5, 5],
                                   [8, 1], [6, 2], [7, 3.6]]
    assert SHEKEL_GAMMA.tolist() == [0.1, 0.2, 0.2, 0.4, 0.4, 0.6, 0.3, 0.7, 0.5, 0.5]


def test_shekel_foxhole_at_4_4_by_hand():
    # Squared distances from (4, 4) to each centre, then 0.1 / (d^2 + gamma):
    # (4,4): 0     -> 0.1/0.1   (1,1): 18 -> 0.1/18.2   (8,8): 32 -> 0.1/32.2
    # (6,6): 8     -> 0.1/8.4   (3,7): 10 -> 0.1/10.4   (2,9): 29 -> 0.1/29.6
    # (5,5): 2     -> 0.1/2.3   (8,1): 25 -> 0.1/25.7   (6,2): 8  -> 0.1/8.5
    # (7,3.6): 9.16 -> 0.1/9.66
    expected = (0.1 / 0.1 + 0.1 / 18.2 + 0.1 / 32.2 + 0.1 / 8.4 + 0.1 / 10.4 + 0.1 / 29.6
                + 0.1 / 2.3 + 0.1 / 25.7 + 0.1 / 8.5 + 0.1 / 9.66)
    assert float(shekel_foxhole(4.0, 4.0)) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(1.10298, abs=1e-5)


def test_shekel_foxhole_with_a_custom_table():
    eta = np.array([[0.0, 0.0], [1.0, 2.0]])
    gamma = np.array([0.5, 1.0])
    # At (1, 1): d^2 = 2 and 1 -> 0.1 / 2.5 + 0.1 / 2 = 0.04 + 0.05 = 0.09.
    assert float(shekel_foxhole(1.0, 1.0, eta, gamma)) == pytest.approx(0.09, rel=1e-12)
    # Broadcasts over arrays: at (0, 0): 0.1/0.5 + 0.1/(5 + 1) = 0.2 + 1/60.
    got = shekel_foxhole(np.array([[0.0, 1.0]]), np.array([[0.0, 1.0]]), eta, gamma)
    assert got.shape == (1, 2)
    np.testing.assert_allclose(got, [[0.2 + 1 / 60, 0.09]], rtol=1e-12)


def test_shekel_terrain_peak_is_peak_m_at_the_4_4_foxhole():
    t = Terrain.shekel(1000.0, 1000.0, peak_m=30.0, resolution_m=10.0)
    assert t.elevation_m.shape == (101, 101)  # ceil(1000 / 10) + 1 samples on each axis
    assert t.max_height_m == 30.0
    # The highest foxhole (gamma 0.1) sits at (4, 4) of the 0..10 domain: x = y = 400 m.
    j, i = np.unravel_index(np.argmax(t.elevation_m), t.elevation_m.shape)
    assert (i, j) == (40, 40)
    assert np.all(t.elevation_m > 0)
    assert t.extent_m == (1000.0, 1000.0)


def test_shekel_terrain_on_a_non_square_area():
    t = Terrain.shekel(300.0, 200.0, peak_m=12.5, resolution_m=25.0)
    assert t.elevation_m.shape == (9, 13)
    assert t.max_height_m == 12.5
    assert t.extent_m == (300.0, 200.0)


def test_zero_peak_gives_flat_ground():
    t = Terrain.shekel(100.0, 100.0, peak_m=0.0)
    assert t.max_height_m == 0.0


GRID = np.array([[0.0, 10.0], [20.0, 40.0]])  # rows are y: h(0,0)=0 h(10,0)=10 h(0,10)=20


def test_height_at_samples_is_exact():
    t = Terrain(10.0, GRID)
    got = t.height_at(np.array([0.0, 10.0, 0.0, 10.0]), np.array([0.0, 0.0, 10.0, 10.0]))
    np.testing.assert_array_equal(got, [0.0, 10.0, 20.0, 40.0])


def test_height_at_mid_cell_by_hand():
    t = Terrain(10.0, GRID)
    # Centre: (0 + 10 + 20 + 40) / 4 = 17.5.
    assert float(t.height_at(5.0, 5.0)) == pytest.approx(17.5)
    # (2.5, 5): tx = 0.25, ty = 0.5:
    # 0 * .75 * .5 + 10 * .25 * .5 + 20 * .75 * .5 + 40 * .25 * .5 = 1.25 + 7.5 + 5 = 13.75.
    assert float(t.height_at(2.5, 5.0)) == pytest.approx(13.75)
    # Along the bottom edge, linear: (7, 0) -> 7.
    assert float(t.height_at(7.0, 0.0)) == pytest.approx(7.0)


def test_height_at_last_row_and_column_of_a_larger_grid():
    grid = np.arange(12, dtype=float).reshape(3, 4)  # h = 4 j + i
    t = Terrain(5.0, grid)
    # A plane is reproduced exactly by bilinear interpolation, including the far corner.
    xs = np.array([0.0, 15.0, 15.0, 7.5, 12.5])
    ys = np.array([0.0, 10.0, 0.0, 2.5, 9.0])
    np.testing.assert_allclose(t.height_at(xs, ys), xs / 5 + 4 * ys / 5, atol=1e-12)
    assert t.extent_m == (15.0, 10.0)


def test_height_outside_is_clamped_to_the_edge():
    t = Terrain(10.0, GRID)
    assert float(t.height_at(-5.0, -5.0)) == 0.0
    # x clamped to 10: 0.5 * 10 + 0.5 * 40 = 25.
    assert float(t.height_at(100.0, 5.0)) == pytest.approx(25.0)
    # y clamped to 10: 0.5 * 20 + 0.5 * 40 = 30.
    assert float(t.height_at(5.0, 1000.0)) == pytest.approx(30.0)
    assert float(t.height_at(1e9, 1e9)) == 40.0


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-50, 200), min_size=2, max_size=2))
def test_height_never_exceeds_the_samples(xy):
    t = Terrain(10.0, GRID)
    h = float(t.height_at(xy[0], xy[1]))
    assert GRID.min() - 1e-9 <= h <= t.max_height_m + 1e-9


def test_flat_terrain_spans_the_extent():
    t = Terrain.flat(95.0, 40.0, 10.0)
    assert t.elevation_m.shape == (5, 11)  # ceil(40/10)+1, ceil(95/10)+1
    assert t.extent_m[0] >= 95.0 and t.extent_m[1] >= 40.0
    assert t.max_height_m == 0.0


def test_elevation_grid_is_read_only():
    t = Terrain(10.0, [[0.0, 1.0], [2.0, 3.0]])
    with pytest.raises(ValueError):
        t.elevation_m[0, 0] = 5.0


@pytest.mark.parametrize("grid", [
    [[0.0, float("nan")], [0.0, 0.0]],
    [[0.0, float("inf")], [0.0, 0.0]],
])
def test_non_finite_grid_is_rejected(grid):
    with pytest.raises(ValueError, match="NaN or infinite"):
        Terrain(10.0, np.array(grid))


@pytest.mark.parametrize("grid", [np.zeros(4), np.zeros((1, 5)), np.zeros((5, 1)),
                                  np.zeros((2, 2, 2))])
def test_grid_shape_is_checked(grid):
    with pytest.raises(ValueError, match="2-D grid"):
        Terrain(10.0, grid)


@pytest.mark.parametrize("resolution", [0.0, -10.0, float("nan"), float("inf")])
def test_bad_resolution_is_rejected(resolution):
    with pytest.raises(ValueError, match="resolution_m"):
        Terrain(resolution, np.zeros((2, 2)))
