"""Tests for planner.bresenham: the paper's line algorithm and the coverage marking on it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.bresenham import (
    _raster_lines,
    bresenham_cells,
    mark_surveyed,
    path_coverage,
    point_segment_distance_m,
    segment_coverage,
)

# (0, 0) -> (2, 5) worked by hand with p0 = 2*2 - 5 = -1:
# p=-1 -> (0,1), p=3 -> (1,2), p=-3 -> (1,3), p=1 -> (2,4), p=-5 -> (2,5).
# Each octant is that line mirrored and/or with its axes swapped, offset to start at (3, 4).
OCTANTS = [
    ((2, 5), [(0, 0), (0, 1), (1, 2), (1, 3), (2, 4), (2, 5)]),
    ((5, 2), [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2), (5, 2)]),
    ((5, -2), [(0, 0), (1, 0), (2, -1), (3, -1), (4, -2), (5, -2)]),
    ((2, -5), [(0, 0), (0, -1), (1, -2), (1, -3), (2, -4), (2, -5)]),
    ((-2, -5), [(0, 0), (0, -1), (-1, -2), (-1, -3), (-2, -4), (-2, -5)]),
    ((-5, -2), [(0, 0), (-1, 0), (-2, -1), (-3, -1), (-4, -2), (-5, -2)]),
    ((-5, 2), [(0, 0), (-1, 0), (-2, 1), (-3, 1), (-4, 2), (-5, 2)]),
    ((-2, 5), [(0, 0), (0, 1), (-1, 2), (-1, 3), (-2, 4), (-2, 5)]),
]


@pytest.mark.parametrize(("delta", "offsets"), OCTANTS)
def test_each_octant_matches_the_hand_worked_line(delta: tuple[int, int],
                                                  offsets: list[tuple[int, int]]) -> None:
    r0, c0 = 3, 4
    got = bresenham_cells(r0, c0, r0 + delta[0], c0 + delta[1])
    assert got.tolist() == [[r0 + dr, c0 + dc] for dr, dc in offsets]


def test_decision_parameter_trace_of_a_longer_line() -> None:
    # dx = 7, dy = 3, p0 = -1; p: -1, 5, -3, 3, -5, 1, -7.
    assert bresenham_cells(1, 1, 4, 8).tolist() == [
        [1, 1], [1, 2], [2, 3], [2, 4], [3, 5], [3, 6], [4, 7], [4, 8]]


def test_tie_steps_the_minor_axis_as_p_equal_zero_does() -> None:
    # p0 = 2*1 - 2 = 0 >= 0, so the first step already moves the row.
    assert bresenham_cells(0, 0, 1, 2).tolist() == [[0, 0], [1, 1], [1, 2]]


def test_straight_diagonal_and_point_lines() -> None:
    assert bresenham_cells(2, 5, 2, 1).tolist() == [[2, 5], [2, 4], [2, 3], [2, 2], [2, 1]]
    assert bresenham_cells(0, 3, 3, 3).tolist() == [[0, 3], [1, 3], [2, 3], [3, 3]]
    assert bresenham_cells(0, 0, -3, 3).tolist() == [[0, 0], [-1, 1], [-2, 2], [-3, 3]]
    assert bresenham_cells(7, 7, 7, 7).tolist() == [[7, 7]]


coord = st.integers(min_value=-40, max_value=40)


@settings(max_examples=300, deadline=None)
@given(coord, coord, coord, coord)
def test_line_properties(r0: int, c0: int, r1: int, c1: int) -> None:
    cells = bresenham_cells(r0, c0, r1, c1)
    assert len(cells) == max(abs(r1 - r0), abs(c1 - c0)) + 1
    assert cells[0].tolist() == [r0, c0]
    assert cells[-1].tolist() == [r1, c1]
    steps = np.abs(np.diff(cells, axis=0))
    assert (steps <= 1).all()
    # Along the major axis every step moves exactly one cell.
    major = 1 if abs(c1 - c0) >= abs(r1 - r0) else 0
    assert (steps[:, major] == 1).all()
    # Within half a cell of the true line, measured along the minor axis.
    if major == 1 and c1 != c0:
        true_r = r0 + (r1 - r0) * (cells[:, 1] - c0) / (c1 - c0)
        assert np.abs(cells[:, 0] - true_r).max() <= 0.5 + 1e-12
    elif major == 0:
        true_c = c0 + (c1 - c0) * (cells[:, 0] - r0) / (r1 - r0)
        assert np.abs(cells[:, 1] - true_c).max() <= 0.5 + 1e-12


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=6))
def test_vectorised_lines_equal_the_decision_parameter_loop(
        lines: list[tuple[int, int, int, int]]) -> None:
    arr = np.array(lines, dtype=np.int64)
    seg, _, rows, cols = _raster_lines(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])
    for k, (r0, c0, r1, c1) in enumerate(lines):
        got = np.stack([rows[seg == k], cols[seg == k]], axis=1)
        assert got.tolist() == bresenham_cells(r0, c0, r1, c1).tolist()


def test_point_segment_distance_hand_values() -> None:
    pts = np.array([[0.0, 0.0], [5.0, 5.0], [12.0, 0.0], [-3.0, 4.0], [10.0, -2.0]])
    got = point_segment_distance_m(pts, np.array([0.0, 0.0]), np.array([10.0, 0.0]))
    np.testing.assert_allclose(got, [0.0, 5.0, 2.0, 5.0, 2.0])
    # A degenerate segment is its point.
    got = point_segment_distance_m(np.array([[4.0, 5.0]]), np.array([1.0, 1.0]),
                                   np.array([1.0, 1.0]))
    np.testing.assert_allclose(got, [5.0])


def test_segment_coverage_band_includes_centres_exactly_at_the_radius() -> None:
    # 5 x 5 cells of 10 m; the segment runs along row 2's centre line, rows 1 and 3 are
    # exactly 10 m away (covered with the slack), rows 0 and 4 are 20 m away.
    got = segment_coverage(np.array([5.0, 25.0]), np.array([45.0, 25.0]), 5, 5, 10.0, 10.0)
    assert got.tolist() == list(range(5, 20))


def test_point_covers_its_disc_not_the_stencil_square() -> None:
    # The stencil is 5 x 5 here (ceil(10/10) + 1 = 2 cells each side), the footprint only the
    # centre cell and its four neighbours at 10 m; the diagonal ones at 14.1 m must be dropped.
    got = segment_coverage(np.array([25.0, 25.0]), np.array([25.0, 25.0]), 5, 5, 10.0, 10.0)
    assert got.tolist() == [7, 11, 12, 13, 17]


def test_segment_coverage_clips_to_the_grid() -> None:
    # A segment mostly outside the grid only reports cells that exist.
    got = segment_coverage(np.array([-100.0, 5.0]), np.array([5.0, 5.0]), 3, 3, 10.0, 6.0)
    assert got.tolist() == [0]


def test_path_coverage_small_grid_by_hand() -> None:
    # An L path on 4 x 4 cells of 10 m with radius 4: only the cells whose centre it passes.
    path = np.array([[5.0, 5.0, 30.0], [35.0, 5.0, 30.0], [35.0, 35.0, 30.0]])
    got = path_coverage(path, 4, 4, 10.0, 4.0)
    expect = np.zeros((4, 4), dtype=bool)
    expect[0, :] = True
    expect[:, 3] = True
    assert (got == expect).all()
    assert not path_coverage(np.zeros((0, 3)), 4, 4, 10.0, 4.0).any()


def _brute_force(path: np.ndarray, rows: int, cols: int, cell: float, radius: float) -> np.ndarray:
    xs = (np.arange(cols) + 0.5) * cell
    ys = (np.arange(rows) + 0.5) * cell
    xx, yy = np.meshgrid(xs, ys)
    centres = np.stack([xx.ravel(), yy.ravel()], axis=1)
    best = np.full(len(centres), np.inf)
    segs = [(path[0], path[0])] if len(path) == 1 else list(zip(path[:-1], path[1:],
                                                                strict=True))
    for a, b in segs:
        ab = b - a
        t = np.clip(((centres - a) @ ab) / ab.dot(ab), 0, 1) if ab.dot(ab) > 0 else 0.0
        proj = a + np.multiply.outer(t, ab) if np.ndim(t) else a
        best = np.minimum(best, np.linalg.norm(centres - proj, axis=1))
    return (best <= radius + 1e-9).reshape(rows, cols)


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 25), st.integers(1, 25), st.floats(5.0, 60.0), st.floats(1.0, 150.0),
       st.integers(1, 8), st.integers(0, 2**32 - 1))
def test_path_coverage_equals_brute_force(rows: int, cols: int, cell: float, radius: float,
                                          points: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    span = max(rows, cols) * cell
    path = rng.uniform(-0.2 * span, 1.2 * span, size=(points, 2))
    got = path_coverage(path, rows, cols, cell, radius)
    assert (got == _brute_force(path, rows, cols, cell, radius)).all()


def test_mark_surveyed_zeroes_covered_cells_only_and_copies() -> None:
    values = np.arange(16, dtype=float).reshape(4, 4) + 4
    path = np.array([[5.0, 5.0], [35.0, 5.0]])
    out = mark_surveyed(values, path, 10.0, 4.0)
    assert out[0].tolist() == [0.0, 0.0, 0.0, 0.0]
    assert (out[1:] == values[1:]).all()
    assert values[0, 0] == 4.0  # the input is untouched
