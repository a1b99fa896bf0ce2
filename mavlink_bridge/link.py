"""Asyncio MAVLink links (UDP, TCP, serial) and a generic driver for mission transfers.

A `Link` owns one connection and one `Codec`: it decodes what arrives, keeps the last
HEARTBEAT of every system it hears (discovery), fans messages out to subscribers, sends a
1 Hz GCS HEARTBEAT and encodes what it is asked to send. Protocol logic lives elsewhere
(`transfer` state machines); `run_transfer` is the thin loop that feeds one of them from a
link, ticks it at its deadlines and sends what it answers.

Connection strings follow mavutil/MAVProxy: `udpin:HOST:PORT` listens (answers the last
peer heard), `udpout:HOST:PORT` sends to a peer, `tcp:HOST:PORT` connects, and
`serial:/dev/ttyUSB0:57600` or a bare device path (`/dev/ttyACM0[:BAUD]`) opens a serial
port through pyserial. MAVSDK's `udpin://`, `udpout://`, `tcp://`, `serial://` spellings
are accepted too.
"""

from __future__ import annotations

import asyncio
import time
from collections import deque
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from mavlink_bridge.codec import Codec
from mavlink_bridge.messages import Address, Heartbeat, Message, StatusText
from mavlink_bridge.transfer import MissionTimeout, Transfer, TransferProgress

# MAV_TYPE_GCS and MAV_AUTOPILOT_INVALID: what a ground station says it is.
MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
# MAV_STATE_ACTIVE.
MAV_STATE_ACTIVE = 4
DEFAULT_BAUD = 57600
DEFAULT_CONNECT_TIMEOUT_S = 5.0
DEFAULT_HEARTBEAT_PERIOD_S = 1.0
# A subscriber that stops reading loses its oldest messages rather than growing forever.
DEFAULT_QUEUE_SIZE = 20_000
# After an error ACK, ArduPilot's explaining STATUSTEXT may follow in the next packet.
_STATUS_GRACE_S = 0.1
_SCHEMES = {"udpin": "udpin", "udp": "udpin", "udpout": "udpout", "tcp": "tcp",
            "serial": "serial"}


class LinkError(Exception):
    """A link that cannot be opened or has gone away; the message says which and why."""


class LinkTimeout(LinkError):
    """Nothing awaited arrived on the link in time."""


@dataclass(frozen=True)
class LinkUrl:
    """A parsed connection string."""

    scheme: str  # "udpin", "udpout", "tcp" or "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial:{self.device}:{self.baud}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme}:{host}:{self.port}"


def parse_url(url: str) -> LinkUrl:
    """Parse a connection string; raises LinkError naming what is wrong with it."""
    text = url.strip()
    if not text:
        raise LinkError("empty connection string")
    if text.startswith("/") or text.upper().startswith("COM"):
        return _parse_serial(text, url)
    scheme, sep, rest = text.partition(":")
    if not sep:
        raise LinkError(f"{url!r}: expected udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
                        "serial:DEVICE:BAUD or a device path")
    scheme = scheme.lower()
    if rest.startswith("//"):
        rest = rest[2:]
    if scheme not in _SCHEMES:
        raise LinkError(f"{url!r}: unknown scheme {scheme!r} (use udpin, udpout, tcp or serial)")
    kind = _SCHEMES[scheme]
    if kind == "serial":
        return _parse_serial(rest, url)
    if rest.startswith("["):
        host, bracket, tail = rest[1:].partition("]")
        if not bracket or not tail.startswith(":"):
            raise LinkError(f"{url!r}: expected [IPV6]:PORT")
        port_text = tail[1:]
    else:
        host, colon, port_text = rest.rpartition(":")
        if not colon:
            raise LinkError(f"{url!r}: missing :PORT")
    if not host:
        # mavutil's "udpin::14550" style means every interface for a listener only.
        if kind != "udpin":
            raise LinkError(f"{url!r}: missing host")
        host = "0.0.0.0"
    port = _int_field(port_text, "port", url)
    low = 0 if kind == "udpin" else 1
    if not low <= port <= 65535:
        raise LinkError(f"{url!r}: port {port} outside {low}..65535")
    return LinkUrl(kind, host=host, port=port)


