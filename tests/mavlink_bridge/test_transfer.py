"""Mission-transfer state machines, driven by hand and against an in-memory vehicle."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from memory_vehicle import (
    GCS_TO_VEHICLE,
    Link,
    LossyChannel,
    MemoryVehicle,
    lossy_link,
)

from mavlink_bridge.messages import (
    Address,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItemMessage,
    MissionRequest,
    MissionRequestList,
    MissionResult,
    MissionSetCurrent,
    StatusText,
)
from mavlink_bridge.mission import Command, Frame, MissionItem, MissionType
from mavlink_bridge.transfer import (
    ClearTransfer,
    DownloadTransfer,
    MissionCancelled,
    MissionError,
    MissionTimeout,
    SetCurrentTransfer,
    Transfer,
    TransferProgress,
    TransferState,
    TransferStats,
    UploadTransfer,
)

US = GCS_TO_VEHICLE
VEHICLE = US.reply()
COMMANDS = {
    MissionType.MISSION: Command.NAV_WAYPOINT,
    MissionType.FENCE: Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MissionType.RALLY: Command.NAV_RALLY_POINT,
}


def make_items(n: int, mission_type: MissionType = MissionType.MISSION) -> list[MissionItem]:
    """`n` distinct items of a type, with deliberately wrong seqs for re-sequencing."""
    return [MissionItem(seq=100 + i, command=COMMANDS[mission_type],
                        frame=Frame.GLOBAL_RELATIVE_ALT_INT, param1=float(i),
                        x_lat_deg=-35.0 + i * 1e-4, y_lon_deg=149.0 - i * 1e-4,
                        z_m=20.0 + i, mission_type=mission_type)
            for i in range(n)]


def request(seq: int, mission_type: MissionType = MissionType.MISSION,
            legacy: bool = False) -> MissionRequest:
    return MissionRequest(VEHICLE, seq, mission_type, legacy=legacy)


def ack(result: MissionResult, mission_type: MissionType = MissionType.MISSION) -> MissionAck:
    return MissionAck(VEHICLE, result, mission_type)


def item_msg(item: MissionItem) -> MissionItemMessage:
    return MissionItemMessage(VEHICLE, item)


def sent_item(msgs: list) -> MissionItem:
    assert len(msgs) == 1 and isinstance(msgs[0], MissionItemMessage)
    assert msgs[0].address == US
    return msgs[0].item


# ---------------------------------------------------------------- upload, by hand


@pytest.mark.parametrize("mission_type", list(MissionType))
def test_upload_happy_path_for_each_mission_type(mission_type: MissionType) -> None:
    items = make_items(3, mission_type)
    up = UploadTransfer(US, mission_type, items)
    assert up.state is TransferState.IDLE and up.next_deadline_s is None
    assert up.start(10.0) == [MissionCount(US, 3, mission_type)]
    assert up.state is TransferState.IN_PROGRESS
    assert up.next_deadline_s == 11.5
    for seq in range(3):
        got = sent_item(up.on_message(request(seq, mission_type), 10.1 + seq))
        assert got.seq == seq
        assert got.mission_type == mission_type
        assert got.param1 == float(seq) and got.command == COMMANDS[mission_type]
        assert up.progress == TransferProgress(seq + 1, 3)
    assert up.on_message(ack(MissionResult.ACCEPTED, mission_type), 12.5) == []
    assert up.state is TransferState.DONE and up.done and up.error is None
    assert up.next_deadline_s is None
    assert up.stats == TransferStats(retries=0, messages_sent=4, duplicates_ignored=0)
    assert up.on_tick(100.0) == []


def test_upload_resequences_items_and_stamps_the_type() -> None:
    items = make_items(2, MissionType.MISSION)
    up = UploadTransfer(US, MissionType.RALLY, items)
    assert [(i.seq, i.mission_type) for i in up.items] == [(0, MissionType.RALLY),
                                                            (1, MissionType.RALLY)]
    assert up.items[1].z_m == items[1].z_m


def test_upload_answers_legacy_mission_request_with_item_int() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(2))
    up.start(0.0)
    assert sent_item(up.on_message(request(0, legacy=True), 0.1)).seq == 0
    assert sent_item(up.on_message(request(1, legacy=True), 0.2)).seq == 1
    up.on_message(ack(MissionResult.ACCEPTED), 0.3)
    assert up.state is TransferState.DONE


def test_upload_of_1000_items() -> None:
    items = make_items(1000)
    up = UploadTransfer(US, MissionType.MISSION, items)
    up.start(0.0)
    for seq in range(1000):
        assert sent_item(up.on_message(request(seq, legacy=seq % 2 == 0), seq * 0.01)).seq == seq
    up.on_message(ack(MissionResult.ACCEPTED), 10.0)
    assert up.state is TransferState.DONE
    assert up.progress == TransferProgress(1000, 1000)
    assert up.stats.messages_sent == 1001


def test_upload_resends_re_requested_items() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3))
    up.start(0.0)
    first = sent_item(up.on_message(request(0), 0.1))
    sent_item(up.on_message(request(1), 0.2))
    # The vehicle lost item 1 and asks again, then goes back even further.
    assert sent_item(up.on_message(request(1), 1.2)).seq == 1
    assert sent_item(up.on_message(request(0), 1.3)) == first
    assert up.stats.retries == 2
    assert up.progress == TransferProgress(2, 3)
    sent_item(up.on_message(request(1), 1.4))
    sent_item(up.on_message(request(2), 1.5))
    up.on_message(ack(MissionResult.ACCEPTED), 1.6)
    assert up.state is TransferState.DONE
    assert up.stats == TransferStats(retries=3, messages_sent=7, duplicates_ignored=0)


def test_upload_ignores_request_beyond_the_list() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(2))
    up.start(0.0)
    assert up.on_message(request(2), 0.1) == []
    assert up.next_deadline_s == 1.5  # not taken as a sign of progress
    assert up.stats.duplicates_ignored == 1


def test_invalid_sequence_mid_upload_is_not_the_end() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3))
    up.start(0.0)
    sent_item(up.on_message(request(0), 0.1))
    sent_item(up.on_message(request(1), 0.2))
    # A duplicated item 0 reached ArduPilot: INVALID_SEQUENCE, then it carries on.
    assert up.on_message(ack(MissionResult.INVALID_SEQUENCE), 0.25) == []
    assert up.state is TransferState.IN_PROGRESS and up.error is None
    sent_item(up.on_message(request(2), 0.3))
    up.on_message(ack(MissionResult.INVALID_SEQUENCE), 0.35)
    up.on_message(ack(MissionResult.ACCEPTED), 0.4)
    assert up.state is TransferState.DONE
    assert up.stats.duplicates_ignored == 2


ERROR_RESULTS = [r for r in MissionResult
                 if r not in (MissionResult.ACCEPTED, MissionResult.INVALID_SEQUENCE)]


@pytest.mark.parametrize("result", ERROR_RESULTS)
@pytest.mark.parametrize("after_items", [0, 2])
def test_error_ack_ends_the_upload_with_that_result(result: MissionResult,
                                                    after_items: int) -> None:
    up = UploadTransfer(US, MissionType.FENCE, make_items(4, MissionType.FENCE))
    up.start(0.0)
    for seq in range(after_items):
        up.on_message(request(seq, MissionType.FENCE), 0.1 * (seq + 1))
    assert up.on_message(ack(result, MissionType.FENCE), 1.0) == []
    assert up.state is TransferState.FAILED and up.done
    assert isinstance(up.error, MissionError) and type(up.error) is MissionError
    assert up.error.result is result
    assert up.error.mission_type is MissionType.FENCE
    assert result.name in str(up.error)
    assert up.next_deadline_s is None
    # Nothing moves a failed transfer again.
    assert up.on_message(request(after_items, MissionType.FENCE), 1.1) == []
    assert up.on_tick(50.0) == []


def test_ack_too_early_fails_the_upload() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3))
    up.start(0.0)
    sent_item(up.on_message(request(0), 0.1))
    up.on_message(ack(MissionResult.ACCEPTED), 0.2)
    assert up.state is TransferState.FAILED
    assert up.error is not None and up.error.result is MissionResult.ERROR
    assert "before item 2" in up.error.detail


def test_ack_before_any_request_is_too_early_too() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(1))
    up.start(0.0)
    up.on_message(ack(MissionResult.ACCEPTED), 0.1)
    assert up.state is TransferState.FAILED


def test_empty_upload_ends_with_the_ack() -> None:
    up = UploadTransfer(US, MissionType.RALLY, [])
    assert up.start(0.0) == [MissionCount(US, 0, MissionType.RALLY)]
    assert up.on_tick(1.5) == [MissionCount(US, 0, MissionType.RALLY)]
    up.on_message(ack(MissionResult.ACCEPTED, MissionType.RALLY), 1.6)
    assert up.state is TransferState.DONE
    assert up.progress == TransferProgress(0, 0)


def test_silent_vehicle_times_out_after_exactly_retries_resends() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(2), timeout_s=1.5, retries=5)
    count = up.start(0.0)
    resend_times = []
    t = 0.0
    while not up.done:
        t = round(t + 0.1, 10)
        out = up.on_tick(t)
        if out and not up.done:
            assert out == count  # COUNT again: no request ever came
            resend_times.append(t)
    assert resend_times == [1.5, 3.0, 4.5, 6.0, 7.5]
    assert t == 9.0
    assert up.state is TransferState.FAILED
    assert isinstance(up.error, MissionTimeout)
    assert "MISSION_REQUEST for item 0" in up.error.detail
    assert "5 retries" in up.error.detail
    assert up.stats == TransferStats(retries=5, messages_sent=7, duplicates_ignored=0)


def test_timeout_gives_up_with_a_cancel_to_the_vehicle() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(1), retries=0)
    up.start(0.0)
    assert up.on_tick(1.49) == []
    assert up.on_tick(1.5) == [MissionAck(US, MissionResult.OPERATION_CANCELLED)]
    assert isinstance(up.error, MissionTimeout)


def test_timeout_resends_the_last_item_once_requests_started() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3), retries=2)
    up.start(0.0)
    sent_item(up.on_message(request(0), 0.5))
    item1 = sent_item(up.on_message(request(1), 1.0))
    assert up.next_deadline_s == 2.5
    assert up.on_tick(2.4) == []
    assert sent_item(up.on_tick(2.5)) == item1
    assert sent_item(up.on_tick(4.0)) == item1
    up.on_tick(5.5)
    assert isinstance(up.error, MissionTimeout)
    assert "after item 1" in up.error.detail


def test_timeout_not_triggered_while_requests_keep_arriving() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3), timeout_s=1.5, retries=1)
    up.start(0.0)
    t = 0.0
    # ArduPilot re-requests item 0 every second for a long time (its side is slow).
    for k in range(1, 30):
        t = float(k)
        assert sent_item(up.on_message(request(0), t)).seq == 0
        assert up.on_tick(t + 0.5) == []
        assert up.on_tick(t + 0.99) == []
    assert up.state is TransferState.IN_PROGRESS
    assert up.stats.retries == 28  # re-requests answered, no timer resends
    for seq in (1, 2):
        up.on_message(request(seq), t + seq)
    up.on_message(ack(MissionResult.ACCEPTED), t + 3)
    assert up.state is TransferState.DONE


def test_lost_final_ack_with_ardupilot_ends_in_timeout_not_a_loop() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(2), retries=3)
    up.start(0.0)
    up.on_message(request(0), 0.1)
    last = sent_item(up.on_message(request(1), 0.2))
    t = 0.2
    while not up.done:
        t = round(t + 0.05, 10)
        out = up.on_tick(t)
        if out and not up.done:
            assert sent_item(out) == last
            # ArduPilot has finished; a repeat of the last item gets INVALID_SEQUENCE.
            up.on_message(ack(MissionResult.INVALID_SEQUENCE), t + 0.01)
        assert t < 20.0
    assert isinstance(up.error, MissionTimeout)
    assert "MISSION_ACK after the last item" in up.error.detail
    assert up.stats.retries == 3


def test_upload_can_be_cancelled() -> None:
    up = UploadTransfer(US, MissionType.FENCE, make_items(3, MissionType.FENCE))
    up.start(0.0)
    up.on_message(request(0, MissionType.FENCE), 0.1)
    assert up.cancel(0.2) == [MissionAck(US, MissionResult.OPERATION_CANCELLED,
                                         MissionType.FENCE)]
    assert up.state is TransferState.CANCELLED and up.done
    assert isinstance(up.error, MissionCancelled)
    assert up.error.result is MissionResult.OPERATION_CANCELLED
    assert up.next_deadline_s is None
    assert up.on_message(request(1, MissionType.FENCE), 0.3) == []
    assert up.on_tick(10.0) == []
    assert up.cancel(0.4) == []


def test_cancel_before_start_sends_nothing() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(1))
    assert up.cancel(0.0) == []
    assert up.state is TransferState.CANCELLED
    with pytest.raises(RuntimeError):
        up.start(0.0)


def test_start_twice_is_an_error() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(1))
    up.start(0.0)
    with pytest.raises(RuntimeError):
        up.start(1.0)


def test_messages_from_other_systems_or_types_are_ignored() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(2))
    up.start(0.0)
    other_vehicle = Address(2, 1, US.source_system, US.source_component)
    other_gcs = Address(US.target_system, US.target_component, 254, 190)
    other_comp = Address(US.target_system, 42, US.source_system, US.source_component)
    for msg in (MissionRequest(other_vehicle, 0), MissionRequest(other_gcs, 0),
                MissionRequest(other_comp, 0), request(0, MissionType.FENCE),
                MissionAck(other_vehicle, MissionResult.NO_SPACE),
                ack(MissionResult.NO_SPACE, MissionType.RALLY),
                StatusText(other_vehicle, 4, "not ours"), object(), "junk"):
        assert up.on_message(msg, 0.1) == []
    assert up.state is TransferState.IN_PROGRESS
    assert up.status_text is None
    assert up.stats.messages_sent == 1
    # A broadcast target still reaches us.
    broadcast = Address(US.target_system, US.target_component, 0, 0)
    assert sent_item(up.on_message(MissionRequest(broadcast, 0), 0.2)).seq == 0


def test_no_space_with_statustext_surfaces_the_text() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(5))
    up.start(0.0)
    up.on_message(StatusText(VEHICLE, 4, "Only 0 items are supported"), 0.05)
    up.on_message(ack(MissionResult.NO_SPACE), 0.1)
    assert up.error is not None
    assert up.error.result is MissionResult.NO_SPACE
    assert up.error.detail == "Only 0 items are supported"
    assert "Only 0 items are supported" in str(up.error)


def test_statustext_right_after_the_error_ack_still_lands_in_the_error() -> None:
    # ArduPilot's order: the NO_SPACE ACK first, the STATUSTEXT just after.
    up = UploadTransfer(US, MissionType.MISSION, make_items(5))
    up.start(0.0)
    up.on_message(ack(MissionResult.NO_SPACE), 0.1)
    assert up.error is not None and up.error.detail == ""
    up.on_message(StatusText(VEHICLE, 4, "Only 0 items are supported"), 0.11)
    up.on_message(StatusText(VEHICLE, 6, "something later"), 0.2)
    assert up.error.result is MissionResult.NO_SPACE
    assert up.error.detail == "Only 0 items are supported"


def test_statustext_joins_a_timeout_detail() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(1), retries=0)
    up.start(0.0)
    up.on_message(StatusText(VEHICLE, 4, "Mission storage busy"), 0.5)
    up.on_tick(1.5)
    assert isinstance(up.error, MissionTimeout)
    assert up.error.detail.endswith("vehicle said: Mission storage busy")


def test_no_space_from_memory_vehicle_then_retry_succeeds() -> None:
    vehicle = MemoryVehicle(max_items=0)
    link = lossy_link(1, drop=0.0, duplicate=0.0, reorder=0.0, vehicle=vehicle)
    first = UploadTransfer(US, MissionType.MISSION, make_items(4))
    link.run(first, max_ticks=100)
    assert first.error is not None and first.error.result is MissionResult.NO_SPACE
    # The text follows the ACK on the link; the transport keeps feeding for a moment.
    for _ in range(10):
        link.ticks += 1
        for msg in link.down.receive(link.now_s):
            first.on_message(msg, link.now_s)
    assert first.error.detail == "Only 0 items are supported"
    vehicle.max_items = None  # storage ready
    second = UploadTransfer(US, MissionType.MISSION, make_items(4))
    link.run(second, max_ticks=100)
    assert second.state is TransferState.DONE


def test_constructor_rejects_nonsense() -> None:
    with pytest.raises(ValueError):
        UploadTransfer(US, MissionType.MISSION, [], timeout_s=0.0)
    with pytest.raises(ValueError):
        DownloadTransfer(US, MissionType.MISSION, retries=-1)
    with pytest.raises(ValueError):
        SetCurrentTransfer(US, -1)


# -------------------------------------------------------------- download, by hand


@pytest.mark.parametrize("mission_type", list(MissionType))
def test_download_happy_path_for_each_mission_type(mission_type: MissionType) -> None:
    stored = [i.with_seq(n) for n, i in enumerate(make_items(3, mission_type))]
    down = DownloadTransfer(US, mission_type)
    assert down.start(0.0) == [MissionRequestList(US, mission_type)]
    assert down.on_message(MissionCount(VEHICLE, 3, mission_type), 0.1) == [
        MissionRequest(US, 0, mission_type)]
    assert down.progress == TransferProgress(0, 3)
    assert down.on_message(item_msg(stored[0]), 0.2) == [MissionRequest(US, 1, mission_type)]
    assert down.on_message(item_msg(stored[1]), 0.3) == [MissionRequest(US, 2, mission_type)]
    assert down.on_message(item_msg(stored[2]), 0.4) == [
        MissionAck(US, MissionResult.ACCEPTED, mission_type)]
    assert down.state is TransferState.DONE
    assert down.items == tuple(stored)
    assert down.progress == TransferProgress(3, 3)
    assert down.stats == TransferStats(retries=0, messages_sent=5, duplicates_ignored=0)


def test_download_of_empty_list() -> None:
    down = DownloadTransfer(US, MissionType.FENCE)
    down.start(0.0)
    assert down.on_message(MissionCount(VEHICLE, 0, MissionType.FENCE), 0.1) == [
        MissionAck(US, MissionResult.ACCEPTED, MissionType.FENCE)]
    assert down.state is TransferState.DONE and down.items == ()


def test_download_of_1000_items() -> None:
    stored = [i.with_seq(n) for n, i in enumerate(make_items(1000))]
    down = DownloadTransfer(US, MissionType.MISSION)
    down.start(0.0)
    out = down.on_message(MissionCount(VEHICLE, 1000), 0.0)
    for n, item in enumerate(stored):
        assert out == [MissionRequest(US, n)]
        out = down.on_message(item_msg(item), n * 0.01)
    assert out == [MissionAck(US, MissionResult.ACCEPTED)]
    assert down.items == tuple(stored)


def test_download_doesnt_have_duplicates() -> None:
    stored = [i.with_seq(n) for n, i in enumerate(make_items(4))]
    down = DownloadTransfer(US, MissionType.MISSION)
    down.start(0.0)
    down.on_message(MissionCount(VEHICLE, 4), 0.1)
    assert down.on_message(MissionCount(VEHICLE, 4), 0.11) == []  # duplicated COUNT
    down.on_message(item_msg(stored[0]), 0.2)
    assert down.on_message(item_msg(stored[0]), 0.21) == []  # duplicate
    down.on_message(item_msg(stored[1]), 0.3)
    # Out of order: item 3 before 2 is dropped and 2 asked for again.
    assert down.on_message(item_msg(stored[3]), 0.31) == [MissionRequest(US, 2)]
    assert down.on_message(item_msg(stored[1]), 0.32) == []
    down.on_message(item_msg(stored[2]), 0.4)
    down.on_message(item_msg(stored[3]), 0.5)
    assert down.state is TransferState.DONE
    assert down.items == tuple(stored)
    assert down.stats.duplicates_ignored == 4
    assert down.stats.retries == 1


def test_download_ignores_items_before_count_and_of_other_types() -> None:
    down = DownloadTransfer(US, MissionType.RALLY)
    down.start(0.0)
    rally = MissionItem(0, Command.NAV_RALLY_POINT, mission_type=MissionType.RALLY)
    assert down.on_message(item_msg(rally), 0.05) == []
    assert down.on_message(MissionCount(VEHICLE, 1, MissionType.MISSION), 0.1) == []
    down.on_message(MissionCount(VEHICLE, 1, MissionType.RALLY), 0.2)
    assert down.on_message(item_msg(MissionItem(0, Command.NAV_WAYPOINT)), 0.3) == []
    # A stale ACCEPTED (an earlier upload's echo) does not end a download.
    assert down.on_message(ack(MissionResult.ACCEPTED, MissionType.RALLY), 0.35) == []
    down.on_message(item_msg(rally), 0.4)
    assert down.items == (rally,)


def test_download_retries_on_timeout_then_times_out() -> None:
    down = DownloadTransfer(US, MissionType.MISSION, timeout_s=1.5, retries=2)
    down.start(0.0)
    assert down.on_tick(1.5) == [MissionRequestList(US)]
    down.on_message(MissionCount(VEHICLE, 2), 2.0)
    assert down.next_deadline_s == 3.5
    assert down.on_tick(3.5) == [MissionRequest(US, 0)]
    assert down.on_tick(5.0) == [MissionRequest(US, 0)]
    assert down.on_tick(6.5) == [MissionAck(US, MissionResult.OPERATION_CANCELLED)]
    assert isinstance(down.error, MissionTimeout)
    assert "MISSION_ITEM_INT 0" in down.error.detail
    assert down.stats.retries == 3


def test_download_error_ack_fails() -> None:
    down = DownloadTransfer(US, MissionType.MISSION)
    down.start(0.0)
    down.on_message(ack(MissionResult.DENIED), 0.1)
    assert down.error is not None and down.error.result is MissionResult.DENIED


def test_download_can_be_cancelled() -> None:
    down = DownloadTransfer(US, MissionType.RALLY)
    down.start(0.0)
    assert down.cancel(0.1) == [MissionAck(US, MissionResult.OPERATION_CANCELLED,
                                           MissionType.RALLY)]
    assert isinstance(down.error, MissionCancelled)


# ------------------------------------------------------------ clear and set current


@pytest.mark.parametrize("mission_type", list(MissionType))
def test_clear(mission_type: MissionType) -> None:
    clear = ClearTransfer(US, mission_type)
    assert clear.start(0.0) == [MissionClearAll(US, mission_type)]
    assert clear.on_message(ack(MissionResult.ACCEPTED, MissionType((mission_type + 1) % 3)),
                            0.1) == []
    assert clear.state is TransferState.IN_PROGRESS
    clear.on_message(ack(MissionResult.ACCEPTED, mission_type), 0.2)
    assert clear.state is TransferState.DONE


def test_clear_retries_and_fails_on_error_ack() -> None:
    clear = ClearTransfer(US, MissionType.MISSION)
    clear.start(0.0)
    assert clear.on_tick(1.5) == [MissionClearAll(US)]
    clear.on_message(ack(MissionResult.ERROR), 2.0)
    assert clear.error is not None and clear.error.result is MissionResult.ERROR
    assert clear.stats.retries == 1


def test_clear_times_out() -> None:
    clear = ClearTransfer(US, MissionType.FENCE, timeout_s=1.0, retries=1)
    clear.start(0.0)
    assert clear.on_tick(1.0) == [MissionClearAll(US, MissionType.FENCE)]
    assert clear.on_tick(2.0) == []
    assert isinstance(clear.error, MissionTimeout)
    assert clear.cancel(2.1) == []


def test_set_current() -> None:
    setter = SetCurrentTransfer(US, 3)
    assert setter.start(0.0) == [MissionSetCurrent(US, 3)]
    # The streamed MISSION_CURRENT still shows the old item.
    assert setter.on_message(MissionCurrent(VEHICLE, 1, total=5), 0.1) == []
    assert setter.on_tick(1.5) == [MissionSetCurrent(US, 3)]
    broadcast = Address(VEHICLE.source_system, VEHICLE.source_component, 0, 0)
    setter.on_message(MissionCurrent(broadcast, 3, total=5), 1.6)
    assert setter.state is TransferState.DONE


def test_set_current_refused_times_out_with_the_text() -> None:
    setter = SetCurrentTransfer(US, 9, retries=0)
    setter.start(0.0)
    setter.on_message(StatusText(VEHICLE, 4, "Mission seq out of range"), 0.1)
    setter.on_tick(1.5)
    assert isinstance(setter.error, MissionTimeout)
    assert "Mission seq out of range" in setter.error.detail
    assert setter.cancel(2.0) == []


def test_set_current_cancel_sends_nothing() -> None:
    setter = SetCurrentTransfer(US, 1)
    setter.start(0.0)
    assert setter.cancel(0.5) == []
    assert isinstance(setter.error, MissionCancelled)


def test_all_four_fit_the_transfer_protocol() -> None:
    transfers: list[Transfer] = [UploadTransfer(US, MissionType.MISSION, []),
                                 DownloadTransfer(US, MissionType.MISSION),
                                 ClearTransfer(US, MissionType.MISSION),
                                 SetCurrentTransfer(US, 0)]
    for transfer in transfers:
        assert transfer.start(0.0)
        assert transfer.next_deadline_s == 1.5
        transfer.on_tick(1.5)
        assert transfer.next_deadline_s == 3.0
        assert not transfer.done and transfer.error is None


# ------------------------------------------- against the in-memory vehicle, lossy link


def perfect_link(**vehicle_kwargs: object) -> Link:
    return lossy_link(0, drop=0.0, duplicate=0.0, reorder=0.0,
                      vehicle=MemoryVehicle(**vehicle_kwargs))  # type: ignore[arg-type]


def test_memory_vehicle_round_trip_on_a_perfect_link() -> None:
    link = perfect_link()
    items = make_items(5)
    up = UploadTransfer(US, MissionType.MISSION, items)
    link.run(up, max_ticks=50)
    assert up.state is TransferState.DONE and up.stats.retries == 0
    assert up.stats.messages_sent == 6
    assert [type(m) for m in link.vehicle.received] == [MissionCount] + [MissionItemMessage] * 5
    down = DownloadTransfer(US, MissionType.MISSION)
    link.run(down, max_ticks=50)
    assert down.items == up.items
    link.run(SetCurrentTransfer(US, 2), max_ticks=50)
    assert link.vehicle.current_seq == 2
    clear = ClearTransfer(US, MissionType.MISSION)
    link.run(clear, max_ticks=50)
    assert clear.state is TransferState.DONE and link.vehicle.lists[MissionType.MISSION] == []


def test_1000_items_round_trip_through_the_memory_vehicle() -> None:
    link = lossy_link(5, drop=0.0, duplicate=0.1, reorder=0.0)
    up = UploadTransfer(US, MissionType.MISSION, make_items(1000))
    link.run(up, max_ticks=5000)
    down = DownloadTransfer(US, MissionType.MISSION)
    link.run(down, max_ticks=5000)
    assert up.state is TransferState.DONE and down.state is TransferState.DONE
    assert down.items == up.items
    assert down.stats.duplicates_ignored > 0  # duplicated items were dropped, not stored


@pytest.mark.parametrize("mission_type", list(MissionType))
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_round_trip_through_a_lossy_link(mission_type: MissionType, seed: int) -> None:
    link = lossy_link(seed * 10 + mission_type, drop=0.2, duplicate=0.1, reorder=0.1)
    items = make_items(25, mission_type)
    up = UploadTransfer(US, mission_type, items)
    up_ticks = link.run(up, max_ticks=4000)
    assert up.state is TransferState.DONE, up.error
    down = DownloadTransfer(US, mission_type)
    down_ticks = link.run(down, max_ticks=4000)
    assert down.state is TransferState.DONE, down.error
    assert down.items == up.items
    assert [i.seq for i in down.items] == list(range(25))
    assert link.vehicle.lists[mission_type] == list(up.items)
    # With a fifth of the messages lost each way, both sides had to retry.
    assert up.stats.retries + down.stats.retries > 0
    assert link.up.dropped > 0 and link.down.dropped > 0
    assert up.stats.messages_sent + down.stats.messages_sent == link.up.sent
    assert up_ticks + down_ticks < 4000


def assert_ended_honestly(transfer: UploadTransfer | DownloadTransfer) -> None:
    """Either done, or failed in one of the ways a lossy link can make a transfer fail."""
    if transfer.state is TransferState.DONE:
        assert transfer.error is None
        return
    assert transfer.state is TransferState.FAILED
    error = transfer.error
    assert error is not None
    # Silence through every retry, or the vehicle refusing because a late duplicate
    # MISSION_COUNT restarted its receiver (ArduPilot does the same); never anything else.
    assert isinstance(error, MissionTimeout) or error.result is MissionResult.DENIED, error


@settings(max_examples=200, deadline=None, derandomize=True)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1),
       n_items=st.integers(min_value=0, max_value=12),
       mission_type=st.sampled_from(list(MissionType)),
       drop=st.floats(min_value=0.0, max_value=0.35))
def test_lossy_round_trip_never_corrupts_and_always_ends(seed: int, n_items: int,
                                                         mission_type: MissionType,
                                                         drop: float) -> None:
    link = lossy_link(seed, drop=drop, duplicate=0.15, reorder=0.15)
    up = UploadTransfer(US, mission_type, make_items(n_items, mission_type))
    link.run(up, max_ticks=3000)  # raises if it has not ended by then
    assert_ended_honestly(up)
    if up.state is TransferState.DONE:
        assert link.vehicle.lists[mission_type] == list(up.items)
    down = DownloadTransfer(US, mission_type)
    link.run(down, max_ticks=3000)
    assert_ended_honestly(down)
    if down.state is TransferState.DONE:
        assert down.items == tuple(link.vehicle.lists[mission_type])
        assert [i.seq for i in down.items] == list(range(len(down.items)))
    assert up.stats.messages_sent + down.stats.messages_sent == link.up.sent


@settings(max_examples=100, deadline=None, derandomize=True)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1),
       n_items=st.integers(min_value=0, max_value=12),
       mission_type=st.sampled_from(list(MissionType)))
def test_reordering_without_loss_always_round_trips(seed: int, n_items: int,
                                                    mission_type: MissionType) -> None:
    # Reordering delays stay under the 1.5 s timeout, so nothing may fail.
    link = lossy_link(seed, drop=0.0, duplicate=0.0, reorder=0.3)
    up = UploadTransfer(US, mission_type, make_items(n_items, mission_type))
    link.run(up, max_ticks=3000)
    down = DownloadTransfer(US, mission_type)
    link.run(down, max_ticks=3000)
    assert up.state is TransferState.DONE and down.state is TransferState.DONE
    assert down.items == up.items


def test_late_duplicate_count_makes_the_vehicle_deny_a_download() -> None:
    vehicle = MemoryVehicle()
    link = lossy_link(0, drop=0.0, duplicate=0.0, reorder=0.0, vehicle=vehicle)
    up = UploadTransfer(US, MissionType.MISSION, make_items(2))
    link.run(up, max_ticks=50)
    assert up.state is TransferState.DONE
    # The copy of our MISSION_COUNT that took the long way round.
    vehicle.on_message(MissionCount(US, 2), link.now_s)
    down = DownloadTransfer(US, MissionType.MISSION)
    link.run(down, max_ticks=50)
    assert down.error is not None and down.error.result is MissionResult.DENIED
    assert vehicle.lists[MissionType.MISSION] == list(up.items)  # nothing overwritten


def test_lossy_channel_is_reproducible_from_its_seed() -> None:
    import random
    a = LossyChannel(random.Random(7))
    b = LossyChannel(random.Random(7))
    msgs = [MissionRequest(US, n) for n in range(200)]
    a.send(msgs, 0.0)
    b.send(msgs, 0.0)
    got_a, got_b = a.receive(10.0), b.receive(10.0)
    assert got_a == got_b
    assert a.dropped > 0 and a.duplicated > 0
    assert len(got_a) == 200 + a.duplicated - a.dropped
    assert got_a != sorted(got_a, key=lambda m: m.seq)  # some arrive out of order


def test_late_invalid_sequence_does_not_end_a_download_or_a_clear() -> None:
    down = DownloadTransfer(US, MissionType.MISSION)
    down.start(0.0)
    down.on_message(MissionCount(VEHICLE, 1), 0.1)
    assert down.on_message(ack(MissionResult.INVALID_SEQUENCE), 0.2) == []
    assert down.state is TransferState.IN_PROGRESS
    assert down.stats.duplicates_ignored == 1
    clear = ClearTransfer(US, MissionType.MISSION)
    clear.start(0.0)
    clear.on_message(ack(MissionResult.INVALID_SEQUENCE), 0.1)
    assert clear.state is TransferState.IN_PROGRESS
    clear.on_message(ack(MissionResult.ACCEPTED), 0.2)
    assert clear.state is TransferState.DONE


# ---------------------------------------------------------------- lossy-link speed-ups


def test_refused_resend_sends_the_next_item_unasked() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3))
    up.start(0.0)
    sent_item(up.on_message(request(0), 0.1))
    assert sent_item(up.on_message(request(1), 0.2)).seq == 1
    # The vehicle's request for item 2 was lost: our timer resends item 1 ...
    assert sent_item(up.on_tick(1.7)).seq == 1
    # ... which the vehicle already holds, so it refuses it; item 2 goes out at once.
    assert sent_item(up.on_message(ack(MissionResult.INVALID_SEQUENCE), 1.71)).seq == 2
    assert up.progress == TransferProgress(3, 3)
    # A second refusal (a duplicate) does not step again.
    assert up.on_message(ack(MissionResult.INVALID_SEQUENCE), 1.72) == []
    up.on_message(ack(MissionResult.ACCEPTED), 1.8)
    assert up.state is TransferState.DONE
    assert up.stats == TransferStats(retries=1, messages_sent=5, duplicates_ignored=2,
                                     items_sent_ahead=1)


def test_refusal_without_a_pending_resend_sends_nothing() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3))
    up.start(0.0)
    sent_item(up.on_message(request(0), 0.1))
    sent_item(up.on_tick(1.6))  # resend of item 0 ...
    sent_item(up.on_message(request(1), 1.61))  # ... answered by a request: not pending
    assert up.on_message(ack(MissionResult.INVALID_SEQUENCE), 1.62) == []
    assert up.stats.items_sent_ahead == 0


def test_adaptive_timer_follows_the_round_trip_then_backs_off() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(3), timeout_s=1.0,
                        min_timeout_s=0.05)
    up.start(0.0)
    assert up.next_deadline_s == 1.0  # nothing measured yet: the ceiling
    sent_item(up.on_message(request(0), 0.01))
    # One 10 ms sample: 10 ms + 4 x 5 ms = 30 ms, raised to the 50 ms floor.
    assert up.resend_timeout_s == pytest.approx(0.05)
    assert up.next_deadline_s == pytest.approx(0.06)
    # Two quick resends at the estimate, then doubling.
    deadlines = []
    for _ in range(4):
        t = up.next_deadline_s
        assert t is not None
        assert sent_item(up.on_tick(t)).seq == 0
        deadlines.append(up.next_deadline_s - t)
    assert deadlines == pytest.approx([0.05, 0.05, 0.1, 0.2])
    # The vehicle answers (no sample after resends): the back-off ends with the silence.
    sent_item(up.on_message(request(1), 0.5))
    assert up.resend_timeout_s == pytest.approx(0.05)
    assert up.stats.retries == 4


def test_adaptive_timer_is_capped_by_timeout_and_budget_still_ends_in_timeout() -> None:
    up = UploadTransfer(US, MissionType.MISSION, make_items(2), timeout_s=0.4, retries=6,
                        min_timeout_s=0.05)
    up.start(0.0)
    up.on_message(request(0), 0.01)
    waits = []
    while not up.done:
        t = up.next_deadline_s
        assert t is not None
        up.on_tick(t)
        if up.next_deadline_s is not None:
            waits.append(round(up.next_deadline_s - t, 6))
    assert waits == pytest.approx([0.05, 0.05, 0.1, 0.2, 0.4, 0.4])
    assert isinstance(up.error, MissionTimeout)


def test_constructor_rejects_a_floor_above_the_ceiling() -> None:
    with pytest.raises(ValueError, match="min_timeout_s"):
        UploadTransfer(US, MissionType.MISSION, [], timeout_s=0.2, min_timeout_s=0.3)
    with pytest.raises(ValueError, match="min_timeout_s"):
        DownloadTransfer(US, MissionType.MISSION, min_timeout_s=0.0)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_lossy_round_trip_is_faster_with_adaptive_timer_and_stepping(seed: int) -> None:
    items = make_items(200)

    def ticks(min_timeout_s: float | None) -> tuple[int, int, UploadTransfer]:
        link = lossy_link(seed, drop=0.2, duplicate=0.0, reorder=0.0)
        up = UploadTransfer(US, MissionType.MISSION, items, timeout_s=1.0, retries=10,
                            min_timeout_s=min_timeout_s)
        up_ticks = link.run(up, max_ticks=20000)
        down = DownloadTransfer(US, MissionType.MISSION, timeout_s=0.25, retries=10,
                                min_timeout_s=min_timeout_s)
        down_ticks = link.run(down, max_ticks=20000)
        assert up.state is TransferState.DONE and down.state is TransferState.DONE
        assert down.items == up.items == tuple(link.vehicle.lists[MissionType.MISSION])
        return up_ticks, down_ticks, up

    fixed_up, _, _ = ticks(None)
    fast_up, _, up = ticks(0.05)
    assert up.stats.items_sent_ahead > 0
    # Counted in simulated ticks of 50 ms, not wall time. This channel's 10-160 ms round
    # trips leave a download little to gain; an upload saves the vehicle's 1 s re-requests.
    assert fast_up * 3 < fixed_up * 2


@settings(max_examples=100, deadline=None, derandomize=True)
@given(seed=st.integers(min_value=0, max_value=2**32 - 1),
       n_items=st.integers(min_value=0, max_value=12),
       mission_type=st.sampled_from(list(MissionType)),
       drop=st.floats(min_value=0.0, max_value=0.35))
def test_adaptive_lossy_round_trip_never_corrupts_and_always_ends(
        seed: int, n_items: int, mission_type: MissionType, drop: float) -> None:
    # Duplicates and reordering make stale refusals: stepping ahead must stay harmless.
    link = lossy_link(seed, drop=drop, duplicate=0.15, reorder=0.15)
    up = UploadTransfer(US, mission_type, make_items(n_items, mission_type),
                        min_timeout_s=0.05)
    link.run(up, max_ticks=3000)
    assert_ended_honestly(up)
    if up.state is TransferState.DONE:
        assert link.vehicle.lists[mission_type] == list(up.items)
    down = DownloadTransfer(US, mission_type, min_timeout_s=0.05)
    link.run(down, max_ticks=3000)
    assert_ended_honestly(down)
    if down.state is TransferState.DONE:
        assert down.items == tuple(link.vehicle.lists[mission_type])
