"""The simulated copter, driven with fake clocks and no sockets."""

from __future__ import annotations

import math
from typing import Any

import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_mock.mission_server import Flavour
from sitl_mock.vehicle import Mode, Vehicle, VehicleConfig, px4_custom_mode, px4_mode_parts

GCS = (255, 190)
_enc = mavlink2.MAVLink(None, srcSystem=GCS[0], srcComponent=GCS[1])
_dec = mavlink2.MAVLink(None)
START = (-35.363262, 149.165237, 584.0)


def wire(msg: Any) -> Any:
    """The message as the vehicle would decode it from a GCS's bytes."""
    (decoded,) = _dec.parse_buffer(msg.pack(_enc))
    return decoded


class Sim:
    """A vehicle with a fake clock: wall time is simulation time divided by the scale."""

    def __init__(self, scale: float = 1.0, **config: Any) -> None:
        self.v = Vehicle(VehicleConfig(sysid=1, start=START, **config))
        self.scale = scale
        self.sim_s = 0.0
        self.out: list[Any] = []

    def send(self, msg: Any) -> list[Any]:
        """Deliver one GCS message now; return the replies."""
        replies = self.v.on_message(wire(msg), self.sim_s / self.scale, self.sim_s)
        self.out += replies
        return replies

    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG; return the COMMAND_ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        replies = self.send(mavlink2.MAVLink_command_long_message(1, 1, command, 0, *p))
        (ack,) = [r for r in replies if r.get_type() == "COMMAND_ACK"]
        assert (ack.command, ack.target_system, ack.target_component) == (command, *GCS)
        return ack.result

    def mode(self, custom_mode: int) -> int:
        """DO_SET_MODE with an ArduPilot mode number."""
        return self.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, custom_mode)

    def run_to(self, sim_s: float, step_s: float = 0.05) -> list[Any]:
        """Tick the vehicle up to `sim_s`; return what it sent."""
        got: list[Any] = []
        while self.sim_s < sim_s - 1e-9:
            self.sim_s = min(self.sim_s + step_s, sim_s)
            got += self.v.on_tick(self.sim_s / self.scale, self.sim_s)
        self.out += got
        return got

    def upload(self, items: list[tuple[int, int, float, float, float, tuple]]) -> None:
        """Upload (command, frame, lat, lon, alt, params) items after a home slot."""
        rows = [(16, 0, 0.0, 0.0, 0.0, (0, 0, 0, 0)), *items]
        self.send(mavlink2.MAVLink_mission_count_message(1, 1, len(rows), 0))
        for seq, (cmd, frame, lat, lon, alt, params) in enumerate(rows):
            replies = self.send(mavlink2.MAVLink_mission_item_int_message(
                1, 1, seq, frame, cmd, 0, 1, *params, round(lat * 1e7), round(lon * 1e7), alt))
        assert replies[-1].get_type() == "MISSION_ACK" and replies[-1].type == 0


def of(msgs: list[Any], kind: str) -> list[Any]:
    """The messages of one type."""
    return [m for m in msgs if m.get_type() == kind]


