"""The GCS side of the MAVLink mission protocol as state machines without I/O.

Each transfer talks to one vehicle (an `Address`: our ids -> the vehicle's ids) about one
list (`MissionType`: MISSION, FENCE or RALLY; the same engine serves all three). A transport
feeds it what arrives with `on_message(msg, now_s)`, calls `on_tick(now_s)` no later than
`next_deadline_s`, and sends whatever messages either returns. Time is only ever passed in,
so every timeout and retry path runs under a fake clock.

Timing follows the MAVLink mission protocol page ("Timeouts and Retries"): a default
timeout of 1500 ms before resending and at most 5 retries; the page suggests 250 ms for
mission items, which a caller on a fast link may pass as `timeout_s`. The vehicle keeps its
own clock: ArduPilot re-requests an unanswered item every 1 s and gives up after 8 s with
MISSION_ACK OPERATION_CANCELLED, which is why 1.5 s x 5 retries outlasts its patience and
a silent GCS-side retry never races its re-requests (each request resets our timer).

On a lossy link a fixed timer makes every lost packet cost a whole timeout, so a transfer
may instead estimate the round trip (`min_timeout_s` given): the resend timer is then
smoothed RTT + 4 x its variation, as TCP's RFC 6298 computes it, kept between
`min_timeout_s` and `timeout_s`, sampled only from answers to messages sent once (Karn's
rule), kept for the first two resends of a silence and doubled after each further one.
An upload also steps past a lost request: ArduPilot accepts the item it expects next
whether or not it has asked for it yet (MissionItemProtocol::handle_mission_item checks
only `seq == request_i`), so when our resend of item k draws INVALID_SEQUENCE, the
vehicle already holds k and we send k + 1 at once instead of waiting for its 1 s
re-request.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import Enum
from typing import Protocol

from mavlink_bridge.messages import (
    Address,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemMessage,
    MissionMessage,
    MissionRequest,
    MissionRequestList,
    MissionResult,
    MissionSetCurrent,
    StatusText,
)
from mavlink_bridge.mission import MissionItem, MissionType

DEFAULT_TIMEOUT_S = 1.5
DEFAULT_RETRIES = 5

# Resends at the estimated round trip before the adaptive timer starts doubling: a lost
# packet on a radio is chance, not congestion, and doubling at once would make a 20 %
# loss link pay 0.72^n-weighted waits; a vehicle that stays silent is still met with
# seconds-long waits within the retry budget.
_QUICK_RESENDS = 2
# MAV_COMP_ID_ALL / broadcast system id: a target of 0 means "everyone".
_BROADCAST = 0


class TransferState(Enum):
    """Where a transfer is in its life."""

    IDLE = "idle"
    IN_PROGRESS = "in_progress"
    DONE = "done"
    FAILED = "failed"
    CANCELLED = "cancelled"


class MissionError(Exception):
    """A mission operation that did not succeed, with the MAV_MISSION_RESULT behind it."""

    def __init__(self, result: MissionResult, mission_type: MissionType, detail: str = "") -> None:
        self.result = result
        self.mission_type = mission_type
        self.detail = detail
        text = f"{mission_type.name} transfer failed: {result.name}"
        super().__init__(f"{text} ({detail})" if detail else text)


class MissionTimeout(MissionError):
    """The vehicle stayed silent through every retry."""


class MissionCancelled(MissionError):
    """We cancelled the operation before it finished."""


@dataclass(frozen=True)
class TransferProgress:
    """How many of a transfer's items have gone across so far."""

    done: int
    total: int


@dataclass(frozen=True)
class TransferStats:
    """Counters a transport or a test can read after (or during) a transfer."""

    retries: int
    messages_sent: int
    duplicates_ignored: int
    items_sent_ahead: int = 0


class Transfer(Protocol):
    """What a transport needs to drive any mission operation generically."""

    def start(self, now_s: float) -> list[MissionMessage]:
        """Begin the operation; returns the first messages to send."""
        ...

    def on_message(self, msg: object, now_s: float) -> list[MissionMessage]:
        """Feed one received message; returns the messages to send in answer."""
        ...

    def on_tick(self, now_s: float) -> list[MissionMessage]:
        """Let time pass; returns resends (or a final cancel) once a timeout expires."""
        ...

    def cancel(self, now_s: float) -> list[MissionMessage]:
        """Abandon the operation; returns what tells the vehicle so."""
        ...

    @property
    def state(self) -> TransferState:
        """Current state."""
        ...

    @property
    def error(self) -> MissionError | None:
        """Why the operation failed or was cancelled, else None."""
        ...

    @property
    def done(self) -> bool:
        """True once the operation has finished in any way."""
        ...

    @property
    def next_deadline_s(self) -> float | None:
        """When `on_tick` next matters, or None when it never will."""
        ...


