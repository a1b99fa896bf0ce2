"""Tests for the independent plan verifier, on hand-worked plan documents."""

from __future__ import annotations

import copy
import json
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.verify import (
    PlanDocumentError,
    first_coverage_times,
    parse_document,
    verify_file,
    verify_plan,
)


def make_doc(rows: int = 2, cols: int = 3, cell_m: float = 10.0, vehicles=None,
             restricted=None, elevation=None, resolution_m: float = 10.0, **limits) -> dict:
    """A gcs.plan/1 document on a flat (or given) terrain with loose limits unless overridden."""
    constraints = {"alt_min_m": 0.0, "alt_max_m": 75.0, "terrain_clearance_m": 5.0,
                   "sensor_radius_m": 6.0, "min_separation_m": 10.0, "max_turn_deg": 90.0,
                   "speed_mps": 1.0}
    constraints.update(limits)
    if elevation is None:
        ny = int(math.ceil(rows * cell_m / resolution_m)) + 1
        nx = int(math.ceil(cols * cell_m / resolution_m)) + 1
        elevation = [[0.0] * nx for _ in range(ny)]
    return {
        "schema": "gcs.plan/1",
        "origin": {"lat": 47.0, "lon": 8.0, "alt_amsl_m": 400.0},
        "area": {"rows": rows, "cols": cols, "cell_size_m": cell_m},
        "constraints": constraints,
        "terrain": {"resolution_m": resolution_m, "elevation_m": elevation},
        "restricted": restricted or [],
        "vehicles": vehicles or [],
        "metrics": {},
    }


def vehicle(vid: str, path, start_s: float = 0.0) -> dict:
    """One vehicle entry."""
    return {"id": vid, "start_time_s": start_s, "sortie_starts": [0],
            "path_m": [list(map(float, p)) for p in path]}


def square(name: str, x0: float, y0: float, x1: float, y1: float) -> dict:
    """A rectangular restricted zone."""
    return {"name": name, "polygon_m": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}


# --------------------------------------------------------------------------- coverage


def test_straight_path_covers_a_2x3_grid():
    # Along y = 10 every centre is 5 m from the track, inside the 6 m radius.
    doc = make_doc(vehicles=[vehicle("uav1", [(5, 10, 20), (25, 10, 20)])])
    report = verify_plan(doc)
    assert report.ok
    assert report.coverage == 1.0
    assert report.required_cells == 6
    assert report.uncovered_cells == ()
    assert report.violations == ()
    (stats,) = report.vehicles
    assert stats.length_2d_m == 20.0 and stats.length_3d_m == 20.0
    assert stats.flight_time_s == 20.0 and stats.end_time_s == 20.0
    assert report.makespan_s == 20.0
    assert report.min_terrain_clearance_m == 20.0
    assert report.min_separation_m == math.inf
    assert report.summary_lines() == [
        "VERIFIED: coverage 100.0 % of 6 required cells, 0 violations"]


def test_one_column_missed():
    # The track ends at x = 15; centre (25, 5) is sqrt(125) m away from its end.
    doc = make_doc(vehicles=[vehicle("uav1", [(5, 10, 20), (15, 10, 20)])])
    report = verify_plan(doc)
    assert not report.ok
    assert report.coverage == pytest.approx(4 / 6, abs=1e-15)
    assert report.uncovered_cells == ((0, 2), (1, 2))
    assert report.count("coverage") == 1
    assert report.violations[0].vehicle is None
    lines = report.summary_lines()
    assert lines[0] == "FAILED: coverage 66.7 % of 6 required cells, 1 violation"
    assert lines[1].startswith("  coverage: 1 (first: 2 of 6 required cells never sensed")


def test_radius_tolerance_is_one_micrometre():
    # Centres sit exactly 5 m from the track: a 5 m radius covers them, 4.999999 does not.
    path = [(5, 10, 20), (25, 10, 20)]
    assert verify_plan(make_doc(vehicles=[vehicle("u", path)], sensor_radius_m=5.0)).ok
    short = verify_plan(make_doc(vehicles=[vehicle("u", path)], sensor_radius_m=4.99999))
    assert short.coverage == 0.0


def test_single_point_path_covers_its_neighbourhood():
    doc = make_doc(vehicles=[vehicle("uav1", [(10, 10, 20)])], sensor_radius_m=7.1)
    report = verify_plan(doc)
    # (5, 5), (15, 5), (5, 15), (15, 15) are sqrt(50) = 7.07 m away; the x = 25 column is not.
    assert report.uncovered_cells == ((0, 2), (1, 2))
    assert report.vehicles[0].length_3d_m == 0.0


