"""Live vehicle state for the service: one Link per vehicle URL, the latest state per vehicle.

The hub runs on the service's event loop. Each distinct connection string gets one task that
opens a mavlink_bridge Link, listens, and reopens it with exponential backoff when it cannot
be opened or goes away, so a missing vehicle never blocks a request. Messages are folded into
per-vehicle state by a synchronous listener; routes on worker threads read that state under a
lock. The hub also remembers, in memory only, which vehicles a plan was uploaded to, when each
started, and every position flown since, from which a plan's covered fraction is computed.

Upload and start go through the hub as well, because a listening connection (udpin, serial)
cannot be opened twice: the hub lets go of it while the fleet upload uses it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavlink_bridge.link import Link, LinkError, open_link
from mavlink_bridge.messages import (
    BatteryStatus,
    GlobalPositionInt,
    Heartbeat,
    Message,
    MissionCurrent,
    MissionItemReached,
    SysStatus,
)
from mavlink_bridge.upload import (
    VehicleStartReport,
    VehicleTarget,
    VehicleUploadReport,
    start_missions,
    upload_plan,
)
from mavlink_bridge.vehicle import mode_name
from planner.plan import Plan

log = logging.getLogger(__name__)

# Reconnect delays double from the first to the last after every failed attempt.
BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 10.0
CONNECT_TIMEOUT_S = 3.0
# A vehicle counts as connected while its autopilot's HEARTBEAT (1 Hz) is this fresh.
CONNECTED_WITHIN_S = 3.0
# MAV_COMP_ID_USER1: the uploader speaks as component 190 on its own links; a second GCS
# endpoint with the same ids would make the autopilot route replies to either link.
HUB_COMPONENT_ID = 25
AUTOPILOT_COMPONENT_ID = 1
MAV_TYPE_GCS = 6
MISSION_STATE_COMPLETE = 5
# The flown track keeps a point once the vehicle moved this far from the last kept one,
# and at most this many points per vehicle (the oldest half goes when it is full).
TRACK_STEP_M = 1.0
TRACK_MAX_POINTS = 200_000
_M_PER_DEG = 111_320.0
# Schemes whose local end is a listener or a device: only one Link can hold them at a time.
_EXCLUSIVE_SCHEMES = ("udpin", "udp", "serial")

Opener = Callable[[str, bytes | None], Awaitable[Link]]
Uploader = Callable[..., Awaitable[list[VehicleUploadReport]]]
Starter = Callable[..., Awaitable[list[VehicleStartReport]]]


async def open_vehicle_link(url: str, signing_key: bytes | None) -> Link:
    """The hub's default way to open a connection string (LinkError when it cannot)."""
    return await open_link(url, component_id=HUB_COMPONENT_ID, signing_key=signing_key,
                           connect_timeout_s=CONNECT_TIMEOUT_S)


@dataclass(frozen=True)
class VehicleAccess:
    """How one registered vehicle is reached: its id, connection string, sysid and key."""

    vehicle_id: int
    url: str
    sysid: int
    signing_key: bytes | None = field(default=None, repr=False)


@dataclass
class _VehicleState:
    access: VehicleAccess
    heartbeat_s: float | None = None
    autopilot: int | None = None
    custom_mode: int | None = None
    armed: bool | None = None
    position: GlobalPositionInt | None = None
    battery_pct: int | None = None
    mission_seq: int | None = None
    mission_total: int | None = None
    mission_state: int | None = None
    reached: set[int] = field(default_factory=set)
    plan_id: int | None = None
    plan_vehicle: str | None = None
    # Flown (lat, lon) points; track[0] has absolute index track_offset.
    track: list[tuple[float, float]] = field(default_factory=list)
    track_offset: int = 0
    flight_start: int | None = None


@dataclass
class _Connection:
    url: str
    signing_key: bytes | None
    link: Link | None = None
    error: str | None = None
    task: asyncio.Task[None] | None = None
    allowed: asyncio.Event = field(default_factory=asyncio.Event)


@dataclass
class _Coverage:
    starts: dict[int, int]
    upto: dict[int, int]
    mask: np.ndarray