class _TransferBase:
    """Timer, retry, addressing and bookkeeping shared by every operation."""

    def __init__(self, address: Address, mission_type: MissionType, timeout_s: float,
                 retries: int, min_timeout_s: float | None = None) -> None:
        if timeout_s <= 0:
            raise ValueError(f"timeout_s must be positive, got {timeout_s}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        if min_timeout_s is not None and not 0 < min_timeout_s <= timeout_s:
            raise ValueError(f"min_timeout_s must be in (0, timeout_s], got {min_timeout_s}")
        self.address = address
        self.mission_type = MissionType(mission_type)
        self.timeout_s = timeout_s
        self.retries = retries
        self.min_timeout_s = min_timeout_s
        # Round-trip estimate (adaptive timer only): smoothed RTT, its variation, the current
        # resend timeout, and when the awaited message went out if it went out only once.
        self._srtt_s: float | None = None
        self._rttvar_s = 0.0
        self._rto_s = timeout_s
        self._probe_s: float | None = None
        self._state = TransferState.IDLE
        self._error: MissionError | None = None
        self._deadline_s: float | None = None
        # Resends since the vehicle last showed progress; reaching `retries` and timing out
        # once more ends the operation.
        self._silent_resends = 0
        self._retries_total = 0
        self._sent = 0
        self._duplicates = 0
        self._status_text: str | None = None

    # -- public surface shared by all operations --

    @property
    def state(self) -> TransferState:
        """Current state."""
        return self._state

    @property
    def error(self) -> MissionError | None:
        """Why the operation failed or was cancelled, else None."""
        return self._error

    @property
    def done(self) -> bool:
        """True once the operation has finished in any way."""
        return self._state in (TransferState.DONE, TransferState.FAILED,
                               TransferState.CANCELLED)

    @property
    def next_deadline_s(self) -> float | None:
        """When `on_tick` next matters, or None when it never will."""
        return self._deadline_s if self._state is TransferState.IN_PROGRESS else None

    @property
    def stats(self) -> TransferStats:
        """Retries, messages sent and duplicates ignored so far."""
        return TransferStats(self._retries_total, self._sent, self._duplicates)

    @property
    def status_text(self) -> str | None:
        """The vehicle's last STATUSTEXT seen during this operation."""
        return self._status_text

    def start(self, now_s: float) -> list[MissionMessage]:
        """Begin the operation; returns the first messages to send."""
        if self._state is not TransferState.IDLE:
            raise RuntimeError(f"transfer already started (state {self._state.value})")
        self._state = TransferState.IN_PROGRESS
        self._arm(now_s)
        self._probe_s = now_s
        return self._send(self._begin(now_s))

    def on_message(self, msg: object, now_s: float) -> list[MissionMessage]:
        """Feed one received message; anything not from our vehicle to us is ignored."""
        if not self._from_vehicle(msg):
            return []
        if isinstance(msg, StatusText):
            self._on_status_text(msg.text)
            return []
        if self._state is not TransferState.IN_PROGRESS:
            return []
        return self._send(self._handle(msg, now_s))

    def on_tick(self, now_s: float) -> list[MissionMessage]:
        """Resend what is awaited once `timeout_s` has passed in silence; fail after retries."""
        if (self._state is not TransferState.IN_PROGRESS or self._deadline_s is None
                or now_s < self._deadline_s):
            return []
        if self._silent_resends >= self.retries:
            self._fail(MissionTimeout(
                MissionResult.ERROR, self.mission_type,
                self._with_status(f"no {self._awaiting()} after {self.retries} retries")))
            return self._send(self._on_give_up())
        self._silent_resends += 1
        self._retries_total += 1
        if self.min_timeout_s is not None and self._silent_resends > _QUICK_RESENDS:
            self._rto_s = min(self._rto_s * 2.0, self.timeout_s)  # back off while silent
        self._probe_s = None  # an answer could be to either copy: no RTT sample from it
        self._arm(now_s)
        return self._send(self._resend())

    def cancel(self, now_s: float) -> list[MissionMessage]:
        """Abandon the operation; tells the vehicle with MISSION_ACK OPERATION_CANCELLED."""
        if self.done:
            return []
        was_running = self._state is TransferState.IN_PROGRESS
        self._state = TransferState.CANCELLED
        self._error = MissionCancelled(MissionResult.OPERATION_CANCELLED, self.mission_type,
                                       "cancelled by the ground station")
        self._deadline_s = None
        if not was_running:
            return []
        return self._send(self._on_cancel())

    def _on_status_text(self, text: str) -> None:
        if self._state is TransferState.IN_PROGRESS:
            self._status_text = text
            return
        # ArduPilot sends NO_SPACE first and "Only 0 items are supported" just after, so a
        # text that follows an error ACK still explains it if the transport passes it on.
        error = self._error
        if (self._state is TransferState.FAILED and error is not None
                and self._status_text is None and not isinstance(error, MissionTimeout)):
            self._status_text = text
            self._error = type(error)(error.result, error.mission_type,
                                      f"{error.detail}; vehicle said: {text}"
                                      if error.detail else text)

    # -- hooks for each operation --

    def _begin(self, now_s: float) -> list[MissionMessage]:
        raise NotImplementedError

    def _handle(self, msg: object, now_s: float) -> list[MissionMessage]:
        raise NotImplementedError

    def _resend(self) -> list[MissionMessage]:
        raise NotImplementedError

    def _awaiting(self) -> str:
        raise NotImplementedError

    def _on_give_up(self) -> list[MissionMessage]:
        return []

    def _on_cancel(self) -> list[MissionMessage]:
        # The spec's way to cancel: answer with MISSION_ACK OPERATION_CANCELLED.
        return [self._ack(MissionResult.OPERATION_CANCELLED)]

    # -- helpers --

    def _from_vehicle(self, msg: object) -> bool:
        address = getattr(msg, "address", None)
        if not isinstance(address, Address):
            return False
        ours = self.address
        if address.source_system != ours.target_system:
            return False
        if (ours.target_component != _BROADCAST
                and address.source_component != ours.target_component):
            return False
        if address.target_system not in (_BROADCAST, ours.source_system):
            return False
        return address.target_component in (_BROADCAST, ours.source_component)

    @property
    def resend_timeout_s(self) -> float:
        """The wait before the next resend: `timeout_s`, or the round-trip estimate."""
        return self.timeout_s if self.min_timeout_s is None else self._rto_s

    def _arm(self, now_s: float) -> None:
        self._deadline_s = now_s + self.resend_timeout_s

    def _progress_heard(self, now_s: float, *, answers_probe: bool = True) -> None:
        """The vehicle moved the operation on: restart the timer and the retry budget.

        `answers_probe` says the message answers the one we sent last (not a re-request
        of something older), so its delay is a round-trip sample when that went out once.
        """
        if answers_probe and self._probe_s is not None and self.min_timeout_s is not None:
            self._sample_rtt(now_s - self._probe_s)
        elif self._srtt_s is not None and self.min_timeout_s is not None:
            # The silence is over: the back-off was for it, not for the next message.
            self._rto_s = self._rto_from_estimate()
        self._silent_resends = 0
        self._probe_s = now_s  # what we send in answer now is the next awaited message
        self._arm(now_s)

    def _sample_rtt(self, rtt_s: float) -> None:
        # RFC 6298 section 2: alpha 1/8, beta 1/4, RTO = SRTT + 4 * RTTVAR.
        if self._srtt_s is None:
            self._srtt_s, self._rttvar_s = rtt_s, rtt_s / 2.0
        else:
            self._rttvar_s = 0.75 * self._rttvar_s + 0.25 * abs(self._srtt_s - rtt_s)
            self._srtt_s = 0.875 * self._srtt_s + 0.125 * rtt_s
        self._rto_s = self._rto_from_estimate()

    def _rto_from_estimate(self) -> float:
        assert self._srtt_s is not None and self.min_timeout_s is not None
        return min(max(self._srtt_s + 4.0 * self._rttvar_s, self.min_timeout_s),
                   self.timeout_s)

    def _send(self, msgs: list[MissionMessage]) -> list[MissionMessage]:
        self._sent += len(msgs)
        return msgs

    def _ack(self, result: MissionResult) -> MissionAck:
        return MissionAck(self.address, result, self.mission_type)

    def _with_status(self, detail: str) -> str:
        if self._status_text is None:
            return detail
        return f"{detail}; vehicle said: {self._status_text}" if detail else self._status_text

    def _is_hiccup(self, result: MissionResult) -> bool:
        """An ACK that cannot end a download: a stale ACCEPTED or INVALID_SEQUENCE."""
        # The vehicle never accepts a download (we do), and ArduPilot's INVALID_SEQUENCE
        # answers a duplicate item of an upload that may have ended a moment ago; on a
        # lossy link either can arrive late, and failing on them would be wrong.
        if result in (MissionResult.ACCEPTED, MissionResult.INVALID_SEQUENCE):
            self._duplicates += 1
            return True
        return False

    def _fail(self, error: MissionError) -> None:
        self._state = TransferState.FAILED
        self._error = error
        self._deadline_s = None

    def _fail_with_ack(self, result: MissionResult) -> None:
        # The vehicle's own words explain an error ACK best (NO_SPACE comes with
        # "Only 0 items are supported" right after boot), so they become the detail.
        self._fail(MissionError(result, self.mission_type, self._with_status("")))

    def _finish(self) -> None:
        self._state = TransferState.DONE
        self._deadline_s = None


class UploadTransfer(_TransferBase):
    """Put a list of items on the vehicle (MISSION_COUNT, answer requests, await the ACK)."""

    def __init__(self, address: Address, mission_type: MissionType,
                 items: Sequence[MissionItem], *, timeout_s: float = DEFAULT_TIMEOUT_S,
                 retries: int = DEFAULT_RETRIES, min_timeout_s: float | None = None) -> None:
        super().__init__(address, mission_type, timeout_s, retries, min_timeout_s)
        # Our list is the truth for seq and type: the vehicle must see 0..n-1 of this type.
        self.items: tuple[MissionItem, ...] = tuple(
            replace(item, seq=seq, mission_type=self.mission_type)
            for seq, item in enumerate(items))
        self._requested: set[int] = set()
        self._sent_seqs: set[int] = set()  # requested, or sent ahead of a lost request
        self._last_sent_seq: int | None = None
        # True from a timer resend of an item until the vehicle answers anything, so an
        # INVALID_SEQUENCE can be read as the answer to that resend.
        self._resend_pending = False
        self._sent_ahead = 0

    @property
    def progress(self) -> TransferProgress:
        """Items sent on the vehicle's request or ahead of it (all once it has accepted)."""
        total = len(self.items)
        done = total if self._state is TransferState.DONE else len(self._sent_seqs)
        return TransferProgress(done, total)

    @property
    def stats(self) -> TransferStats:
        """Retries, messages sent, duplicates ignored and items sent ahead so far."""
        return replace(super().stats, items_sent_ahead=self._sent_ahead)

    def _begin(self, now_s: float) -> list[MissionMessage]:
        return [self._count()]

    def _count(self) -> MissionCount:
        return MissionCount(self.address, len(self.items), self.mission_type)

    def _item(self, seq: int) -> MissionItemMessage:
        return MissionItemMessage(self.address, self.items[seq])

    def _handle(self, msg: object, now_s: float) -> list[MissionMessage]:
        if isinstance(msg, MissionRequest) and msg.mission_type == self.mission_type:
            return self._on_request(msg.seq, now_s)
        if isinstance(msg, MissionAck) and msg.mission_type == self.mission_type:
            return self._on_ack(msg.result)
        return []

    def _on_request(self, seq: int, now_s: float) -> list[MissionMessage]:
        if not 0 <= seq < len(self.items):
            self._duplicates += 1
            return []
        fresh = seq not in self._requested
        if not fresh:
            # A re-request: the vehicle lost our item (or we lost its first request).
            self._retries_total += 1
        self._requested.add(seq)
        self._sent_seqs.add(seq)
        self._last_sent_seq = seq
        self._resend_pending = False
        self._progress_heard(now_s, answers_probe=fresh)
        return [self._item(seq)]

    def _on_ack(self, result: MissionResult) -> list[MissionMessage]:
        if result == MissionResult.INVALID_SEQUENCE:
            # ArduPilot's answer to a duplicate or out-of-order item; it re-requests what it
            # wants next. It is not progress, so it does not refill the retry budget: after
            # a lost final ACCEPTED, ArduPilot answers every resend of the last item this way
            # and the upload must still end in a timeout rather than loop forever.
            self._duplicates += 1
            return self._step_past_lost_request()
        if result != MissionResult.ACCEPTED:
            self._fail_with_ack(result)
            return []
        last = len(self.items) - 1
        if last >= 0 and last not in self._sent_seqs:
            self._fail(MissionError(
                MissionResult.ERROR, self.mission_type,
                self._with_status(f"ACCEPTED before item {last} was sent")))
            return []
        self._finish()
        return []

    def _step_past_lost_request(self) -> list[MissionMessage]:
        """After our timer resend of item k is refused, send k + 1 unasked."""
        # The vehicle expects k or later (it asked for k, or held k - 1 when we stepped to
        # k); refusing k means it holds k and its request for k + 1 was lost. The reading
        # needs the refusal to answer that resend, which holds while round trips stay under
        # the resend timer; a stale one at worst sends an item the vehicle refuses, and its
        # own 1 s re-request puts us back on the seq it wants. It never stores a wrong seq.
        k = self._last_sent_seq
        if not self._resend_pending or k is None:
            return []
        self._resend_pending = False
        if k + 1 >= len(self.items):
            return []  # the last item: only the final ACK can follow
        self._last_sent_seq = k + 1
        self._sent_seqs.add(k + 1)
        self._sent_ahead += 1
        self._probe_s = None  # its answer may come after the vehicle's own re-request
        return [self._item(k + 1)]

    def _resend(self) -> list[MissionMessage]:
        if self._last_sent_seq is None:
            return [self._count()]
        self._resend_pending = True
        return [self._item(self._last_sent_seq)]

    def _awaiting(self) -> str:
        if not self.items:
            return "MISSION_ACK for an empty list"
        if self._last_sent_seq is None:
            return "MISSION_REQUEST for item 0"
        if len(self._sent_seqs) == len(self.items):
            return "MISSION_ACK after the last item"
        return f"MISSION_REQUEST after item {self._last_sent_seq}"

    def _on_give_up(self) -> list[MissionMessage]:
        # The spec says the client cancels after its retries; telling the vehicle lets it
        # return to idle instead of waiting out its own timeout.
        return [self._ack(MissionResult.OPERATION_CANCELLED)]


class DownloadTransfer(_TransferBase):
    """Read a list from the vehicle (MISSION_REQUEST_LIST, request each item, ACK)."""

    def __init__(self, address: Address, mission_type: MissionType, *,
                 timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = DEFAULT_RETRIES,
                 min_timeout_s: float | None = None) -> None:
        super().__init__(address, mission_type, timeout_s, retries, min_timeout_s)
        self._count: int | None = None
        self._items: list[MissionItem] = []

    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The items received so far, in seq order (the whole list once DONE)."""
        return tuple(self._items)

    @property
    def progress(self) -> TransferProgress:
        """Items received out of the count the vehicle announced (0 before it did)."""
        return TransferProgress(len(self._items), self._count or 0)

    def _begin(self, now_s: float) -> list[MissionMessage]:
        return [MissionRequestList(self.address, self.mission_type)]

    def _request(self, seq: int) -> MissionRequest:
        return MissionRequest(self.address, seq, self.mission_type)

    def _handle(self, msg: object, now_s: float) -> list[MissionMessage]:
        if isinstance(msg, MissionCount) and msg.mission_type == self.mission_type:
            return self._on_count(msg.count, now_s)
        if (isinstance(msg, MissionItemMessage)
                and msg.item.mission_type == self.mission_type):
            return self._on_item(msg.item, now_s)
        if (isinstance(msg, MissionAck) and msg.mission_type == self.mission_type
                and not self._is_hiccup(msg.result)):
            self._fail_with_ack(msg.result)
        return []

    def _on_count(self, count: int, now_s: float) -> list[MissionMessage]:
        if self._count is not None:
            # Our REQUEST_LIST was resent or duplicated; the first answer stands.
            self._duplicates += 1
            return []
        self._count = count
        self._progress_heard(now_s)
        if count == 0:
            self._finish()
            return [self._ack(MissionResult.ACCEPTED)]
        return [self._request(0)]

    def _on_item(self, item: MissionItem, now_s: float) -> list[MissionMessage]:
        if self._count is None:
            self._duplicates += 1
            return []
        expected = len(self._items)
        if item.seq != expected:
            self._duplicates += 1
            if item.seq > expected and item.seq < self._count:
                # The spec: an out-of-sequence item is dropped and the expected one
                # re-requested. An older seq is only a duplicate; our request is in flight.
                self._retries_total += 1
                return [self._request(expected)]
            return []
        self._items.append(item)
        self._progress_heard(now_s)
        if len(self._items) == self._count:
            self._finish()
            return [self._ack(MissionResult.ACCEPTED)]
        return [self._request(len(self._items))]

    def _resend(self) -> list[MissionMessage]:
        if self._count is None:
            return [MissionRequestList(self.address, self.mission_type)]
        return [self._request(len(self._items))]

    def _awaiting(self) -> str:
        if self._count is None:
            return "MISSION_COUNT"
        return f"MISSION_ITEM_INT {len(self._items)}"

    def _on_give_up(self) -> list[MissionMessage]:
        return [self._ack(MissionResult.OPERATION_CANCELLED)]


class ClearTransfer(_TransferBase):
    """Delete a list on the vehicle (MISSION_CLEAR_ALL, await the ACK)."""

    def __init__(self, address: Address, mission_type: MissionType, *,
                 timeout_s: float = DEFAULT_TIMEOUT_S, retries: int = DEFAULT_RETRIES) -> None:
        super().__init__(address, mission_type, timeout_s, retries)

    def _clear(self) -> MissionClearAll:
        return MissionClearAll(self.address, self.mission_type)

    def _begin(self, now_s: float) -> list[MissionMessage]:
        return [self._clear()]

    def _handle(self, msg: object, now_s: float) -> list[MissionMessage]:
        if isinstance(msg, MissionAck) and msg.mission_type == self.mission_type:
            if msg.result == MissionResult.ACCEPTED:
                self._finish()
            elif msg.result == MissionResult.INVALID_SEQUENCE:
                # A late answer to an earlier upload's duplicate item, not about this clear.
                self._duplicates += 1
            else:
                self._fail_with_ack(msg.result)
        return []

    def _resend(self) -> list[MissionMessage]:
        return [self._clear()]

    def _awaiting(self) -> str:
        return "MISSION_ACK for MISSION_CLEAR_ALL"

    def _on_cancel(self) -> list[MissionMessage]:
        # Nothing is open on the vehicle side of this operation.
        return []
        self._state = TransferState.CANCELLED
        self._error = MissionCancelled(MissionResult.OPERATION_CANCELLED, self.mission_type,
                                       "cancelled by the ground station")
        self._deadline_s = None
        return []


class SetCurrentTransfer(_TransferBase):
    """Make item `seq` the next to fly (MISSION_SET_CURRENT, await MISSION_CURRENT)."""

    def __init__(self, address: Address, seq: int, *, timeout_s: float = DEFAULT_TIMEOUT_S,
                 retries: int = DEFAULT_RETRIES) -> None:
        super().__init__(address, MissionType.MISSION, timeout_s, retries)
        if seq < 0:
            raise ValueError(f"seq must be >= 0, got {seq}")
        self.seq = seq

    def _set(self) -> MissionSetCurrent:
        return MissionSetCurrent(self.address, self.seq)

    def _begin(self, now_s: float) -> list[MissionMessage]:
        return [self._set()]

    def _handle(self, msg: object, now_s: float) -> list[MissionMessage]:
        # MISSION_CURRENT is streamed, so one with another seq is just the old state;
        # a refusal comes only as STATUSTEXT, which a timeout then carries.
        if isinstance(msg, MissionCurrent) and msg.seq == self.seq:
            self._finish()
        return []

    def _resend(self) -> list[MissionMessage]:
        return [self._set()]

    def _awaiting(self) -> str:
        return f"MISSION_CURRENT with seq {self.seq}"

    def _on_cancel(self) -> list[MissionMessage]:
        # Nothing is open on the vehicle side of this operation.
        return []
        self._state = TransferState.CANCELLED
        self._error = MissionCancelled(MissionResult.OPERATION_CANCELLED, self.mission_type,
                                       "cancelled by the ground station")
        self._deadline_s = None
        return []