def test_cell_inside_zone_is_not_required():
    zone = square("z", 20, 0, 30, 10)
    doc = make_doc(vehicles=[vehicle("uav1", [(5, 10, 20), (15, 10, 20)])], restricted=[zone])
    report = verify_plan(doc)
    assert report.required_cells == 5
    assert report.uncovered_cells == ((1, 2),)
    assert report.count("zone") == 0


def test_cell_whose_centre_is_on_a_zone_corner_is_not_required():
    zone = square("z", 20, 0, 25, 5)
    doc = make_doc(vehicles=[vehicle("uav1", [(5, 10, 20), (15, 10, 20)])], restricted=[zone])
    report = verify_plan(doc)
    assert report.required_cells == 5
    assert report.uncovered_cells == ((1, 2),)


# --------------------------------------------------------------------------- zones


ZONE = square("zone-1", 10, 10, 20, 20)


@pytest.mark.parametrize(("path", "enters"), [
    ([(0, 15, 20), (30, 15, 20)], True),   # straight through the middle
    ([(0, 10, 20), (30, 10, 20)], False),  # along the bottom edge
    ([(0, 20, 20), (20, 0, 20)], False),   # grazes the corner (10, 10) only
    ([(10, 0, 20), (10, 30, 20)], False),  # along the left edge
    ([(15, 15, 20)], True),                # hovering inside
    ([(10, 15, 20)], False),               # hovering on the edge
    ([(0, 0, 20), (12, 12, 20), (12, 12, 20)], True),  # ends inside, with a repeated point
    ([(0, 0, 20), (10, 15, 20), (0, 30, 20)], False),  # bounces off the edge at a vertex
])
def test_zone_intrusion_vs_touching(path, enters):
    doc = make_doc(rows=3, cols=3, vehicles=[vehicle("uav1", path)], restricted=[ZONE],
                   sensor_radius_m=1.0)
    report = verify_plan(doc)
    assert report.count("zone") == int(enters)
    if enters:
        (v,) = [v for v in report.violations if v.kind == "zone"]
        assert v.vehicle == "uav1" and "zone-1" in v.detail


def test_zone_violation_reports_length_inside():
    doc = make_doc(rows=3, cols=3, vehicles=[vehicle("uav1", [(0, 15, 20), (30, 15, 20)])],
                   restricted=[ZONE])
    (v,) = [v for v in verify_plan(doc).violations if v.kind == "zone"]
    assert v.detail == "uav1 enters zone-1 for 10.0 m"


def test_one_zone_violation_per_vehicle_and_zone():
    # Crosses the zone twice: still one violation.
    path = [(0, 12, 20), (30, 12, 20), (30, 18, 20), (0, 18, 20)]
    doc = make_doc(rows=3, cols=3, vehicles=[vehicle("a", path)],
                   restricted=[ZONE, square("zone-2", 22, 0, 28, 5)])
    report = verify_plan(doc)
    assert report.count("zone") == 1
    assert report.violations[-1].detail == "a enters zone-1 for 20.0 m"


# --------------------------------------------------------------------------- area, altitude


@pytest.mark.parametrize(("x", "bad"), [(-0.5, True), (-1e-7, False), (30.0, False),
                                        (30.5, True)])
def test_point_outside_area(x, bad):
    doc = make_doc(vehicles=[vehicle("uav1", [(5, 10, 20), (x, 10, 20)])])
    assert verify_plan(doc).count("area") == int(bad)


@pytest.mark.parametrize(("z", "bad"), [(75.0, False), (75.01, True), (0.0, False),
                                        (-0.5, True)])
def test_altitude_bounds(z, bad):
    # Flat ground and zero clearance so only the altitude rule can object.
    doc = make_doc(vehicles=[vehicle("uav1", [(5, 10, 20), (25, 10, z)])],
                   terrain_clearance_m=0.0, elevation=[[-10.0] * 4] * 3)
    report = verify_plan(doc)
    assert report.count("altitude") == int(bad)
    assert report.count("terrain") == 0


# --------------------------------------------------------------------------- terrain