class TelemetryHub:
    """Links to the registered vehicles, their latest state and the flights of started plans."""

    def __init__(self, *, opener: Opener = open_vehicle_link, uploader: Uploader = upload_plan,
                 starter: Starter = start_missions) -> None:
        self._opener = opener
        self._uploader = uploader
        self._starter = starter
        self._loop: asyncio.AbstractEventLoop | None = None
        self._lock = threading.Lock()
        self._coverage_lock = threading.Lock()
        self._vehicles: dict[int, _VehicleState] = {}
        self._connections: dict[str, _Connection] = {}
        self._uploads: dict[int, list[tuple[int, str]]] = {}
        self._coverage: dict[int, _Coverage] = {}
        self._closed = False

    # --- life cycle ---

    async def start(self) -> None:
        """Bind the hub to the running event loop; links open as vehicles are used."""
        self._loop = asyncio.get_running_loop()

    async def close(self) -> None:
        """Stop every link task and close every link."""
        self._closed = True
        with self._lock:
            connections = list(self._connections.values())
            self._connections.clear()
        tasks = [c.task for c in connections if c.task is not None]
        for task in tasks:
            task.cancel()
        if tasks:
            await asyncio.wait(tasks, timeout=5.0)
        for c in connections:
            if c.link is not None:
                await c.link.close()

    # --- vehicles ---

    def ensure(self, access: VehicleAccess) -> None:
        """Know this vehicle and open (or keep) a link to its URL; callable from any thread."""
        with self._lock:
            state = self._vehicles.get(access.vehicle_id)
            if state is None or state.access != access:
                self._vehicles[access.vehicle_id] = _VehicleState(access)
            known = access.url in self._connections
        if known or self._loop is None or self._closed:
            return
        try:
            here = asyncio.get_running_loop() is self._loop
        except RuntimeError:
            here = False
        if here:
            # At once, so an upload that follows sees (and can release) the connection.
            self._connect(access.url, access.signing_key)
        else:
            self._loop.call_soon_threadsafe(self._connect, access.url, access.signing_key)

    def forget(self, vehicle_id: int) -> None:
        """Drop an unregistered vehicle, and its link when no other vehicle uses the URL."""
        with self._lock:
            state = self._vehicles.pop(vehicle_id, None)
            if state is None:
                return
            url = state.access.url
            if any(v.access.url == url for v in self._vehicles.values()):
                return
            conn = self._connections.pop(url, None)
        if conn is not None and conn.task is not None and self._loop is not None:
            self._loop.call_soon_threadsafe(conn.task.cancel)

    def _connect(self, url: str, signing_key: bytes | None) -> None:
        with self._lock:
            if url in self._connections or self._closed:
                return
            conn = _Connection(url, signing_key)
            conn.allowed.set()
            self._connections[url] = conn
        conn.task = asyncio.get_running_loop().create_task(self._maintain(conn),
                                                           name=f"telemetry {url}")

    async def _maintain(self, conn: _Connection) -> None:
        delay_s = BACKOFF_FIRST_S
        while True:
            await conn.allowed.wait()
            try:
                link = await self._opener(conn.url, conn.signing_key)
            except (LinkError, OSError, ValueError) as exc:
                conn.error = str(exc)
                await asyncio.sleep(delay_s)
                delay_s = min(2 * delay_s, BACKOFF_MAX_S)
                continue
            conn.link, conn.error, delay_s = link, None, BACKOFF_FIRST_S
            remove = link.add_listener(lambda msg, url=conn.url: self._on_message(url, msg))
            closed = link.subscribe(lambda _msg: False)
            try:
                with contextlib.suppress(LinkError):
                    await closed.get()  # returns only by raising, once the link is gone
                conn.error = link.closed_reason
            finally:
                closed.close()
                remove()
                conn.link = None
                await link.close()
            await asyncio.sleep(delay_s)

    def _on_message(self, url: str, msg: Message) -> None:
        sysid = msg.address.source_system
        with self._lock:
            for state in self._vehicles.values():
                if state.access.url == url and state.access.sysid == sysid:
                    _fold(state, msg)

    # --- reading state ---

    def state(self, vehicle_id: int) -> dict[str, Any]:
        """The latest state of a vehicle (nulls where nothing has been heard)."""
        with self._lock:
            state = self._vehicles.get(vehicle_id)
            if state is None:
                return _unknown_state()
            return self._public(state)

    def states(self) -> list[dict[str, Any]]:
        """Every known vehicle's state with its id and plan vehicle, by vehicle id."""
        with self._lock:
            return [{"vehicle_id": vid, "plan_vehicle": s.plan_vehicle, **self._public(s)}
                    for vid, s in sorted(self._vehicles.items())]

    def _public(self, s: _VehicleState) -> dict[str, Any]:
        now_s = time.monotonic()
        age_s = None if s.heartbeat_s is None else now_s - s.heartbeat_s
        conn = self._connections.get(s.access.url)
        link_up = conn is not None and conn.link is not None and not conn.link.closed
        p = s.position
        return {
            "connected": bool(link_up and age_s is not None and age_s <= CONNECTED_WITHIN_S),
            "heartbeat_age_s": None if age_s is None else round(age_s, 3),
            "mode": (None if s.autopilot is None or s.custom_mode is None
                     else mode_name(s.autopilot, s.custom_mode)),
            "armed": s.armed,
            "lat_deg": None if p is None else p.lat_deg,
            "lon_deg": None if p is None else p.lon_deg,
            "alt_rel_m": None if p is None else p.relative_alt_m,
            "heading_deg": None if p is None else p.heading_deg,
            "battery_pct": s.battery_pct,
            "mission_seq": s.mission_seq,
            "mission_total": s.mission_total,
            "mission_state": s.mission_state,
            "items_reached": len(s.reached),
        }

    # --- upload, start and flights ---

    @contextlib.asynccontextmanager
    async def _released(self, urls: Sequence[str]) -> AsyncIterator[None]:
        """Let go of listening links on these URLs while the fleet code opens its own."""
        held = []
        with self._lock:
            for url in dict.fromkeys(urls):
                conn = self._connections.get(url)
                if conn is not None and url.partition(":")[0] in _EXCLUSIVE_SCHEMES:
                    held.append(conn)
        for conn in held:
            conn.allowed.clear()
            if conn.link is not None:
                await conn.link.close()
        try:
            yield
        finally:
            for conn in held:
                conn.allowed.set()

    async def upload(self, plan_id: int, plan: Plan,
                     assignments: Sequence[tuple[VehicleAccess, str]]
                     ) -> list[VehicleUploadReport]:
        """Upload and verify each plan vehicle's lists on its registered vehicle, all at once.

        Vehicles whose upload succeeded become the plan's uploaded vehicles.
        """
        for access, _ in assignments:
            self.ensure(access)
        targets = [VehicleTarget(name, a.url, a.sysid, a.signing_key) for a, name in assignments]
        async with self._released([a.url for a, _ in assignments]):
            reports = await self._uploader(plan, targets)
        uploaded = [(a.vehicle_id, name) for (a, name), r in zip(assignments, reports, strict=True)
                    if r.ok]
        with self._lock:
            self._uploads[plan_id] = uploaded
            self._coverage.pop(plan_id, None)
            for vid, name in uploaded:
                state = self._vehicles.get(vid)
                if state is not None:
                    state.plan_id, state.plan_vehicle = plan_id, name
                    state.flight_start = None
                    _reset_mission(state)
        return reports

    def uploaded(self, plan_id: int) -> list[tuple[int, str]]:
        """(vehicle id, plan vehicle) of the vehicles the plan was last uploaded to."""
        with self._lock:
            return list(self._uploads.get(plan_id, []))

    def plan_vehicle(self, vehicle_id: int) -> str | None:
        """The plan vehicle (uav1, ...) this vehicle last received, if any."""
        with self._lock:
            state = self._vehicles.get(vehicle_id)
            return None if state is None else state.plan_vehicle

    async def start_missions(self, vehicles: Sequence[tuple[VehicleAccess, str]]
                             ) -> list[VehicleStartReport]:
        """Arm each vehicle, switch it to AUTO and start its mission; a flight begins for each."""
        for access, _ in vehicles:
            self.ensure(access)
        targets = [VehicleTarget(name, a.url, a.sysid, a.signing_key) for a, name in vehicles]
        # Mark the flight's start before commanding it: a fast vehicle reaches items (and
        # moves) while the other vehicles are still being started.
        with self._lock:
            before = {}
            for access, _ in vehicles:
                state = self._vehicles.get(access.vehicle_id)
                if state is not None:
                    before[access.vehicle_id] = (state.flight_start, set(state.reached))
                    state.flight_start = state.track_offset + len(state.track)
                    _reset_mission(state)
        async with self._released([a.url for a, _ in vehicles]):
            reports = await self._starter(targets)
        with self._lock:
            for (access, _), report in zip(vehicles, reports, strict=True):
                state = self._vehicles.get(access.vehicle_id)
                if not report.ok and state is not None and access.vehicle_id in before:
                    # Nothing started: the vehicle's earlier flight still stands.
                    state.flight_start, state.reached = before[access.vehicle_id]
        return reports

    def progress(self, plan_id: int, doc: dict[str, Any],
                 required: np.ndarray) -> dict[str, Any]:
        """Each uploaded vehicle's mission progress and the fraction of required cells covered.

        A cell counts once its centre was within the sensor radius of the polyline of the
        positions a vehicle reported since it started this plan.
        """
        from mavlink_bridge.convert import geodetic_to_local
        from planner.area import Origin
        from planner.bresenham import path_coverage

        area = doc["area"]
        rows, cols, cell_m = int(area["rows"]), int(area["cols"]), float(area["cell_size_m"])
        radius_m = float(doc["constraints"]["sensor_radius_m"])
        o = doc["origin"]
        origin = Origin(float(o["lat"]), float(o["lon"]), float(o["alt_amsl_m"]))
        vehicles: dict[str, dict[str, Any]] = {}
        pieces: dict[int, tuple[int, list[tuple[float, float]]]] = {}
        with self._coverage_lock:
            with self._lock:
                cov = self._coverage.get(plan_id)
                starts = {}
                for vid, name in self._uploads.get(plan_id, []):
                    s = self._vehicles.get(vid)
                    flying = s is not None and s.plan_id == plan_id
                    reached = len(s.reached) if flying else 0
                    vehicles[name] = {
                        "vehicle_id": vid, "items_reached": reached,
                        "mission_total": (s.mission_total or 0) if flying else 0,
                        "mission_state": (s.mission_state or 0) if flying else 0,
                        "complete": bool(flying and s.mission_state == MISSION_STATE_COMPLETE
                                         and s.flight_start is not None and reached > 0)}
                    if flying and s.flight_start is not None:
                        starts[vid] = s.flight_start
                if cov is None or cov.starts != starts or cov.mask.shape != (rows, cols):
                    cov = _Coverage(dict(starts), dict(starts), np.zeros((rows, cols), bool))
                    self._coverage[plan_id] = cov
                for vid, start in starts.items():
                    s = self._vehicles[vid]
                    first = max(cov.upto[vid] - 1, start, s.track_offset)
                    end = s.track_offset + len(s.track)
                    if end > first:
                        pieces[vid] = (end, s.track[first - s.track_offset:])
            for vid, (end, points) in pieces.items():
                lat, lon = np.asarray(points, float).T
                x_m, y_m = geodetic_to_local(lat, lon, origin)
                cov.mask |= path_coverage(np.column_stack([x_m, y_m]), rows, cols, cell_m,
                                          radius_m)
                cov.upto[vid] = end
            need = int(required.sum())
            covered = int((cov.mask & required).sum())
        return {"vehicles": vehicles, "covered_fraction": 1.0 if need == 0 else covered / need}


