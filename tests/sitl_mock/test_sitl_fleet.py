"""Many vehicles in one process, and a mission flown end to end over a socket."""

from __future__ import annotations

import math
import socket

import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2
from sitl_raw_gcs import FleetThread, item_int

from sitl_mock.fleet import DEFAULT_HOME, Fleet

pytestmark = pytest.mark.socket
LAT, LON, ALT = DEFAULT_HOME


def _consecutive_free_ports(n: int) -> int:
    """A base port with n free TCP ports after it (checked now; a race is retried by callers)."""
    for _ in range(50):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            base = probe.getsockname()[1]
        if base + n > 65535:
            continue
        socks = []
        try:
            for p in range(base, base + n):
                s = socket.socket()
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no run of free ports")


def _offset(north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude this far from the default home."""
    lat, lon, _ = pymap3d.enu2geodetic(east_m, north_m, 0.0, LAT, LON, ALT)
    return float(lat), float(lon)


def test_four_vehicles_on_four_consecutive_ports(gcs_for) -> None:
    base = _consecutive_free_ports(4)
    with FleetThread(Fleet(4, base)) as ft:
        assert ft.fleet.ports == (base, base + 1, base + 2, base + 3)
        assert ft.fleet.urls[2] == f"tcp:127.0.0.1:{base + 2}"
        clients = [gcs_for(url) for url in ft.fleet.urls]
        for k, g in enumerate(clients, start=1):
            assert g.expect("HEARTBEAT").get_srcSystem() == k
            items = [item_int(0, 16, target=k)] + [
                item_int(i, 16, LAT, LON, 10.0 * k + i, target=k) for i in range(1, k + 1)]
            assert g.upload(k, items)[0] == mavlink2.MAV_MISSION_ACCEPTED
        for k, g in enumerate(clients, start=1):
            got = g.download(k)
            assert [m.z for m in got[1:]] == [10.0 * k + i for i in range(1, k + 1)]
            assert {m.get_srcSystem() for m in got} == {k}
            assert ft.state(k).mission[1:] == ft.call(
                lambda k=k: ft.fleet.vehicle(k).server.items()[1:])


def test_port_in_use_fails_start_and_releases_the_others() -> None:
    base = _consecutive_free_ports(3)
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", base + 2))
        busy.listen()
        fleet = Fleet(3, base)
        with pytest.raises(OSError), FleetThread(fleet):
            pass
    # The two ports bound before the failure were closed again.
    with socket.socket() as s1, socket.socket() as s2:
        s1.bind(("127.0.0.1", base))
        s2.bind(("127.0.0.1", base + 1))


@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_four_vehicles_share_one_port_told_apart_by_sysid(transport: str, gcs_for) -> None:
    with FleetThread(Fleet(4, 0, transport=transport, shared_port=True)) as ft:
        assert len(set(ft.fleet.urls)) == 1
        g = gcs_for(ft.fleet.urls[0])
        g.send(mavlink2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        heard = {m.get_srcSystem() for m in g.collect(1.2) if m.get_type() == "HEARTBEAT"}
        assert heard == {1, 2, 3, 4}
        assert g.command(3, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert [ft.state(k).armed for k in (1, 2, 3, 4)] == [False, False, True, False]
        items = [item_int(0, 16, target=2), item_int(1, 16, LAT, LON, 42.0, target=2)]
        assert g.upload(2, items)[0] == 0
        assert [len(ft.state(k).mission) for k in (1, 2, 3, 4)] == [1, 2, 1, 1]


def test_short_mission_flown_end_to_end_under_time_scale(gcs_for) -> None:
    wps = [_offset(60, 0), _offset(60, 60), _offset(0, 60)]
    items = [item_int(0, 16, LAT, LON, 0),
             item_int(1, 22, 0, 0, 15),
             item_int(2, 178, params=(1, 12, -1, 0), frame=2),
             *[item_int(3 + i, 16, lat, lon, 15, params=(0, 2, 0, 0))
               for i, (lat, lon) in enumerate(wps)],
             item_int(6, 21, *wps[-1], 0)]
    with FleetThread(Fleet(1, 0, time_scale=50.0)) as ft:
        g = gcs_for(ft.fleet.urls[0])
        assert g.upload(1, items)[0] == 0
        assert g.set_mode(1, 4) == 0  # GUIDED
        assert g.command(1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert g.set_mode(1, 3) == 0  # AUTO
        assert g.command(1, mavlink2.MAV_CMD_MISSION_START) == 0
        # ~5 s climb, ~15 s of legs, 15 s descent: about 0.8 s of wall time at x50.
        done = g.expect("MISSION_CURRENT", lambda m: m.mission_state == 5, timeout_s=8.0)
        g.collect(0.1)
        assert (done.seq, done.total) == (6, 6)
        reached = [m.seq for m in g.seen if m.get_type() == "MISSION_ITEM_REACHED"]
        assert reached == [1, 2, 3, 4, 5, 6]
        states = [m.mission_state for m in g.seen if m.get_type() == "MISSION_CURRENT"]
        assert 3 in states and states[-1] == 5
        track = [m for m in g.seen if m.get_type() == "GLOBAL_POSITION_INT"]
        for lat, lon in wps:
            closest = min(math.hypot(*pymap3d.geodetic2enu(
                p.lat / 1e7, p.lon / 1e7, p.alt / 1000, lat, lon, ALT + 15)) for p in track)
            assert closest <= 2.0
        assert max(p.relative_alt for p in track) == 15000
        st = ft.state(1)
        assert not st.armed and st.mission_state == 5 and st.sim_time_s > 30
        hb = g.expect("HEARTBEAT")
        assert not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        home = g.download(1)[0]
        assert (home.frame, home.x, home.y, home.z) == (0, round(LAT * 1e7), round(LON * 1e7),
                                                        ALT)


def test_auto_without_mission_start_disarms_after_10_sim_seconds(gcs_for) -> None:
    with FleetThread(Fleet(1, 0, time_scale=20.0)) as ft:
        g = gcs_for(ft.fleet.urls[0])
        assert g.upload(1, [item_int(0, 16), item_int(1, 22, 0, 0, 10)])[0] == 0
        assert g.command(1, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        assert g.set_mode(1, 3) == 0
        g.collect(0.25)  # 5 s of simulation
        st = ft.state(1)
        assert st.armed and st.alt_rel_m == 0.0
        disarmed = g.expect("HEARTBEAT", lambda m: not m.base_mode & 128, timeout_s=3.0)
        assert disarmed.custom_mode == 3  # still AUTO, never left the ground
        assert ft.state(1).alt_rel_m == 0.0


def test_fleet_rejects_bad_arguments() -> None:
    with pytest.raises(ValueError, match="vehicles"):
        Fleet(0, 0)
    with pytest.raises(ValueError, match="transport"):
        Fleet(1, 0, transport="serial")
    with pytest.raises(ValueError, match="32 bytes"):
        Fleet(1, 0, signing_key=b"short")
    with pytest.raises(ValueError, match="ports"):
        Fleet(4, 65534)
