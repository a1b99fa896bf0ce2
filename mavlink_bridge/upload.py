"""Put a plan on a fleet: upload every vehicle's mission, fence and rally, verify by download.

Vehicles run concurrently; vehicles sharing one connection string share one Link and are
told apart by sysid. Verification compares what the items mean, as DESIGN.md requires for
ArduPilot, which rewrites what it stores: seq, command, position (1e-7 deg), altitude
(0.01 m), frame up to its INT twin (6 <-> 3, 5 <-> 0, 11 <-> 10); the MISSION home slot
(seq 0) is skipped since the autopilot replaces it, and parameters a command does not use
may come back as 0.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass
from typing import TypeVar

from mavlink_bridge.convert import ConversionError, VehicleMission, mission_for_vehicle
from mavlink_bridge.link import Link, LinkError, open_link
from mavlink_bridge.messages import MissionResult
from mavlink_bridge.mission import Command, MissionItem, MissionType
from mavlink_bridge.transfer import MissionCancelled, MissionError, MissionTimeout
from mavlink_bridge.vehicle import MAV_AUTOPILOT_PX4, CommandError, VehicleClient
from planner.plan import Plan

POSITION_TOLERANCE_DEG = 1e-7
ALTITUDE_TOLERANCE_M = 0.01
PARAM_TOLERANCE = 1e-4
# float32 on the wire and 1e7 quantisation each add a hair to the stated tolerances.
_SLACK = 1e-9
_FRAME_TWIN = {6: 3, 3: 3, 5: 0, 0: 0, 11: 10, 10: 10}
# Parameters (1-based) each command needs kept; any other may come back 0 (ArduCopter
# drops a waypoint's acceptance radius, for instance) but must otherwise match.
_NEEDED_PARAMS: dict[int, tuple[int, ...]] = {
    Command.NAV_WAYPOINT: (1,),
    Command.DO_CHANGE_SPEED: (1, 2),
    Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION: (1,),
    Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION: (1,),
}
# Commands whose x/y/z are a place; for the others the vehicle may zero them and the frame.
_POSITIONAL = frozenset({16, 17, 18, 19, 21, 22, 31, 5001, 5002, 5003, 5004, 5100})
_LISTS = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)
DEFAULT_DISCOVER_TIMEOUT_S = 5.0
# Floor of the adaptive resend timer: well above loopback and LAN round trips with an
# event loop's jitter, and the estimate rises on its own on a slow radio.
DEFAULT_MIN_TIMEOUT_S = 0.05
T = TypeVar("T")


@dataclass(frozen=True)
class VehicleTarget:
    """Where one plan vehicle is reached: its plan id, connection string, sysid and key."""

    vehicle_id: str
    url: str
    sysid: int = 1
    signing_key: bytes | None = None


@dataclass(frozen=True)
class VehicleUploadReport:
    """The outcome of putting one vehicle's lists on it and reading them back."""

    vehicle_id: str
    url: str
    sysid: int
    ok: bool
    mission_items: int
    fence_items: int
    rally_items: int
    retries: int
    elapsed_s: float
    error: str | None


@dataclass(frozen=True)
class VehicleStartReport:
    """The outcome of arming and starting one vehicle's mission."""

    vehicle_id: str
    url: str
    sysid: int
    ok: bool
    elapsed_s: float
    error: str | None


class VerificationError(Exception):
    """A downloaded list that does not mean what was uploaded; names the seq and field."""


def _close(a: float, b: float, tol: float) -> bool:
    return math.isclose(a, b, rel_tol=0.0, abs_tol=tol + _SLACK)


def compare_items(mission_type: MissionType, uploaded: Sequence[MissionItem],
                  downloaded: Sequence[MissionItem]) -> str | None:
    """None when `downloaded` means what `uploaded` did, else what first differs."""
    name = MissionType(mission_type).name
    if len(uploaded) != len(downloaded):
        return (f"{name}: the vehicle holds {len(downloaded)} items, "
                f"{len(uploaded)} were uploaded")
    for seq, (up, down) in enumerate(zip(uploaded, downloaded, strict=True)):
        if mission_type == MissionType.MISSION and seq == 0:
            continue  # home: the autopilot writes its own
        problem = _compare_item(up, down)
        if problem is not None:
            return f"{name} seq {seq}: {problem}"
    return None


def _compare_item(up: MissionItem, down: MissionItem) -> str | None:
    if down.seq != up.seq:
        return f"seq came back as {down.seq}"
    command = int(up.command)
    if int(down.command) != command:
        return f"command uploaded {command}, downloaded {int(down.command)}"
    positional = command in _POSITIONAL
    if positional and _FRAME_TWIN.get(int(up.frame), int(up.frame)) != _FRAME_TWIN.get(
            int(down.frame), int(down.frame)):
        return f"frame uploaded {int(up.frame)}, downloaded {int(down.frame)}"
    needed = _NEEDED_PARAMS.get(command, ())
    for k in range(1, 5):
        a = getattr(up, f"param{k}")
        b = getattr(down, f"param{k}")
        if _close(a, b, PARAM_TOLERANCE * max(1.0, abs(a))):
            continue
        if b == 0.0 and k not in needed:
            continue  # a parameter the command does not use, normalised away
        return f"param{k} uploaded {a!r}, downloaded {b!r}"
    checks = (("x_lat_deg", POSITION_TOLERANCE_DEG), ("y_lon_deg", POSITION_TOLERANCE_DEG),
              ("z_m", ALTITUDE_TOLERANCE_M))
    for field, tol in checks:
        a = getattr(up, field)
        b = getattr(down, field)
        if _close(a, b, tol) or (not positional and b == 0.0):
            continue
        return f"{field} uploaded {a!r}, downloaded {b!r}"
    return None


