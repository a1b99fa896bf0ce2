"""Many simulated vehicles in one process, each on its own port or all on one shared port."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Sequence
from types import TracebackType

from sitl_mock.link import Faults, TcpServer, UdpServer, VehicleEndpoint
from sitl_mock.mission_server import DEFAULT_CAPACITY, Flavour
from sitl_mock.vehicle import Vehicle, VehicleConfig, VehicleState

DEFAULT_HOME = (-35.363262, 149.165237, 584.0)  # lat, lon, alt AMSL (ArduPilot's SITL field)
TICK_S = 0.01


class Fleet:
    """Simulated copters with sysids 1..N behind TCP or UDP servers on loopback by default."""

    def __init__(self, vehicles: int, base_port: int, *, transport: str = "tcp",
                 flavour: Flavour | str = Flavour.ARDUPILOT, time_scale: float = 1.0,
                 faults: Faults | None = None, host: str = "127.0.0.1",
                 boot_delay_s: float = 0.0,
                 home: tuple[float, float, float] = DEFAULT_HOME,
                 homes: Sequence[tuple[float, float, float]] | None = None,
                 signing_key: bytes | None = None, shared_port: bool = False,
                 capacity: int = DEFAULT_CAPACITY, speed_mps: float = 10.0) -> None:
        if vehicles < 1 or vehicles > 255:
            raise ValueError(f"vehicles must be 1..255, got {vehicles}")
        if transport not in ("tcp", "udp"):
            raise ValueError(f"transport must be 'tcp' or 'udp', got {transport!r}")
        if not 0 <= base_port <= 65535 or (base_port and base_port + vehicles - 1 > 65535):
            raise ValueError(f"ports {base_port}..{base_port + vehicles - 1} are not valid")
        if time_scale <= 0:
            raise ValueError(f"time_scale must be > 0, got {time_scale}")
        if boot_delay_s < 0:
            raise ValueError(f"boot_delay_s must be >= 0, got {boot_delay_s}")
        if signing_key is not None and len(signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")
        if homes is not None and len(homes) != vehicles:
            raise ValueError("homes must give one start position per vehicle")
        self.count = vehicles
        self.base_port = base_port
        self.transport = transport
        self.flavour = Flavour(flavour)
        self.time_scale = float(time_scale)
        self.faults = faults or Faults()
        self.host = host
        self.boot_delay_s = boot_delay_s
        self.signing_key = signing_key
        self.shared_port = shared_port
        self._homes = list(homes) if homes is not None else [home] * vehicles
        self._capacity = capacity
        self._speed_mps = speed_mps
        self._t0 = 0.0
        self._urls: tuple[str, ...] = ()
        self._ports: tuple[int, ...] = ()
        self.endpoints: list[VehicleEndpoint] = []
        self.servers: list[TcpServer | UdpServer] = []
        self._task: asyncio.Task | None = None
        self.error: BaseException | None = None

    # --- lifecycle ---------------------------------------------------------------------------
    async def start(self) -> None:
        """Create the vehicles, bind their ports and start the simulation clock."""
        self._t0 = time.monotonic()
        self.endpoints = []
        for k in range(1, self.count + 1):
            config = VehicleConfig(sysid=k, flavour=self.flavour, start=self._homes[k - 1],
                                   boot_delay_s=self.boot_delay_s, capacity=self._capacity,
                                   speed_mps=self._speed_mps, time_scale=self.time_scale)
            self.endpoints.append(VehicleEndpoint(
                Vehicle(config, boot_wall_s=self._t0), signing_key=self.signing_key,
                silent_after_items=self.faults.silent_after_items))
        server_cls = TcpServer if self.transport == "tcp" else UdpServer
        groups = ([self.endpoints] if self.shared_port else [[ep] for ep in self.endpoints])
        self.servers = []
        try:
            for i, group in enumerate(groups):
                port = self.base_port + i if self.base_port else 0
                server = server_cls(group, self.host, port, self.clock, self.faults,
                                    self.signing_key)
                await server.start()
                self.servers.append(server)
        except BaseException:
            await self._close_servers()
            raise
        self._urls = tuple(self.server_of(k).url for k in range(1, self.count + 1))
        self._ports = tuple(self.server_of(k).port for k in range(1, self.count + 1))
        self._task = asyncio.create_task(self._run())

    async def stop(self) -> None:
        """Stop the clock and close every socket; re-raise a failure of the simulation loop."""
        if self._task is not None:
            self._task.cancel()
            await asyncio.wait([self._task], timeout=2.0)
            self._task = None
        await self._close_servers()
        if self.error is not None:
            raise RuntimeError("the simulation loop failed") from self.error

    async def __aenter__(self) -> Fleet:
        await self.start()
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        await self.stop()

    # --- access ------------------------------------------------------------------------------
    def clock(self) -> tuple[float, float]:
        """(wall seconds, simulation seconds since start)."""
        wall_s = time.monotonic()
        return wall_s, (wall_s - self._t0) * self.time_scale

    @property
    def ports(self) -> tuple[int, ...]:
        """The port of each vehicle, by sysid order."""
        return self._ports

    @property
    def urls(self) -> tuple[str, ...]:
        """The connection string of each vehicle, e.g. tcp:127.0.0.1:5760."""
        return self._urls

    def server_of(self, sysid: int) -> TcpServer | UdpServer:
        """The server carrying vehicle `sysid`."""
        return self.servers[0] if self.shared_port else self.servers[sysid - 1]

    def endpoint(self, sysid: int) -> VehicleEndpoint:
        """The link end of vehicle `sysid` (for go_silent and counters)."""
        return self.endpoints[sysid - 1]

    def vehicle(self, sysid: int) -> Vehicle:
        """The simulated vehicle `sysid`."""
        return self.endpoints[sysid - 1].vehicle

    def state(self, sysid: int) -> VehicleState:
        """A snapshot of vehicle `sysid`."""
        return self.vehicle(sysid).state()

    def go_silent(self, sysid: int) -> None:
        """Make vehicle `sysid` stop answering and sending."""
        self.endpoint(sysid).go_silent()

    # --- internals ---------------------------------------------------------------------------
    async def _run(self) -> None:
        try:
            while True:
                for server in self.servers:
                    server.tick()
                await asyncio.sleep(TICK_S)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # kept for stop() so a broken simulation fails loudly
            self.error = exc

    async def _close_servers(self) -> None:
        for server in self.servers:
            await server.stop()
        self.servers = []
