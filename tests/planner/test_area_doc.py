"""Tests for planner.area_doc: a full document round trip and every refusal naming its field."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from planner.area import AreaError, Constraints
from planner.area_doc import area_from_doc

FULL = {
    "rows": 6,
    "cols": 8,
    "cell_size_m": 50.0,
    "origin": {"lat": 47.397742, "lon": 8.545594, "alt_amsl_m": 488.0},
    "constraints": {"alt_min_m": 10.0, "alt_max_m": 90.0, "terrain_clearance_m": 6.0,
                    "sensor_radius_m": 40.0, "min_separation_m": 12.0, "max_turn_deg": 100.0,
                    "speed_mps": 8.0},
    "terrain": {"shekel": {"peak_m": 20.0, "resolution_m": 25.0}},
    "zones": [{"name": "school", "polygon_m": [[100, 100], [200, 100], [200, 200], [100, 200]]},
              {"polygon_m": [[250, 150], [350, 150], [300, 250]]}],
    "base_station_m": [200, 0],
    "vehicles": 3,
}


def _doc(**changes):
    doc = copy.deepcopy(FULL)
    for key, value in changes.items():
        if value is _DROP:
            doc.pop(key)
        else:
            doc[key] = value
    return doc


_DROP = object()


def test_full_document_round_trips():
    area, vehicles = area_from_doc(json.loads(json.dumps(FULL)))
    assert vehicles == 3
    assert (area.rows, area.cols, area.cell_size_m) == (6, 8, 50.0)
    assert (area.origin.lat_deg, area.origin.lon_deg, area.origin.alt_amsl_m) == (
        47.397742, 8.545594, 488.0)
    assert area.constraints == Constraints(10.0, 90.0, 6.0, 40.0, 12.0, 100.0, 8.0)
    assert area.base_station_m == (200.0, 0.0)
    assert [z.name for z in area.zones] == ["school", "zone-2"]
    assert area.zones[0].polygon_m == ((100.0, 100.0), (200.0, 100.0), (200.0, 200.0),
                                       (100.0, 200.0))
    assert area.zones[1].polygon_m == ((250.0, 150.0), (350.0, 150.0), (300.0, 250.0))
    # Shekel terrain over 400 x 300 m at 25 m: 17 x 13 samples, scaled to the peak.
    assert area.terrain.resolution_m == 25.0
    assert area.terrain.elevation_m.shape == (13, 17)
    assert area.terrain.max_height_m == pytest.approx(20.0)


def test_minimal_document_takes_the_defaults():
    area, vehicles = area_from_doc({"rows": 4, "cols": 6, "cell_size_m": 25})
    assert vehicles is None
    assert area.constraints == Constraints()
    assert area.zones == ()
    # Base station defaults to the middle of the south edge: (6 * 25 / 2, 0).
    assert area.base_station_m == (75.0, 0.0)
    assert area.origin.lat_deg == 0.0
    # Flat ground, resolution min(25 / 5, 25) = 5 m.
    assert area.terrain.max_height_m == 0.0
    assert area.terrain.resolution_m == 5.0


def test_explicit_elevation_grid_is_used():
    grid = [[0.0, 1.0, 2.0], [3.0, 4.0, 5.0], [6.0, 7.0, 8.0]]
    area, _ = area_from_doc(_doc(rows=2, cols=2, zones=[], base_station_m=[0, 0],
                                 terrain={"resolution_m": 50.0, "elevation_m": grid}))
    np.testing.assert_array_equal(area.terrain.elevation_m, grid)
    assert area.terrain.resolution_m == 50.0


@pytest.mark.parametrize("doc, field", [
    ([], "JSON object"),
    (_doc(rows=_DROP), r"area\.rows"),
    (_doc(cols=0), r"area\.cols"),
    (_doc(rows=2.0), r"area\.rows"),
    (_doc(rows=True), r"area\.rows"),
    (_doc(rows=600, cols=600), r"area\.rows x area\.cols"),
    (_doc(cell_size_m=_DROP), r"area\.cell_size_m is missing"),
    (_doc(cell_size_m="50"), r"area\.cell_size_m must be a number"),
    (_doc(cell_size_m=float("nan")), r"area\.cell_size_m must be finite"),
    (_doc(cell_size_m=float("inf")), r"area\.cell_size_m must be finite"),
    (_doc(cell_size_m=True), r"area\.cell_size_m must be a number"),
    (_doc(cell_size_m=-5), r"area\.cell_size_m must be positive"),
    (_doc(origin=[1, 2]), r"area\.origin"),
    (_doc(origin={"lat": "north"}), r"origin\.lat"),
    (_doc(origin={"lat": 91.0}), "origin lat/lon"),
    (_doc(origin={"lon": -180.5}), "origin lat/lon"),
    (_doc(constraints=[]), r"area\.constraints"),
    (_doc(constraints={"speed_mps": True}), r"constraints\.speed_mps must be a number"),
    (_doc(constraints={"speed_mps": float("nan")}), r"constraints\.speed_mps must be finite"),
    (_doc(constraints={"alt_max_m": "75"}), r"constraints\.alt_max_m"),
    (_doc(constraints={"speed": 10, "ceiling_m": 3}),
     "constraints has unknown fields: ceiling_m, speed"),
    (_doc(terrain="hilly"), r"area\.terrain"),
    (_doc(terrain={"shekel": 3}), r"terrain\.shekel must be an object"),
    (_doc(terrain={"shekel": {"peak_m": -1}}), r"terrain\.shekel\.peak_m"),
    (_doc(terrain={"shekel": {"resolution_m": 0}}), r"terrain\.shekel\.resolution_m"),
    (_doc(terrain={"elevation_m": [[0, 0], [0, 0]]}), r"terrain\.resolution_m is missing"),
    (_doc(terrain={"resolution_m": 10, "elevation_m": [[0, "a"], [0, 0]]}),
     r"terrain\.elevation_m must be a 2-D list"),
    (_doc(terrain={"resolution_m": 10, "elevation_m": [[0, 0], [0]]}),
     r"terrain\.elevation_m must be a 2-D list"),
    (_doc(terrain={"resolution_m": 10, "elevation_m": [0, 0, 0]}), r"terrain\.elevation_m"),
    (_doc(terrain={"resolution_m": 500, "elevation_m": [[0, float("nan")], [0, 0]]}),
     r"terrain\.elevation_m contains NaN"),
    (_doc(terrain={"resolution_m": -1, "elevation_m": [[0, 0], [0, 0]]}),
     r"terrain\.resolution_m"),
    (_doc(terrain={"resolution_m": 10, "elevation_m": [[0, 0], [0, 0]]}), "terrain spans"),
    (_doc(zones={"a": 1}), r"area\.zones must be a list"),
    (_doc(zones=[[[0, 0], [1, 0], [1, 1]]]), r"zones\[0\] must be an object"),
    (_doc(zones=[{"name": "x"}]), r"zones\[0\] must be an object with polygon_m"),
    (_doc(zones=[FULL["zones"][0], {"polygon_m": [[0, 0], [1], [1, 1]]}]),
     r"zones\[1\]\.polygon_m\[1\] must be \[x, y\]"),
    (_doc(zones=[{"polygon_m": [[0, 0], [1, "2"], [1, 1]]}]), r"zones\[0\]\.polygon_m\[1\]"),
    (_doc(zones=[{"polygon_m": [[0, 0], [1, 0], [True, 1]]}]), r"zones\[0\]\.polygon_m\[2\]"),
    (_doc(zones=[{"polygon_m": [[0, 0], [1, 0], [float("nan"), 1]]}]),
     r"zones\[0\] \('zone-1'\)\.polygon_m contains NaN"),
    (_doc(zones=[{"name": "big", "polygon_m": [[0, 0], [500, 0], [500, 100]]}]),
     r"zones\[0\] \('big'\) extends outside"),
    (_doc(base_station_m=[1]), r"area\.base_station_m"),
    (_doc(base_station_m=["a", 0]), r"area\.base_station_m"),
    (_doc(base_station_m=[True, 0]), r"area\.base_station_m"),
    (_doc(base_station_m={"x": 1, "y": 2}), r"area\.base_station_m"),
    (_doc(base_station_m=[-10, 0]), "base_station_m"),
    (_doc(vehicles=0), r"area\.vehicles"),
    (_doc(vehicles=65), r"area\.vehicles"),
    (_doc(vehicles=2.0), r"area\.vehicles"),
    (_doc(vehicles=True), r"area\.vehicles"),
    (_doc(vehicles="4"), r"area\.vehicles"),
], ids=lambda v: v if isinstance(v, str) else None)
def test_every_refusal_names_its_field(doc, field):
    with pytest.raises(AreaError, match=field):
        area_from_doc(doc)


@pytest.mark.parametrize("vehicles", [1, 64])
def test_vehicle_count_bounds_are_inclusive(vehicles):
    assert area_from_doc(_doc(vehicles=vehicles))[1] == vehicles


def test_document_is_not_modified():
    doc = _doc()
    before = copy.deepcopy(doc)
    area_from_doc(doc)
    assert doc == before
