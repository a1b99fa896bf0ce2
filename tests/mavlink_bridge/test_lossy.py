"""Everything the bridge transfers still arrives intact with 20 % of packets lost both ways."""

from __future__ import annotations

import pytest
from memory_vehicle import lossy_link
from test_transfer import US, make_items
from test_upload import plan_doc, run

from mavlink_bridge.mission import MissionType
from mavlink_bridge.transfer import DownloadTransfer, TransferState, UploadTransfer
from mavlink_bridge.upload import VehicleTarget, upload_plan
from planner.plan import Plan
from sitl_mock.fleet import Fleet
from sitl_mock.link import Faults


@pytest.mark.parametrize("seed", [3, 4])
def test_thousand_items_round_trip_at_twenty_percent_loss(seed: int) -> None:
    """A 1,000-item mission goes up and comes back identical through a lossy link."""
    link = lossy_link(seed, drop=0.2, duplicate=0.05, reorder=0.05)
    items = make_items(1000)
    up = UploadTransfer(US, MissionType.MISSION, items, timeout_s=1.0, retries=10,
                        min_timeout_s=0.05)
    link.run(up, max_ticks=200_000)
    assert up.state is TransferState.DONE, up.error
    down = DownloadTransfer(US, MissionType.MISSION, timeout_s=0.25, retries=10,
                            min_timeout_s=0.05)
    link.run(down, max_ticks=200_000)
    assert down.state is TransferState.DONE, down.error
    assert down.items == up.items
    assert up.stats.retries > 0 and down.stats.retries > 0


@pytest.mark.socket
def test_four_vehicles_mission_fence_rally_at_twenty_percent_loss() -> None:
    """Four mock vehicles at once over lossy TCP: every list uploaded and verified by download."""
    plan = Plan.from_json(plan_doc(4, 12, zones=True))

    async def scenario() -> None:
        async with Fleet(4, 0, faults=Faults(loss=0.2, seed=11)) as fleet:
            targets = [VehicleTarget(f"uav{k}", fleet.urls[k - 1], k) for k in (1, 2, 3, 4)]
            reports = await upload_plan(plan, targets, discover_timeout_s=8.0)
            assert [r.ok for r in reports] == [True] * 4, reports
            for k, r in enumerate(reports, start=1):
                state = fleet.state(k)
                # home + take-off + speed + 12 waypoints + land; area inclusion (4) and the
                # zone exclusion (4); one rally point.
                assert (r.mission_items, r.fence_items, r.rally_items) == (16, 8, 1)
                assert len(state.mission) == 16 and len(state.fence) == 8
                assert len(state.rally) == 1
            assert sum(r.retries for r in reports) > 0
            lost = sum(s.incoming.lost + s.outgoing.lost for s in fleet.servers)
            assert lost > 0

    run(scenario(), timeout_s=90.0)