def _unknown_state() -> dict[str, Any]:
    return {"connected": False, "heartbeat_age_s": None, "mode": None, "armed": None,
            "lat_deg": None, "lon_deg": None, "alt_rel_m": None, "heading_deg": None,
            "battery_pct": None, "mission_seq": None, "mission_total": None,
            "mission_state": None, "items_reached": 0}


def _reset_mission(state: _VehicleState) -> None:
    # What the vehicle said about its previous mission says nothing about the new one.
    state.reached = set()
    state.mission_seq = state.mission_total = state.mission_state = None


def _fold(state: _VehicleState, msg: Message) -> None:
    """Update one vehicle's state with a message it sent."""
    if isinstance(msg, Heartbeat):
        if msg.address.source_component == AUTOPILOT_COMPONENT_ID and msg.type != MAV_TYPE_GCS:
            state.heartbeat_s = time.monotonic()
            state.autopilot, state.custom_mode, state.armed = (msg.autopilot, msg.custom_mode,
                                                               msg.armed)
    elif isinstance(msg, GlobalPositionInt):
        state.position = msg
        _track(state, msg.lat_deg, msg.lon_deg)
    elif isinstance(msg, SysStatus):
        if msg.battery_remaining_pct is not None:
            state.battery_pct = msg.battery_remaining_pct
    elif isinstance(msg, BatteryStatus):
        if msg.remaining_pct is not None:
            state.battery_pct = msg.remaining_pct
    elif isinstance(msg, MissionCurrent):
        state.mission_seq, state.mission_total = msg.seq, msg.total
        state.mission_state = msg.mission_state
    elif isinstance(msg, MissionItemReached):
        state.reached.add(msg.seq)


def _track(state: _VehicleState, lat_deg: float, lon_deg: float) -> None:
    if state.track:
        lat0, lon0 = state.track[-1]
        north_m = (lat_deg - lat0) * _M_PER_DEG
        east_m = (lon_deg - lon0) * _M_PER_DEG * math.cos(math.radians(lat0))
        if north_m * north_m + east_m * east_m < TRACK_STEP_M * TRACK_STEP_M:
            return
    state.track.append((lat_deg, lon_deg))
    if len(state.track) > TRACK_MAX_POINTS:
        drop = TRACK_MAX_POINTS // 2
        del state.track[:drop]
        state.track_offset += drop