def _parse_serial(rest: str, url: str) -> LinkUrl:
    # Both "DEVICE:BAUD" and mavutil's "DEVICE,BAUD"; a device path never contains either.
    device, baud_text = rest, ""
    for sep in (",", ":"):
        if sep in rest:
            device, _, baud_text = rest.rpartition(sep)
            break
    if not device:
        raise LinkError(f"{url!r}: missing serial device")
    baud = _int_field(baud_text, "baud rate", url) if baud_text else DEFAULT_BAUD
    if baud <= 0:
        raise LinkError(f"{url!r}: baud rate must be positive, got {baud}")
    return LinkUrl("serial", device=device, baud=baud)


def _int_field(text: str, name: str, url: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise LinkError(f"{url!r}: {name} {text!r} is not a number") from None


@dataclass(frozen=True)
class HeardSystem:
    """A system heard on a link: its ids, its last HEARTBEAT and when (monotonic seconds)."""

    sysid: int
    compid: int
    heartbeat: Heartbeat
    heard_s: float

    @property
    def is_vehicle(self) -> bool:
        """False for other ground stations, which also send heartbeats."""
        return self.heartbeat.type != MAV_TYPE_GCS


@dataclass(frozen=True)
class LinkStats:
    """Counters of one link."""

    bytes_in: int
    bytes_out: int
    messages_in: int
    messages_out: int
    heartbeats_sent: int
    rejected_unsigned: int
    rejected_bad_signature: int
    bad_packets: int
    dropped_by_slow_subscribers: int


MessageFilter = Callable[[Message], bool] | type | tuple[type, ...] | None


def _as_predicate(flt: MessageFilter) -> Callable[[Message], bool]:
    if flt is None:
        return lambda _m: True
    if isinstance(flt, type | tuple):
        kinds = flt
        return lambda m: isinstance(m, kinds)
    return flt


_CLOSED = object()


class Subscription:
    """Messages of one filter, queued from the moment of subscribing; an async iterator.

    Use `async with link.subscribe(...) as sub:` (or `close()` in a finally) so the link
    stops queueing for it; iteration ends when the subscription or the link closes.
    """

    def __init__(self, link: Link, predicate: Callable[[Message], bool], maxsize: int) -> None:
        self._link = link
        self._predicate = predicate
        self._queue: deque[Any] = deque()
        self._maxsize = maxsize
        self._waiter: asyncio.Future[None] | None = None
        self._closed = False
        self.dropped = 0

    def _offer(self, msg: Any) -> None:
        if self._closed:
            return
        if msg is not _CLOSED:
            if not self._predicate(msg):
                return
            if len(self._queue) >= self._maxsize:
                self._queue.popleft()
                self.dropped += 1
                self._link._dropped += 1
        self._queue.append(msg)
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)

    def get_nowait(self) -> Message | None:
        """The next queued message, or None when none is queued."""
        if not self._queue or self._queue[0] is _CLOSED:
            if self._queue and self._queue[0] is _CLOSED:
                raise LinkError(self._link.closed_reason or "link closed")
            return None
        return self._queue.popleft()

    async def get(self, timeout_s: float | None = None) -> Message:
        """The next message; LinkTimeout after `timeout_s`, LinkError if the link closed."""
        if self._closed:
            raise LinkError("subscription closed")
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while True:
            msg = self.get_nowait()
            if msg is not None:
                return msg
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                raise LinkTimeout(f"no message within {timeout_s} s")
            await self._wait(remaining)

    async def _wait(self, timeout_s: float | None) -> None:
        waiter = self._waiter = asyncio.get_running_loop().create_future()
        try:
            await asyncio.wait([waiter], timeout=timeout_s)
        finally:
            self._waiter = None
            waiter.cancel()

    def close(self) -> None:
        """Stop receiving; idempotent."""
        if not self._closed:
            self._closed = True
            self._link._unsubscribe(self)
            self._queue.clear()

    def __aiter__(self) -> Subscription:
        return self

    async def __anext__(self) -> Message:
        try:
            return await self.get()
        except LinkError:
            self.close()
            raise StopAsyncIteration from None

    async def __aenter__(self) -> Subscription:
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        self.close()