def test_terrain_ridge_between_clear_waypoints_on_a_grid_line():
    # Ground along y = 10 rises linearly to 10 m at x = 10 and falls again; both waypoints
    # stand over 0 m ground with 12 m of air, the ridge leaves only 2 m.
    elevation = [[0, 0, 0], [0, 10, 0], [0, 0, 0]]
    doc = make_doc(rows=2, cols=2, elevation=elevation,
                   vehicles=[vehicle("uav1", [(0, 10, 12), (20, 10, 12)])])
    report = verify_plan(doc)
    assert report.count("terrain") == 1
    assert report.min_terrain_clearance_m == pytest.approx(2.0, abs=1e-12)
    assert "(10.0, 10.0, 12.0)" in report.violations[-1].detail


def test_terrain_bump_inside_one_bilinear_cell():
    # Ground 20 s (1 - s) along the diagonal: 0 at both ends, 5 m in the middle, where no
    # grid line is crossed; only the interior extremum of the quadratic finds it.
    elevation = [[0, 10], [10, 0]]
    bad = make_doc(rows=1, cols=1, elevation=elevation,
                   vehicles=[vehicle("uav1", [(0, 0, 9), (10, 10, 9)])])
    report = verify_plan(bad)
    assert report.count("terrain") == 1
    assert report.vehicles[0].min_terrain_clearance_m == pytest.approx(4.0, abs=1e-12)
    assert "(5.0, 5.0, 9.0)" in report.violations[-1].detail
    exact = make_doc(rows=1, cols=1, elevation=elevation,
                     vehicles=[vehicle("uav1", [(0, 0, 10), (10, 10, 10)])])
    assert verify_plan(exact).count("terrain") == 0


def test_terrain_clamps_outside_the_grid():
    # Samples stop at x = 10; beyond, the ground stays at the edge height of 8 m.
    elevation = [[0, 8], [0, 8]]
    doc = make_doc(rows=1, cols=2, elevation=elevation,
                   vehicles=[vehicle("uav1", [(0, 5, 14), (20, 5, 12)])])
    report = verify_plan(doc)
    assert report.min_terrain_clearance_m == pytest.approx(4.0, abs=1e-12)


def test_terrain_clearance_matches_dense_sampling():
    rng = np.random.default_rng(7)
    elevation = rng.uniform(0, 20, size=(6, 6))
    path = np.column_stack([rng.uniform(0, 50, 6), rng.uniform(0, 50, 6), rng.uniform(25, 30, 6)])
    doc = make_doc(rows=5, cols=5, elevation=elevation.tolist(),
                   vehicles=[vehicle("uav1", path)])
    exact = verify_plan(doc).min_terrain_clearance_m
    s = np.linspace(0, 1, 20001)[:, None]
    dense = np.concatenate([a + s * (b - a) for a, b in zip(path[:-1], path[1:], strict=True)])
    fx, fy = dense[:, 0] / 10, dense[:, 1] / 10
    i0, j0 = np.minimum(fx.astype(int), 4), np.minimum(fy.astype(int), 4)
    tx, ty = fx - i0, fy - j0
    e = elevation
    ground = (e[j0, i0] * (1 - tx) * (1 - ty) + e[j0, i0 + 1] * tx * (1 - ty)
              + e[j0 + 1, i0] * (1 - tx) * ty + e[j0 + 1, i0 + 1] * tx * ty)
    sampled = float((dense[:, 2] - ground).min())
    assert exact <= sampled + 1e-12
    assert sampled - exact < 1e-3


# --------------------------------------------------------------------------- turns


def turn_path(angle_deg: float) -> list[tuple[float, float, float]]:
    """Two 10 m legs from (20, 20) with the second turned by angle_deg."""
    a = math.radians(angle_deg)
    return [(10, 20, 20), (20, 20, 20), (20 + 10 * math.cos(a), 20 + 10 * math.sin(a), 20)]


@pytest.mark.parametrize(("angle_deg", "bad"), [(100.0, True), (80.0, False), (90.0, False)])
def test_turn_limit(angle_deg, bad):
    doc = make_doc(rows=5, cols=5, vehicles=[vehicle("uav1", turn_path(angle_deg))])
    report = verify_plan(doc)
    assert report.count("turn") == int(bad)
    assert report.max_turn_deg == pytest.approx(angle_deg, abs=1e-9)