def offset(north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude this far from the start."""
    lat, lon, _ = pymap3d.enu2geodetic(east_m, north_m, 0.0, *START)
    return float(lat), float(lon)


def test_ardupilot_heartbeat_and_modes() -> None:
    s = Sim()
    (hb,) = of(s.run_to(0.05), "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.custom_mode, hb.system_status) == (
        mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0,
        mavlink2.MAV_STATE_STANDBY)
    assert hb.base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    for number, mode in [(4, Mode.GUIDED), (3, Mode.AUTO), (6, Mode.GUIDED), (9, Mode.LAND),
                         (0, Mode.STABILIZE)]:
        expected = mavlink2.MAV_RESULT_FAILED if number == 6 else mavlink2.MAV_RESULT_ACCEPTED
        assert s.mode(number) == expected  # RTL needs a home, which arming sets
        if number != 6:
            assert s.v.heartbeat().custom_mode == number
            assert s.v.state().mode is mode
    assert s.mode(42) == mavlink2.MAV_RESULT_FAILED
    assert s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink2.MAV_RESULT_ACCEPTED
    hb = s.v.heartbeat()
    assert hb.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == mavlink2.MAV_STATE_ACTIVE
    assert s.mode(6) == mavlink2.MAV_RESULT_ACCEPTED


def test_set_mode_message_is_acked_with_its_message_id() -> None:
    s = Sim()
    (ack,) = s.send(mavlink2.MAVLink_set_mode_message(1, 1, 4))
    assert (ack.get_type(), ack.command, ack.result) == ("COMMAND_ACK", 11, 0)
    assert s.v.state().mode is Mode.GUIDED


def test_px4_heartbeat_encodes_main_and_sub_mode() -> None:
    s = Sim(flavour=Flavour.PX4)
    assert s.v.heartbeat().autopilot == mavlink2.MAV_AUTOPILOT_PX4
    assert px4_custom_mode(4, 4) == 0x04040000
    assert px4_mode_parts(0x05040000) == (4, 5)  # sub mode in the top byte
    # PX4's DO_SET_MODE carries the main mode in param2 and the sub mode in param3.
    assert s.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, 4, 4) == mavlink2.MAV_RESULT_ACCEPTED
    assert s.v.heartbeat().custom_mode == 0x04040000
    (ack,) = s.send(mavlink2.MAVLink_set_mode_message(1, 1, px4_custom_mode(4, 3)))
    assert ack.result == 0 and s.v.state().mode is Mode.LOITER
    assert s.command(mavlink2.MAV_CMD_DO_SET_MODE, 1, 9, 9) == mavlink2.MAV_RESULT_FAILED


def test_heartbeat_follows_wall_time_not_simulation_time() -> None:
    s = Sim(scale=50.0, time_scale=50.0)
    got = s.run_to(149.0, step_s=0.5)  # 2.98 s of wall time
    assert len(of(got, "HEARTBEAT")) == 3
    # Telemetry follows simulation time: 5 Hz of positions over ~149 s.
    assert len(of(got, "GLOBAL_POSITION_INT")) == pytest.approx(149 * 5, abs=2)


def test_unknown_command_is_unsupported_and_start_needs_mission_and_arming() -> None:
    s = Sim()
    assert s.command(31337) == mavlink2.MAV_RESULT_UNSUPPORTED
    assert s.command(mavlink2.MAV_CMD_MISSION_START) == mavlink2.MAV_RESULT_FAILED
    s.upload([(22, 3, 0, 0, 10, (0, 0, 0, 0))])
    assert s.command(mavlink2.MAV_CMD_MISSION_START) == mavlink2.MAV_RESULT_FAILED
    s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert s.command(mavlink2.MAV_CMD_MISSION_START) == mavlink2.MAV_RESULT_ACCEPTED
    assert s.v.state().mode is Mode.AUTO  # MISSION_START switches to AUTO itself


def test_auto_alone_does_not_lift_off_and_disarms_after_10_s() -> None:
    s = Sim()
    s.upload([(22, 3, 0, 0, 10, (0, 0, 0, 0))])
    s.run_to(5.0)
    assert s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert s.mode(3) == 0
    s.run_to(14.9)
    st = s.v.state()
    assert st.armed and st.alt_rel_m == 0.0 and not st.airborne
    assert st.mission_state == mavlink2.MISSION_STATE_NOT_STARTED
    s.run_to(15.05)
    assert not s.v.state().armed
    assert s.v.state().home == pytest.approx(START)


def test_upload_denied_while_armed_in_auto() -> None:
    s = Sim()
    s.upload([(22, 3, 0, 0, 10, (0, 0, 0, 0))])
    s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    s.mode(3)
    (ack,) = s.send(mavlink2.MAVLink_mission_count_message(1, 1, 3, 0))
    assert (ack.get_type(), ack.type) == ("MISSION_ACK", mavlink2.MAV_MISSION_DENIED)
    s.mode(4)
    (req,) = s.send(mavlink2.MAVLink_mission_count_message(1, 1, 3, 0))
    assert req.get_type() == "MISSION_REQUEST"


def test_mission_flown_end_to_end() -> None:
    s = Sim()
    wp = [offset(50, 0), offset(50, 40), offset(0, 40)]
    s.upload([(22, 3, 0, 0, 10, (0, 0, 0, 0)),                   # seq 1
              (178, 2, 0, 0, 0, (1, 5, -1, 0)),                  # seq 2: 5 m/s
              (16, 6, *wp[0], 10, (0, 0, 0, 0)),                 # seq 3
              (16, 6, *wp[1], 20, (0, 0, 0, 0)),                 # seq 4
              (16, 0, *wp[2], 584 + 20, (0, 0, 0, 0)),           # seq 5, AMSL
              (21, 6, *wp[2], 0, (0, 0, 0, 0))])                 # seq 6
    mc = of(s.run_to(1.0), "MISSION_CURRENT")[-1]
    assert (mc.seq, mc.total, mc.mission_state) == (1, 6, mavlink2.MISSION_STATE_NOT_STARTED)
    assert s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    assert s.command(mavlink2.MAV_CMD_MISSION_START) == 0
    reached_at: dict[int, float] = {}
    while s.sim_s < 200 and (s.v.state().armed or not reached_at):
        for m in of(s.run_to(s.sim_s + 0.05), "MISSION_ITEM_REACHED"):
            reached_at[m.seq] = s.sim_s
    assert sorted(reached_at) == [1, 2, 3, 4, 5, 6]
    assert reached_at[1] == pytest.approx(1.0 + 10 / 3, abs=0.06)  # climb 10 m at 3 m/s
    # Then 50 m north at 5 m/s, reported on entering the 2 m acceptance radius.
    assert reached_at[3] - reached_at[1] == pytest.approx(48 / 5, abs=0.06)
    leg2 = math.hypot(40, 10)
    assert reached_at[4] - reached_at[3] == pytest.approx(leg2 / 5, abs=0.06)
    assert reached_at[6] - reached_at[5] == pytest.approx(2 / 5 + 20 / 1.0, abs=0.06)
    positions = of(s.out, "GLOBAL_POSITION_INT")
    airborne = [p for p in positions if p.relative_alt > 0]
    for (lat, lon), alt in zip(wp, (10, 20, 20), strict=True):
        closest = min(math.hypot(*pymap3d.geodetic2enu(p.lat / 1e7, p.lon / 1e7, p.alt / 1000,
                                                       lat, lon, START[2] + alt))
                      for p in airborne)
        assert closest <= 2.0
    last = of(s.out, "MISSION_CURRENT")[-1]
    assert (last.seq, last.total, last.mission_state) == (6, 6, mavlink2.MISSION_STATE_COMPLETE)
    states = [m.mission_state for m in of(s.out, "MISSION_CURRENT")]
    assert states.index(3) < states.index(5) and 2 in states[: states.index(3)]
    st = s.v.state()
    assert not st.armed and st.alt_rel_m == 0.0
    assert (st.lat_deg, st.lon_deg) == pytest.approx(wp[2], abs=1e-7)
    assert positions[-1].relative_alt == 0


def test_battery_drains_with_flight_time() -> None:
    s = Sim()
    s.upload([(22, 3, 0, 0, 30, (0, 0, 0, 0)), (16, 6, *offset(600, 0), 30, (0, 0, 0, 0))])
    s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    s.command(mavlink2.MAV_CMD_MISSION_START)
    s.run_to(60.0)
    assert s.v.state().battery_remaining_pct == pytest.approx(100 * (1 - 60 / 1200), abs=0.1)
    got = s.run_to(61.0)
    (bat,) = of(got, "BATTERY_STATUS")
    (sys_status,) = of(got, "SYS_STATUS")
    assert bat.battery_remaining == 95
    assert sys_status.battery_remaining == 95
    assert sys_status.voltage_battery == round((10.5 + 2.1 * (1 - 61 / 1200)) * 1000)


def test_disarm_in_flight_refused_unless_forced_and_rtl_lands_at_home() -> None:
    s = Sim()
    s.upload([(22, 3, 0, 0, 20, (0, 0, 0, 0)), (16, 6, *offset(100, 0), 20, (0, 0, 0, 0))])
    s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    s.command(mavlink2.MAV_CMD_MISSION_START)
    s.run_to(12.0)  # 6.7 s climb, then about 5 s north
    assert s.v.state().airborne
    assert s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mavlink2.MAV_RESULT_FAILED
    assert s.command(mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH) == mavlink2.MAV_RESULT_ACCEPTED
    assert s.v.state().mode is Mode.RTL
    s.run_to(60.0)
    st = s.v.state()
    assert not st.armed and st.alt_rel_m == 0.0
    assert (st.lat_deg, st.lon_deg) == pytest.approx(START[:2], abs=1e-7)
    assert st.mission_state == mavlink2.MISSION_STATE_PAUSED


def test_mission_set_current_answers_mission_current() -> None:
    s = Sim()
    s.upload([(22, 3, 0, 0, 10, (0, 0, 0, 0)), (16, 6, *offset(10, 0), 10, (0, 0, 0, 0)),
              (21, 6, 0, 0, 0, (0, 0, 0, 0))])
    (mc,) = s.send(mavlink2.MAVLink_mission_set_current_message(1, 1, 2))
    assert (mc.get_type(), mc.seq, mc.total, mc.mission_state) == ("MISSION_CURRENT", 2, 3, 2)
    (mc,) = s.send(mavlink2.MAVLink_mission_set_current_message(1, 1, 9))
    assert mc.seq == 2  # out of range: unchanged
    assert s.v.state().mission_seq == 2


def test_px4_counts_every_item_as_mission_total() -> None:
    s = Sim(flavour=Flavour.PX4)
    s.send(mavlink2.MAVLink_mission_count_message(1, 1, 2, 0))
    for seq in range(2):
        replies = s.send(mavlink2.MAVLink_mission_item_int_message(
            1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 10.0))
    assert replies[-1].type == 0
    mc = of(s.run_to(1.0), "MISSION_CURRENT")[-1]
    assert (mc.seq, mc.total) == (0, 2)


def test_requested_messages_autopilot_version_and_home() -> None:
    s = Sim()
    replies = s.send(mavlink2.MAVLink_command_long_message(
        1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
        0, 0, 0, 0, 0, 0))
    assert [(r.get_type(), getattr(r, "result", None)) for r in replies] == [
        ("COMMAND_ACK", mavlink2.MAV_RESULT_FAILED)]  # no home before arming
    s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    home = of(s.out, "HOME_POSITION")[-1]
    assert (home.latitude, home.longitude, home.altitude) == (
        round(START[0] * 1e7), round(START[1] * 1e7), round(START[2] * 1000))
    replies = s.send(mavlink2.MAVLink_command_long_message(
        1, 1, mavlink2.MAV_CMD_REQUEST_MESSAGE, 0, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
        0, 0, 0, 0, 0, 0))
    ack, version = replies
    assert ack.result == 0
    assert version.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert version.capabilities & mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2


def test_waypoint_hold_time_and_rtl_item_end_on_the_ground_at_home() -> None:
    s = Sim()
    s.upload([(22, 3, 0, 0, 10, (0, 0, 0, 0)),
              (16, 6, *offset(30, 0), 10, (3, 0, 0, 0)),  # hold 3 s
              (20, 2, 0, 0, 0, (0, 0, 0, 0))])
    s.command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    s.command(mavlink2.MAV_CMD_MISSION_START)
    reached_at: dict[int, float] = {}
    while s.sim_s < 60 and 3 not in reached_at:
        for m in of(s.run_to(s.sim_s + 0.05), "MISSION_ITEM_REACHED"):
            reached_at[m.seq] = s.sim_s
    assert reached_at[2] == pytest.approx(10 / 3 + 28 / 10, abs=0.06)
    # 2 m to the point, 3 s hold, climb to the 15 m RTL altitude, 30 m home, 15 m down.
    assert reached_at[3] == pytest.approx(10 / 3 + 3.0 + 3.0 + 5 / 3 + 3.0 + 15.0, abs=0.06)
    st = s.v.state()
    assert not st.armed and st.mission_state == mavlink2.MISSION_STATE_COMPLETE
    assert (st.lat_deg, st.lon_deg, st.alt_rel_m) == pytest.approx((*START[:2], 0.0), abs=1e-7)
