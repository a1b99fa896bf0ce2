"""Sockets for simulated vehicles: TCP and UDP servers with seeded fault injection.

The vehicles themselves are pure (`Vehicle`); this module turns their messages into bytes with
pymavlink (signing them if a key is set), applies link faults per packet in both directions and
routes incoming messages to the vehicle they address, so several vehicles can share one port.
"""

from __future__ import annotations

import asyncio
import random
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_mock.vehicle import Vehicle

Clock = Callable[[], tuple[float, float]]  # -> (wall_s, sim_s)
_SIGNING_EPOCH_S = 1420070400  # 2015-01-01, the MAVLink signing timestamp origin
_REORDER_FLUSH_S = 0.2  # a held packet goes out alone if nothing follows it


def signing_timestamp_now() -> int:
    """The MAVLink 2 signing timestamp for now (10 microsecond units since 2015)."""
    return int((time.time() - _SIGNING_EPOCH_S) * 100_000)


@dataclass(frozen=True)
class Faults:
    """Seeded link faults, applied to every packet in each direction."""

    loss: float = 0.0
    delay_ms: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    seed: int = 0
    silent_after_items: int | None = None

    def __post_init__(self) -> None:
        for name in ("loss", "duplicate", "reorder"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {value}")
        if self.delay_ms < 0:
            raise ValueError(f"delay_ms must be >= 0, got {self.delay_ms}")
        if self.silent_after_items is not None and self.silent_after_items < 0:
            raise ValueError("silent_after_items must be >= 0")


class _Capture:
    """A write-only file that keeps what pymavlink writes into it."""

    def __init__(self) -> None:
        self.packets: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.packets.append(bytes(data))


class FaultyPipe:
    """Loses, duplicates, reorders and delays packets on their way to `deliver`."""

    def __init__(self, faults: Faults, rng: random.Random,
                 deliver: Callable[[Any], None]) -> None:
        self._faults = faults
        self._rng = rng
        self._deliver = deliver
        self._held: Any = None
        self._flush: asyncio.TimerHandle | None = None
        self.lost = 0
        self.duplicated = 0
        self.reordered = 0

    def push(self, packet: Any) -> None:
        """Send one packet through the faults."""
        f = self._faults
        if f.loss and self._rng.random() < f.loss:
            self.lost += 1
            return
        copies = 1
        if f.duplicate and self._rng.random() < f.duplicate:
            copies = 2
            self.duplicated += 1
        if self._held is None and f.reorder and self._rng.random() < f.reorder:
            self._held = packet
            self.reordered += 1
            self._flush = asyncio.get_running_loop().call_later(_REORDER_FLUSH_S,
                                                                 self._release)
            return
        for _ in range(copies):
            self._later(packet)
        self._release()

    def close(self) -> None:
        """Forget a held packet and its timer."""
        if self._flush is not None:
            self._flush.cancel()
        self._held = None

    def _release(self) -> None:
        if self._flush is not None:
            self._flush.cancel()
            self._flush = None
        if self._held is not None:
            held, self._held = self._held, None
            self._later(held)

    def _later(self, packet: Any) -> None:
        if self._faults.delay_ms > 0:
            asyncio.get_running_loop().call_later(self._faults.delay_ms / 1000.0,
                                                  self._deliver, packet)
        else:
            self._deliver(packet)


class VehicleEndpoint:
    """One vehicle on a link: its encoder, its silence switch and its counters."""

    def __init__(self, vehicle: Vehicle, *, signing_key: bytes | None = None,
                 silent_after_items: int | None = None) -> None:
        self.vehicle = vehicle
        self.sysid = vehicle.config.sysid
        self._capture = _Capture()
        self._encoder = mavlink2.MAVLink(self._capture, srcSystem=self.sysid,
                                         srcComponent=vehicle.config.compid)
        if signing_key is not None:
            self._encoder.signing.secret_key = signing_key
            self._encoder.signing.sign_outgoing = True
            self._encoder.signing.timestamp = signing_timestamp_now()
        self._silent_after_items = silent_after_items
        self.items_received = 0
        self.silent = False
        self.sent: dict[str, int] = {}
        self.received: dict[str, int] = {}

    def go_silent(self) -> None:
        """Stop answering and sending anything, as a vehicle that lost its radio."""
        self.silent = True

    def resume(self) -> None:
        """Talk again after `go_silent`."""
        self.silent = False

    def handle(self, msg: mavlink2.MAVLink_message, wall_s: float, sim_s: float) -> list[bytes]:
        """Feed one incoming message to the vehicle; return the packets to send."""
        if self.silent:
            return []
        kind = msg.get_type()
        self.received[kind] = self.received.get(kind, 0) + 1
        if kind in ("MISSION_ITEM", "MISSION_ITEM_INT"):
            limit = self._silent_after_items
            if limit is not None and self.items_received >= limit:
                self.silent = True  # N items were answered; item N + 1 never is
                return []
            self.items_received += 1
        return self._encode(self.vehicle.on_message(msg, wall_s, sim_s))

    def tick(self, wall_s: float, sim_s: float, *, listened: bool = True) -> list[bytes]:
        """Advance the vehicle; return the packets to send (none when nobody listens)."""
        out = self.vehicle.on_tick(wall_s, sim_s)
        return [] if self.silent or not listened else self._encode(out)

    def _encode(self, msgs: list) -> list[bytes]:
        for m in msgs:
            self._encoder.send(m)
            kind = m.get_type()
            self.sent[kind] = self.sent.get(kind, 0) + 1
        packets, self._capture.packets = self._capture.packets, []
        return packets


def _make_parser(signing_key: bytes | None) -> mavlink2.MAVLink:
    parser = mavlink2.MAVLink(None)
    parser.robust_parsing = True  # bad bytes and bad signatures come back as BAD_DATA
    if signing_key is not None:
        parser.signing.secret_key = signing_key
        parser.signing.timestamp = signing_timestamp_now()
    return parser


class _Server:
    """What TCP and UDP servers share: routing to vehicles and the fault pipes."""

    scheme = ""

    def __init__(self, endpoints: list[VehicleEndpoint], host: str, port: int, clock: Clock,
                 faults: Faults, signing_key: bytes | None) -> None:
        self.endpoints = endpoints
        self.host = host
        self.port = port
        self._clock = clock
        self._faults = faults
        self._signing_key = signing_key
        rng = random.Random(f"{faults.seed}:{port}:{[e.sysid for e in endpoints]}")
        self.incoming = FaultyPipe(faults, random.Random(rng.random()), self._dispatch)
        self.outgoing = FaultyPipe(faults, random.Random(rng.random()), self._write)
        self.rejected = 0  # incoming packets refused: bad bytes or bad/missing signature

    @property
    def url(self) -> str:
        """The connection string a GCS uses, e.g. tcp:127.0.0.1:5760."""
        return f"{self.scheme}:{self.host}:{self.port}"

    def send(self, packets: list[bytes]) -> None:
        """Send vehicle packets to the GCS through the outgoing faults."""
        for p in packets:
            self.outgoing.push(p)

    def tick(self) -> None:
        """Advance every vehicle on this server and send what they produce."""
        wall_s, sim_s = self._clock()
        listened = self.has_peer()
        for ep in self.endpoints:
            self.send(ep.tick(wall_s, sim_s, listened=listened))

    def has_peer(self) -> bool:
        """Whether any GCS could hear what the vehicles send now."""
        raise NotImplementedError

    def _feed(self, parser: mavlink2.MAVLink, data: bytes) -> None:
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises plain errors on some malformed input
            self.rejected += 1
            return
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.rejected += 1
                continue
            self.incoming.push(m)

    def _dispatch(self, msg: mavlink2.MAVLink_message) -> None:
        target = getattr(msg, "target_system", 0)
        wall_s, sim_s = self._clock()
        for ep in self.endpoints:
            if target in (0, ep.sysid):
                self.send(ep.handle(msg, wall_s, sim_s))

    def _write(self, packet: bytes) -> None:
        raise NotImplementedError

    def _close_pipes(self) -> None:
        self.incoming.close()
        self.outgoing.close()


class TcpServer(_Server):
    """A TCP server a GCS connects to; every connected client hears the vehicles."""

    scheme = "tcp"

    def __init__(self, endpoints: list[VehicleEndpoint], host: str, port: int, clock: Clock,
                 faults: Faults, signing_key: bytes | None = None) -> None:
        super().__init__(endpoints, host, port, clock, faults, signing_key)
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._tasks: set[asyncio.Task] = set()

    async def start(self) -> None:
        """Bind and listen; with port 0 the system picks a free port."""
        self._server = await asyncio.start_server(self._client, self.host, self.port)
        self.port = self._server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        """Close the listening socket and every client connection."""
        self._close_pipes()
        if self._server is not None:
            self._server.close()
        for w in list(self._writers):
            w.close()
        for t in list(self._tasks):
            t.cancel()
        if self._tasks:
            await asyncio.wait(list(self._tasks), timeout=2.0)
        if self._server is not None:
            await asyncio.wait_for(self._server.wait_closed(), timeout=2.0)
            self._server = None

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        task = asyncio.current_task()
        if task is not None:
            self._tasks.add(task)
        self._writers.add(writer)
        parser = _make_parser(self._signing_key)
        try:
            while True:
                data = await reader.read(4096)
                if not data:
                    break
                self._feed(parser, data)
        except (ConnectionError, asyncio.CancelledError):
            pass
        finally:
            self._writers.discard(writer)
            writer.close()
            if task is not None:
                self._tasks.discard(task)

    def has_peer(self) -> bool:
        """Whether a GCS is connected."""
        return bool(self._writers)

    def _write(self, packet: bytes) -> None:
        for w in list(self._writers):
            if w.is_closing():
                self._writers.discard(w)
                continue
            w.write(packet)


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, server: UdpServer) -> None:
        self._server = server

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._server.on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        pass  # an ICMP "port unreachable" from a GCS that went away is not fatal


