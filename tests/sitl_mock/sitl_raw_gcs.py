"""Test helpers: a fleet running on a background event loop and a raw pymavlink GCS."""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sitl_mock.fleet import Fleet
from sitl_mock.link import signing_timestamp_now

GCS_SYSID = 255
GCS_COMPID = 190


class FleetThread:
    """Runs a Fleet on its own event loop thread so blocking test clients can talk to it."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)

    def __enter__(self) -> FleetThread:
        self._thread.start()
        try:
            self.run(self.fleet.start())
        except BaseException:
            self._halt()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        try:
            self.run(self.fleet.stop())
        finally:
            self._halt()

    def run(self, coro: Any, timeout_s: float = 10.0) -> Any:
        """Run a coroutine on the fleet's loop and wait for its result."""
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout_s)

    def call(self, fn: Callable[[], Any], timeout_s: float = 5.0) -> Any:
        """Call a function on the fleet's loop (so it sees a consistent simulation)."""
        fut: Future = Future()

        def _do() -> None:
            try:
                fut.set_result(fn())
            except BaseException as exc:  # handed to the test thread
                fut.set_exception(exc)

        self.loop.call_soon_threadsafe(_do)
        return fut.result(timeout_s)

    def state(self, sysid: int) -> Any:
        """A snapshot of one vehicle, taken on the loop."""
        return self.call(lambda: self.fleet.state(sysid))

    def _halt(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5.0)
        self.loop.close()


