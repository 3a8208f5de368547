"""RX supervision: each failure kind is detected, counted and never updates values."""

from __future__ import annotations

import can
import pytest

from can_io import Codec, ContractError, RxSupervisor

CYCLE_S = 0.001  # SAC_Status
TIMEOUT_S = 10 * CYCLE_S


def _frame(codec: Codec, position_m: float, counter: int, name: str = "SAC_Status") -> can.Message:
    return codec.encode(name, {"SleevePosition_m": position_m, "ActuatorState": 2}, counter=counter)


def _primed(codec: Codec, frames: int = 3) -> tuple[RxSupervisor, float]:
    """A supervisor that has accepted ``frames`` good SAC_Status frames (counters 0..)."""
    supervisor = RxSupervisor(codec, ["SAC_Status", "INV_Status", "TESTER_ShiftRequest"])
    now_s = 0.0
    for counter in range(frames):
        assert supervisor.process(_frame(codec, 0.001, counter), now_s)
        now_s += CYCLE_S
    assert supervisor.valid("SAC_Status")
    return supervisor, now_s


def _position(supervisor: RxSupervisor) -> float:
    return float(supervisor.values("SAC_Status")["SleevePosition_m"])


def test_not_valid_before_the_first_good_frame(codec: Codec) -> None:
    supervisor = RxSupervisor(codec, ["SAC_Status"])
    supervisor.update(0.0)
    assert not supervisor.valid("SAC_Status")
    assert supervisor.values("SAC_Status")["SleevePosition_m"] == 0.0
    assert supervisor.process(_frame(codec, 0.002, 4), 0.0001)
    assert supervisor.valid("SAC_Status")
    assert _position(supervisor) == pytest.approx(0.002)