class _Transport:
    """Bytes in and out; the Link does everything else."""

    def write(self, data: bytes) -> None:
        raise NotImplementedError

    async def drain(self) -> None:
        return None

    async def close(self) -> None:
        raise NotImplementedError

    @property
    def local_address(self) -> tuple[str, int] | None:
        return None


class Link:
    """One MAVLink connection with discovery, subscriptions and a GCS heartbeat."""

    def __init__(self, url: LinkUrl, codec: Codec, *,
                 heartbeat_period_s: float | None = DEFAULT_HEARTBEAT_PERIOD_S) -> None:
        self.url = url
        self.codec = codec
        self._transport: _Transport | None = None
        self._subs: set[Subscription] = set()
        self._listeners: list[Callable[[Message], None]] = []
        self._heard: dict[tuple[int, int], HeardSystem] = {}
        self._heartbeat_period_s = heartbeat_period_s
        self._heartbeat_task: asyncio.Task[None] | None = None
        self._closed = False
        self.closed_reason: str | None = None
        self._bytes_in = 0
        self._bytes_out = 0
        self._msgs_in = 0
        self._msgs_out = 0
        self._heartbeats_sent = 0
        self._dropped = 0

    # --- life cycle ---

    def _attach(self, transport: _Transport) -> None:
        self._transport = transport
        if self._heartbeat_period_s is not None:
            self._heartbeat_task = asyncio.get_running_loop().create_task(
                self._heartbeat_loop(self._heartbeat_period_s))

    async def close(self) -> None:
        """Stop the heartbeat, close the connection and end every subscription."""
        if self._closed:
            return
        self._lost("link closed")
        task, self._heartbeat_task = self._heartbeat_task, None
        if task is not None:
            task.cancel()
            await asyncio.wait([task], timeout=1.0)
        if self._transport is not None:
            await self._transport.close()

    async def __aenter__(self) -> Link:
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        await self.close()

    @property
    def closed(self) -> bool:
        """True once closed by us or lost."""
        return self._closed

    @property
    def local_address(self) -> tuple[str, int] | None:
        """The (host, port) this end is bound to, for sockets."""
        return None if self._transport is None else self._transport.local_address

    # --- sending ---

    def send(self, *msgs: Message) -> None:
        """Encode and write messages now; raises LinkError once the link is closed."""
        if self._closed or self._transport is None:
            raise LinkError(self.closed_reason or f"{self.url}: link not open")
        for msg in msgs:
            data = self.codec.encode(msg)
            self._transport.write(data)
            self._bytes_out += len(data)
            self._msgs_out += 1

    async def drain(self) -> None:
        """Wait until the operating system has taken what was written (TCP flow control)."""
        if self._transport is not None and not self._closed:
            await self._transport.drain()

    def address(self, target_system: int, target_component: int = 0) -> Address:
        """An address from this link's own ids to a target."""
        return self.codec.address(target_system, target_component)

    async def _heartbeat_loop(self, period_s: float) -> None:
        hb = Heartbeat(self.codec.address(0, 0), MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0,
                       MAV_STATE_ACTIVE)
        next_s = time.monotonic()
        while not self._closed:
            try:
                self.send(hb)
                self._heartbeats_sent += 1
            except LinkError:
                return
            except OSError:
                pass  # a UDP peer not there yet; the next beat tries again
            next_s += period_s
            # Scheduled against the first beat so the rate does not drift with load.
            await asyncio.sleep(max(0.0, next_s - time.monotonic()))

    # --- receiving ---

    def _on_bytes(self, data: bytes) -> None:
        self._bytes_in += len(data)
        now_s = time.monotonic()
        for msg in self.codec.decode(data):
            self._msgs_in += 1
            if isinstance(msg, Heartbeat):
                a = msg.address
                self._heard[(a.source_system, a.source_component)] = HeardSystem(
                    a.source_system, a.source_component, msg, now_s)
            for listener in list(self._listeners):
                listener(msg)
            for sub in list(self._subs):
                sub._offer(msg)

    def _lost(self, reason: str) -> None:
        if self._closed:
            return
        self._closed = True
        self.closed_reason = reason
        for sub in list(self._subs):
            sub._offer(_CLOSED)

    def subscribe(self, flt: MessageFilter = None, *,
                  maxsize: int = DEFAULT_QUEUE_SIZE) -> Subscription:
        """Queue every later message passing `flt` (a predicate, a type or a tuple of types)."""
        sub = Subscription(self, _as_predicate(flt), maxsize)
        if self._closed:
            sub._offer(_CLOSED)
        self._subs.add(sub)
        return sub

    async def messages(self, flt: MessageFilter = None) -> AsyncIterator[Message]:
        """Messages passing `flt` as an async generator that unsubscribes when it ends."""
        sub = self.subscribe(flt)
        try:
            async for msg in sub:
                yield msg
        finally:
            sub.close()

    def _unsubscribe(self, sub: Subscription) -> None:
        self._subs.discard(sub)

    def add_listener(self, callback: Callable[[Message], None]) -> Callable[[], None]:
        """Call `callback` synchronously for every message; returns the function removing it."""
        self._listeners.append(callback)

        def remove() -> None:
            if callback in self._listeners:
                self._listeners.remove(callback)
        return remove

    # --- discovery ---

    @property
    def heard(self) -> dict[tuple[int, int], HeardSystem]:
        """Every system heard so far by (sysid, compid), with its last HEARTBEAT."""
        return dict(self._heard)

    def vehicles(self) -> list[HeardSystem]:
        """The systems heard that are not ground stations, by sysid then compid."""
        return [h for _, h in sorted(self._heard.items()) if h.is_vehicle]

    def _find(self, sysid: int | None) -> HeardSystem | None:
        for h in self.vehicles():
            if sysid is None or h.sysid == sysid:
                return h
        return None

    async def wait_for_vehicle(self, sysid: int | None = None,
                               timeout_s: float = 5.0) -> HeardSystem:
        """The first vehicle (or vehicle `sysid`) heard; LinkTimeout if none within timeout_s."""
        sub = self.subscribe(Heartbeat)
        try:
            deadline = time.monotonic() + timeout_s
            while True:
                found = self._find(sysid)
                if found is not None:
                    return found
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    who = "any vehicle" if sysid is None else f"sysid {sysid}"
                    raise LinkTimeout(f"{self.url}: no HEARTBEAT from {who} within "
                                      f"{timeout_s:g} s")
                try:
                    await sub.get(remaining)
                except LinkTimeout:
                    continue
        finally:
            sub.close()

    @property
    def stats(self) -> LinkStats:
        """Traffic and rejection counters so far."""
        c = self.codec
        return LinkStats(self._bytes_in, self._bytes_out, self._msgs_in, self._msgs_out,
                         self._heartbeats_sent, c.rejected_unsigned, c.rejected_bad_signature,
                         c.bad_packets, self._dropped)