def test_turn_skips_repeated_points_and_counts_climbs():
    path = [(0, 0, 20), (10, 0, 20), (10, 0, 20), (10, 10, 20), (10, 10, 30)]
    doc = make_doc(rows=2, cols=2, vehicles=[vehicle("uav1", path)])
    report = verify_plan(doc)
    assert report.max_turn_deg == 90.0
    assert report.count("turn") == 0


# --------------------------------------------------------------------------- separation


def crossing_doc(b_start_s: float = 0.0, b_z_m: float = 20.0) -> dict:
    """A flies east along y = 10, B north along x = 10; both pass (10, 10) at t = 10 s."""
    return make_doc(rows=2, cols=2, sensor_radius_m=8.0, vehicles=[
        vehicle("a", [(0, 10, 20), (20, 10, 20)]),
        vehicle("b", [(10, 0, b_z_m), (10, 20, b_z_m)], start_s=b_start_s)])


def test_simultaneous_crossing_violates_separation():
    report = verify_plan(crossing_doc())
    assert report.min_separation_m == 0.0
    (v,) = [v for v in report.violations if v.kind == "separation"]
    assert v.vehicle == "a,b"
    assert v.detail.startswith("a and b 0.00 m apart at t = 10.00 s")


def test_crossing_above_gives_exact_closest_distance():
    report = verify_plan(crossing_doc(b_z_m=23.0))
    assert report.min_separation_m == pytest.approx(3.0, abs=1e-12)
    assert report.count("separation") == 1


def test_delayed_crossing_is_separated():
    # B starts 15 s late: over [15, 20] s the gap is sqrt((t-10)^2 + (25-t)^2), least at 17.5 s.
    report = verify_plan(crossing_doc(b_start_s=15.0))
    assert report.min_separation_m == pytest.approx(math.sqrt(112.5), abs=1e-12)
    assert report.count("separation") == 0
    assert report.ok


def test_partly_delayed_crossing_still_too_close():
    report = verify_plan(crossing_doc(b_start_s=5.0))
    assert report.min_separation_m == pytest.approx(math.sqrt(12.5), abs=1e-12)
    assert report.count("separation") == 1


def test_vehicles_never_airborne_together():
    report = verify_plan(crossing_doc(b_start_s=20.5))
    assert report.min_separation_m == math.inf
    assert report.to_dict()["min_separation_m"] is None
    assert report.makespan_s == 40.5


def test_separation_with_breakpoints_and_a_pause():
    # A repeats a waypoint (no time passes there) and turns north at t = 10 s; B follows 2 m to
    # its east from t = 15 s, so the gap is 2 m from the first common instant on.
    doc = make_doc(rows=3, cols=3, sensor_radius_m=20.0, vehicles=[
        vehicle("a", [(0, 0, 20), (10, 0, 20), (10, 0, 20), (10, 20, 20)]),
        vehicle("b", [(12, 5, 20), (12, 25, 20)], start_s=15.0)])
    report = verify_plan(doc)
    assert report.min_separation_m == pytest.approx(2.0, abs=1e-12)
    assert "t = 15.00 s" in report.violations[-1].detail


# --------------------------------------------------------------------------- first coverage


def test_first_coverage_times_worked_example():
    # 3x3 cells of 10 m; track along y = 15 from x = 0 at 1 m/s; radius 11.
    # Middle row: entry at x = centre - 11; outer rows (10 m off): x = centre - sqrt(21).
    doc = make_doc(rows=3, cols=3, sensor_radius_m=11.0,
                   vehicles=[vehicle("uav1", [(0, 15, 20), (30, 15, 20)])])
    t = first_coverage_times(doc)
    r21 = math.sqrt(21)
    outer = [5 - r21, 15 - r21, 25 - r21]
    expected = np.array([outer, [0.0, 4.0, 14.0], outer])
    np.testing.assert_allclose(t, expected, rtol=0, atol=1e-12)
    report = verify_plan(doc)
    # SAI levels on 3x3: the ring is 3, the centre (1, 1) is 2.
    weighted = (3 * (0 + 14) + 2 * 4 + 3 * 2 * (45 - 3 * r21)) / 26
    assert report.weighted_mean_first_coverage_s == pytest.approx(weighted, abs=1e-12)
    assert report.mean_first_coverage_s == pytest.approx((108 - 6 * r21) / 9, abs=1e-12)