def test_a_good_sequence_updates_values(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    assert supervisor.process(_frame(codec, 0.004, 3), now_s)
    assert _position(supervisor) == pytest.approx(0.004)
    assert supervisor.counters("SAC_Status").accepted == 4
    assert supervisor.counters("SAC_Status").faults == 0


def test_flipped_bit_is_a_crc_error_and_never_updates(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    good = _frame(codec, 0.004, 3)
    for bit in range(8 * len(good.data)):
        corrupted = bytearray(good.data)
        corrupted[bit // 8] ^= 1 << (bit % 8)
        frame = can.Message(
            arbitration_id=good.arbitration_id, is_extended_id=False, data=corrupted
        )
        assert not supervisor.process(frame, now_s)
        assert _position(supervisor) == pytest.approx(0.001)
    assert supervisor.counters("SAC_Status").crc_errors == 64
    # the reference counter was not moved by the bad frames: the good one is accepted
    assert supervisor.process(good, now_s)
    assert _position(supervisor) == pytest.approx(0.004)


def test_repeated_counter_is_counted_and_never_updates(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)  # last counter 2
    assert not supervisor.process(_frame(codec, 0.009, 2), now_s)
    assert _position(supervisor) == pytest.approx(0.001)
    counters = supervisor.counters("SAC_Status")
    assert counters.counter_repetitions == 1
    assert counters.crc_errors == 0


def test_skipped_counter_is_a_loss_and_never_updates(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)  # last counter 2
    assert not supervisor.process(_frame(codec, 0.009, 4), now_s)  # counter 3 lost
    assert _position(supervisor) == pytest.approx(0.001)
    assert supervisor.counters("SAC_Status").counter_losses == 1
    assert supervisor.valid("SAC_Status")  # one error is below the hysteresis threshold
    # the sequence resynchronises on the lost frame's successor
    assert supervisor.process(_frame(codec, 0.005, 5), now_s)
    assert _position(supervisor) == pytest.approx(0.005)


def test_counter_jump_is_a_wrong_sequence(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)  # last counter 2
    assert not supervisor.process(_frame(codec, 0.009, 12), now_s)
    assert supervisor.counters("SAC_Status").counter_sequence_errors == 1
    assert _position(supervisor) == pytest.approx(0.001)


def test_counter_wraps_from_15_to_0(codec: Codec) -> None:
    supervisor = RxSupervisor(codec, ["SAC_Status"])
    for i in range(40):
        assert supervisor.process(_frame(codec, 0.001 * (i % 5), i % 16), i * CYCLE_S)
    assert supervisor.counters("SAC_Status").faults == 0


def test_masquerade_with_another_messages_data_id_is_detected(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)  # last counter 2
    # a frame laid out like SAC_Status but protected with INV_Status' data IDs
    inv_ids = codec.message("INV_Status").e2e
    assert inv_ids is not None
    from can_io import e2e

    payload = bytearray(_frame(codec, 0.009, 3).data)
    e2e.protect(payload, 3, inv_ids.data_id_list)
    impostor = can.Message(arbitration_id=0x0B0, is_extended_id=False, data=payload)
    assert not supervisor.process(impostor, now_s)
    assert supervisor.counters("SAC_Status").crc_errors == 1
    assert _position(supervisor) == pytest.approx(0.001)


def test_wrong_dlc_is_counted_and_never_updates(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    good = _frame(codec, 0.009, 3)
    short = can.Message(arbitration_id=0x0B0, is_extended_id=False, data=good.data[:7])
    long_ = can.Message(arbitration_id=0x0D0, is_extended_id=False, data=bytes(8))
    assert not supervisor.process(short, now_s)
    assert not supervisor.process(long_, now_s)
    assert supervisor.counters("SAC_Status").dlc_errors == 1
    assert supervisor.counters("INV_Status").dlc_errors == 1
    assert _position(supervisor) == pytest.approx(0.001)


def test_hysteresis_invalidates_at_threshold_and_needs_good_frames_to_recover(
    codec: Codec,
) -> None:
    supervisor, now_s = _primed(codec)  # last counter 2
    repeated = _frame(codec, 0.001, 2)
    for errors in range(1, 11):
        supervisor.process(repeated, now_s)
        assert supervisor.error_level("SAC_Status") == min(errors, 10)
        assert supervisor.valid("SAC_Status") == (errors < 5)
    # level is held at 2 x threshold = 10: six good frames bring it to 4 (< 5)
    for counter in range(3, 9):
        assert not supervisor.valid("SAC_Status")
        assert supervisor.process(_frame(codec, 0.002, counter), now_s)
    assert supervisor.error_level("SAC_Status") == 4
    assert supervisor.valid("SAC_Status")


def test_timeout_after_ten_cycles_and_recovery(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    last_s = now_s - CYCLE_S
    supervisor.update(last_s + TIMEOUT_S * 0.99)
    assert supervisor.valid("SAC_Status")
    supervisor.update(last_s + TIMEOUT_S * 1.01)
    assert not supervisor.valid("SAC_Status")
    assert supervisor.counters("SAC_Status").timeouts == 1
    supervisor.update(last_s + TIMEOUT_S * 5)
    assert supervisor.counters("SAC_Status").timeouts == 1  # counted once per outage
    # after a gap any counter starts a new sequence
    assert supervisor.process(_frame(codec, 0.003, 11), last_s + TIMEOUT_S * 6)
    assert supervisor.valid("SAC_Status")
    assert supervisor.counters("SAC_Status").counter_sequence_errors == 0


def test_a_message_that_never_arrives_times_out_once_as_a_start_up_not_a_fault(
    codec: Codec,
) -> None:
    supervisor = RxSupervisor(codec, ["INV_Status"])
    supervisor.update(0.0)
    supervisor.update(0.049)
    assert supervisor.counters("INV_Status").startup_timeouts == 0
    supervisor.update(0.051)
    counters = supervisor.counters("INV_Status")
    assert (counters.startup_timeouts, counters.timeouts, counters.faults) == (1, 0, 0)
    assert supervisor.total_faults() == 0
    assert not supervisor.valid("INV_Status")


def test_a_message_lost_after_it_arrived_is_a_timeout_fault(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    supervisor.update(now_s + TIMEOUT_S * 2)
    counters = supervisor.counters("SAC_Status")
    assert (counters.startup_timeouts, counters.timeouts, counters.faults) == (0, 1, 1)


def test_frames_the_contract_has_no_place_for_are_counted_as_ignored(codec: Codec) -> None:
    supervisor = RxSupervisor(codec, ["SAC_Status"])
    frames = [
        can.Message(arbitration_id=0x555, data=b"\x00"),  # unknown
        can.Message(arbitration_id=0xB0, is_extended_id=True, data=b"\x00" * 8),
        can.Message(arbitration_id=0xB0, is_remote_frame=True, dlc=8),
        can.Message(is_error_frame=True),
    ]
    for frame in frames:
        assert not supervisor.process(frame, 0.0)
    assert supervisor.bus_counters.ignored == 4


def test_bad_frames_alone_let_the_message_time_out(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    for i in range(20):
        t = now_s + i * CYCLE_S
        supervisor.process(_frame(codec, 0.001, 2), t)  # repetition every cycle
        supervisor.update(t)
    assert not supervisor.valid("SAC_Status")
    assert supervisor.counters("SAC_Status").timeouts == 1


def test_bus_timeout(codec: Codec) -> None:
    supervisor = RxSupervisor(codec, ["SAC_Status", "INV_Status"])
    assert supervisor.bus_timeout_s == pytest.approx(0.010)
    supervisor.update(0.0)
    assert not supervisor.bus_ok  # nothing received yet
    supervisor.process(can.Message(arbitration_id=0x555, data=b"\x01"), 0.001)
    assert supervisor.bus_ok  # any frame shows the bus is alive
    supervisor.update(0.0105)
    assert supervisor.bus_ok
    supervisor.update(0.012)
    assert not supervisor.bus_ok
    assert supervisor.bus_counters.bus_timeouts == 1


def test_error_remote_extended_and_unknown_frames_are_counted_and_ignored(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    good = _frame(codec, 0.009, 3)
    frames = [
        can.Message(arbitration_id=0x0B0, is_error_frame=True, data=good.data),
        can.Message(arbitration_id=0x0B0, is_remote_frame=True, dlc=8, is_extended_id=False),
        can.Message(arbitration_id=0x0B0, is_extended_id=True, data=good.data),
        can.Message(arbitration_id=0x123, is_extended_id=False, data=good.data),
    ]
    for frame in frames:
        assert not supervisor.process(frame, now_s)
    counters = supervisor.bus_counters
    assert (counters.error_frames, counters.remote_frames, counters.unknown_ids) == (1, 1, 2)
    assert _position(supervisor) == pytest.approx(0.001)
    assert supervisor.process(good, now_s)


def test_event_message_without_e2e_is_accepted_and_never_times_out(codec: Codec) -> None:
    supervisor, now_s = _primed(codec)
    frame = codec.encode("TESTER_ShiftRequest", {"RequestedGear": 2})
    assert supervisor.process(frame, now_s)
    assert supervisor.process(frame, now_s)  # no counter: a repeat is a new request
    assert supervisor.update_count("TESTER_ShiftRequest") == 2
    supervisor.update(now_s + 1000.0)
    assert supervisor.valid("TESTER_ShiftRequest")
    assert supervisor.values("TESTER_ShiftRequest")["RequestedGear"] == 2


def test_values_returns_a_copy(codec: Codec) -> None:
    supervisor, _ = _primed(codec)
    supervisor.values("SAC_Status")["SleevePosition_m"] = 99.0
    assert _position(supervisor) == pytest.approx(0.001)


def test_unknown_names_fail_at_construction_and_lookup(codec: Codec) -> None:
    with pytest.raises(ContractError, match="Bogus_Msg"):
        RxSupervisor(codec, ["SAC_Status", "Bogus_Msg"])
    supervisor = RxSupervisor(codec, ["SAC_Status"])
    with pytest.raises(ContractError, match="INV_Status"):
        supervisor.valid("INV_Status")


def test_process_never_raises_on_garbage_objects(codec: Codec) -> None:
    supervisor = RxSupervisor(codec, ["SAC_Status"])
    assert not supervisor.process(None, 0.0)  # type: ignore[arg-type]
    assert not supervisor.process(_frame(codec, 0.0, 0), float("nan"))
    supervisor.update(float("nan"))
    supervisor.update(float("inf"))
    assert supervisor.process(_frame(codec, 0.002, 0), 0.0)
    supervisor.update(0.005)
    assert supervisor.valid("SAC_Status")
    assert _position(supervisor) == pytest.approx(0.002)


def test_latest_values_are_not_copied_and_an_accepted_frame_never_changes_the_old_ones() -> None:
    codec = Codec()
    rx = RxSupervisor(codec, ["SAC_Status"])
    rx.process(codec.encode("SAC_Status", {"SleevePosition_m": 0.001}, counter=0), 0.0)
    before = rx.latest("SAC_Status")
    assert rx.latest("SAC_Status") is before  # no copy per read
    rx.process(codec.encode("SAC_Status", {"SleevePosition_m": 0.002}, counter=1), 0.001)
    assert before["SleevePosition_m"] == pytest.approx(0.001)  # the old mapping kept its values
    assert rx.latest("SAC_Status")["SleevePosition_m"] == pytest.approx(0.002)
    assert rx.latest("SAC_Status") == rx.values("SAC_Status")