# --- transports ---

class _StreamTransport(_Transport):
    def __init__(self, link: Link, reader: asyncio.StreamReader,
                 writer: asyncio.StreamWriter) -> None:
        self._writer = writer
        self._task = asyncio.get_running_loop().create_task(self._read(link, reader))

    async def _read(self, link: Link, reader: asyncio.StreamReader) -> None:
        try:
            while True:
                data = await reader.read(65536)
                if not data:
                    link._lost(f"{link.url}: connection closed by the peer")
                    return
                link._on_bytes(data)
        except (ConnectionError, OSError) as exc:
            link._lost(f"{link.url}: {exc}")

    def write(self, data: bytes) -> None:
        self._writer.write(data)

    async def drain(self) -> None:
        try:
            await self._writer.drain()
        except ConnectionError as exc:
            raise LinkError(str(exc)) from exc

    async def close(self) -> None:
        self._task.cancel()
        self._writer.close()
        try:
            await asyncio.wait_for(self._writer.wait_closed(), 1.0)
        except (TimeoutError, ConnectionError, OSError):
            pass
        await asyncio.wait([self._task], timeout=1.0)

    @property
    def local_address(self) -> tuple[str, int] | None:
        name = self._writer.get_extra_info("sockname")
        return (name[0], name[1]) if name else None


