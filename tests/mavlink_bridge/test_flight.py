"""A whole flight: the paper-20x20 plan uploaded to 4 mock vehicles, flown, and verified.

Time scale 40: the longest sortie (about 4 km at 10 m/s plus climb and a 1 m/s landing,
some 470 s of flight) takes about 12 s of wall time. Up to time scale 50 the mock reports
GLOBAL_POSITION_INT every 0.2 s of simulated time, 2 m apart at 10 m/s (above 50 it thins
them to keep the socket rate bounded). A polyline through samples 2 m apart cuts a corner by
at most 1 m, while the plan's worst cell centre lies 35.4 m from its path, 4.6 m inside
the 40 m sensor radius, so full coverage of the flown tracks is a fair demand. ArduCopter
disarms 10 simulated seconds after arming without take-off: 0.25 s of wall time here, far
more than the three loopback round trips from arming to MISSION_START.
"""

from __future__ import annotations

import asyncio
import time
from typing import Any

import numpy as np
import pytest

from mavlink_bridge.convert import local_to_geodetic, mission_for_vehicle
from mavlink_bridge.upload import VehicleTarget, start_missions, upload_plan
from mavlink_bridge.watch import FlownTrack, VehicleProgress, flown_plan_document, watch_missions
from planner.pso_planner import PlannerSettings, plan_pso
from planner.scenarios import scenario
from planner.verify import verify_plan
from sitl_mock.fleet import Fleet

TIME_SCALE = 40.0
SAMPLE_PERIOD_S = 0.2  # simulated seconds between positions at TIME_SCALE <= 50


@pytest.mark.socket
def test_paper_plan_flown_by_four_mock_vehicles_covers_every_cell() -> None:
    s = scenario("paper-20x20")
    plan = plan_pso(s.area, s.vehicles, settings=PlannerSettings.build(particles=32,
                                                                       iterations=40), seed=1)
    assert verify_plan(plan.to_json()).coverage == 1.0
    origin = plan.area.origin
    # Each mock vehicle stands on its take-off site (the first path point's ground).
    homes = []
    for v in plan.vehicles:
        x_m, y_m = float(v.path_m[0][0]), float(v.path_m[0][1])
        lat, lon = local_to_geodetic(x_m, y_m, origin)
        ground_m = float(plan.area.terrain.height_at(np.array([x_m]), np.array([y_m]))[0])
        homes.append((float(lat), float(lon), origin.alt_amsl_m + ground_m))
    progress: list[VehicleProgress] = []

    async def scenario_run() -> tuple[dict[str, FlownTrack], float]:
        async with Fleet(4, 0, time_scale=TIME_SCALE, homes=homes) as fleet:
            targets = [VehicleTarget(v.id, fleet.urls[k], k + 1)
                       for k, v in enumerate(plan.vehicles)]
            reports = await upload_plan(plan, targets)
            assert [r.ok for r in reports] == [True] * 4, reports
            ready = asyncio.Event()
            watch = asyncio.create_task(watch_missions(
                targets, timeout_s=60.0, progress=progress.append, ready=ready))
            try:
                await asyncio.wait_for(ready.wait(), 10.0)
                started_s = time.monotonic()
                starts = await start_missions(targets)
                assert [r.ok for r in starts] == [True] * 4, starts
                tracks = await watch
            finally:
                watch.cancel()
            flight_s = time.monotonic() - started_s
            for k in range(1, 5):
                assert not fleet.state(k).armed and not fleet.state(k).airborne
            return tracks, flight_s

    tracks, flight_s = asyncio.run(asyncio.wait_for(scenario_run(), 120.0))
    assert sorted(tracks) == [v.id for v in plan.vehicles]
    for k, v in enumerate(plan.vehicles):
        track = tracks[v.id]
        assert track.completed
        # Every item after home reached, once each, in order; the last on touchdown.
        n_items = len(mission_for_vehicle(plan, k).mission)
        assert track.items_reached == tuple(range(1, n_items)), v.id
        gaps_s = np.diff(track.times_s)
        assert np.all(gaps_s > 0)
        # No position lost on loopback: one every SAMPLE_PERIOD_S of simulated time.
        assert float(gaps_s.max()) <= SAMPLE_PERIOD_S + 1e-3, v.id
    doc: dict[str, Any] = flown_plan_document(plan, tracks)
    report = verify_plan(doc)
    assert report.coverage == 1.0, report.summary_lines()
    assert report.uncovered_cells == ()
    assert report.count("zone") == 0, report.summary_lines()
    # The base station sits on the area's edge (y = 0): reported positions, quantised to
    # 1e-7 degrees (about 1 cm), may land a hair outside it, never more.
    xy = np.concatenate([np.asarray(v["path_m"])[:, :2] for v in doc["vehicles"]])
    side_m = plan.area.cols * plan.area.cell_size_m
    assert xy.min() >= -0.02 and xy.max() <= side_m + 0.02
    # The flown path is the planned one: each vehicle's length within 2 %.
    planned = {st.id: st.length_2d_m for st in verify_plan(plan.to_json()).vehicles}
    for st in report.vehicles:
        assert abs(st.length_2d_m - planned[st.id]) <= 0.02 * planned[st.id], st
    assert progress and progress[-1].completed
    assert flight_s < 60.0
    print(f"flight {flight_s:.1f} s wall, samples "
          f"{ {v: len(t.times_s) for v, t in tracks.items()} }, coverage {report.coverage}")