class RawGcs:
    """A blocking GCS built from pymavlink's codec and a plain socket."""

    def __init__(self, url: str, *, signing_key: bytes | None = None,
                 sysid: int = GCS_SYSID, compid: int = GCS_COMPID) -> None:
        scheme, host, port = url.split(":")
        self.addr = (host, int(port))
        self.udp = scheme == "udp"
        self._out: list[bytes] = []
        self.mav = mavlink2.MAVLink(self, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        if signing_key is not None:
            for m in (self.mav, self.parser):
                m.signing.secret_key = signing_key
                m.signing.timestamp = signing_timestamp_now()
            self.mav.signing.sign_outgoing = True
        if self.udp:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
        else:
            self.sock = socket.create_connection(self.addr, timeout=5.0)
        self.inbox: list[Any] = []
        self.seen: list[Any] = []

    def write(self, data: bytes) -> None:
        """pymavlink's file interface: send the bytes."""
        if self.udp:
            self.sock.sendto(data, self.addr)
        else:
            self.sock.sendall(data)

    def send(self, msg: Any) -> None:
        """Encode and send one message."""
        self.mav.send(msg)

    def send_raw(self, data: bytes) -> None:
        """Send bytes as they are."""
        self.write(data)

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()

    def _pump(self, timeout_s: float) -> None:
        self.sock.settimeout(max(timeout_s, 0.001))
        try:
            data = self.sock.recv(65536)
        except TimeoutError:
            return
        if not data:
            raise ConnectionError("vehicle closed the connection")
        for m in self.parser.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA":
                self.inbox.append(m)
                self.seen.append(m)

    def recv_match(self, types: str | tuple[str, ...],
                   pred: Callable[[Any], bool] | None = None,
                   timeout_s: float = 3.0) -> Any | None:
        """The next message of one of `types` (and matching `pred`), or None after timeout."""
        wanted = (types,) if isinstance(types, str) else types
        deadline = time.monotonic() + timeout_s
        while True:
            for i, m in enumerate(self.inbox):
                if m.get_type() in wanted and (pred is None or pred(m)):
                    del self.inbox[: i + 1]
                    return m
            self.inbox = []
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._pump(min(left, 0.1))

    def expect(self, types: str | tuple[str, ...], pred: Callable[[Any], bool] | None = None,
               timeout_s: float = 3.0) -> Any:
        """Like recv_match, but failing the test when nothing comes."""
        m = self.recv_match(types, pred, timeout_s)
        assert m is not None, f"no {types} within {timeout_s} s"
        return m

    def collect(self, duration_s: float) -> list[Any]:
        """Everything received during `duration_s`."""
        deadline = time.monotonic() + duration_s
        start = len(self.seen)
        while (left := deadline - time.monotonic()) > 0:
            self._pump(min(left, 0.1))
        self.inbox = []
        return self.seen[start:]

    def command(self, target: int, command: int, *params: float,
                timeout_s: float = 3.0) -> int:
        """Send COMMAND_LONG and return the COMMAND_ACK result."""
        p = list(params) + [0.0] * (7 - len(params))
        self.send(mavlink2.MAVLink_command_long_message(target, 1, command, 0, *p))
        ack = self.expect("COMMAND_ACK", lambda m: m.command == command
                          and m.get_srcSystem() == target, timeout_s)
        return ack.result

    def set_mode(self, target: int, custom_mode: int) -> int:
        """MAV_CMD_DO_SET_MODE with an ArduPilot custom mode number."""
        return self.command(target, mavlink2.MAV_CMD_DO_SET_MODE,
                            mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, custom_mode)

    def upload(self, target: int, items: list[Any], mission_type: int = 0,
               timeout_s: float = 10.0) -> tuple[int, list[Any]]:
        """Patient upload: answer every request, retry the count; return (result, requests)."""
        requests: list[Any] = []
        deadline = time.monotonic() + timeout_s
        self.send(mavlink2.MAVLink_mission_count_message(target, 1, len(items), mission_type))
        last_heard = time.monotonic()
        while time.monotonic() < deadline:
            m = self.recv_match(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"),
                                lambda m: m.get_srcSystem() == target
                                and m.mission_type == mission_type, 0.3)
            if m is None:
                if time.monotonic() - last_heard > 1.5:
                    # Our count or the final ack was lost: ask again (a restart or an ACK).
                    if requests:
                        self._send_item(target, items[requests[-1].seq])
                    else:
                        self.send(mavlink2.MAVLink_mission_count_message(
                            target, 1, len(items), mission_type))
                    last_heard = time.monotonic()
                continue
            last_heard = time.monotonic()
            if m.get_type() == "MISSION_ACK":
                if m.type == mavlink2.MAV_MISSION_INVALID_SEQUENCE:
                    continue
                return m.type, requests
            requests.append(m)
            self._send_item(target, items[m.seq])
        raise AssertionError("upload did not finish")

    def _send_item(self, target: int, item: Any) -> None:
        item.target_system = target
        self.send(item)

    def download(self, target: int, mission_type: int = 0,
                 timeout_s: float = 5.0) -> list[Any]:
        """Download a list with MISSION_REQUEST_INT, ending with our MISSION_ACK."""
        self.send(mavlink2.MAVLink_mission_request_list_message(target, 1, mission_type))
        count = self.expect("MISSION_COUNT", lambda m: m.get_srcSystem() == target
                            and m.mission_type == mission_type, timeout_s).count
        got: list[Any] = []
        for seq in range(count):
            self.send(mavlink2.MAVLink_mission_request_int_message(target, 1, seq, mission_type))
            got.append(self.expect("MISSION_ITEM_INT", lambda m, s=seq: m.seq == s
                                   and m.get_srcSystem() == target, timeout_s))
        self.send(mavlink2.MAVLink_mission_ack_message(target, 1, 0, mission_type))
        return got


def item_int(seq: int, command: int, lat_deg: float = 0.0, lon_deg: float = 0.0,
             alt_m: float = 0.0, *, frame: int = 6, params: tuple[float, ...] = (0, 0, 0, 0),
             mission_type: int = 0, target: int = 1) -> Any:
    """A MISSION_ITEM_INT as a GCS would send it."""
    return mavlink2.MAVLink_mission_item_int_message(
        target, 1, seq, frame, command, 0, 1, *params, round(lat_deg * 1e7),
        round(lon_deg * 1e7), alt_m, mission_type)