class _DatagramProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: Link, remember_peer: bool) -> None:
        self.link = link
        self.remember_peer = remember_peer
        self.peer: tuple[str, int] | None = None

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.remember_peer:
            self.peer = addr
        self.link._on_bytes(data)

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable from a peer not (yet) listening: UDP carries on regardless.
        pass


class _UdpTransport(_Transport):
    def __init__(self, transport: asyncio.DatagramTransport, protocol: _DatagramProtocol,
                 connected: bool) -> None:
        self._transport = transport
        self._protocol = protocol
        self._connected = connected

    def write(self, data: bytes) -> None:
        if self._connected:
            self._transport.sendto(data)
        elif self._protocol.peer is not None:
            # A listener answers whoever spoke last, as mavutil's udpin does.
            self._transport.sendto(data, self._protocol.peer)

    async def close(self) -> None:
        self._transport.close()

    @property
    def local_address(self) -> tuple[str, int] | None:
        name = self._transport.get_extra_info("sockname")
        return (name[0], name[1]) if name else None


class _SerialTransport(_Transport):
    def __init__(self, link: Link, port: Any) -> None:
        self._port = port
        self._loop = asyncio.get_running_loop()
        self._link = link
        self._loop.add_reader(port.fileno(), self._readable)

    def _readable(self) -> None:
        try:
            data = self._port.read(self._port.in_waiting or 1)
        except OSError as exc:
            self._loop.remove_reader(self._port.fileno())
            self._link._lost(f"{self._link.url}: {exc}")
            return
        if data:
            self._link._on_bytes(data)

    def write(self, data: bytes) -> None:
        self._port.write(data)

    async def close(self) -> None:
        try:
            self._loop.remove_reader(self._port.fileno())
        finally:
            self._port.close()


async def open_link(url: str | LinkUrl, *, system_id: int = 255, component_id: int = 190,
                    signing_key: bytes | None = None, link_id: int = 0,
                    heartbeat_period_s: float | None = DEFAULT_HEARTBEAT_PERIOD_S,
                    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S) -> Link:
    """Open a link from a connection string; raises LinkError if it cannot be opened.

    `system_id` / `component_id` / `signing_key` / `link_id` configure the link's Codec;
    with a key every packet sent is signed and unsigned or badly signed ones are refused.
    `heartbeat_period_s=None` sends no GCS heartbeat.
    """
    parsed = url if isinstance(url, LinkUrl) else parse_url(url)
    try:
        codec = Codec(system_id, component_id, signing_key, link_id)
    except ValueError as exc:
        raise LinkError(f"{parsed}: {exc}") from exc
    link = Link(parsed, codec, heartbeat_period_s=heartbeat_period_s)
    loop = asyncio.get_running_loop()
    if parsed.scheme == "tcp":
        try:
            reader, writer = await asyncio.wait_for(
                asyncio.open_connection(parsed.host, parsed.port), connect_timeout_s)
        except TimeoutError:
            raise LinkError(f"{parsed}: no answer within {connect_timeout_s:g} s") from None
        except ConnectionRefusedError:
            raise LinkError(f"{parsed}: connection refused (is the vehicle listening?)") from None
        except OSError as exc:
            raise LinkError(f"{parsed}: {exc.strerror or exc}") from None
        transport: _Transport = _StreamTransport(link, reader, writer)
    elif parsed.scheme in ("udpin", "udpout"):
        listening = parsed.scheme == "udpin"
        protocol = _DatagramProtocol(link, remember_peer=listening)
        try:
            if listening:
                dt, _ = await loop.create_datagram_endpoint(
                    lambda: protocol, local_addr=(parsed.host, parsed.port))
            else:
                dt, _ = await loop.create_datagram_endpoint(
                    lambda: protocol, remote_addr=(parsed.host, parsed.port))
        except OSError as exc:
            raise LinkError(f"{parsed}: {exc.strerror or exc}") from None
        transport = _UdpTransport(dt, protocol, connected=not listening)
    else:
        transport = _open_serial(link, parsed)
    link._attach(transport)
    return link


