"""One simulated copter: heartbeat, commands, mission flight and telemetry, without I/O.

Two clocks are passed in: wall time drives the heartbeat and the mission-transfer timers (a GCS
judges a link by them), simulation time drives flight and the telemetry it produces, so a
mission can be flown faster than real time while the link still looks like a real one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_mock.mission_server import (
    GLOBAL_FRAMES,
    MISSION,
    Flavour,
    Item,
    MissionServer,
)

FORCE_DISARM_MAGIC = 21196
_UINT16_MAX = 65535


class Mode(StrEnum):
    """Flight modes the mock simulates."""

    STABILIZE = "STABILIZE"
    AUTO = "AUTO"
    GUIDED = "GUIDED"
    LOITER = "LOITER"
    RTL = "RTL"
    LAND = "LAND"


ARDUPILOT_MODES: dict[Mode, int] = {Mode.STABILIZE: 0, Mode.AUTO: 3, Mode.GUIDED: 4,
                                    Mode.LOITER: 5, Mode.RTL: 6, Mode.LAND: 9}
# PX4 custom mode: (main mode, sub mode) of px4_custom_mode.h.
PX4_MODES: dict[Mode, tuple[int, int]] = {Mode.STABILIZE: (7, 0), Mode.GUIDED: (6, 0),
                                          Mode.LOITER: (4, 3), Mode.AUTO: (4, 4),
                                          Mode.RTL: (4, 5), Mode.LAND: (4, 6)}


def px4_custom_mode(main_mode: int, sub_mode: int) -> int:
    """Encode a PX4 main/sub mode pair as HEARTBEAT.custom_mode."""
    return (main_mode << 16) | (sub_mode << 24)


def px4_mode_parts(custom_mode: int) -> tuple[int, int]:
    """Split a PX4 HEARTBEAT.custom_mode into (main mode, sub mode)."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def metres_per_degree(lat_deg: float) -> tuple[float, float]:
    """WGS-84 metres per degree of latitude and of longitude at this latitude.

    A flat-earth map about the start position, used both ways, so a waypoint's latitude and
    longitude come back exactly when the vehicle reaches it. Distances (and so flight times)
    differ from true ones by about 0.1 m per km at 1 km and 1 m at 3 km from the start.
    """
    a_m, e2 = 6378137.0, 6.69437999014e-3
    s = math.sin(math.radians(lat_deg))
    w = math.sqrt(1.0 - e2 * s * s)
    meridian_m = a_m * (1.0 - e2) / w**3
    normal_m = a_m / w
    return (math.radians(1.0) * meridian_m,
            math.radians(1.0) * normal_m * math.cos(math.radians(lat_deg)))


@dataclass(frozen=True)
class VehicleConfig:
    """What one simulated copter is like."""

    sysid: int
    flavour: Flavour = Flavour.ARDUPILOT
    start: tuple[float, float, float] = (-35.363262, 149.165237, 584.0)  # lat, lon, alt AMSL
    compid: int = 1
    boot_delay_s: float = 0.0
    capacity: int = 2000
    speed_mps: float = 10.0
    climb_mps: float = 3.0
    land_speed_mps: float = 1.0
    wp_radius_m: float = 2.0
    rtl_alt_m: float = 15.0
    auto_disarm_s: float = 10.0
    endurance_s: float = 1200.0  # airborne time from full to empty battery
    time_scale: float = 1.0  # only used to keep telemetry to a rate a socket can carry


@dataclass(frozen=True)
class VehicleState:
    """A snapshot of a simulated vehicle, for tests and displays."""

    sysid: int
    armed: bool
    mode: Mode
    custom_mode: int
    airborne: bool
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    alt_rel_m: float  # above the start position
    home: tuple[float, float, float] | None
    speed_mps: float
    mission_seq: int
    mission_state: int
    battery_remaining_pct: float
    sim_time_s: float
    mission: tuple[Item, ...]
    fence: tuple[Item, ...]
    rally: tuple[Item, ...]


