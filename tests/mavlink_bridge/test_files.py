"""QGroundControl .plan and Mission Planner .waypoints files: round trips, hand files, MAVSDK."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from mavlink_bridge.codec import Codec
from mavlink_bridge.convert import VehicleMission, mission_for_vehicle
from mavlink_bridge.files import (
    MissionFileError,
    export_qgc_plan,
    export_waypoints,
    import_qgc_plan,
    import_waypoints,
)
from mavlink_bridge.messages import Address, Heartbeat
from mavlink_bridge.mission import Command, Frame, MissionItem, MissionType
from planner.plan import Plan, VehiclePlan
from planner.scenarios import paper_20x20

PATH = np.array([[500.0, 0.0, 40.0], [500.0, 200.0, 45.0], [800.0, 900.0, 50.0],
                 [100.0, 50.0, 40.0]])
TWIN = {Frame.GLOBAL_INT: Frame.GLOBAL, Frame.GLOBAL_RELATIVE_ALT_INT: Frame.GLOBAL_RELATIVE_ALT,
        Frame.GLOBAL_TERRAIN_ALT_INT: Frame.GLOBAL_TERRAIN_ALT}


def _mission(**kwargs: str) -> VehicleMission:
    plan = Plan(paper_20x20().area, [VehiclePlan("uav1", 0.0, PATH)], "hand")
    return mission_for_vehicle(plan, 0, **kwargs)


def _home(vm: VehicleMission) -> tuple[float, float, float]:
    h = vm.mission[0]
    return (h.x_lat_deg, h.y_lon_deg, h.z_m)


@pytest.mark.parametrize("kwargs", [{}, {"altitude_frame": "amsl", "end": "rtl"}])
def test_qgc_plan_round_trip(kwargs: dict) -> None:
    vm = _mission(**kwargs)
    doc = export_qgc_plan(vm, _home(vm), 10.0)
    text = json.dumps(doc, allow_nan=False)  # valid JSON: no NaN slipped through
    assert import_qgc_plan(json.loads(text), "uav1") == vm


def test_qgc_plan_layout() -> None:
    vm = _mission()
    doc = export_qgc_plan(vm, (47.1, 8.2, 500.0), 12.0, firmware="px4")
    assert (doc["fileType"], doc["version"], doc["groundStation"]) == ("Plan", 1,
                                                                        "QGroundControl")
    m = doc["mission"]
    assert (m["version"], m["firmwareType"], m["vehicleType"], m["cruiseSpeed"],
            m["hoverSpeed"], m["plannedHomePosition"]) == (2, 12, 2, 12.0, 12.0,
                                                           [47.1, 8.2, 500.0])
    assert len(m["items"]) == len(vm.mission) - 1  # home lives in plannedHomePosition
    takeoff, speed = m["items"][0], m["items"][1]
    assert (takeoff["command"], takeoff["frame"], takeoff["doJumpId"], takeoff["AltitudeMode"],
            takeoff["AMSLAltAboveTerrain"], takeoff["type"], takeoff["autoContinue"]) == \
        (22, 6, 1, 1, None, "SimpleItem", True)
    assert takeoff["params"][4:] == [vm.mission[1].x_lat_deg, vm.mission[1].y_lon_deg,
                                     vm.mission[1].z_m]
    assert takeoff["Altitude"] == vm.mission[1].z_m
    assert speed["params"] == [1.0, 10.0, -1.0, 0.0, 0.0, 0.0, 0.0]
    assert "AltitudeMode" not in speed
    fence = doc["geoFence"]
    assert (fence["version"], fence["circles"]) == (2, [])
    assert [p["inclusion"] for p in fence["polygons"]] == [True, False, False, False]
    assert all(p["version"] == 1 and len(p["polygon"]) == 4 for p in fence["polygons"])
    assert doc["rallyPoints"] == {"version": 2, "points": [[vm.rally[0].x_lat_deg,
                                                            vm.rally[0].y_lon_deg,
                                                            vm.rally[0].z_m]]}


def test_nan_params_are_null_in_the_plan_and_nan_again_after_import() -> None:
    vm = _mission()
    wp = vm.mission[3]
    nan_wp = MissionItem(wp.seq, wp.command, wp.frame, wp.param1, wp.param2, wp.param3,
                         math.nan, wp.x_lat_deg, wp.y_lon_deg, wp.z_m)
    vm = VehicleMission("v", vm.mission[:3] + (nan_wp,) + vm.mission[4:], (), ())
    doc = export_qgc_plan(vm, _home(vm), 10.0)
    assert doc["mission"]["items"][2]["params"][3] is None
    assert math.isnan(import_qgc_plan(doc).mission[3].param4)


HAND_PLAN = """{
  "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
  "mission": {"version": 2, "firmwareType": 3, "vehicleType": 2, "cruiseSpeed": 15,
    "hoverSpeed": 5, "plannedHomePosition": [47.3977507, 8.5456074, 488],
    "items": [
      {"AMSLAltAboveTerrain": null, "Altitude": 16, "AltitudeMode": 1, "autoContinue": true,
       "command": 22, "doJumpId": 1, "frame": 3,
       "params": [0, 0, 0, null, 47.3977507, 8.5456074, 16], "type": "SimpleItem"},
      {"autoContinue": true, "command": 20, "doJumpId": 2, "frame": 2,
       "params": [0, 0, 0, 0, 0, 0, 0], "type": "SimpleItem"}]},
  "geoFence": {"version": 2, "circles": [],
    "polygons": [{"inclusion": false, "version": 1,
                  "polygon": [[47.1, 8.1], [47.2, 8.1], [47.2, 8.2]]}]},
  "rallyPoints": {"version": 2, "points": [[47.3, 8.3, 30]]}
}"""


def test_hand_written_qgc_plan() -> None:
    vm = import_qgc_plan(json.loads(HAND_PLAN))
    home, takeoff, rtl = vm.mission
    assert home == MissionItem(0, Command.NAV_WAYPOINT, Frame.GLOBAL, x_lat_deg=47.3977507,
                               y_lon_deg=8.5456074, z_m=488.0)
    assert (takeoff.seq, takeoff.command, takeoff.frame, takeoff.z_m) == (1, 22, 3, 16.0)
    assert math.isnan(takeoff.param4)
    assert (rtl.seq, rtl.command, rtl.frame) == (2, 20, 2)
    assert [(it.command, it.param1, it.x_lat_deg, it.mission_type) for it in vm.fence] == \
        [(5002, 3.0, 47.1, MissionType.FENCE), (5002, 3.0, 47.2, MissionType.FENCE),
         (5002, 3.0, 47.2, MissionType.FENCE)]
    assert vm.rally == (MissionItem(0, Command.NAV_RALLY_POINT, Frame.GLOBAL_RELATIVE_ALT_INT,
                                    x_lat_deg=47.3, y_lon_deg=8.3, z_m=30.0,
                                    mission_type=MissionType.RALLY),)


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d.update(fileType="Mission"), "fileType"),
    (lambda d: d.update(version=2), r"plan\.version is 2"),
    (lambda d: d["mission"].pop("plannedHomePosition"), "plannedHomePosition is missing"),
    (lambda d: d["mission"]["items"][1].update(type="ComplexItem"), r"items\[1\]\.type"),
    (lambda d: d["mission"]["items"][0]["params"].pop(), r"items\[0\]\.params must hold 7"),
    (lambda d: d["mission"]["items"][0]["params"].__setitem__(4, "north"),
     r"items\[0\]\.params\[4\] must be a number"),
    (lambda d: d["mission"]["items"][0].update(command=True), r"items\[0\]\.command"),
    (lambda d: d["geoFence"]["polygons"][0]["polygon"].pop(), "at least 3 vertices"),
    (lambda d: d["rallyPoints"]["points"][0].pop(), r"rallyPoints\.points\[0\]"),
    (lambda d: d["geoFence"].update(version=1), r"geoFence\.version is 1"),
])
def test_bad_qgc_plans_name_the_field(mutate: Callable[[dict], object], message: str) -> None:
    doc = json.loads(HAND_PLAN)
    mutate(doc)
    with pytest.raises(MissionFileError, match=message):
        import_qgc_plan(doc)


def test_waypoints_round_trip_is_exact() -> None:
    for vm in (_mission(), _mission(altitude_frame="amsl", end="rtl")):
        assert import_waypoints(export_waypoints(vm.mission)) == vm.mission


HAND_WAYPOINTS = (
    "QGC WPL 110\n"
    "0\t1\t0\t16\t0\t0\t0\t0\t-35.363262\t149.165237\t584.09\t1\n"
    "1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t-35.36\t149.16\t20.0\t1\n"
    "\n"
    "2\t0\t3\t16\t0\t2\t0\tNaN\t-35.3612\t149.1621\t30\t1\r\n"
    "3\t0\t2\t178\t1\t10\t-1\t0\t0\t0\t0\t1\n"
)


def test_hand_written_waypoints() -> None:
    items = import_waypoints(HAND_WAYPOINTS)
    assert [it.seq for it in items] == [0, 1, 2, 3]
    assert items[0] == MissionItem(0, 16, 0, x_lat_deg=-35.363262, y_lon_deg=149.165237,
                                   z_m=584.09, current=1)
    assert (items[1].command, items[1].frame, items[1].z_m) == (22, 3, 20.0)
    assert (items[2].param2, items[2].x_lat_deg, items[2].y_lon_deg) == (2.0, -35.3612,
                                                                         149.1621)
    assert math.isnan(items[2].param4)
    assert (items[3].command, items[3].frame, items[3].param2, items[3].param3) == \
        (178, 2, 10.0, -1.0)
    lines = export_waypoints(items[:1]).splitlines()
    assert lines == ["QGC WPL 110", "0\t1\t0\t16\t0.0\t0.0\t0.0\t0.0\t-35.363262\t149.165237"
                     "\t584.09\t1"]


@pytest.mark.parametrize("text, message", [
    ("QGC WPL 100\n", "line 1: expected the header"),
    ("", "line 1"),
    ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t3\n", "line 2: expected 12"),
    ("QGC WPL 110\n1\t0\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "line 2: index 1, expected 0"),
    ("QGC WPL 110\n0\t0\tX\t16\t0\t0\t0\t0\t1\t2\t3\t1\n", "line 2: frame 'X'"),
    ("QGC WPL 110\n0\t0\t0\t16\t0\t0\t0\t0\t1\t2\t3\t1\n1\t0\t0\t16\t0\t0\t0\t0\tlat\t2\t3\t1\n",
     "line 3: latitude 'lat'"),
])
def test_bad_waypoints_name_the_line(text: str, message: str) -> None:
    with pytest.raises(MissionFileError, match=message):
        import_waypoints(text)


def test_export_waypoints_refuses_gaps_and_infinity() -> None:
    vm = _mission()
    with pytest.raises(MissionFileError, match="seq"):
        export_waypoints(vm.mission[1:])
    bad = (MissionItem(0, 16, 0, z_m=math.inf),)
    with pytest.raises(MissionFileError, match="infinite"):
        export_waypoints(bad)


# --- interop with MAVSDK's importers ---

MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12


@pytest.fixture
def mavsdk_mission_raw(request: pytest.FixtureRequest) -> Iterator[object]:
    """A MAVSDK MissionRaw plugin on a system seen through a raw:// link (no socket)."""
    import mavsdk
    from mavsdk.plugins.mission_raw import MissionRaw

    sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
        mavsdk.ComponentType.GROUND_STATION))
    try:
        assert sdk.add_any_connection("raw://") == mavsdk.ConnectionResult.SUCCESS
        heartbeat = Codec(1, 1).encode(Heartbeat(Address(1, 1, 0, 0), 2, request.param, 0, 0, 3))
        sdk.pass_received_raw_bytes(heartbeat)
        system = sdk.first_autopilot(3.0)
        assert system is not None
        yield MissionRaw(system)
    finally:
        sdk.destroy()