def _open_serial(link: Link, parsed: LinkUrl) -> _Transport:
    try:
        import serial  # type: ignore[import-not-found]
    except ImportError:
        raise LinkError(f"{parsed}: serial links need pyserial "
                        "(pip install pyserial)") from None
    try:
        port = serial.Serial(parsed.device, parsed.baud, timeout=0)
    except (OSError, ValueError, serial.SerialException) as exc:
        raise LinkError(f"{parsed}: {exc}") from None
    return _SerialTransport(link, port)


# --- the generic transfer driver ---

def _vehicle_of(transfer: Transfer) -> Address:
    address = getattr(transfer, "address", None)
    if not isinstance(address, Address):
        raise TypeError("run_transfer needs a transfer with an `address` (our ids -> vehicle)")
    return address


async def run_transfer(link: Link, transfer: Transfer, *, tick_s: float = 0.05,
                       progress: Callable[[int, int], None] | None = None) -> Transfer:
    """Drive one mission transfer over `link` to its end; returns it, or raises its error.

    Messages from the transfer's vehicle are fed to it as they arrive, it is ticked at its
    `next_deadline_s` (and at least every `tick_s`), and whatever it returns is sent.
    `progress(done, total)` is called whenever its progress changes. A cancelled driver
    cancels the transfer and tells the vehicle; a lost link raises LinkError.
    Many transfers (to different vehicles) may run at once on one or many links.
    """
    vehicle = _vehicle_of(transfer)
    sysid = vehicle.target_system
    sub = link.subscribe(lambda m: getattr(m, "address", None) is not None
                         and m.address.source_system == sysid)
    last_progress: TransferProgress | None = None

    def report() -> None:
        nonlocal last_progress
        if progress is None:
            return
        p = getattr(transfer, "progress", None)
        if isinstance(p, TransferProgress) and p != last_progress:
            last_progress = p
            progress(p.done, p.total)

    try:
        link.send(*transfer.start(time.monotonic()))
        report()
        while not transfer.done:
            now_s = time.monotonic()
            deadline = transfer.next_deadline_s
            wait_s = tick_s if deadline is None else min(tick_s, max(0.0, deadline - now_s))
            try:
                msg: Message | None = await sub.get(wait_s)
            except LinkTimeout:
                msg = None
            out = []
            while msg is not None and not transfer.done:
                out += transfer.on_message(msg, time.monotonic())
                msg = sub.get_nowait()
            if not transfer.done:
                out += transfer.on_tick(time.monotonic())
            if out:
                link.send(*out)
                await link.drain()
            report()
        error = transfer.error
        if error is not None and not isinstance(error, MissionTimeout):
            await _collect_status_text(sub, transfer)
            error = transfer.error
        if error is not None:
            raise error
        return transfer
    except asyncio.CancelledError:
        if not transfer.done and not link.closed:
            try:
                link.send(*transfer.cancel(time.monotonic()))
            except (LinkError, OSError):
                pass
        raise
    except LinkError:
        transfer.cancel(time.monotonic())
        raise
    finally:
        sub.close()


async def _collect_status_text(sub: Subscription, transfer: Transfer) -> None:
    """Give a STATUSTEXT that trails an error ACK the chance to explain it."""
    deadline = time.monotonic() + _STATUS_GRACE_S
    while (remaining := deadline - time.monotonic()) > 0:
        try:
            msg = await sub.get(remaining)
        except LinkError:
            return
        if isinstance(msg, StatusText):
            transfer.on_message(msg, time.monotonic())
            return