class Vehicle:
    """A simulated copter speaking MAVLink through pymavlink message objects."""

    def __init__(self, config: VehicleConfig, boot_wall_s: float = 0.0) -> None:
        self.config = config
        self.flavour = Flavour(config.flavour)
        self.server = MissionServer(config.sysid, config.compid, flavour=self.flavour,
                                    capacity=config.capacity, boot_s=boot_wall_s,
                                    boot_delay_s=config.boot_delay_s,
                                    upload_denied=self._upload_denied)
        self._lat0, self._lon0, self._alt0 = config.start
        self._m_per_deg_lat, self._m_per_deg_lon = metres_per_degree(self._lat0)
        self._pos = [0.0, 0.0, 0.0]  # east, north, up from the start position, metres
        self._vel = (0.0, 0.0, 0.0)
        self._armed = False
        self._mode = Mode.STABILIZE
        self._home_enu: tuple[float, float, float] | None = None
        self._home: tuple[float, float, float] | None = None
        self._sim_s = 0.0
        self._last_hb_wall_s: float | None = None
        self._pos_period_s = max(0.2, config.time_scale / 250.0)
        self._slow_period_s = max(1.0, config.time_scale / 50.0)
        self._dt_s = self._pos_period_s / 4.0
        self._next_pos_s = 0.0
        self._next_slow_s = 0.0
        self._speed_mps = config.speed_mps
        self._index = 0  # next flight item (0-based, without home)
        self._started = False
        self._complete = False
        self._seen_changes = self.server.changes
        self._ground_since_s: float | None = None
        self._airborne_s = 0.0
        # Motion: fly to `_goal` at `_goal_speed`; `_phase` says what arriving means.
        self._phase = "ground"
        self._goal: tuple[float, float, float] | None = None
        self._goal_speed = 0.0
        self._hold_until_s = 0.0
        self._after_climb: tuple[float, float, float] | None = None
        self._reach_reported = False
        self._pending: list = []

    # --- public --------------------------------------------------------------------------------
    def state(self) -> VehicleState:
        """A snapshot of the vehicle now."""
        lat, lon, alt = self._geodetic()
        return VehicleState(
            sysid=self.config.sysid, armed=self._armed, mode=self._mode,
            custom_mode=self._custom_mode(), airborne=self._airborne(), lat_deg=lat,
            lon_deg=lon, alt_amsl_m=alt, alt_rel_m=self._pos[2], home=self._home,
            speed_mps=self._speed_mps, mission_seq=self._current_seq(),
            mission_state=self._mission_state(), battery_remaining_pct=self._battery_pct(),
            sim_time_s=self._sim_s, mission=self.server.items(MISSION),
            fence=self.server.items(mavlink2.MAV_MISSION_TYPE_FENCE),
            rally=self.server.items(mavlink2.MAV_MISSION_TYPE_RALLY))

    def heartbeat(self) -> mavlink2.MAVLink_message:
        """The HEARTBEAT this vehicle sends now."""
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self._mode in (Mode.AUTO, Mode.GUIDED, Mode.RTL, Mode.LAND, Mode.LOITER):
            base |= mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        if self._mode is Mode.AUTO:
            base |= mavlink2.MAV_MODE_FLAG_AUTO_ENABLED
        if self._armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        autopilot = (mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA if self.flavour is Flavour.ARDUPILOT
                     else mavlink2.MAV_AUTOPILOT_PX4)
        status = mavlink2.MAV_STATE_ACTIVE if self._armed else mavlink2.MAV_STATE_STANDBY
        return mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, autopilot, base,
                                                  self._custom_mode(), status, 3)

    def on_message(self, msg: mavlink2.MAVLink_message, wall_s: float, sim_s: float) -> list:
        """Handle one message from a GCS; return what the vehicle sends in answer."""
        out = self._advance(sim_s)
        target = getattr(msg, "target_system", None)
        if target is not None and target not in (0, self.config.sysid):
            return out
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            out += self._on_command(msg, (msg.param1, msg.param2, msg.param3, msg.param4,
                                          msg.param5, msg.param6, msg.param7))
        elif kind == "COMMAND_INT":
            out += self._on_command(msg, (msg.param1, msg.param2, msg.param3, msg.param4,
                                          float(msg.x), float(msg.y), msg.z))
        elif kind == "SET_MODE":
            result = self._set_mode_from(msg.custom_mode, None)
            out.append(self._ack(msg, mavlink2.MAVLINK_MSG_ID_SET_MODE, result))
        elif kind == "MISSION_SET_CURRENT":
            self._set_current(msg.seq)
            out.append(self._mission_current())
        else:
            out += self.server.on_message(msg, wall_s)
            self._check_mission_changed()
        out += self._take_pending()
        return out

    def on_tick(self, wall_s: float, sim_s: float) -> list:
        """Advance both clocks; return heartbeats, telemetry and protocol retries now due."""
        out: list = []
        if self._last_hb_wall_s is None or wall_s - self._last_hb_wall_s >= 1.0:
            self._last_hb_wall_s = wall_s
            out.append(self.heartbeat())
        out += self.server.on_tick(wall_s)
        out += self._advance(sim_s)
        out += self._take_pending()
        return out

    # --- commands ------------------------------------------------------------------------------
    def _on_command(self, msg: mavlink2.MAVLink_message, p: tuple[float, ...]) -> list:
        cmd = msg.command
        extra: list = []
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm() if p[0] == 1 else self._disarm(p[1] == FORCE_DISARM_MAGIC)
        elif cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            sub = int(p[2]) if self.flavour is Flavour.PX4 else None
            result = self._set_mode_from(int(p[1]), sub)
        elif cmd == mavlink2.MAV_CMD_MISSION_START:
            result = self._mission_start()
        elif cmd == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = self._set_mode(Mode.RTL)
        elif cmd == mavlink2.MAV_CMD_NAV_LAND:
            result = self._set_mode(Mode.LAND)
        elif cmd == mavlink2.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self._set_current(int(p[0]))
            result = mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_FAILED
            extra.append(self._mission_current())
        elif cmd in (mavlink2.MAV_CMD_REQUEST_MESSAGE,
                     mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            wanted = (int(p[0]) if cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE
                      else mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            reply = self._requested(wanted)
            result = mavlink2.MAV_RESULT_ACCEPTED if reply is not None else (
                mavlink2.MAV_RESULT_FAILED)
            if reply is not None:
                extra.append(reply)
        else:
            result = mavlink2.MAV_RESULT_UNSUPPORTED
        return [self._ack(msg, cmd, result), *extra]

    def _ack(self, msg: mavlink2.MAVLink_message, command: int,
             result: int) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                    msg.get_srcComponent())

    def _requested(self, msg_id: int) -> mavlink2.MAVLink_message | None:
        if msg_id == mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            caps = (mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
                    | mavlink2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | mavlink2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
                    | mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY)
            return mavlink2.MAVLink_autopilot_version_message(
                caps, 0x04070000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.config.sysid)
        if msg_id == mavlink2.MAVLINK_MSG_ID_HOME_POSITION:
            return self._home_position()
        return None

    def _arm(self) -> int:
        if not self._armed:
            self._armed = True
            lat, lon, alt = self._geodetic()
            self._home = (lat, lon, alt)
            self._home_enu = (self._pos[0], self._pos[1], self._pos[2])
            self.server.set_home(lat, lon, alt)
            self._ground_since_s = self._sim_s if not self._airborne() else None
            self._pending.append(self._home_position())
        return mavlink2.MAV_RESULT_ACCEPTED

    def _disarm(self, forced: bool) -> int:
        if self._airborne() and not forced:
            return mavlink2.MAV_RESULT_FAILED
        self._armed = False
        self._pos[2] = 0.0  # a forced disarm in the air ends on the ground
        self._to_ground()
        return mavlink2.MAV_RESULT_ACCEPTED

    def _set_mode_from(self, custom_mode: int, px4_sub_mode: int | None) -> int:
        if self.flavour is Flavour.ARDUPILOT:
            wanted = [m for m, n in ARDUPILOT_MODES.items() if n == custom_mode]
        else:
            if px4_sub_mode is None:
                main, sub = px4_mode_parts(custom_mode)
            else:
                main, sub = custom_mode, px4_sub_mode
            wanted = [m for m, parts in PX4_MODES.items() if parts == (main, sub)]
        if not wanted:
            return mavlink2.MAV_RESULT_FAILED
        return self._set_mode(wanted[0])

    def _set_mode(self, mode: Mode) -> int:
        if mode is Mode.RTL and self._home is None:
            return mavlink2.MAV_RESULT_FAILED  # RTL needs a home, set at arming
        self._mode = mode
        if mode is Mode.AUTO:
            if self._airborne() and self._started:
                self._begin_item(self._index)
            return mavlink2.MAV_RESULT_ACCEPTED
        if not self._airborne():
            if mode in (Mode.RTL, Mode.LAND) and self._armed:
                self._touchdown()
            return mavlink2.MAV_RESULT_ACCEPTED
        if mode is Mode.LAND:
            self._fly("land", (self._pos[0], self._pos[1], 0.0), self.config.land_speed_mps)
        elif mode is Mode.RTL:
            self._start_rtl("rtl")
        else:
            self._fly("hover", None, 0.0)
        return mavlink2.MAV_RESULT_ACCEPTED

    def _mission_start(self) -> int:
        items = self.server.flight_items()
        if not items or not self._armed:
            return mavlink2.MAV_RESULT_FAILED
        self._mode = Mode.AUTO
        if self._complete or not self._started:
            self._index = 0
        self._started, self._complete = True, False
        self._ground_since_s = None
        self._begin_item(self._index)
        return mavlink2.MAV_RESULT_ACCEPTED

    def _set_current(self, seq: int) -> bool:
        first = 1 if self.server.has_home_slot else 0
        index = seq - first
        if not 0 <= index < len(self.server.flight_items()):
            return False
        self._index = index
        self._complete = False
        if self._mode is Mode.AUTO and self._started and self._airborne():
            self._begin_item(index)
        return True

    def _upload_denied(self, mission_type: int) -> bool:
        return mission_type == MISSION and self._armed and self._mode is Mode.AUTO

    def _check_mission_changed(self) -> None:
        if self.server.changes != self._seen_changes:
            self._seen_changes = self.server.changes
            if not (self._started and self._airborne()):
                self._index, self._started, self._complete = 0, False, False

    # --- mission execution ---------------------------------------------------------------------
    def _begin_item(self, index: int) -> None:
        items = self.server.flight_items()
        self._index = index
        if index >= len(items):
            self._complete = True
            self._fly("hover", None, 0.0)
            self._pending.append(self._mission_current())
            return
        self._pending.append(self._mission_current())
        item = items[index]
        cmd = item.command
        self._reach_reported = False
        if cmd == mavlink2.MAV_CMD_NAV_TAKEOFF:
            alt = max(self._target_up(item), self._pos[2])
            self._fly("takeoff", (self._pos[0], self._pos[1], alt), self.config.climb_mps)
        elif cmd == mavlink2.MAV_CMD_NAV_WAYPOINT:
            target = self._target_enu(item)
            if not self._airborne():
                self._after_climb = target
                self._fly("climb", (self._pos[0], self._pos[1], target[2]),
                          self.config.climb_mps)
            else:
                self._fly("leg", target, self._speed_mps)
        elif cmd == mavlink2.MAV_CMD_NAV_LAND:
            e, n, _ = self._target_enu(item)
            if math.hypot(e - self._pos[0], n - self._pos[1]) > 0.1 and self._airborne():
                self._fly("land_leg", (e, n, self._pos[2]), self._speed_mps)
            else:
                self._fly("land", (self._pos[0], self._pos[1], 0.0), self.config.land_speed_mps)
        elif cmd == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._start_rtl("rtl")
        else:
            if cmd == mavlink2.MAV_CMD_DO_CHANGE_SPEED and item.param2 > 0:
                self._speed_mps = float(item.param2)
            self._item_done()

    def _item_done(self) -> None:
        self._report_reached()
        self._begin_item(self._index + 1)

    def _report_reached(self) -> None:
        if not self._reach_reported:
            self._reach_reported = True
            self._pending.append(mavlink2.MAVLink_mission_item_reached_message(
                self._current_seq()))

    def _start_rtl(self, phase: str) -> None:
        up = max(self._pos[2], self.config.rtl_alt_m)
        self._fly(phase + "_climb", (self._pos[0], self._pos[1], up), self.config.climb_mps)

    def _fly(self, phase: str, goal: tuple[float, float, float] | None, speed_mps: float) -> None:
        self._phase, self._goal, self._goal_speed = phase, goal, speed_mps

    def _arrived(self) -> None:
        """Decide what comes after reaching the current goal."""
        phase = self._phase
        in_auto = self._mode is Mode.AUTO
        if phase == "climb" and self._after_climb is not None:
            self._fly("leg", self._after_climb, self._speed_mps)
            self._after_climb = None
        elif phase == "takeoff" and in_auto:
            self._item_done()
        elif phase == "leg" and in_auto:
            self._report_reached()
            hold_s = self.server.flight_items()[self._index].param1
            if hold_s > 0:
                self._hold_until_s = self._sim_s + hold_s
                self._fly("hold", None, 0.0)
            else:
                self._item_done()
        elif phase == "land_leg":
            self._fly("land", (self._pos[0], self._pos[1], 0.0), self.config.land_speed_mps)
        elif phase.endswith("_climb"):
            home = self._home_enu or (0.0, 0.0, 0.0)
            self._fly(phase[:-6] + "_leg_home", (home[0], home[1], self._pos[2]),
                      self._speed_mps)
        elif phase.endswith("_leg_home"):
            self._fly("land", (self._pos[0], self._pos[1], 0.0), self.config.land_speed_mps)
        elif phase == "land":
            self._touchdown()
        else:
            self._fly("hover", None, 0.0)

    def _touchdown(self) -> None:
        self._pos[2] = 0.0
        if self._mode is Mode.AUTO and self._started and not self._complete:
            self._report_reached()
            self._complete = True
            self._pending.append(self._mission_current())
        self._armed = False
        self._to_ground()

    def _to_ground(self) -> None:
        self._fly("ground", None, 0.0)
        self._vel = (0.0, 0.0, 0.0)
        self._ground_since_s = None

    # --- physics and telemetry -----------------------------------------------------------------
    def _advance(self, sim_s: float) -> list:
        out: list = []
        while self._sim_s + self._dt_s <= sim_s + 1e-9:
            self._sim_s += self._dt_s
            self._physics(self._dt_s)
            out += self._take_pending()
            if self._sim_s >= self._next_pos_s - 1e-9:
                self._next_pos_s += self._pos_period_s
                out.append(self._global_position())
            if self._sim_s >= self._next_slow_s - 1e-9:
                self._next_slow_s += self._slow_period_s
                out += [self._sys_status(), self._battery_status(), self._mission_current()]
        return out

    def _physics(self, dt_s: float) -> None:
        start = tuple(self._pos)
        if self._airborne():
            self._airborne_s += dt_s
        left_s = dt_s
        for _ in range(64):  # zero-length legs and instant items chain within one step
            if self._phase == "hold":
                if self._sim_s >= self._hold_until_s:
                    self._item_done()
                    continue
                break
            if self._goal is None or left_s <= 0.0:
                break
            delta = [g - p for g, p in zip(self._goal, self._pos, strict=True)]
            dist = math.sqrt(sum(d * d for d in delta))
            step = self._goal_speed * left_s
            if dist > step:
                self._pos = [p + d * step / dist for p, d in zip(self._pos, delta, strict=True)]
                self._check_radius()
                break
            self._pos = list(self._goal)
            left_s -= dist / self._goal_speed if self._goal_speed > 0 else left_s
            self._check_radius()
            self._arrived()
        self._vel = tuple((p - s) / dt_s for p, s in zip(self._pos, start, strict=True))
        self._auto_disarm()

    def _check_radius(self) -> None:
        if self._phase != "leg" or self._mode is not Mode.AUTO or self._goal is None:
            return
        if math.dist(self._goal, self._pos) <= self.config.wp_radius_m:
            self._report_reached()

    def _auto_disarm(self) -> None:
        # ArduCopter disarms an armed copter left on the ground without taking off.
        if not self._armed or self._phase != "ground":
            self._ground_since_s = None if not self._armed else self._ground_since_s
            return
        if self._ground_since_s is None:
            self._ground_since_s = self._sim_s
        elif self._sim_s - self._ground_since_s >= self.config.auto_disarm_s - 1e-9:
            self._armed = False
            self._ground_since_s = None

    def _airborne(self) -> bool:
        return self._pos[2] > 0.01 or self._phase in ("takeoff", "climb")

    def _target_up(self, item: Item) -> float:
        home_up = (self._home_enu or (0.0, 0.0, 0.0))[2]
        if item.frame in (mavlink2.MAV_FRAME_GLOBAL, mavlink2.MAV_FRAME_GLOBAL_INT):
            return item.z - self._alt0
        return home_up + item.z  # relative and (flat) terrain frames

    def _target_enu(self, item: Item) -> tuple[float, float, float]:
        up = self._target_up(item)
        if item.frame not in GLOBAL_FRAMES or (item.x == 0 and item.y == 0):
            return (self._pos[0], self._pos[1], up)  # ArduPilot flies 0,0 as "here"
        e = (item.y / 1e7 - self._lon0) * self._m_per_deg_lon
        n = (item.x / 1e7 - self._lat0) * self._m_per_deg_lat
        return (e, n, up)

    def _geodetic(self) -> tuple[float, float, float]:
        lat = self._lat0 + self._pos[1] / self._m_per_deg_lat
        lon = self._lon0 + self._pos[0] / self._m_per_deg_lon
        return lat, lon, self._alt0 + self._pos[2]

    def _custom_mode(self) -> int:
        if self.flavour is Flavour.ARDUPILOT:
            return ARDUPILOT_MODES[self._mode]
        return px4_custom_mode(*PX4_MODES[self._mode])

    def _current_seq(self) -> int:
        first = 1 if self.server.has_home_slot else 0
        last = max(len(self.server.flight_items()) - 1, 0)
        return first + min(self._index, last)

    def _mission_state(self) -> int:
        if self.server.mission_total() == 0:
            return mavlink2.MISSION_STATE_NO_MISSION
        if self._complete:
            return mavlink2.MISSION_STATE_COMPLETE
        if not self._started:
            return mavlink2.MISSION_STATE_NOT_STARTED
        if self._mode is Mode.AUTO:
            return mavlink2.MISSION_STATE_ACTIVE
        return mavlink2.MISSION_STATE_PAUSED

    def _mission_current(self) -> mavlink2.MAVLink_message:
        return mavlink2.MAVLink_mission_current_message(
            self._current_seq(), self.server.mission_total(), self._mission_state(), 0)

    def _global_position(self) -> mavlink2.MAVLink_message:
        lat, lon, alt = self._geodetic()
        ve, vn, vu = self._vel
        hdg = (round(math.degrees(math.atan2(ve, vn)) * 100) % 36000
               if math.hypot(ve, vn) > 0.1 else _UINT16_MAX)
        return mavlink2.MAVLink_global_position_int_message(
            int(self._sim_s * 1000) & 0xFFFFFFFF, round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000), round(self._pos[2] * 1000), round(vn * 100), round(ve * 100),
            round(-vu * 100), hdg)

    def _battery_pct(self) -> float:
        return max(0.0, 100.0 * (1.0 - self._airborne_s / self.config.endurance_s))

    def _battery_volts(self) -> float:
        return 10.5 + 2.1 * self._battery_pct() / 100.0  # 3S pack, 12.6 V full

    def _current_ca(self) -> int:
        return 2500 if self._airborne() else 50  # centi-amperes

    def _sys_status(self) -> mavlink2.MAVLink_message:
        sensors = (mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | mavlink2.MAV_SYS_STATUS_SENSOR_GPS | mavlink2.MAV_SYS_STATUS_SENSOR_BATTERY)
        return mavlink2.MAVLink_sys_status_message(
            sensors, sensors, sensors, 100, round(self._battery_volts() * 1000),
            self._current_ca(), round(self._battery_pct()), 0, 0, 0, 0, 0, 0)

    def _battery_status(self) -> mavlink2.MAVLink_message:
        cell_mv = round(self._battery_volts() * 1000 / 3)
        voltages = [cell_mv] * 3 + [_UINT16_MAX] * 7
        consumed_mah = round(5000 * (1.0 - self._battery_pct() / 100.0))
        return mavlink2.MAVLink_battery_status_message(
            0, mavlink2.MAV_BATTERY_FUNCTION_ALL, mavlink2.MAV_BATTERY_TYPE_LIPO, 2500, voltages,
            self._current_ca(), consumed_mah, -1, round(self._battery_pct()))

    def _home_position(self) -> mavlink2.MAVLink_message | None:
        if self._home is None:
            return None
        lat, lon, alt = self._home
        return mavlink2.MAVLink_home_position_message(
            round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0.0, 0.0, 0.0,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    def _take_pending(self) -> list:
        out, self._pending = [p for p in self._pending if p is not None], []
        return out