def _same(ours: MissionItem, theirs: object, allow_twin: bool = False) -> None:
    frame = ours.frame
    their_frame = theirs.frame  # type: ignore[attr-defined]
    if allow_twin:
        frame, their_frame = TWIN.get(frame, frame), TWIN.get(their_frame, their_frame)
    assert (theirs.seq, theirs.command, their_frame) == (ours.seq, ours.command, frame)  # type: ignore[attr-defined]
    if ours.frame in (0, 3, 5, 6):
        assert abs(theirs.x / 1e7 - ours.x_lat_deg) <= 1e-7  # type: ignore[attr-defined]
        assert abs(theirs.y / 1e7 - ours.y_lon_deg) <= 1e-7  # type: ignore[attr-defined]
    assert theirs.z == pytest.approx(ours.z_m, abs=0.01)  # type: ignore[attr-defined]
    for k in (1, 2, 3, 4):
        assert getattr(theirs, f"param{k}") == pytest.approx(getattr(ours, f"param{k}"),
                                                             abs=1e-6)


@pytest.mark.parametrize("mavsdk_mission_raw", [MAV_AUTOPILOT_ARDUPILOTMEGA], indirect=True)
def test_mavsdk_loads_our_qgc_plan(mavsdk_mission_raw: object) -> None:
    vm = _mission()
    text = json.dumps(export_qgc_plan(vm, _home(vm), 10.0))
    data = mavsdk_mission_raw.import_qgroundcontrol_mission_from_string(text)  # type: ignore[attr-defined]
    # For ArduPilot MAVSDK puts plannedHomePosition back at seq 0, as GLOBAL_INT.
    assert len(data.mission_items) == len(vm.mission)
    for ours, theirs in zip(vm.mission, data.mission_items, strict=True):
        _same(ours, theirs, allow_twin=ours.seq == 0)
    assert len(data.geofence_items) == len(vm.fence)
    for ours, theirs in zip(vm.fence, data.geofence_items, strict=True):
        _same(ours, theirs)
        assert theirs.mission_type == MissionType.FENCE
    (rally,) = data.rally_items
    # MAVSDK writes the non-INT twin for rally points; ArduPilot accepts both.
    _same(vm.rally[0], rally, allow_twin=True)


