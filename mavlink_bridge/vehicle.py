"""One vehicle seen through a Link: mission transfers, commands with acks, telemetry, state.

Commands follow the MAVLink command protocol: COMMAND_LONG, await the COMMAND_ACK for that
command, resend with `confirmation` + 1 after a silent timeout, keep waiting while the
vehicle says IN_PROGRESS. Flight modes are named; the number sent depends on the
autopilot the vehicle's HEARTBEAT announces (ArduCopter custom modes or PX4 main/sub
modes packed into custom_mode as px4_custom_mode.h does).
"""

from __future__ import annotations

import time
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import dataclass

from mavlink_bridge.link import Link, LinkError, LinkTimeout, Subscription, run_transfer
from mavlink_bridge.messages import (
    Address,
    BatteryStatus,
    CommandAck,
    CommandLong,
    CommandResult,
    GlobalPositionInt,
    Heartbeat,
    Message,
    MissionCurrent,
    MissionItemReached,
    SysStatus,
)
from mavlink_bridge.mission import MissionItem, MissionType
from mavlink_bridge.transfer import (
    DEFAULT_TIMEOUT_S,
    ClearTransfer,
    DownloadTransfer,
    SetCurrentTransfer,
    TransferStats,
    UploadTransfer,
)

# MAV_AUTOPILOT values that decide how custom_mode is read and written.
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
# MAV_CMD values the client sends.
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_MISSION_START = 300
MAV_CMD_COMPONENT_ARM_DISARM = 400
# MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: DO_SET_MODE param1 saying param2 is a custom mode.
_CUSTOM_MODE_ENABLED = 1.0
# ArduPilot's magic param2 of ARM_DISARM that disarms even in flight.
FORCE_DISARM_MAGIC = 21196.0
DEFAULT_COMMAND_TIMEOUT_S = 1.0
DEFAULT_COMMAND_RETRIES = 3
# A HEARTBEAT comes every second; one older than this says nothing about now.
HEARTBEAT_FRESH_S = 1.5
# How long to wait for telemetry to confirm a command whose every ACK was lost: over two
# heartbeat periods, so one lost HEARTBEAT on a lossy link does not decide it.
STATE_CONFIRM_TIMEOUT_S = 2.5
# MISSION_STATE_ACTIVE of MISSION_CURRENT.mission_state.
MISSION_STATE_ACTIVE = 3

# ArduCopter's mode numbers (ArduCopter/mode.h).
ARDUCOPTER_MODES: dict[str, int] = {
    "STABILIZE": 0, "ACRO": 1, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6,
    "CIRCLE": 7, "LAND": 9, "DRIFT": 11, "SPORT": 13, "POSHOLD": 16, "BRAKE": 17,
    "SMART_RTL": 21,
}
# PX4 (main mode, sub mode) pairs of px4_custom_mode.h, under ArduPilot-like names where
# one exists (GUIDED is PX4's OFFBOARD, LOITER its AUTO.LOITER "hold").
PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "TAKEOFF": (4, 2),
    "LOITER": (4, 3), "AUTO": (4, 4), "RTL": (4, 5), "LAND": (4, 6), "ACRO": (5, 0),
    "GUIDED": (6, 0), "STABILIZE": (7, 0),
}
_PX4_ALIASES = {"MISSION": "AUTO", "HOLD": "LOITER", "OFFBOARD": "GUIDED",
                "STABILIZED": "STABILIZE"}


def px4_custom_mode(main_mode: int, sub_mode: int) -> int:
    """HEARTBEAT.custom_mode for a PX4 main/sub mode (main in byte 2, sub in byte 3)."""
    return (main_mode << 16) | (sub_mode << 24)


