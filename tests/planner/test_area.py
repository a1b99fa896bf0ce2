"""Tests for planner.area: SAI rings, cell values, risk, zone cells and every refusal."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.area import (
    MAX_CELLS,
    Area,
    AreaError,
    Constraints,
    Zone,
    environmental_risk,
    initial_cell_values,
    sai_levels,
    validate_area,
)
from planner.terrain import Terrain


def _area(rows: int = 4, cols: int = 4, cell: float = 10.0, zones: tuple[Zone, ...] = (),
          base: tuple[float, float] = (40.0, 40.0), terrain: Terrain | None = None,
          constraints: Constraints | None = None) -> Area:
    if terrain is None:
        terrain = Terrain.flat(max(cols * cell, 1.0), max(rows * cell, 1.0), 10.0)
    return Area(rows, cols, cell, terrain, zones, base, constraints=constraints or Constraints())


# --- SAI levels ------------------------------------------------------------------------------

def test_sai_levels_20x20_ring_counts():
    levels = sai_levels(20, 20)
    # half = 10, ring = ceil(10 / 3) = 4: depth 0-3 -> 3, 4-7 -> 2, 8-9 -> 1.
    # Level 1: the central 4 x 4 = 16; level 2: 12 x 12 - 16 = 128; level 3: 400 - 144 = 256.
    assert levels.dtype == np.int8
    assert int(np.sum(levels == 1)) == 16
    assert int(np.sum(levels == 2)) == 128
    assert int(np.sum(levels == 3)) == 256
    assert np.all(levels[8:12, 8:12] == 1)
    assert np.all(levels[0, :] == 3) and np.all(levels[:, -1] == 3)
    assert levels[4, 10] == 2 and levels[3, 10] == 3 and levels[7, 10] == 2 and levels[8, 10] == 1


def test_sai_levels_9x9_odd_grid():
    levels = sai_levels(9, 9)
    # half = (9 + 1) // 2 = 5, ring = ceil(5 / 3) = 2: depth 0-1 -> 3, 2-3 -> 2, 4 -> 1.
    # Level 1: the centre cell; level 2: 5 x 5 - 1 = 24; level 3: 81 - 25 = 56.
    assert int(np.sum(levels == 1)) == 1 and levels[4, 4] == 1
    assert int(np.sum(levels == 2)) == 24
    assert int(np.sum(levels == 3)) == 56


def test_sai_levels_7x7_has_no_centre_level():
    levels = sai_levels(7, 7)
    # half = 4, ring = ceil(4 / 3) = 2: depth 0-1 -> 3, 2-3 -> 2; no cell is deep enough for 1.
    assert int(np.sum(levels == 3)) == 40  # 49 - 3 x 3
    assert int(np.sum(levels == 2)) == 9
    assert int(np.sum(levels == 1)) == 0


def test_sai_levels_rectangular_and_tiny():
    levels = sai_levels(3, 5)
    # half = (3 + 1) // 2 = 2, ring = 1: border (depth 0) -> 3, depth 1 -> 2.
    assert levels.shape == (3, 5)
    assert levels[1, 1:4].tolist() == [2, 2, 2]
    assert int(np.sum(levels == 3)) == 12
    assert sai_levels(1, 1).tolist() == [[3]]


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40))
def test_sai_levels_are_symmetric_and_fall_inwards(rows, cols):
    levels = sai_levels(rows, cols)
    assert set(np.unique(levels)) <= {1, 2, 3}
    assert np.array_equal(levels, levels[::-1, :]) and np.array_equal(levels, levels[:, ::-1])
    assert np.all(levels[0, :] == 3) and np.all(levels[:, 0] == 3)
    # Moving one step towards the centre never raises the level.
    mid = rows // 2
    assert np.all(np.diff(levels[: mid + 1, cols // 2]) <= 0)


# --- cell values and environmental risk ------------------------------------------------------

def test_initial_cell_values_follow_table_2_ranges():
    levels = sai_levels(20, 20)
    values = initial_cell_values(levels, np.random.default_rng(0))
    assert values.shape == (20, 20)
    for level, allowed in ((1, {4, 5, 6}), (2, {6, 7, 8}), (3, {8, 9, 10})):
        got = set(values[levels == level].tolist())
        assert got == allowed, (level, got)


def test_initial_cell_values_are_deterministic_by_seed():
    levels = sai_levels(20, 20)
    a = initial_cell_values(levels, np.random.default_rng(42))
    b = initial_cell_values(levels, np.random.default_rng(42))
    c = initial_cell_values(levels, np.random.default_rng(43))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_environmental_risk_is_whole_1_to_5():
    risk = environmental_risk(20, 20, np.random.default_rng(3))
    assert risk.shape == (20, 20)
    assert set(np.unique(risk).tolist()) == {1.0, 2.0, 3.0, 4.0, 5.0}
    assert np.array_equal(risk, environmental_risk(20, 20, np.random.default_rng(3)))


# --- zones and cells -------------------------------------------------------------------------

def test_restricted_and_required_cells_for_a_zone():
    # 4 x 4 cells of 10 m; centres at 5, 15, 25, 35. The zone x 10..30, y 10..20 holds the
    # centres (15, 15) and (25, 15): cells (row 1, col 1) and (row 1, col 2).
    area = _area(zones=(Zone.rectangle("z", 10, 10, 30, 20),))
    restricted = area.restricted_cells()
    expected = np.zeros((4, 4), dtype=bool)
    expected[1, 1:3] = True
    assert np.array_equal(restricted, expected)
    assert np.array_equal(area.required_cells(), ~expected)


def test_cell_centre_on_a_zone_edge_is_restricted():
    # The zone's right edge x = 25 passes through centres (25, 15): on the edge counts.
    area = _area(zones=(Zone.rectangle("z", 10, 10, 25, 20),))
    assert np.argwhere(area.restricted_cells()).tolist() == [[1, 1], [1, 2]]


def test_no_zones_means_every_cell_is_required():
    area = _area()
    assert area.required_cells().all()
    assert area.zone_union() is None
    assert area.width_m == 40.0 and area.height_m == 40.0
    np.testing.assert_array_equal(area.cell_centres_m()[2, 3], [35.0, 25.0])


def test_triangle_zone_cells():
    # Triangle (0,0)-(40,0)-(0,40) minus nothing: centres with x + y <= 40 are inside.
    # Base at (40, 40) is sqrt(2) * 20 = 28 m from the hypotenuse, clear of 10 m.
    area = _area(zones=(Zone("tri", ((0, 0), (40, 0), (0, 40))),))
    centres = area.cell_centres_m()
    expected = centres[..., 0] + centres[..., 1] <= 40.0
    assert np.array_equal(area.restricted_cells(), expected)
    assert int(expected.sum()) == 10  # 4 + 3 + 2 + 1


# --- refusals --------------------------------------------------------------------------------

def test_area_error_is_a_value_error():
    assert issubclass(AreaError, ValueError)


@pytest.mark.parametrize("cell", [-10.0, 0.0, float("nan"), float("inf")])
def test_bad_cell_size_is_refused(cell):
    with pytest.raises(AreaError, match=r"area\.cell_size_m"):
        Area(4, 4, cell, Terrain.flat(40, 40), base_station_m=(0.0, 0.0))


@pytest.mark.parametrize("rows, cols, field", [(0, 4, "rows"), (4, 0, "cols"), (-1, 4, "rows"),
                                               (2.5, 4, "rows"), (4, 3.0, "cols")])
def test_bad_row_or_column_count_is_refused(rows, cols, field):
    with pytest.raises(AreaError, match=rf"area\.{field}"):
        Area(rows, cols, 10.0, Terrain.flat(40, 40), base_station_m=(0.0, 0.0))


def test_too_many_cells_is_refused():
    # 501 x 500 = 250,500 > 250,000; refused before the (too small) terrain is looked at.
    assert MAX_CELLS == 250_000
    with pytest.raises(AreaError, match=r"area\.rows x area\.cols = 250500"):
        Area(501, 500, 1.0, Terrain.flat(10, 10), base_station_m=(0.0, 0.0))


def test_zone_over_the_base_station_is_refused():
    with pytest.raises(AreaError, match=r"zones\[0\] \('hq'\).*base station"):
        _area(zones=(Zone.rectangle("hq", 30, 30, 40, 40),))


def test_zone_crowding_the_base_station_is_refused():
    # 5 m from the base station, closer than min_separation 10 m.
    with pytest.raises(AreaError, match=r"zones\[1\] \('near'\)"):
        _area(zones=(Zone.rectangle("far", 0, 0, 10, 10), Zone.rectangle("near", 20, 20, 35, 35)))


def test_bow_tie_zone_is_refused():
    bow = Zone("bow", ((10, 10), (30, 30), (30, 10), (10, 30)))
    with pytest.raises(AreaError, match=r"zones\[0\] \('bow'\)\.polygon_m is self-intersecting"):
        _area(zones=(bow,))


@pytest.mark.parametrize("points, message", [
    (((0, 0), (10, 0)), "at least three"),
    (((0, 0), (10, 0), (float("nan"), 5)), "NaN or infinite"),
    (((0, 0), (10, 0), (20, 0)), "self-intersecting or degenerate|encloses no area"),
])
def test_degenerate_zone_is_refused(points, message):
    with pytest.raises(AreaError, match=message):
        _area(zones=(Zone("bad", points),))


def test_zone_outside_the_area_is_refused():
    with pytest.raises(AreaError, match=r"zones\[0\] \('out'\) extends outside"):
        _area(zones=(Zone.rectangle("out", 10, 10, 45, 20),))


def test_zone_on_the_area_edge_is_accepted():
    area = _area(zones=(Zone.rectangle("edge", 0, 0, 10, 40),))
    assert area.restricted_cells()[:, 0].all()


def test_zones_leaving_no_free_cell_are_refused():
    # 2 x 2 cells of 50 m, centres at 25 and 75; the zone 20..80 holds all four.
    # The base at (0, 0) is sqrt(20^2 + 20^2) = 28 m from the zone: clear.
    with pytest.raises(AreaError, match="no free cell"):
        Area(2, 2, 50.0, Terrain.flat(100, 100), (Zone.rectangle("all", 20, 20, 80, 80),),
             (0.0, 0.0))


@pytest.mark.parametrize("alt_min, alt_max", [(50.0, 50.0), (60.0, 40.0)])
def test_alt_max_not_above_alt_min_is_refused(alt_min, alt_max):
    with pytest.raises(AreaError, match=r"constraints\.alt_max_m"):
        _area(constraints=Constraints(alt_min_m=alt_min, alt_max_m=alt_max))


def test_terrain_peak_plus_clearance_above_alt_max_is_refused():
    high = Terrain.shekel(40.0, 40.0, peak_m=70.1)
    with pytest.raises(AreaError, match=r"terrain peak 70\.1 m.*constraints\.alt_max_m"):
        _area(terrain=high)
    # 70 + 5 = 75 is exactly alt_max: accepted.
    assert _area(terrain=Terrain.shekel(40.0, 40.0, peak_m=70.0)).terrain.max_height_m == 70.0


def test_terrain_smaller_than_the_area_is_refused():
    with pytest.raises(AreaError, match="terrain spans 30 x 40 m"):
        _area(terrain=Terrain.flat(30.0, 40.0))


@pytest.mark.parametrize("base", [(-1.0, 0.0), (0.0, 40.1), (41.0, 20.0),
                                  (float("nan"), 0.0), (0.0, float("inf"))])
def test_base_station_outside_is_refused(base):
    with pytest.raises(AreaError, match="base_station_m"):
        _area(base=base)


def test_base_station_on_the_corner_is_accepted():
    assert _area(base=(0.0, 0.0)).base_station_m == (0.0, 0.0)


@pytest.mark.parametrize("field, value", [
    ("speed_mps", 0.0), ("speed_mps", -1.0), ("sensor_radius_m", 0.0), ("max_turn_deg", 0.0),
    ("speed_mps", float("nan")), ("alt_max_m", float("inf")),
])
def test_bad_constraint_values_are_refused(field, value):
    with pytest.raises(AreaError, match=rf"constraints\.{field}"):
        _area(constraints=dataclasses.replace(Constraints(), **{field: value}))


@pytest.mark.parametrize("field", ["min_separation_m", "terrain_clearance_m"])
def test_negative_distances_are_refused(field):
    with pytest.raises(AreaError, match=field):
        _area(constraints=dataclasses.replace(Constraints(), **{field: -1.0}))


def test_validate_area_passes_a_good_area():
    area = _area(zones=(Zone.rectangle("z", 10, 10, 30, 20),))
    validate_area(area)  # no exception


def test_bool_column_count_is_refused_by_name():
    # True is an int subclass, so validate_area's type check lets it through and
    # restricted_cells() then fails inside np.zeros with a TypeError.
    with pytest.raises(AreaError, match=r"area\.cols"):
        Area(4, True, 10.0, Terrain.flat(40, 40), base_station_m=(0.0, 0.0))
