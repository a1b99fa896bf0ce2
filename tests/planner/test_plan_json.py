"""Tests for planner.plan: the gcs.plan/1 document, its round trip and its refusals."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest

from planner.area import Area, Constraints, Origin, Zone
from planner.plan import SCHEMA, Plan, PlanFormatError, VehiclePlan
from planner.terrain import Terrain


def _plan(metrics: dict | None = None) -> Plan:
    area = Area(4, 6, 50.0, Terrain.shekel(300.0, 200.0, peak_m=12.345678, resolution_m=25.0),
                (Zone.rectangle("zone-1", 100.0, 50.0, 150.0, 150.0),
                 Zone("tri", ((200.0, 120.0), (260.0, 120.0), (230.0, 180.0)))),
                (150.0, 0.0), Origin(47.397742, 8.545594, 488.0),
                Constraints(alt_min_m=5.0, alt_max_m=80.0, terrain_clearance_m=4.0,
                            sensor_radius_m=40.0, min_separation_m=12.0, max_turn_deg=95.0,
                            speed_mps=8.0))
    rng = np.random.default_rng(0)
    a = np.column_stack([rng.uniform(0, 300, 7), rng.uniform(0, 200, 7), rng.uniform(20, 60, 7)])
    b = np.array([[150.0, 0.0, 30.0], [150.0, 200.0, 30.0], [0.0, 200.0, 30.0]])
    vehicles = [VehiclePlan("uav1", 0.0, a, (0, 3)), VehiclePlan("uav2", 12.5, b)]
    return Plan(area, vehicles, "pso", 7, metrics if metrics is not None else
                {"coverage": 0.975, "length_m": {"uav1": 10.0, "uav2": 550.0},
                 "makespan_s": 81.25})


def _round_trip(plan: Plan) -> Plan:
    return Plan.from_json(json.loads(json.dumps(plan.to_json())))


def test_document_has_the_schema_fields():
    doc = _plan().to_json()
    assert doc["schema"] == SCHEMA == "gcs.plan/1"
    for key in ("origin", "area", "constraints", "terrain", "restricted", "vehicles", "metrics"):
        assert key in doc
    assert doc["origin"] == {"lat": 47.397742, "lon": 8.545594, "alt_amsl_m": 488.0}
    assert doc["area"] == {"rows": 4, "cols": 6, "cell_size_m": 50.0}
    assert set(doc["constraints"]) == {"alt_min_m", "alt_max_m", "terrain_clearance_m",
                                       "sensor_radius_m", "min_separation_m", "max_turn_deg",
                                       "speed_mps"}
    assert doc["constraints"]["max_turn_deg"] == 95.0
    assert doc["restricted"][0] == {
        "name": "zone-1",
        "polygon_m": [[100.0, 50.0], [150.0, 50.0], [150.0, 150.0], [100.0, 150.0]]}
    v = doc["vehicles"][1]
    assert v["id"] == "uav2" and v["start_time_s"] == 12.5
    assert v["path_m"] == [[150.0, 0.0, 30.0], [150.0, 200.0, 30.0], [0.0, 200.0, 30.0]]
    # elevation_m[j][i] is the height at x = i * resolution, y = j * resolution.
    elev = doc["terrain"]["elevation_m"]
    assert len(elev) == 9 and len(elev[0]) == 13  # 200 / 25 + 1 rows, 300 / 25 + 1 columns
    assert doc["terrain"]["resolution_m"] == 25.0


def test_round_trip_through_json_text():
    plan = _plan()
    back = _round_trip(plan)
    a, b = plan.area, back.area
    assert (b.rows, b.cols, b.cell_size_m) == (a.rows, a.cols, a.cell_size_m)
    assert b.origin == a.origin
    assert b.constraints == a.constraints
    assert b.zones == a.zones
    assert b.base_station_m == a.base_station_m
    assert b.terrain.resolution_m == a.terrain.resolution_m
    np.testing.assert_allclose(b.terrain.elevation_m, a.terrain.elevation_m, atol=5e-4)
    assert [v.id for v in back.vehicles] == ["uav1", "uav2"]
    for v, w in zip(plan.vehicles, back.vehicles, strict=True):
        assert w.start_time_s == v.start_time_s
        assert w.sortie_starts == v.sortie_starts
        assert w.path_m.shape == v.path_m.shape
        np.testing.assert_allclose(w.path_m, v.path_m, atol=1e-3)
    assert back.planner == "pso" and back.seed == 7
    assert back.metrics == plan.metrics


def test_round_trip_is_stable_after_the_first_pass():
    once = _round_trip(_plan())
    twice = _round_trip(once)
    assert once.to_json() == twice.to_json()


def test_dumps_is_json_text_of_to_json():
    plan = _plan()
    assert json.loads(plan.dumps()) == json.loads(json.dumps(plan.to_json()))


def test_non_finite_metrics_serialise_as_null():
    plan = _plan({"coverage": float("nan"), "makespan_s": float("inf"),
                  "length_m": {"uav1": np.float64("nan"), "uav2": np.float32(2.5)},
                  "per_sortie": [1.0, -math.inf, np.int64(3)], "count": np.int64(4),
                  "note": "ok"})
    text = json.dumps(plan.to_json(), allow_nan=False)  # would raise on NaN or inf
    metrics = json.loads(text)["metrics"]
    assert metrics == {"coverage": None, "makespan_s": None,
                       "length_m": {"uav1": None, "uav2": 2.5},
                       "per_sortie": [1.0, None, 3], "count": 4, "note": "ok"}
    assert type(metrics["count"]) is int


def test_plan_lengths_times_and_makespan():
    plan = _plan()
    b = plan.vehicles[1]
    # (150,0) -> (150,200) -> (0,200): 200 + 150 = 350 m at 8 m/s = 43.75 s, from t = 12.5.
    assert b.length_m() == pytest.approx(350.0)
    assert b.length_2d_m() == pytest.approx(350.0)
    assert plan.flight_time_s(b) == pytest.approx(43.75)
    a = plan.vehicles[0]
    assert plan.makespan_s() == pytest.approx(max(56.25, a.length_m() / 8.0))
    assert a.length_2d_m() <= a.length_m()
    assert Plan(plan.area, [], "none").makespan_s() == 0.0


def _mutated(change) -> dict:
    doc = copy.deepcopy(_plan().to_json())
    change(doc)
    return doc


@pytest.mark.parametrize("doc", [
    None,
    [],
    _mutated(lambda d: d.pop("schema")),
    _mutated(lambda d: d.__setitem__("schema", "gcs.plan/2")),
])
def test_wrong_schema_is_refused(doc):
    with pytest.raises(PlanFormatError, match="schema must be 'gcs.plan/1'"):
        Plan.from_json(doc)


@pytest.mark.parametrize("change", [
    lambda d: d.pop("origin"),
    lambda d: d["origin"].pop("lat"),
    lambda d: d.pop("area"),
    lambda d: d["area"].pop("cell_size_m"),
    lambda d: d.pop("terrain"),
    lambda d: d["terrain"].pop("elevation_m"),
    lambda d: d.pop("constraints"),
    lambda d: d.pop("vehicles"),
    lambda d: d.__setitem__("vehicles", 5),
    lambda d: d["vehicles"][0].pop("path_m"),
    lambda d: d["vehicles"][0].pop("id"),
    lambda d: d["restricted"][0].pop("polygon_m"),
    lambda d: d["restricted"][0].__setitem__("polygon_m", [[1.0], [2.0], [3.0]]),
    lambda d: d.__setitem__("origin", None),
], ids=["no-origin", "no-lat", "no-area", "no-cell", "no-terrain", "no-elevation",
        "no-constraints", "no-vehicles", "vehicles-int", "no-path", "no-id", "no-polygon",
        "short-points", "origin-null"])
def test_missing_or_mistyped_fields_raise_plan_format_error(change):
    with pytest.raises(PlanFormatError, match="missing or mistypes"):
        Plan.from_json(_mutated(change))


@pytest.mark.parametrize("path", [[], [[0.0, 0.0]], [1.0, 2.0, 3.0], [[[0.0, 0.0, 0.0]]]])
def test_bad_path_shape_names_the_vehicle(path):
    doc = _mutated(lambda d: d["vehicles"][1].__setitem__("path_m", path))
    message = r"vehicles\[1\]\.path_m must be a list of \[x, y, z\]"
    with pytest.raises(PlanFormatError, match=message):
        Plan.from_json(doc)


def test_unknown_constraint_fields_are_ignored_and_missing_ones_default():
    doc = _mutated(lambda d: d["constraints"].update({"wind_mps": 3.0}))
    doc["constraints"].pop("speed_mps")
    plan = Plan.from_json(doc)
    assert plan.constraints.speed_mps == Constraints().speed_mps
    assert plan.constraints.max_turn_deg == 95.0


def test_optional_fields_default():
    doc = _mutated(lambda d: [d.pop(k) for k in ("planner", "seed", "metrics", "restricted")])
    doc["vehicles"][0].pop("start_time_s")
    doc["vehicles"][0].pop("sortie_starts")
    plan = Plan.from_json(doc)
    assert plan.planner == "unknown" and plan.seed is None and plan.metrics == {}
    assert plan.area.zones == ()
    assert plan.vehicles[0].start_time_s == 0.0
    assert plan.vehicles[0].sortie_starts == (0,)


@pytest.mark.parametrize("change", [
    lambda d: d["origin"].__setitem__("lat", "north"),
    lambda d: d["vehicles"][0].__setitem__("path_m", [[0.0, 0.0, 1.0], [1.0, 1.0]]),
    lambda d: d["vehicles"][0].__setitem__("path_m", [[0.0, 0.0, "x"]]),
    lambda d: d.__setitem__("metrics", [1, 2]),
    lambda d: d["area"].__setitem__("rows", 4.5),
], ids=["lat-string", "ragged-path", "path-string", "metrics-list", "fractional-rows"])
def test_mistyped_values_raise_plan_format_error(change):
    with pytest.raises(PlanFormatError):
        Plan.from_json(_mutated(change))
