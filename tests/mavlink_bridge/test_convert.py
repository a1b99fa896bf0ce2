"""Path -> mission / fence / rally items and back, geodesy through pymap3d."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.codec import Codec
from mavlink_bridge.convert import (
    ConversionError,
    fence_to_polygons,
    geodetic_to_local,
    local_to_geodetic,
    mission_for_vehicle,
    mission_to_path,
)
from mavlink_bridge.messages import Address, MissionItemMessage
from mavlink_bridge.mission import Command, Frame, MissionType
from planner.area import Area, Constraints, Origin, Zone
from planner.plan import Plan, VehiclePlan
from planner.scenarios import paper_20x20
from planner.terrain import Terrain

WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3
PATH = np.array([[500.0, 0.0, 40.0], [500.0, 200.0, 45.0], [800.0, 900.0, 50.0],
                 [100.0, 50.0, 40.0]])


def _paper_plan(path: np.ndarray = PATH) -> Plan:
    return Plan(paper_20x20().area, [VehiclePlan("uav1", 0.0, path),
                                     VehiclePlan("uav2", 5.0, path + [10.0, 0.0, 0.0])], "hand")


def _sloped_plan(origin: Origin, path: np.ndarray) -> Plan:
    """A 200 m square on a plane rising 0.05 m per metre east: heights easy to work out."""
    xs = np.arange(3) * 100.0
    elevation = np.tile(0.05 * xs, (3, 1))
    area = Area(2, 2, 100.0, Terrain(100.0, elevation), (Zone.rectangle("z", 120, 120, 180, 180),),
                (0.0, 0.0), origin, Constraints(alt_max_m=120.0))
    return Plan(area, [VehiclePlan("v", 0.0, path)], "hand")


def test_item_layout_for_the_paper_scenario() -> None:
    plan = _paper_plan()
    vm = mission_for_vehicle(plan, 1)
    assert vm.vehicle_id == "uav2"
    m = vm.mission
    assert [it.seq for it in m] == list(range(len(PATH) + 4))
    assert [int(it.command) for it in m] == [16, 22, 178] + [16] * len(PATH) + [21]
    assert all(it.mission_type == MissionType.MISSION for it in m)
    terrain = plan.area.terrain
    home_z = float(terrain.height_at(510.0, 0.0))
    origin = plan.area.origin
    home, takeoff, speed = m[0], m[1], m[2]
    assert home.frame == Frame.GLOBAL
    assert home.z_m == pytest.approx(origin.alt_amsl_m + home_z)
    assert (takeoff.x_lat_deg, takeoff.y_lon_deg) == (home.x_lat_deg, home.y_lon_deg)
    assert takeoff.frame == Frame.GLOBAL_RELATIVE_ALT_INT
    assert takeoff.z_m == pytest.approx(40.0 - home_z)
    assert (speed.frame, speed.param1, speed.param2, speed.param3) == (Frame.MISSION, 1.0, 10.0,
                                                                       -1.0)
    waypoints = m[3:-1]
    assert all(it.param2 == 2.0 and it.frame == Frame.GLOBAL_RELATIVE_ALT_INT for it in waypoints)
    assert [it.z_m for it in waypoints] == pytest.approx(list(PATH[:, 2] - home_z))
    land = m[-1]
    assert (land.x_lat_deg, land.y_lon_deg) == (waypoints[-1].x_lat_deg, waypoints[-1].y_lon_deg)
    assert land.z_m == pytest.approx(float(terrain.height_at(110.0, 50.0)) - home_z)


def test_amsl_frame_adds_the_origin_altitude() -> None:
    plan = _paper_plan()
    m = mission_for_vehicle(plan, 0, altitude_frame="amsl", acceptance_radius_m=5.0).mission
    assert {it.frame for it in m[3:]} == {Frame.GLOBAL_INT}
    assert [it.z_m for it in m[3:-1]] == pytest.approx(list(488.0 + PATH[:, 2]))
    assert m[1].z_m == pytest.approx(528.0)
    assert {it.param2 for it in m[3:-1]} == {5.0}


def test_rtl_end_has_no_position() -> None:
    last = mission_for_vehicle(_paper_plan(), 0, end="rtl").mission[-1]
    assert (int(last.command), last.frame, last.x_lat_deg, last.y_lon_deg, last.z_m) == \
        (Command.NAV_RETURN_TO_LAUNCH, Frame.MISSION, 0.0, 0.0, 0.0)


def test_hand_worked_heights_on_a_sloped_terrain() -> None:
    origin = Origin(10.0, 20.0, 100.0)
    path = np.array([[100.0, 50.0, 30.0], [150.0, 150.0, 40.0], [200.0, 0.0, 35.0]])
    vm = mission_for_vehicle(_sloped_plan(origin, path), 0)
    # Home ground at x = 100 is 5 m; landing ground at x = 200 is 10 m.
    assert vm.mission[0].z_m == pytest.approx(105.0)
    assert [it.z_m for it in vm.mission[3:6]] == pytest.approx([25.0, 35.0, 30.0])
    assert vm.mission[-1].z_m == pytest.approx(5.0)
    # Rally at the base station (0, 0), ground 0 m: cruise 30 m local is 25 m above home.
    (rally,) = vm.rally
    assert (int(rally.command), rally.frame, rally.mission_type, rally.z_m) == \
        (Command.NAV_RALLY_POINT, Frame.GLOBAL_RELATIVE_ALT_INT, MissionType.RALLY, 25.0)
    assert (rally.x_lat_deg, rally.y_lon_deg) == pytest.approx((10.0, 20.0), abs=1e-12)


def test_geodesy_against_hand_worked_ellipsoid_radii() -> None:
    origin = Origin(47.397742, 8.545594, 488.0)
    phi = math.radians(origin.lat_deg)
    w = 1 - WGS84_E2 * math.sin(phi) ** 2
    # Radii of curvature at the origin's height: the local plane touches the earth there.
    n_m = WGS84_A_M / math.sqrt(w) + origin.alt_amsl_m  # prime vertical
    m_m = WGS84_A_M * (1 - WGS84_E2) / w ** 1.5 + origin.alt_amsl_m  # meridian
    lat, lon = local_to_geodetic(np.array([0.0, 1000.0]), np.array([1000.0, 0.0]), origin)
    # 1 km north: along the meridian.
    assert (lat[0] - origin.lat_deg) * math.radians(1) * m_m == pytest.approx(1000.0, abs=0.01)
    # 1 km east: along the parallel, and the tangent plane drifts d^2 tan(phi) / 2N south.
    dlon_m = math.radians(lon[1] - origin.lon_deg) * n_m * math.cos(phi)
    assert dlon_m == pytest.approx(1000.0, abs=0.01)
    drift_m = (origin.lat_deg - lat[1]) * math.radians(1) * m_m
    assert drift_m == pytest.approx(1000.0 ** 2 * math.tan(phi) / (2 * n_m), abs=0.005)


def test_geodetic_to_local_inverts_local_to_geodetic_far_from_the_origin() -> None:
    origin = Origin(-33.9, 151.2, 20.0)
    x = np.array([0.0, 5000.0, -20000.0, 50000.0])
    y = np.array([0.0, -3000.0, 40000.0, 50000.0])
    bx, by = geodetic_to_local(*local_to_geodetic(x, y, origin), origin)
    assert np.max(np.abs(bx - x)) < 1e-6 and np.max(np.abs(by - y)) < 1e-6


@pytest.mark.parametrize("altitude_frame", ["relative", "amsl"])
@pytest.mark.parametrize("end", ["land", "rtl"])
def test_path_mission_path_round_trip_through_the_codec(altitude_frame: str, end: str) -> None:
    plan = _paper_plan()
    vm = mission_for_vehicle(plan, 0, altitude_frame=altitude_frame, end=end)
    codec = Codec()
    wire = b"".join(codec.encode(MissionItemMessage(Address(255, 190, 1, 1), it))
                    for it in vm.mission)
    items = [m.item for m in Codec(1, 1).decode(wire)]
    home_z = float(plan.area.terrain.height_at(500.0, 0.0))
    back = mission_to_path(items, plan.area.origin, home_z)
    assert back.shape == PATH.shape
    assert np.max(np.abs(back - PATH)) < 0.1
    # Before quantisation the round trip is exact to the micrometre.
    assert np.max(np.abs(mission_to_path(vm.mission, plan.area.origin, home_z) - PATH)) < 1e-6


@settings(max_examples=60, deadline=None)
@given(lat=st.floats(-70, 70), lon=st.floats(-179, 179), alt=st.floats(-100, 4000),
       points=st.lists(st.tuples(st.floats(0, 200), st.floats(0, 200), st.floats(12, 110)),
                       min_size=1, max_size=12),
       altitude_frame=st.sampled_from(["relative", "amsl"]))
def test_round_trip_over_random_paths_and_origins(lat: float, lon: float, alt: float,
                                                  points: list, altitude_frame: str) -> None:
    origin = Origin(lat, lon, alt)
    path = np.asarray(points, dtype=float)
    plan = _sloped_plan(origin, path)
    vm = mission_for_vehicle(plan, 0, altitude_frame=altitude_frame)
    home_z = float(plan.area.terrain.height_at(path[0, 0], path[0, 1]))
    codec = Codec()
    wire = b"".join(codec.encode(MissionItemMessage(Address(255, 190, 1, 1), it))
                    for it in vm.mission)
    items = [m.item for m in Codec(1, 1).decode(wire)]
    back = mission_to_path(items, origin, home_z)
    # 1e7 quantisation is 1.1 cm of latitude; float32 altitude a few mm at 4 km.
    assert np.max(np.abs(back - path)) < 0.1


def test_fence_polygons_and_their_inverse() -> None:
    plan = _paper_plan()
    fence = mission_for_vehicle(plan, 0).fence
    zones = plan.area.zones
    assert len(fence) == 4 + 4 * len(zones)
    assert [it.seq for it in fence] == list(range(len(fence)))
    assert all(it.mission_type == MissionType.FENCE and it.frame == Frame.GLOBAL
               and it.param1 == 4.0 for it in fence)
    polygons = fence_to_polygons(fence)
    assert [inc for inc, _ in polygons] == [True, False, False, False]
    origin = plan.area.origin
    expected = [((0, 0), (1000, 0), (1000, 1000), (0, 1000))] + [z.polygon_m for z in zones]
    for (_, vertices), want in zip(polygons, expected, strict=True):
        lat, lon = np.array(vertices).T
        x, y = geodetic_to_local(lat, lon, origin)
        assert np.allclose(np.column_stack([x, y]), np.asarray(want, float), atol=1e-6)


def test_fence_with_a_closed_ring_drops_the_repeated_vertex() -> None:
    area = paper_20x20().area
    closed = Zone("tri", ((300.0, 300.0), (400.0, 300.0), (350.0, 400.0), (300.0, 300.0)))
    area = Area(area.rows, area.cols, area.cell_size_m, area.terrain, (closed,),
                area.base_station_m, area.origin, area.constraints)
    fence = mission_for_vehicle(Plan(area, [VehiclePlan("v", 0.0, PATH)], "hand"), 0).fence
    assert [it.param1 for it in fence[4:]] == [3.0, 3.0, 3.0]


def test_fence_to_polygons_refuses_inconsistent_counts() -> None:
    fence = mission_for_vehicle(_paper_plan(), 0).fence
    with pytest.raises(ConversionError, match="seq 4"):
        fence_to_polygons(fence[:6])
    with pytest.raises(ConversionError, match="vertex count"):
        fence_to_polygons([fence[0].__class__(0, Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                              Frame.GLOBAL, param1=2.0)] * 2)
    with pytest.raises(ConversionError, match="not a polygon vertex"):
        fence_to_polygons(mission_for_vehicle(_paper_plan(), 0).rally)


def test_bad_arguments_are_refused() -> None:
    plan = _paper_plan()
    with pytest.raises(ConversionError, match="altitude_frame"):
        mission_for_vehicle(plan, 0, altitude_frame="terrain")
    with pytest.raises(ConversionError, match="end"):
        mission_for_vehicle(plan, 0, end="loiter")
    with pytest.raises(ConversionError, match="index 2"):
        mission_for_vehicle(plan, 2)
    bad = Plan(plan.area, [VehiclePlan("v", 0.0, np.array([[1.0, 2.0, np.nan]]))], "hand")
    with pytest.raises(ConversionError, match="NaN"):
        mission_for_vehicle(bad, 0)


def test_mission_to_path_refuses_terrain_frames() -> None:
    item = mission_for_vehicle(_paper_plan(), 0).mission[3]
    with pytest.raises(ConversionError, match="frame 10"):
        mission_to_path([item.__class__(3, 16, Frame.GLOBAL_TERRAIN_ALT)],
                        Origin(), 0.0)
    assert mission_to_path([], Origin(), 0.0).shape == (0, 3)