def test_first_coverage_respects_start_time_and_earliest_vehicle():
    doc = make_doc(rows=1, cols=2, sensor_radius_m=5.0, min_separation_m=0.0, vehicles=[
        vehicle("late", [(5, 5, 20), (15, 5, 20)], start_s=100.0),
        vehicle("early", [(15, 5, 20), (15, 5, 30)], start_s=3.0)])
    t = first_coverage_times(doc)
    np.testing.assert_allclose(t, [[100.0, 3.0]], rtol=0, atol=1e-12)


def test_first_coverage_nan_where_not_required_or_missed():
    doc = make_doc(restricted=[square("z", 20, 0, 30, 10)],
                   vehicles=[vehicle("uav1", [(5, 10, 20), (15, 10, 20)])])
    t = first_coverage_times(doc)
    assert np.isnan(t[0, 2]) and np.isnan(t[1, 2])
    assert np.isfinite(t[:, :2]).all()


# --------------------------------------------------------------------------- documents


def test_report_to_dict_is_strict_json():
    report = verify_plan(crossing_doc())
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert data["ok"] is False
    assert data["violations"][0]["kind"] == "separation"
    assert data["vehicles"][1]["id"] == "b"


def test_plan_written_by_the_planner_model_verifies(tmp_path):
    from planner.area import Area, Constraints, Zone
    from planner.plan import Plan, VehiclePlan
    from planner.terrain import Terrain

    area = Area(2, 3, 10.0, Terrain.flat(30, 20, 10.0), (Zone.rectangle("z", 20, 0, 30, 10),),
                (5.0, 5.0), constraints=Constraints(sensor_radius_m=6.0, speed_mps=2.0))
    plan = Plan(area, [VehiclePlan("uav1", 1.0, np.array([[5, 10, 20], [15, 10, 20.0]]))],
                "hand")
    path = tmp_path / "plan.json"
    path.write_text(plan.dumps())
    report = verify_file(path)
    assert report.required_cells == 5
    assert report.uncovered_cells == ((1, 2),)
    assert report.vehicles[0].end_time_s == 6.0
    assert parse_document(plan.to_json()).base_station_m == (5.0, 5.0)


def test_verify_file_refuses_non_json(tmp_path):
    path = tmp_path / "plan.json"
    path.write_text("{not json")
    with pytest.raises(PlanDocumentError, match="not valid JSON"):
        verify_file(path)


def _broken(edit) -> dict:
    doc = make_doc(vehicles=[vehicle(f"uav{k}", [(5, 10, 20)] * 7) for k in range(3)])
    doc = copy.deepcopy(doc)
    edit(doc)
    return doc


@pytest.mark.parametrize(("edit", "message"), [
    (lambda d: d["vehicles"][2]["path_m"].__setitem__(5, [1.0, 2.0]),
     r"^vehicles\[2\]\.path_m\[5\] is not \[x, y, z\]$"),
    (lambda d: d["vehicles"][0]["path_m"].__setitem__(1, [1.0, "2", 3.0]),
     r"^vehicles\[0\]\.path_m\[1\] is not \[x, y, z\]$"),
    (lambda d: d["vehicles"][1]["path_m"].__setitem__(0, [1.0, float("nan"), 3.0]),
     r"^vehicles\[1\]\.path_m\[0\] is not finite$"),
    (lambda d: d["vehicles"][1].__setitem__("path_m", []), r"^vehicles\[1\]\.path_m is empty$"),
    (lambda d: d["vehicles"][1].pop("path_m"), r"^vehicles\[1\]\.path_m is missing$"),
    (lambda d: d["vehicles"][2].__setitem__("id", "uav0"),
     r"^vehicles\[2\]\.id 'uav0' repeats vehicles\[0\]$"),
    (lambda d: d["vehicles"][0].__setitem__("start_time_s", "soon"),
     r"^vehicles\[0\]\.start_time_s is not a number"),
    (lambda d: d.__setitem__("schema", "gcs.plan/2"), r"^schema must be 'gcs.plan/1'"),
    (lambda d: d.pop("area"), r"^area is missing$"),
    (lambda d: d["area"].__setitem__("rows", 0), r"^area\.rows must be a positive whole"),
    (lambda d: d["area"].__setitem__("cols", 2.5), r"^area\.cols must be a positive whole"),
    (lambda d: d["constraints"].pop("speed_mps"), r"^constraints\.speed_mps is missing$"),
    (lambda d: d["constraints"].__setitem__("speed_mps", 0), r"^constraints\.speed_mps must be"),
    (lambda d: d["constraints"].__setitem__("alt_max_m", True),
     r"^constraints\.alt_max_m is not a number"),
    (lambda d: d["terrain"]["elevation_m"][1].pop(),
     r"^terrain\.elevation_m\[1\] has 3 samples, row 0 has 4$"),
    (lambda d: d["terrain"].__setitem__("resolution_m", -1),
     r"^terrain\.resolution_m must be positive"),
    (lambda d: d.__setitem__("restricted", [{"name": "z", "polygon_m": [[0, 0], [1, 1]]}]),
     r"^restricted\[0\]\.polygon_m needs at least 3 points$"),
    (lambda d: d.__setitem__("restricted", [{"name": "z", "polygon_m": [[0, 0], [1, 1, 1]]}]),
     r"^restricted\[0\]\.polygon_m\[1\] is not \[x, y\]$"),
    (lambda d: d.__setitem__("vehicles", {"uav1": []}), r"^vehicles is not a list$"),
])
def test_malformed_documents_name_the_field(edit, message):
    with pytest.raises(PlanDocumentError, match=message):
        verify_plan(_broken(edit))


