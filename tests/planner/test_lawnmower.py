"""Tests for planner.lawnmower: every planned area is checked against the hard constraints."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from planner.area import Area, AreaError, Constraints, Zone
from planner.bresenham import path_coverage
from planner.lawnmower import lane_spacing_rows, plan_lawnmower
from planner.plan import Plan
from planner.scenarios import scenario
from planner.terrain import Terrain


def _flat_area(rows: int, cols: int, zones: list[Zone], base: tuple[float, float],
               cell: float = 50.0, alt_max_m: float = 75.0) -> Area:
    return Area(rows, cols, cell, Terrain.flat(cols * cell, rows * cell), tuple(zones), base,
                constraints=Constraints(alt_max_m=alt_max_m))


HAND_MADE = {
    "open-10x10": (_flat_area(10, 10, [], (250.0, 0.0)), 3),
    "corner-zone": (_flat_area(12, 12, [Zone.rectangle("corner", 450, 450, 600, 600)],
                               (300.0, 0.0)), 2),
    "l-zone": (_flat_area(20, 20, [Zone("L", ((300, 300), (600, 300), (600, 450), (450, 450),
                                                (450, 700), (300, 700)))], (500.0, 0.0)), 4),
    "odd-rows-offgrid-zone": (_flat_area(7, 9, [Zone.rectangle("z", 130, 120, 260, 230)],
                                         (200.0, 0.0)), 2),
    "triangle-zone": (_flat_area(12, 14, [Zone("tri", ((130, 120), (420, 180), (220, 430)))],
                                 (350.0, 0.0)), 3),
    "wall-from-edge": (_flat_area(9, 9, [Zone.rectangle("wall", 0, 240, 300, 260)],
                                  (400.0, 0.0)), 2),
    # Only one 6 m layer fits under 12 m: all four share it and are kept apart in time alone.
    "one-layer": (_flat_area(12, 12, [Zone.rectangle("z", 200, 250, 350, 400)], (300.0, 0.0),
                             alt_max_m=12.0), 4),
}

CASES = {name: (lambda n=name: (scenario(n).area, scenario(n).vehicles))
         for name in ("paper-20x20", "paper-30x30", "large")}
CASES.update({name: (lambda v=value: v) for name, value in HAND_MADE.items()})

_PLANS: dict[str, Plan] = {}


@pytest.fixture(params=sorted(CASES))
def planned(request: pytest.FixtureRequest) -> Plan:
    """Each case planned once and shared by the checks below."""
    if request.param not in _PLANS:
        area, vehicles = CASES[request.param]()
        _PLANS[request.param] = plan_lawnmower(area, vehicles)
    return _PLANS[request.param]


def _segments(path: np.ndarray) -> np.ndarray:
    d = np.diff(path, axis=0)
    return d[np.linalg.norm(d, axis=1) > 1e-9]


def _timed(path: np.ndarray, start_s: float, speed: float) -> np.ndarray:
    return start_s + np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0),
                                                                     axis=1))]) / speed


def _least_distance(pa: np.ndarray, ta: np.ndarray, pb: np.ndarray, tb: np.ndarray) -> float:
    """Exact closest approach of two vehicles moving linearly between their timed vertices."""
    lo, hi = max(ta[0], tb[0]), min(ta[-1], tb[-1])
    if lo > hi:
        return math.inf
    times = np.unique(np.concatenate([[lo, hi], ta[(ta > lo) & (ta < hi)],
                                      tb[(tb > lo) & (tb < hi)]]))

    def where(t: np.ndarray, tt: np.ndarray, pp: np.ndarray) -> np.ndarray:
        keep = np.concatenate([[True], np.diff(tt) > 0])
        return np.stack([np.interp(t, tt[keep], pp[keep, k]) for k in range(3)], axis=1)

    rel = where(times, ta, pa) - where(times, tb, pb)
    best = float(np.linalg.norm(rel, axis=1).min())
    for d0, d1 in zip(rel[:-1], rel[1:], strict=True):
        v = d1 - d0
        if v @ v > 0:
            u = min(1.0, max(0.0, -(d0 @ v) / (v @ v)))
            best = min(best, float(np.linalg.norm(d0 + u * v)))
    return best


def test_least_distance_check_by_hand() -> None:
    # A flies east along y = 0, B north along x = 50, both at 10 m/s and 10 m up. Started
    # together they meet at (50, 0) at t = 5 s; B a second late, the gap (10 t - 50, 60 - 10 t)
    # is smallest at t = 5.5 s: (5, 5), 7.07 m.
    pa = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0]])
    pb = np.array([[50.0, -50.0, 10.0], [50.0, 50.0, 10.0]])
    assert _least_distance(pa, _timed(pa, 0.0, 10.0), pb, _timed(pb, 0.0, 10.0)) == 0.0
    got = _least_distance(pa, _timed(pa, 0.0, 10.0), pb, _timed(pb, 1.0, 10.0))
    assert got == pytest.approx(math.sqrt(50.0))
    # Never airborne together: no constraint.
    assert _least_distance(pa, _timed(pa, 0.0, 10.0), pb, _timed(pb, 20.0, 10.0)) == math.inf


def test_one_layer_fleet_is_spread_in_time() -> None:
    plan = _PLANS.get("one-layer") or plan_lawnmower(HAND_MADE["one-layer"][0], 4)
    starts = sorted(v.start_time_s for v in plan.vehicles)
    assert {v.path_m[0, 2] for v in plan.vehicles} == {6.0}
    # Distinct starts, each a whole number of 2 s staggers (2 * 10 m at 10 m/s).
    assert len(set(starts)) == 4 and starts[0] == 0.0
    assert all(float(s / 2.0).is_integer() for s in starts)


def test_every_required_cell_is_covered(planned: Plan) -> None:
    a = planned.area
    covered = np.zeros((a.rows, a.cols), dtype=bool)
    for v in planned.vehicles:
        covered |= path_coverage(v.path_m, a.rows, a.cols, a.cell_size_m,
                                 a.constraints.sensor_radius_m)
    missing = a.required_cells() & ~covered
    assert not missing.any(), np.argwhere(missing)[:5]
    assert planned.metrics["coverage"] == 1.0


def test_no_zone_interior_is_entered(planned: Plan) -> None:
    for v in planned.vehicles:
        xy = v.path_m[:, :2]
        lines = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1))
        for zone in planned.area.zones:
            poly = zone.shape()
            enters = shapely.intersects(poly, lines) & ~shapely.touches(poly, lines)
            assert not enters.any(), (v.id, zone.name)
            assert not shapely.contains_properly(poly, shapely.points(xy)).any()


def test_turns_stay_within_the_limit(planned: Plan) -> None:
    limit = planned.constraints.max_turn_deg
    for v in planned.vehicles:
        d = _segments(v.path_m)
        cos = np.einsum("ij,ij->i", d[:-1], d[1:]) / (
            np.linalg.norm(d[:-1], axis=1) * np.linalg.norm(d[1:], axis=1))
        turns = np.degrees(np.arccos(np.clip(cos, -1, 1)))
        assert turns.max(initial=0.0) <= limit + 1e-6, v.id
        # No zero-length legs and no straight run split in two.
        raw = np.linalg.norm(np.diff(v.path_m, axis=0), axis=1)
        assert (raw > 1e-9).all()
        assert (turns > 1e-6).all()


def test_altitude_is_constant_safe_and_layered(planned: Plan) -> None:
    a = planned.area
    c = a.constraints
    alts = []
    for v in planned.vehicles:
        z = v.path_m[:, 2]
        assert np.ptp(z) == 0.0
        assert c.alt_min_m <= z[0] <= c.alt_max_m
        # Constant z at or above the peak plus clearance keeps clearance along every segment.
        assert z[0] >= a.terrain.max_height_m + c.terrain_clearance_m + 1.0 - 1e-9
        alts.append(z[0])
    layers = sorted(set(alts))
    assert np.allclose(np.diff(layers), c.min_separation_m)


def test_vehicles_stay_separated_at_every_instant(planned: Plan) -> None:
    c = planned.constraints
    tracks = [(v.path_m, _timed(v.path_m, v.start_time_s, c.speed_mps))
              for v in planned.vehicles]
    for i in range(len(tracks)):
        for j in range(i + 1, len(tracks)):
            gap = _least_distance(*tracks[i], *tracks[j])
            assert gap >= c.min_separation_m - 1e-6, (i, j, gap)


def test_paths_stay_inside_the_area_and_start_and_end_on_the_pad(planned: Plan) -> None:
    a = planned.area
    c = a.constraints
    pads = []
    for v in planned.vehicles:
        xy = v.path_m[:, :2]
        assert xy[:, 0].min() >= 0 and xy[:, 0].max() <= a.width_m
        assert xy[:, 1].min() >= 0 and xy[:, 1].max() <= a.height_m
        assert np.array_equal(xy[0], xy[-1])
        assert xy[0, 1] == a.base_station_m[1]
        pads.append(xy[0, 0])
    spacing = np.diff(pads)
    assert np.allclose(spacing, 2 * c.min_separation_m)
    assert abs(np.mean(pads) - a.base_station_m[0]) < 1e-9 or min(pads) == 0 \
        or max(pads) == a.width_m


def test_plan_fields_and_balance(planned: Plan) -> None:
    ids = [v.id for v in planned.vehicles]
    assert ids == [f"uav{k + 1}" for k in range(len(ids))]
    assert planned.planner == "lawnmower"
    assert all(v.sortie_starts == (0,) for v in planned.vehicles)
    assert planned.metrics["length_m"] == {v.id: v.length_m() for v in planned.vehicles}
    assert planned.metrics["makespan_s"] == planned.makespan_s()
    ends = [v.start_time_s + planned.flight_time_s(v) for v in planned.vehicles]
    assert planned.makespan_s() <= 1.15 * float(np.mean(ends))


def test_tiny_area_lanes_by_hand() -> None:
    # 4 x 4 cells of 50 m, radius 40: bands of floor(80 / 50) + 1 = 2 rows, so lanes on the
    # boundaries y = 50 and y = 150, each from the first to the last cell centre (25 .. 175).
    # One vehicle from the pad at (100, 0): west along the edge, north onto lane 1 flying
    # east, up the east end onto lane 2 flying west, back down the west side to the pad.
    # Flat ground: altitude 0 + 5 m clearance + 1 m = 6 m.
    plan = plan_lawnmower(_flat_area(4, 4, [], (100.0, 0.0)), 1)
    (v,) = plan.vehicles
    assert v.path_m.tolist() == [[100, 0, 6], [25, 0, 6], [25, 50, 6], [175, 50, 6],
                                 [175, 150, 6], [25, 150, 6], [25, 0, 6], [100, 0, 6]]
    assert v.start_time_s == 0.0
    assert v.length_m() == 750.0
    assert plan.metrics["makespan_s"] == 75.0


def test_lane_spacing_rows() -> None:
    assert lane_spacing_rows(50.0, 40.0) == 2
    assert lane_spacing_rows(100.0, 80.0) == 2
    assert lane_spacing_rows(50.0, 50.0) == 3  # centres 50 m off the centre line still count
    assert lane_spacing_rows(50.0, 20.0) == 1


def test_paper_scenario_layers_and_lane_heights() -> None:
    plan = plan_lawnmower(scenario("paper-20x20").area, 4)
    # Shekel peak 30 m + 5 m + 1 m = 36 m, then 10 m layers while under 75 m.
    assert [v.path_m[0, 2] for v in plan.vehicles] == [36.0, 46.0, 56.0, 66.0]
    assert all(v.start_time_s == 0.0 for v in plan.vehicles)
    # Lane legs (long horizontal runs along x) lie on band boundaries 50 + 100 k or on a
    # zone edge moved out by the 1 m margin.
    zone_ys = {y + side for z in plan.area.zones for _, y in z.polygon_m for side in (-1, 1)}
    for v in plan.vehicles:
        p = v.path_m
        for a, b in zip(p[:-1], p[1:], strict=True):
            if a[1] == b[1] and abs(b[0] - a[0]) >= 100 and a[1] > 0:
                assert a[1] in zone_ys or (a[1] - 50) % 100 == 0, a


def test_large_shares_layers_with_staggered_starts() -> None:
    plan = _PLANS.get("large") or plan_lawnmower(scenario("large").area, 16)
    alts = [v.path_m[0, 2] for v in plan.vehicles]
    assert alts[:8] == [46.0 + 10 * k for k in range(8)]
    assert alts[8:] == alts[:8]
    assert all(v.start_time_s == 0.0 for v in plan.vehicles[:8])
    assert all(v.start_time_s >= 2.0 for v in plan.vehicles[8:])


def test_cruise_altitude_is_honoured_and_checked() -> None:
    area = _flat_area(4, 4, [], (100.0, 0.0))
    plan = plan_lawnmower(area, 2, cruise_alt_m=30.0)
    assert [v.path_m[0, 2] for v in plan.vehicles] == [30.0, 40.0]
    with pytest.raises(AreaError, match="cruise_alt_m"):
        plan_lawnmower(area, 1, cruise_alt_m=3.0)
    with pytest.raises(AreaError, match="cruise_alt_m"):
        plan_lawnmower(area, 1, cruise_alt_m=80.0)


def test_refuses_a_fleet_of_nobody() -> None:
    with pytest.raises(AreaError, match="vehicles"):
        plan_lawnmower(_flat_area(4, 4, [], (100.0, 0.0)), 0)
