"""Follow a fleet's missions to the end and turn what the vehicles reported into a plan.

`watch_missions` records every GLOBAL_POSITION_INT, MISSION_CURRENT and MISSION_ITEM_REACHED
of each target until its mission is complete (MISSION_CURRENT.mission_state 5, after it was
seen active or an item was reached) and its HEARTBEAT shows it disarmed on the ground.
`flown_plan_document` makes a gcs.plan/1 document of the flown tracks, so the planner's
verifier can judge what was flown exactly as it judges what was planned.

Start watching before the missions start (pass `ready` and wait for it): positions sent
before the watcher's link hears a vehicle are not recorded.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavlink_bridge.convert import geodetic_to_local
from mavlink_bridge.link import Link, LinkError
from mavlink_bridge.messages import GlobalPositionInt, Heartbeat, MissionCurrent, MissionItemReached
from mavlink_bridge.upload import DEFAULT_DISCOVER_TIMEOUT_S, VehicleTarget, _Links
from planner.plan import Plan

MISSION_STATE_ACTIVE = 3
MISSION_STATE_COMPLETE = 5
# Samples this far below the plan's lowest cruise altitude are the climb or the descent.
AIRBORNE_MARGIN_M = 1.0
AUTOPILOT_COMPID = 1  # MAV_COMP_ID_AUTOPILOT1: the component whose HEARTBEAT tells arming


class WatchError(Exception):
    """A watch that could not finish: a vehicle not heard, a link lost, or a timeout."""


@dataclass(frozen=True)
class VehicleProgress:
    """One vehicle's mission as last reported, passed to `progress` on every change."""

    vehicle_id: str
    current_seq: int | None
    mission_total: int | None
    mission_state: int | None
    items_reached: int
    samples: int
    armed: bool | None
    completed: bool


@dataclass(frozen=True)
class FlownTrack:
    """What one vehicle reported: positions (times in its boot clock, seconds) and items."""

    vehicle_id: str
    times_s: tuple[float, ...]
    lat_deg: tuple[float, ...]
    lon_deg: tuple[float, ...]
    alt_rel_m: tuple[float, ...]
    items_reached: tuple[int, ...]
    completed: bool


@dataclass
class _Recorder:
    """Mutable per-vehicle state filled by a link listener."""

    target: VehicleTarget
    times_s: list[float] = field(default_factory=list)
    lat_deg: list[float] = field(default_factory=list)
    lon_deg: list[float] = field(default_factory=list)
    alt_rel_m: list[float] = field(default_factory=list)
    reached: list[int] = field(default_factory=list)
    current: MissionCurrent | None = None
    armed: bool | None = None
    started: bool = False
    completed: bool = False
    done: asyncio.Event = field(default_factory=asyncio.Event)

    def on_message(self, msg: object) -> bool:
        """Record one message; True when it changed the reported progress."""
        if self.done.is_set():
            return False  # landed and disarmed: the flight is over
        if isinstance(msg, GlobalPositionInt):
            self.times_s.append(msg.time_boot_ms / 1000.0)
            self.lat_deg.append(msg.lat_deg)
            self.lon_deg.append(msg.lon_deg)
            self.alt_rel_m.append(msg.relative_alt_m)
            return False
        if isinstance(msg, MissionItemReached):
            if not self.reached or self.reached[-1] != msg.seq:  # repeats are one event
                self.reached.append(msg.seq)
            self.started = True
        elif isinstance(msg, MissionCurrent):
            self.current = msg
            if msg.mission_state == MISSION_STATE_ACTIVE:
                self.started = True
            elif msg.mission_state == MISSION_STATE_COMPLETE and self.started:
                self.completed = True
        elif isinstance(msg, Heartbeat):
            if msg.address.source_component != AUTOPILOT_COMPID:
                return False
            self.armed = msg.armed
        else:
            return False
        if self.completed and self.armed is False:
            self.done.set()
        return True

    def progress(self) -> VehicleProgress:
        """The progress as last reported."""
        cur = self.current
        return VehicleProgress(self.target.vehicle_id, None if cur is None else cur.seq,
                               None if cur is None else cur.total,
                               None if cur is None else cur.mission_state, len(self.reached),
                               len(self.times_s), self.armed, self.done.is_set())

    def track(self) -> FlownTrack:
        """What was recorded, frozen."""
        return FlownTrack(self.target.vehicle_id, tuple(self.times_s), tuple(self.lat_deg),
                          tuple(self.lon_deg), tuple(self.alt_rel_m), tuple(self.reached),
                          self.done.is_set())