def test_non_object_document_is_refused():
    with pytest.raises(PlanDocumentError, match="not a JSON object"):
        verify_plan([1, 2, 3])  # type: ignore[arg-type]


# --------------------------------------------------------------------------- property


coord = st.floats(min_value=0.0, max_value=40.0, allow_nan=False, allow_infinity=False)


@settings(max_examples=60, deadline=None)
@given(points=st.lists(st.tuples(coord, coord), min_size=1, max_size=5),
       radius=st.floats(min_value=2.0, max_value=15.0), rows=st.integers(1, 4),
       cols=st.integers(1, 4))
def test_coverage_equals_brute_force(points, radius, rows, cols):
    path = [(x, y, 20.0) for x, y in points]
    doc = make_doc(rows=rows, cols=cols, sensor_radius_m=radius, vehicles=[vehicle("u", path)])
    t = first_coverage_times(doc)
    covered = np.isfinite(t)
    xs = (np.arange(cols) + 0.5) * 10.0
    ys = (np.arange(rows) + 0.5) * 10.0
    cx, cy = np.meshgrid(xs, ys)
    xy = np.array(points)
    # Dense sampling of the track, and shapely's exact distance, as two independent referees.
    s = np.linspace(0.0, 1.0, 801)[:, None]
    dense = np.concatenate([xy[:1]] + [a + s * (b - a) for a, b in zip(xy[:-1], xy[1:],
                                                                       strict=True)])
    d_dense = np.hypot(cx[..., None] - dense[:, 0], cy[..., None] - dense[:, 1]).min(axis=-1)
    step = max((np.linalg.norm(np.diff(xy, axis=0), axis=1).max(initial=0.0)) / 800, 0.0)
    track = shapely.Point(xy[0]) if len(xy) == 1 else shapely.LineString(xy)
    if track.length == 0:
        track = shapely.Point(xy[0])
    d_exact = shapely.distance(track, shapely.points(cx, cy))
    assert np.all(covered[d_dense <= radius])
    assert np.all(d_dense[covered] <= radius + 1e-6 + step / 2 + 1e-9)
    clear = np.abs(d_exact - radius) > 1e-6
    np.testing.assert_array_equal(covered[clear], (d_exact <= radius)[clear])
    report = verify_plan(doc)
    assert report.coverage == pytest.approx(covered.mean(), abs=1e-15)
    assert report.uncovered_cells == tuple((int(r), int(c)) for r, c in np.argwhere(~covered))


def test_candidate_chunking_does_not_change_results(monkeypatch):
    import planner.verify as verify

    rng = np.random.default_rng(3)
    path = np.column_stack([rng.uniform(0, 60, 12), rng.uniform(0, 40, 12), np.full(12, 20.0)])
    doc = make_doc(rows=4, cols=6, sensor_radius_m=7.0, vehicles=[vehicle("u", path)])
    whole = first_coverage_times(doc)
    monkeypatch.setattr(verify, "_CANDIDATE_CHUNK", 5)
    chunked = first_coverage_times(doc)
    np.testing.assert_array_equal(np.isnan(whole), np.isnan(chunked))
    np.testing.assert_array_equal(whole[~np.isnan(whole)], chunked[~np.isnan(chunked)])
    assert np.isfinite(whole).sum() > 5