@pytest.mark.parametrize("mavsdk_mission_raw", [MAV_AUTOPILOT_PX4], indirect=True)
def test_mavsdk_loads_our_waypoints_file(mavsdk_mission_raw: object) -> None:
    vm = _mission()
    data = mavsdk_mission_raw.import_mission_planner_mission_from_string(  # type: ignore[attr-defined]
        export_waypoints(vm.mission))
    assert len(data.mission_items) == len(vm.mission)
    for ours, theirs in zip(vm.mission, data.mission_items, strict=True):
        _same(ours, theirs)


@pytest.mark.parametrize("mavsdk_mission_raw", [MAV_AUTOPILOT_ARDUPILOTMEGA], indirect=True)
def test_mavsdk_prepends_its_own_home_to_waypoints_for_ardupilot(
        mavsdk_mission_raw: object) -> None:
    # MAVSDK treats a .waypoints file as having no home line when talking to ArduPilot and
    # inserts a copy of line 0; our items follow it, one seq later.
    vm = _mission()
    data = mavsdk_mission_raw.import_mission_planner_mission_from_string(  # type: ignore[attr-defined]
        export_waypoints(vm.mission))
    assert len(data.mission_items) == len(vm.mission) + 1
    for ours, theirs in zip(vm.mission, data.mission_items[1:], strict=True):
        _same(ours.with_seq(ours.seq + 1), theirs)