# --- links shared by URL ---

class _Links:
    """One open Link per distinct URL, opened on first use, closed together."""

    def __init__(self, system_id: int, component_id: int, connect_timeout_s: float) -> None:
        self._links: dict[str, Link | LinkError] = {}
        self._keys: dict[str, bytes | None] = {}
        self._locks: dict[str, asyncio.Lock] = {}
        self._system_id = system_id
        self._component_id = component_id
        self._connect_timeout_s = connect_timeout_s

    async def get(self, target: VehicleTarget) -> Link:
        url = target.url
        lock = self._locks.setdefault(url, asyncio.Lock())
        async with lock:
            if url not in self._links:
                self._keys[url] = target.signing_key
                try:
                    self._links[url] = await open_link(
                        url, system_id=self._system_id, component_id=self._component_id,
                        signing_key=target.signing_key,
                        connect_timeout_s=self._connect_timeout_s)
                except LinkError as exc:
                    self._links[url] = exc
            if self._keys[url] != target.signing_key:
                raise LinkError(f"{url}: vehicles on one connection must share a signing key")
            link = self._links[url]
            if isinstance(link, LinkError):
                raise link
            return link

    async def close(self) -> None:
        for link in self._links.values():
            if isinstance(link, Link):
                await link.close()


def _describe(exc: BaseException) -> str:
    if isinstance(exc, MissionError | LinkError | CommandError | VerificationError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"


def _worth_repeating(exc: MissionError) -> bool:
    """Silence on either side: ours (MissionTimeout) or the vehicle's (it cancelled)."""
    if isinstance(exc, MissionTimeout):
        return True
    return (exc.result == MissionResult.OPERATION_CANCELLED
            and not isinstance(exc, MissionCancelled))


async def _with_attempts(attempts: int, counter: list[int],
                         op: Callable[[], Awaitable[T]]) -> T:
    """Run `op` again from scratch after a timeout on either side, `attempts` times in all."""
    for attempt in range(1, attempts + 1):
        try:
            return await op()
        except MissionError as exc:
            if attempt == attempts or not _worth_repeating(exc):
                raise
            counter[0] += 1
    raise AssertionError("attempts must be >= 1")


async def _upload_vehicle(links: _Links, target: VehicleTarget, vm: VehicleMission, *,
                          progress: Callable[[str, str, int, int], None] | None,
                          timeout_s: float, download_timeout_s: float, retries: int,
                          attempts: int, discover_timeout_s: float,
                          min_timeout_s: float | None) -> VehicleUploadReport:
    started = time.monotonic()
    retried = [0]
    lists = {MissionType.MISSION: vm.mission, MissionType.FENCE: vm.fence,
             MissionType.RALLY: vm.rally}

    client: VehicleClient | None = None

    def report(ok: bool, error: str | None) -> VehicleUploadReport:
        retries_seen = retried[0] + (0 if client is None else client.retries_total)
        return VehicleUploadReport(target.vehicle_id, target.url, target.sysid, ok,
                                   len(vm.mission), len(vm.fence), len(vm.rally), retries_seen,
                                   time.monotonic() - started, error)

    def phase_cb(phase: str) -> Callable[[int, int], None] | None:
        if progress is None:
            return None
        return lambda done, total: progress(target.vehicle_id, phase, done, total)

    try:
        link = await links.get(target)
        await link.wait_for_vehicle(target.sysid, discover_timeout_s)
        client = VehicleClient(link, target.sysid, timeout_s=timeout_s, retries=retries,
                               download_timeout_s=download_timeout_s,
                               min_timeout_s=min_timeout_s)
        c = client
        for mtype in _LISTS:
            async def up(mtype: MissionType = mtype) -> object:
                return await c.upload(mtype, lists[mtype],
                                      progress=phase_cb(f"upload {mtype.name.lower()}"))
            await _with_attempts(attempts, retried, up)
        for mtype in _LISTS:
            async def down(mtype: MissionType = mtype) -> tuple[MissionItem, ...]:
                return await c.download(mtype,
                                        progress=phase_cb(f"verify {mtype.name.lower()}"))
            got = await _with_attempts(attempts, retried, down)
            problem = compare_items(mtype, lists[mtype], got)
            if problem is not None:
                raise VerificationError(f"verification failed: {problem}")
        return report(True, None)
    except (MissionError, LinkError, VerificationError, OSError) as exc:
        return report(False, _describe(exc))
    finally:
        if client is not None:
            client.close()


async def upload_plan(plan: Plan, targets: Sequence[VehicleTarget], *,
                      progress: Callable[[str, str, int, int], None] | None = None,
                      retries: int = 10, timeout_s: float = 1.0,
                      download_timeout_s: float = 0.25,
                      min_timeout_s: float | None = DEFAULT_MIN_TIMEOUT_S, attempts: int = 2,
                      discover_timeout_s: float = DEFAULT_DISCOVER_TIMEOUT_S,
                      connect_timeout_s: float = 5.0, altitude_frame: str = "relative",
                      system_id: int = 255, component_id: int = 190
                      ) -> list[VehicleUploadReport]:
    """Upload and verify each target's lists, all vehicles at once; one report per target.

    `timeout_s` is the longest wait before a resend during uploads, `download_timeout_s`
    during the verifying downloads, `retries` the resends per step without progress,
    `attempts` how often a whole transfer is tried when it times out. With
    `min_timeout_s` the resend timer follows the measured round trip between it and those
    ceilings (doubling while the vehicle is silent), so on a lossy link a lost packet
    costs about a round trip instead of a timeout, and an upload sends the next item
    itself when ArduPilot refuses a resend it already holds; None keeps fixed timers.
    The silent-retry budget still spans seconds (0.05 s doubling to 1.0 s, 10 retries,
    about 6.5 s), and ArduPilot re-requests every 1 s on its own. A vehicle
    that is silent, refuses or reads back different items gets ok=False and a reason.
    `progress(vehicle_id, phase, done, total)` follows every transfer.
    """
    index = {v.id: k for k, v in enumerate(plan.vehicles)}
    links = _Links(system_id, component_id, connect_timeout_s)

    async def one(target: VehicleTarget) -> VehicleUploadReport:
        if target.vehicle_id not in index:
            return VehicleUploadReport(target.vehicle_id, target.url, target.sysid, False, 0, 0,
                                       0, 0, 0.0, f"no vehicle {target.vehicle_id!r} in the plan")
        try:
            vm = mission_for_vehicle(plan, index[target.vehicle_id],
                                     altitude_frame=altitude_frame)
        except ConversionError as exc:
            return VehicleUploadReport(target.vehicle_id, target.url, target.sysid, False, 0, 0,
                                       0, 0, 0.0, str(exc))
        return await _upload_vehicle(links, target, vm, progress=progress, timeout_s=timeout_s,
                                     download_timeout_s=download_timeout_s, retries=retries,
                                     attempts=attempts,
                                     discover_timeout_s=discover_timeout_s,
                                     min_timeout_s=min_timeout_s)

    try:
        return list(await asyncio.gather(*(one(t) for t in targets)))
    finally:
        await links.close()


async def start_missions(targets: Sequence[VehicleTarget], *,
                         discover_timeout_s: float = DEFAULT_DISCOVER_TIMEOUT_S,
                         command_timeout_s: float = 1.0, command_retries: int = 5,
                         connect_timeout_s: float = 5.0, system_id: int = 255,
                         component_id: int = 190) -> list[VehicleStartReport]:
    """Arm each vehicle, switch it to AUTO and send MISSION_START, all at once.

    ArduCopter refuses to arm in AUTO by default, so it is armed in GUIDED first; PX4 arms
    in any mode. A refusal or silence gives ok=False with the reason.

    Each step is idempotent and judged by the vehicle's telemetry as well as its ACK: a
    step the HEARTBEAT (or MISSION_CURRENT) already shows is skipped, and one whose ACKs
    were all lost counts as done once telemetry shows it. With 20 % loss both ways a
    command and its ACK both get through only 64 % of the time, so 1 + 3 tries failed
    1.7 % of the time per command, about one start in four over 4 vehicles x 4 commands;
    5 retries and the telemetry check make that negligible.
    """
    links = _Links(system_id, component_id, connect_timeout_s)

    async def one(target: VehicleTarget) -> VehicleStartReport:
        started = time.monotonic()
        client: VehicleClient | None = None
        try:
            link = await links.get(target)
            await link.wait_for_vehicle(target.sysid, discover_timeout_s)
            client = VehicleClient(link, target.sysid, command_timeout_s=command_timeout_s,
                                   command_retries=command_retries)
            px4 = await client.autopilot(discover_timeout_s) == MAV_AUTOPILOT_PX4
            if client.state.armed is not True:
                # Only on the ground: switching an armed (perhaps flying) vehicle to GUIDED
                # would interrupt what it is doing.
                if not px4:
                    await client.set_mode("GUIDED")
                await client.arm()
            await client.set_mode("AUTO")
            await client.start_mission()
            return VehicleStartReport(target.vehicle_id, target.url, target.sysid, True,
                                      time.monotonic() - started, None)
        except (LinkError, CommandError, OSError, ValueError) as exc:
            return VehicleStartReport(target.vehicle_id, target.url, target.sysid, False,
                                      time.monotonic() - started, _describe(exc))
        finally:
            if client is not None:
                client.close()

    try:
        return list(await asyncio.gather(*(one(t) for t in targets)))
    finally:
        await links.close()
