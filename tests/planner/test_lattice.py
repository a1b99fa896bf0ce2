"""Tests for planner.lattice: lattice geometry, snapping, sharing cells, zone-free routes, turns."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.area import Area, Constraints, Zone
from planner.lattice import (
    limit_turns,
    partition_cells,
    route_m,
    segment_hits_zones,
    survey_lattice,
    turn_angles_deg,
)
from planner.terrain import Terrain


def _area(rows: int, cols: int, cell: float, radius: float, zones: tuple[Zone, ...] = (),
          base: tuple[float, float] | None = None) -> Area:
    width, height = cols * cell, rows * cell
    return Area(rows, cols, cell, Terrain.flat(width, height, max(cell, 10.0)), zones,
                base if base is not None else (width / 2.0, 0.0),
                constraints=Constraints(sensor_radius_m=radius))


def _heading(deg: float, length: float) -> np.ndarray:
    return length * np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])


# --- survey lattice --------------------------------------------------------------------------

def test_lattice_for_50_m_cells_and_40_m_radius():
    # A 2 x 2 block seen from its centre: corner cell centres are (25, 25) away,
    # hypot = 35.4 <= 40. A 3 x 3 block needs (50, 50): 70.7 > 40. So block 2.
    lat = survey_lattice(_area(20, 20, 50.0, 40.0))
    assert lat.block == 2
    assert lat.spacing_m == 100.0
    assert lat.offset_m == 50.0
    assert lat.shape == (10, 10)
    np.testing.assert_array_equal(lat.node_x_m, 50.0 + 100.0 * np.arange(10))
    np.testing.assert_array_equal(lat.node_y_m, 50.0 + 100.0 * np.arange(10))
    assert lat.node_xy_m().shape == (10, 10, 2)
    np.testing.assert_array_equal(lat.node_xy_m()[3, 7], [750.0, 350.0])


def test_lattice_for_100_m_cells_and_80_m_radius():
    # (50, 50): 70.7 <= 80 -> block 2; (100, 100): 141 > 80. Spacing 200, offset 100.
    lat = survey_lattice(_area(30, 30, 100.0, 80.0))
    assert (lat.block, lat.spacing_m, lat.offset_m) == (2, 200.0, 100.0)
    assert lat.shape == (15, 15)
    assert lat.node_x_m[-1] == 2900.0


def test_lattice_block_3_for_a_wide_sensor():
    # (50, 50) = 70.7 <= 75 -> 3; (75, 75) = 106 > 75. Spacing 150, offset 75.
    lat = survey_lattice(_area(9, 9, 50.0, 75.0))
    assert (lat.block, lat.spacing_m, lat.offset_m) == (3, 150.0, 75.0)
    np.testing.assert_array_equal(lat.node_x_m, [75.0, 225.0, 375.0])


def test_lattice_block_1_uses_cell_centres():
    # (25, 25) = 35.4 > 30: a single cell per node.
    lat = survey_lattice(_area(3, 4, 50.0, 30.0))
    assert (lat.block, lat.spacing_m, lat.offset_m) == (1, 50.0, 25.0)
    np.testing.assert_array_equal(lat.node_x_m, [25.0, 75.0, 125.0, 175.0])
    np.testing.assert_array_equal(lat.node_y_m, [25.0, 75.0, 125.0])


def test_odd_area_keeps_the_last_node_inside():
    # 5 columns of 50 m with block 2: nodes 50, 150, then 250 clamped to 250 - 25 = 225.
    lat = survey_lattice(_area(5, 5, 50.0, 40.0))
    np.testing.assert_array_equal(lat.node_x_m, [50.0, 150.0, 225.0])


@pytest.mark.parametrize("rows, cols, cell, radius", [(20, 20, 50.0, 40.0), (7, 9, 50.0, 40.0),
                                                      (30, 30, 100.0, 80.0), (6, 5, 50.0, 75.0),
                                                      (4, 3, 50.0, 30.0)])
def test_every_cell_centre_is_within_range_of_a_node(rows, cols, cell, radius):
    area = _area(rows, cols, cell, radius)
    lat = survey_lattice(area)
    nodes = lat.node_xy_m().reshape(-1, 2)
    centres = area.cell_centres_m().reshape(-1, 2)
    d = np.linalg.norm(centres[:, None, :] - nodes[None, :, :], axis=-1).min(axis=1)
    assert np.all(d <= radius + 1e-9)


def test_snap_to_the_nearest_node():
    lat = survey_lattice(_area(20, 20, 50.0, 40.0))
    pts = np.array([[0.0, 0.0], [120.0, 990.0], [1e6, -1e6], [99.0, 101.0]])
    # (0,0) -> (50,50); 120 -> rint(0.7) = 1 -> 150, 990 -> rint(9.4) = 9 -> 950;
    # far outside clamps to the corner nodes; 99 -> rint(0.49) = 0 -> 50, 101 -> 150.
    np.testing.assert_array_equal(lat.snap_m(pts),
                                  [[50.0, 50.0], [150.0, 950.0], [950.0, 50.0], [50.0, 150.0]])
    assert lat.snap_m(np.zeros((2, 3, 2))).shape == (2, 3, 2)


# --- partition -------------------------------------------------------------------------------

def _check_partition(owner: np.ndarray, required: np.ndarray, vehicles: int) -> None:
    assert owner.dtype == np.int32
    assert np.array_equal(owner >= 0, required)
    assert np.all(owner[~required] == -1)
    sizes = np.bincount(owner[owner >= 0], minlength=vehicles)
    assert len(sizes) == vehicles
    assert sizes.sum() == required.sum()
    if required.sum() >= vehicles:
        assert sizes.min() >= 1


def test_partition_of_the_paper_area_gives_far_slices_fewer_cells():
    zones = (Zone.rectangle("zone-1", 200.0, 600.0, 300.0, 800.0),
             Zone.rectangle("zone-2", 600.0, 200.0, 800.0, 300.0),
             Zone.rectangle("zone-3", 500.0, 400.0, 600.0, 600.0))
    area = _area(20, 20, 50.0, 40.0, zones, (500.0, 0.0))
    required = area.required_cells()
    # Zones hold 2x4 + 4x2 + 2x4 = 24 cells: 376 free.
    assert int(required.sum()) == 376
    owner = partition_cells(area, 4, required)
    _check_partition(owner, required, 4)
    sizes = np.bincount(owner[owner >= 0])
    centres = area.cell_centres_m()
    to_base = [np.hypot(*(centres[owner == k].mean(axis=0) - (500.0, 0.0))) for k in range(4)]
    # Balancing the flight (lanes + transit) gives the slice farthest from the base fewer
    # cells than the nearest one, and every slice a reasonable share.
    assert sizes[int(np.argmax(to_base))] < sizes[int(np.argmin(to_base))]
    assert sizes.min() >= 0.5 * 376 / 4


@settings(max_examples=40, deadline=None)
@given(rows=st.integers(1, 12), cols=st.integers(1, 12), vehicles=st.integers(1, 7),
       seed=st.integers(0, 1000))
def test_partition_shares_any_required_mask_exactly(rows, cols, vehicles, seed):
    area = _area(rows, cols, 50.0, 40.0)
    required = np.random.default_rng(seed).random((rows, cols)) < 0.7
    owner = partition_cells(area, vehicles, required)
    _check_partition(owner, required, vehicles)


# --- zones on segments -----------------------------------------------------------------------

ZONE = shapely.box(10.0, 10.0, 20.0, 20.0)


def test_segment_hits_zones_crossing_touching_far():
    a = np.array([[0.0, 15.0], [0.0, 10.0], [0.0, 0.0], [15.0, 0.0], [15.0, 15.0],
                  [0.0, 0.0], [15.0, 15.0], [10.0, 10.0], [12.0, 0.0]])
    b = np.array([[30.0, 15.0], [30.0, 10.0], [10.0, 10.0], [15.0, 10.0], [40.0, 40.0],
                  [5.0, 0.0], [15.0, 15.0], [10.0, 10.0], [18.0, 30.0]])
    got = segment_hits_zones(a, b, ZONE)
    assert got.tolist() == [
        True,   # crosses the middle
        False,  # runs along the bottom edge
        False,  # ends on the corner
        False,  # ends on the bottom edge from outside
        True,   # starts inside
        False,  # far away
        True,   # a point inside
        False,  # a point on the corner
        True,   # crosses from bottom to top
    ]
    assert segment_hits_zones(a, b, None).tolist() == [False] * len(a)


def test_segment_hits_a_union_of_zones():
    zones = shapely.union_all([ZONE, shapely.box(40.0, 0.0, 50.0, 5.0)])
    got = segment_hits_zones(np.array([[30.0, 2.0], [30.0, 30.0]]),
                             np.array([[60.0, 2.0], [60.0, 30.0]]), zones)
    assert got.tolist() == [True, False]


# --- routes around zones ---------------------------------------------------------------------

def _enters(zone: shapely.Geometry, a: np.ndarray, route: np.ndarray) -> bool:
    line = shapely.LineString(np.vstack([a, route]))
    return bool(zone.buffer(-1e-6).intersects(line))


def test_route_is_straight_when_clear():
    a, b = np.array([10.0, 90.0]), np.array([90.0, 95.0])
    got = route_m(a, b, shapely.box(40.0, 20.0, 60.0, 80.0), 100.0, 100.0, 10.0)
    np.testing.assert_array_equal(got, [[90.0, 95.0]])
    np.testing.assert_array_equal(route_m(a, b, None, 100.0, 100.0, 10.0), [[90.0, 95.0]])


@pytest.mark.parametrize("a, b, zone", [
    ((10.0, 50.0), (90.0, 50.0), shapely.box(40.0, 20.0, 60.0, 80.0)),
    ((50.0, 5.0), (50.0, 95.0), shapely.box(10.0, 40.0, 90.0, 60.0)),
    ((5.0, 5.0), (95.0, 95.0), shapely.Polygon([(30, 20), (80, 40), (60, 80), (20, 60)])),
    ((10.0, 50.0), (90.0, 50.0), shapely.union_all([shapely.box(30.0, 0.0, 40.0, 70.0),
                                                    shapely.box(60.0, 30.0, 70.0, 100.0)])),
])
def test_route_avoids_a_zone_on_the_straight_line(a, b, zone):
    a, b = np.array(a), np.array(b)
    assert segment_hits_zones(a, b, zone)[0]
    route = route_m(a, b, zone, 100.0, 100.0, 10.0)
    assert route.ndim == 2 and route.shape[1] == 2
    np.testing.assert_array_equal(route[-1], b)
    assert not np.array_equal(route[0], a)
    assert not _enters(zone, a, route)
    assert np.all((route >= 0.0) & (route <= 100.0))
    # No longer than going around the whole area's perimeter.
    legs = np.linalg.norm(np.diff(np.vstack([a, route]), axis=0), axis=1)
    assert legs.sum() < 400.0


# --- turns -----------------------------------------------------------------------------------

def test_turn_angles_by_hand():
    # East, north, a hover, west: 90, 90 (the hover is skipped).
    path = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [10, 10, 0], [0, 10, 0]], dtype=float)
    np.testing.assert_allclose(turn_angles_deg(path), [90.0, 90.0], atol=1e-9)
    np.testing.assert_allclose(turn_angles_deg([[0, 0, 0], [1, 0, 0], [2, 0, 0]]), [0.0],
                               atol=1e-6)
    np.testing.assert_allclose(turn_angles_deg([[0, 0, 0], [1, 0, 0], [0, 0, 0]]), [180.0])
    # A 3-D turn: east then up-and-east at 45 degrees.
    np.testing.assert_allclose(turn_angles_deg([[0, 0, 0], [1, 0, 0], [2, 0, 1]]), [45.0])
    assert turn_angles_deg([[0, 0, 0], [1, 0, 0]]).shape == (0,)
    assert turn_angles_deg([[0, 0, 0], [0, 0, 0], [0, 0, 0]]).shape == (0,)


def _turning_path(y0: float, length: float, turn_deg: float) -> np.ndarray:
    b = np.array([50.0, y0]) + _heading(turn_deg, length)
    return np.array([[0.0, y0, 10.0], [50.0, y0, 10.0], [b[0], b[1], 10.0]])


@pytest.mark.parametrize("y0, length, zone", [
    (50.0, 50.0, None),                          # room on both sides
    (90.0, 20.0, None),                          # the turning side leaves the area
    (95.0, 50.0, None),
    (50.0, 50.0, shapely.box(45.0, 60.0, 70.0, 90.0)),  # the turning side is blocked
])
def test_limit_turns_splits_a_150_degree_turn(y0, length, zone):
    path = _turning_path(y0, length, 150.0)
    assert turn_angles_deg(path)[0] == pytest.approx(150.0)
    out = limit_turns(path, 90.0, zone, 100.0, 100.0, 20.0)
    assert np.all(turn_angles_deg(out) <= 90.0 + 1e-6)
    # Original points kept, in order, with the ends unchanged.
    np.testing.assert_array_equal(out[0], path[0])
    np.testing.assert_array_equal(out[-1], path[-1])
    assert any(np.array_equal(p, path[1]) for p in out)
    inserted = out[1:-1]
    assert len(out) > len(path)
    assert np.all((inserted[:, 0] >= 0) & (inserted[:, 0] <= 100)
                  & (inserted[:, 1] >= 0) & (inserted[:, 1] <= 100))
    assert np.all(inserted[:, 2] == 10.0)
    if zone is not None:
        line = shapely.LineString(out[1:, :2])
        assert not zone.buffer(-1e-6).intersects(line)


def test_limit_turns_leaves_legal_paths_alone():
    path = _turning_path(50.0, 40.0, 60.0)
    np.testing.assert_array_equal(limit_turns(path, 90.0, None, 100.0, 100.0, 20.0), path)


def test_snap_lands_on_a_clamped_last_node():
    # 5 x 5 cells of 50 m, block 2: node_x_m = [50, 150, 225] (250 clamped to 250 - 25).
    lat = survey_lattice(_area(5, 5, 50.0, 40.0))
    snapped = lat.snap_m(np.array([[240.0, 240.0], [230.0, 10.0]]))
    np.testing.assert_array_equal(snapped, [[225.0, 225.0], [225.0, 50.0]])