def mode_name(autopilot: int, custom_mode: int) -> str | None:
    """The name of a HEARTBEAT's custom mode for its autopilot, or None if unknown."""
    if autopilot == MAV_AUTOPILOT_PX4:
        parts = ((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)
        for name, p in PX4_MODES.items():
            if p == parts:
                return name
        return None
    for name, number in ARDUCOPTER_MODES.items():
        if number == custom_mode:
            return name
    return None


class CommandError(Exception):
    """A command the vehicle refused or never acknowledged (`result` None then)."""

    def __init__(self, command: int, result: CommandResult | int | None, detail: str = "") -> None:
        self.command = command
        self.result = result
        name = getattr(result, "name", str(result)) if result is not None else "no COMMAND_ACK"
        text = f"command {command} failed: {name}"
        super().__init__(f"{text} ({detail})" if detail else text)


class CommandTimeout(CommandError):
    """No COMMAND_ACK through every retry."""


@dataclass(frozen=True)
class VehicleStateSnapshot:
    """What the client last heard from its vehicle; None where nothing has been heard."""

    heartbeat_age_s: float | None
    autopilot: int | None
    mode: str | None
    custom_mode: int | None
    armed: bool | None
    position: GlobalPositionInt | None
    battery_pct: int | None
    battery_voltage_v: float | None
    current_seq: int | None
    mission_total: int | None
    mission_state: int | None
    last_reached_seq: int | None


class VehicleClient:
    """Missions, commands and telemetry of vehicle `sysid` (component `compid`) on a link."""

    def __init__(self, link: Link, sysid: int, compid: int = 1, *,
                 timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = 10,
                 download_timeout_s: float | None = None,
                 min_timeout_s: float | None = None,
                 command_timeout_s: float = DEFAULT_COMMAND_TIMEOUT_S,
                 command_retries: int = DEFAULT_COMMAND_RETRIES) -> None:
        self.link = link
        self.sysid = sysid
        self.compid = compid
        self.timeout_s = timeout_s
        self.retries = retries
        # A download is paced by us alone, so a short resend timer costs nothing; an upload
        # to ArduPilot is paced by its 1 s re-requests, which a short timer cannot beat.
        self.download_timeout_s = timeout_s if download_timeout_s is None else download_timeout_s
        # Given, uploads and downloads resend after a round-trip estimate between this and
        # their timeout (see mavlink_bridge.transfer), so a lost packet costs a round trip
        # or two rather than a whole timeout.
        self.min_timeout_s = min_timeout_s
        # Resends and re-requests over every transfer this client ran, failed ones included.
        self.retries_total = 0
        self.command_timeout_s = command_timeout_s
        self.command_retries = command_retries
        # The link keeps each system's last HEARTBEAT, so a client made after discovery
        # knows the mode and arming state at once instead of a second later.
        heard = link.heard.get((sysid, compid))
        self._heartbeat: Heartbeat | None = None if heard is None else heard.heartbeat
        self._heartbeat_s: float | None = None if heard is None else heard.heard_s
        self._position: GlobalPositionInt | None = None
        self._battery_pct: int | None = None
        self._battery_v: float | None = None
        self._current: MissionCurrent | None = None
        self._reached: int | None = None
        # A synchronous listener, not a task: state stays current with nothing to cancel.
        self._remove_listener = link.add_listener(self._track)

    def close(self) -> None:
        """Stop tracking the vehicle's state (the link stays open)."""
        self._remove_listener()

    @property
    def address(self) -> Address:
        """Our ids -> the vehicle's ids."""
        return self.link.address(self.sysid, self.compid)

    def _mine(self, msg: Message) -> bool:
        return msg.address.source_system == self.sysid

    def _track(self, msg: Message) -> None:
        if not self._mine(msg):
            return
        if isinstance(msg, Heartbeat):
            if msg.address.source_component == self.compid:
                self._heartbeat, self._heartbeat_s = msg, time.monotonic()
        elif isinstance(msg, GlobalPositionInt):
            self._position = msg
        elif isinstance(msg, SysStatus):
            if msg.battery_remaining_pct is not None:
                self._battery_pct = msg.battery_remaining_pct
            if msg.voltage_v is not None:
                self._battery_v = msg.voltage_v
        elif isinstance(msg, BatteryStatus):
            if msg.remaining_pct is not None:
                self._battery_pct = msg.remaining_pct
        elif isinstance(msg, MissionCurrent):
            self._current = msg
        elif isinstance(msg, MissionItemReached):
            self._reached = msg.seq

    @property
    def state(self) -> VehicleStateSnapshot:
        """A snapshot of the vehicle as last heard."""
        hb = self._heartbeat
        cur = self._current
        return VehicleStateSnapshot(
            heartbeat_age_s=None if self._heartbeat_s is None
            else time.monotonic() - self._heartbeat_s,
            autopilot=None if hb is None else hb.autopilot,
            mode=None if hb is None else mode_name(hb.autopilot, hb.custom_mode),
            custom_mode=None if hb is None else hb.custom_mode,
            armed=None if hb is None else hb.armed,
            position=self._position, battery_pct=self._battery_pct,
            battery_voltage_v=self._battery_v,
            current_seq=None if cur is None else cur.seq,
            mission_total=None if cur is None else cur.total,
            mission_state=None if cur is None else cur.mission_state,
            last_reached_seq=self._reached)

    # --- missions ---

    async def upload(self, mission_type: MissionType, items: Sequence[MissionItem], *,
                     progress: Callable[[int, int], None] | None = None) -> TransferStats:
        """Upload a list (seq rewritten 0..n-1); raises MissionError; returns the counters."""
        t = UploadTransfer(self.address, mission_type, items, timeout_s=self.timeout_s,
                           retries=self.retries,
                           min_timeout_s=self._min_timeout(self.timeout_s))
        await self._run(t, progress)
        return t.stats

    def _min_timeout(self, timeout_s: float) -> float | None:
        return None if self.min_timeout_s is None else min(self.min_timeout_s, timeout_s)

    async def _run(self, t: UploadTransfer | DownloadTransfer | ClearTransfer
                   | SetCurrentTransfer, progress: Callable[[int, int], None] | None) -> None:
        try:
            await run_transfer(self.link, t, progress=progress)
        finally:
            self.retries_total += t.stats.retries

    async def download(self, mission_type: MissionType, *,
                       progress: Callable[[int, int], None] | None = None
                       ) -> tuple[MissionItem, ...]:
        """Download a list; raises MissionError."""
        items, _ = await self.download_with_stats(mission_type, progress=progress)
        return items

    async def download_with_stats(self, mission_type: MissionType, *,
                                  progress: Callable[[int, int], None] | None = None
                                  ) -> tuple[tuple[MissionItem, ...], TransferStats]:
        """Download a list and the transfer's counters; raises MissionError."""
        t = DownloadTransfer(self.address, mission_type, timeout_s=self.download_timeout_s,
                             retries=self.retries,
                             min_timeout_s=self._min_timeout(self.download_timeout_s))
        await self._run(t, progress)
        return t.items, t.stats

    async def clear(self, mission_type: MissionType) -> None:
        """Delete a list on the vehicle; raises MissionError."""
        await self._run(ClearTransfer(self.address, mission_type, timeout_s=self.timeout_s,
                                      retries=self.retries), None)

    async def set_current(self, seq: int) -> None:
        """Make mission item `seq` the next to fly; raises MissionError."""
        await self._run(SetCurrentTransfer(self.address, seq, timeout_s=self.timeout_s,
                                           retries=self.retries), None)

    # --- commands ---

    async def command(self, command: int, *params: float, timeout_s: float | None = None,
                      retries: int | None = None) -> CommandResult | int:
        """Send COMMAND_LONG and await its ACK; raises CommandError unless ACCEPTED."""
        if len(params) > 7:
            raise ValueError("COMMAND_LONG has seven parameters")
        timeout_s = self.command_timeout_s if timeout_s is None else timeout_s
        retries = self.command_retries if retries is None else retries
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        sub = self.link.subscribe(lambda m: isinstance(m, CommandAck) and self._mine(m)
                                  and int(m.command) == command)
        try:
            for confirmation in range(retries + 1):
                self.link.send(CommandLong(self.address, command, *p,
                                           confirmation=min(confirmation, 255)))
                deadline = time.monotonic() + timeout_s
                while True:
                    try:
                        ack = await sub.get(max(0.0, deadline - time.monotonic()))
                    except LinkTimeout:
                        break
                    assert isinstance(ack, CommandAck)
                    if ack.result == CommandResult.IN_PROGRESS:
                        # Still working: the spec says wait, not resend.
                        deadline = time.monotonic() + timeout_s
                        continue
                    if ack.result == CommandResult.ACCEPTED:
                        return ack.result
                    raise CommandError(command, ack.result)
            raise CommandTimeout(command, None, f"no COMMAND_ACK from sysid {self.sysid} "
                                                f"after {retries} retries")
        finally:
            sub.close()

    async def _command_idempotent(self, command: int, *params: float,
                                  done: Callable[[VehicleStateSnapshot], bool]) -> None:
        """Send a command whose effect the vehicle's own telemetry shows; done when it does.

        Already true on a fresh HEARTBEAT: nothing is sent. No ACK through every retry: on a
        lossy link the ACK is as likely lost as the command, so the next HEARTBEAT (or
        MISSION_CURRENT) settles it; only if it still shows nothing is it a CommandTimeout.
        """
        if self._fresh() and done(self.state):
            return
        try:
            await self.command(command, *params)
        except CommandTimeout:
            if self._heartbeat is None:
                raise  # never heard: there is no telemetry to settle it by
            try:
                await self.wait_for(lambda s: self._fresh() and done(s),
                                    STATE_CONFIRM_TIMEOUT_S)
            except LinkTimeout:
                raise CommandTimeout(command, None,
                                     f"no COMMAND_ACK from sysid {self.sysid} after "
                                     f"{self.command_retries} retries, and its telemetry "
                                     f"does not show the change") from None

    def _fresh(self) -> bool:
        age = self.state.heartbeat_age_s
        return age is not None and age <= HEARTBEAT_FRESH_S

    async def arm(self) -> None:
        """Arm the motors; done at once if the HEARTBEAT already shows them armed."""
        await self._command_idempotent(MAV_CMD_COMPONENT_ARM_DISARM, 1.0,
                                       done=lambda s: s.armed is True)

    async def disarm(self, *, force: bool = False) -> None:
        """Disarm (`force` also in flight, ArduPilot's magic number)."""
        await self.command(MAV_CMD_COMPONENT_ARM_DISARM, 0.0,
                           FORCE_DISARM_MAGIC if force else 0.0)

    async def autopilot(self, timeout_s: float = 5.0) -> int:
        """MAV_AUTOPILOT of the vehicle from its HEARTBEAT (waits for one if none yet)."""
        if self._heartbeat is None:
            await self.link.wait_for_vehicle(self.sysid, timeout_s)
            heard = self.link.heard.get((self.sysid, self.compid))
            if heard is None:
                raise LinkError(f"sysid {self.sysid} heard, but not component {self.compid}")
            return heard.heartbeat.autopilot
        return self._heartbeat.autopilot

    async def set_mode(self, name: str) -> None:
        """Switch flight mode by name (STABILIZE, GUIDED, AUTO, RTL, LAND, ...)."""
        key = name.strip().upper()
        autopilot = await self.autopilot()
        if autopilot == MAV_AUTOPILOT_PX4:
            key = _PX4_ALIASES.get(key, key)
            if key not in PX4_MODES:
                raise ValueError(f"unknown PX4 mode {name!r}; known: {', '.join(PX4_MODES)}")
            main, sub = PX4_MODES[key]
            # PX4 reads DO_SET_MODE as param2 = main mode, param3 = sub mode.
            await self._command_idempotent(MAV_CMD_DO_SET_MODE, _CUSTOM_MODE_ENABLED, main,
                                           sub, done=lambda s: s.mode == key)
            return
        if key not in ARDUCOPTER_MODES:
            raise ValueError(f"unknown ArduCopter mode {name!r}; "
                             f"known: {', '.join(ARDUCOPTER_MODES)}")
        await self._command_idempotent(MAV_CMD_DO_SET_MODE, _CUSTOM_MODE_ENABLED,
                                       ARDUCOPTER_MODES[key], done=lambda s: s.mode == key)

    async def start_mission(self, first_seq: int = 0, last_seq: int = 0) -> None:
        """MAV_CMD_MISSION_START: take off and fly the mission (arm first).

        A lost ACK is settled by MISSION_CURRENT: mission_state ACTIVE means it started.
        An armed vehicle not yet heard on MISSION_CURRENT gets a moment to report first, so
        a mission already running is not restarted from its current item.
        """
        if self.state.armed is True and self.state.mission_state is None:
            try:
                await self.wait_for(lambda s: s.mission_state is not None,
                                    STATE_CONFIRM_TIMEOUT_S)
            except LinkTimeout:
                pass  # nothing streamed: decide by the command's ACK alone
        await self._command_idempotent(
            MAV_CMD_MISSION_START, float(first_seq), float(last_seq),
            done=lambda s: s.armed is True and s.mission_state == MISSION_STATE_ACTIVE)

    async def return_to_launch(self) -> None:
        """MAV_CMD_NAV_RETURN_TO_LAUNCH."""
        await self.command(MAV_CMD_NAV_RETURN_TO_LAUNCH)

    # --- telemetry streams ---

    def _subscribe(self, kinds: type | tuple[type, ...]) -> Subscription:
        return self.link.subscribe(lambda m: isinstance(m, kinds) and self._mine(m))

    async def heartbeats(self) -> AsyncIterator[Heartbeat]:
        """Every HEARTBEAT of the vehicle from now on."""
        sub = self._subscribe(Heartbeat)
        try:
            async for msg in sub:
                assert isinstance(msg, Heartbeat)
                yield msg
        finally:
            sub.close()

    async def positions(self) -> AsyncIterator[GlobalPositionInt]:
        """Every GLOBAL_POSITION_INT of the vehicle from now on."""
        sub = self._subscribe(GlobalPositionInt)
        try:
            async for msg in sub:
                assert isinstance(msg, GlobalPositionInt)
                yield msg
        finally:
            sub.close()

    async def mission_progress(self) -> AsyncIterator[MissionCurrent | MissionItemReached]:
        """MISSION_CURRENT and MISSION_ITEM_REACHED of the vehicle from now on."""
        sub = self._subscribe((MissionCurrent, MissionItemReached))
        try:
            async for msg in sub:
                assert isinstance(msg, MissionCurrent | MissionItemReached)
                yield msg
        finally:
            sub.close()

    async def battery(self) -> AsyncIterator[SysStatus | BatteryStatus]:
        """SYS_STATUS and BATTERY_STATUS of the vehicle from now on."""
        sub = self._subscribe((SysStatus, BatteryStatus))
        try:
            async for msg in sub:
                assert isinstance(msg, SysStatus | BatteryStatus)
                yield msg
        finally:
            sub.close()

    async def wait_for(self, predicate: Callable[[VehicleStateSnapshot], bool],
                       timeout_s: float) -> VehicleStateSnapshot:
        """The first state satisfying `predicate`; LinkTimeout after timeout_s."""
        sub = self.link.subscribe(self._mine)
        try:
            deadline = time.monotonic() + timeout_s
            while not predicate(snap := self.state):
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise LinkTimeout(f"sysid {self.sysid}: state not reached in {timeout_s} s")
                try:
                    await sub.get(remaining)
                except LinkTimeout:
                    continue
            return snap
        finally:
            sub.close()