class UdpServer(_Server):
    """A UDP port the vehicles listen on; they answer the address they last heard from."""

    scheme = "udp"

    def __init__(self, endpoints: list[VehicleEndpoint], host: str, port: int, clock: Clock,
                 faults: Faults, signing_key: bytes | None = None) -> None:
        super().__init__(endpoints, host, port, clock, faults, signing_key)
        self._transport: asyncio.DatagramTransport | None = None
        self._peer: tuple[str, int] | None = None
        self._parsers: dict[tuple[str, int], mavlink2.MAVLink] = {}

    async def start(self) -> None:
        """Bind the UDP port; with port 0 the system picks a free port."""
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(lambda: _Datagrams(self),
                                                           local_addr=(self.host, self.port))
        self._transport = transport
        self.port = transport.get_extra_info("sockname")[1]

    async def stop(self) -> None:
        """Close the UDP socket."""
        self._close_pipes()
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    def on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        """Take one datagram from a GCS."""
        self._peer = addr
        parser = self._parsers.get(addr)
        if parser is None:
            parser = self._parsers[addr] = _make_parser(self._signing_key)
        self._feed(parser, data)

    def has_peer(self) -> bool:
        """Whether a GCS has been heard from."""
        return self._peer is not None

    def _write(self, packet: bytes) -> None:
        if self._transport is not None and self._peer is not None:
            self._transport.sendto(packet, self._peer)
