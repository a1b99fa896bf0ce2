"""An independent GCS implementation (MAVSDK's MissionRaw) against the mock autopilot."""

from __future__ import annotations

import mavsdk
import pytest
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from sitl_raw_gcs import FleetThread

from sitl_mock.fleet import DEFAULT_HOME, Fleet

pytestmark = pytest.mark.socket
LAT, LON, _ = DEFAULT_HOME


@pytest.mark.parametrize("flavour,frame_back", [("ardupilot", 3), ("px4", 6)])
def test_mavsdk_uploads_and_downloads_1000_items(flavour: str, frame_back: int) -> None:
    items = [MissionItem(i, 6 if i else 0, 16, 1 if i == 0 else 0, 1, 0.0, 0.0, 0.0, 0.0,
                         round((LAT + i * 1e-5) * 1e7), round(LON * 1e7), 10.0 + i % 50, 0)
             for i in range(1000)]
    with FleetThread(Fleet(1, 0, flavour=flavour)) as ft:
        gcs = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
            mavsdk.ComponentType.GROUND_STATION))
        try:
            url = ft.fleet.urls[0].replace("tcp:", "tcpout://")
            assert gcs.add_any_connection(url) == mavsdk.ConnectionResult.SUCCESS
            system = gcs.first_autopilot(5.0)
            assert system is not None
            raw = MissionRaw(system)
            raw.upload_mission(items)  # raises MissionRawError unless the vehicle accepted
            got = raw.download_mission()
        finally:
            gcs.destroy()
        assert len(got) == 1000
        for sent, back in zip(items[1:], got[1:], strict=True):
            assert (back.seq, back.command, back.frame, back.x, back.y, back.z) == (
                sent.seq, 16, frame_back, sent.x, sent.y, sent.z)
        assert len(ft.state(1).mission) == 1000