async def watch_missions(targets: Sequence[VehicleTarget], *, timeout_s: float,
                         progress: Callable[[VehicleProgress], None] | None = None,
                         ready: asyncio.Event | None = None,
                         discover_timeout_s: float = DEFAULT_DISCOVER_TIMEOUT_S,
                         connect_timeout_s: float = 5.0, system_id: int = 255,
                         component_id: int = 191) -> dict[str, FlownTrack]:
    """Record each target's flight until its mission is complete and it has disarmed.

    Returns one FlownTrack per vehicle id. `ready` is set once every vehicle has been heard
    (start the missions after it). Raises WatchError naming the vehicles still flying
    after `timeout_s`, or one not heard within `discover_timeout_s`. The default component
    id differs from the uploader's so both may run on one machine at once.
    """
    if timeout_s <= 0:
        raise ValueError(f"timeout_s must be > 0, got {timeout_s}")
    links = _Links(system_id, component_id, connect_timeout_s)
    recorders = [_Recorder(t) for t in targets]
    removers: list[Callable[[], None]] = []
    try:
        for rec in recorders:
            link: Link = await links.get(rec.target)
            sysid = rec.target.sysid

            def listen(msg: Any, rec: _Recorder = rec, sysid: int = sysid) -> None:
                address = getattr(msg, "address", None)
                if address is None or address.source_system != sysid:
                    return
                if rec.on_message(msg) and progress is not None:
                    progress(rec.progress())

            removers.append(link.add_listener(listen))
        for rec in recorders:
            link = await links.get(rec.target)
            await link.wait_for_vehicle(rec.target.sysid, discover_timeout_s)
        if ready is not None:
            ready.set()
        deadline = time.monotonic() + timeout_s
        waits = [asyncio.ensure_future(r.done.wait()) for r in recorders]
        try:
            await asyncio.wait(waits, timeout=max(0.0, deadline - time.monotonic()))
        finally:
            for w in waits:
                w.cancel()
        flying = [r.target.vehicle_id for r in recorders if not r.done.is_set()]
        if flying:
            raise WatchError(f"missions not complete after {timeout_s:g} s: "
                             + ", ".join(flying))
        return {r.target.vehicle_id: r.track() for r in recorders}
    except LinkError as exc:
        raise WatchError(str(exc)) from exc
    finally:
        for remove in removers:
            remove()
        await links.close()


def flown_plan_document(plan: Plan, tracks: Mapping[str, FlownTrack]) -> dict[str, Any]:
    """The plan's document with each vehicle's path replaced by its flown, airborne track.

    Positions go to the local frame with `geodetic_to_local`; z is the take-off site's
    ground height (home) plus the reported relative altitude. Only the airborne part is
    kept, as `path_m` means: from the first sample at the plan's lowest cruise altitude
    (less AIRBORNE_MARGIN_M) to the last, so the vertical climb and descent stay implicit.
    `start_time_s` is when that first sample was taken, on the fleet's shared clock
    (vehicles are timed from the earliest). Vehicles without a track keep no path.
    """
    doc = plan.to_json()
    origin = plan.area.origin
    vehicles = []
    starts: dict[str, float] = {}
    for v in plan.vehicles:
        track = tracks.get(v.id)
        if track is None or not track.times_s:
            continue
        path = np.asarray(v.path_m, dtype=float)
        home_z_m = float(plan.area.terrain.height_at(path[:1, 0], path[:1, 1])[0])
        cruise_rel_m = float(path[:, 2].min()) - home_z_m - AIRBORNE_MARGIN_M
        alt = np.asarray(track.alt_rel_m, dtype=float)
        airborne = np.nonzero(alt >= cruise_rel_m)[0]
        if len(airborne) == 0:
            continue
        keep = slice(int(airborne[0]), int(airborne[-1]) + 1)
        x, y = geodetic_to_local(np.asarray(track.lat_deg)[keep],
                                 np.asarray(track.lon_deg)[keep], origin)
        z = home_z_m + alt[keep]
        starts[v.id] = float(track.times_s[keep.start])
        vehicles.append({"id": v.id, "path_m": np.column_stack([x, y, z]).tolist()})
    epoch_s = min(starts.values(), default=0.0)
    for entry in vehicles:
        entry["start_time_s"] = starts[entry["id"]] - epoch_s
    doc["vehicles"] = vehicles
    doc["metrics"] = {}
    return doc
