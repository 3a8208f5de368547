"""Cyclic TX: DBC cycle times, absolute schedule, counters and CRC per frame."""

from __future__ import annotations

from collections import Counter

import pytest

from can_io import Codec, ContractError, CyclicTx, RxSupervisor

TCU_CYCLIC = ["TCU_ShiftCmd", "TCU_MotorCmd", "TCU_Status", "TCU_Health"]


def _run(tx: CyclicTx, seconds: float, dt_s: float) -> list[tuple[float, str]]:
    codec = Codec()
    sent = []
    for tick in range(round(seconds / dt_s)):
        now_s = tick * dt_s
        for frame in tx.due(now_s):
            spec = codec.by_frame_id(frame.arbitration_id)
            assert spec is not None
            sent.append((now_s, spec.name))
    return sent


def test_frames_follow_the_dbc_cycle_times(codec: Codec) -> None:
    tx = CyclicTx(codec, TCU_CYCLIC)
    sent = _run(tx, 1.0, 0.001)
    counts = Counter(name for _, name in sent)
    assert counts == {
        "TCU_ShiftCmd": 1000,
        "TCU_MotorCmd": 200,
        "TCU_Status": 100,
        "TCU_Health": 10,
    }
    motor_times = [t for t, name in sent if name == "TCU_MotorCmd"]
    assert motor_times[:3] == pytest.approx([0.0, 0.005, 0.010])
    assert all(tx.skipped_slots(name) == 0 for name in TCU_CYCLIC)


def test_schedule_is_absolute_with_a_jittery_clock(codec: Codec) -> None:
    tx = CyclicTx(codec, ["TCU_Status"])
    frames = 0
    for tick in range(10_000):  # 10 s at 1 ms with +0.3 ms jitter on every other tick
        now_s = tick * 0.001 + (0.0003 if tick % 2 else 0.0)
        frames += len(tx.due(now_s))
    assert frames == 1000  # no drift: exactly one frame per 10 ms slot
    assert tx.skipped_slots("TCU_Status") == 0


def test_a_late_tick_skips_slots_instead_of_bursting(codec: Codec) -> None:
    tx = CyclicTx(codec, ["TCU_ShiftCmd"])
    assert len(tx.due(0.0)) == 1
    assert len(tx.due(0.0055)) == 1  # slots 1..4 missed, slot 5 sent once
    assert tx.skipped_slots("TCU_ShiftCmd") == 4
    assert tx.due(0.0059) == []
    assert len(tx.due(0.006)) == 1
    assert tx.next_due_s() == pytest.approx(0.007)


def test_frames_carry_values_counters_and_valid_crc(codec: Codec) -> None:
    tx = CyclicTx(codec, ["TCU_ShiftCmd"])
    rx = RxSupervisor(codec, ["TCU_ShiftCmd"])
    for tick in range(40):
        now_s = tick * 0.001
        tx.set_values(
            "TCU_ShiftCmd", {"ShiftForceRequest_N": 10.0 * tick, "ShiftActuatorEnable": 1}
        )
        frames = tx.due(now_s)
        assert len(frames) == 1
        assert frames[0].data[1] & 0x0F == tick % 16
        assert frames[0].timestamp == now_s
        assert rx.process(frames[0], now_s)
        assert rx.values("TCU_ShiftCmd")["ShiftForceRequest_N"] == pytest.approx(10.0 * tick)
    assert rx.counters("TCU_ShiftCmd").faults == 0


def test_unset_signals_send_initial_values(codec: Codec) -> None:
    tx = CyclicTx(codec, ["TCU_MotorCmd"])
    decoded = codec.decode(tx.due(0.0)[0])
    assert decoded is not None
    assert decoded[1]["MotorModeRequest"] == 0  # OFF
    assert decoded[1]["MotorTorqueRequest_Nm"] == 0.0


def test_offsets_delay_a_message(codec: Codec) -> None:
    tx = CyclicTx(codec, ["TCU_Status"], offsets_s={"TCU_Status": 0.002})
    assert tx.due(0.001) == []
    assert len(tx.due(0.002)) == 1


def test_bad_names_and_event_messages_fail_at_construction(codec: Codec) -> None:
    with pytest.raises(ContractError, match="Nope"):
        CyclicTx(codec, ["Nope"])
    with pytest.raises(ContractError, match="TESTER_ShiftRequest is an event message"):
        CyclicTx(codec, ["TESTER_ShiftRequest"])
    with pytest.raises(ContractError, match="offset"):
        CyclicTx(codec, ["TCU_Status"], offsets_s={"TCU_Status": 0.02})
    tx = CyclicTx(codec, ["TCU_Status"])
    with pytest.raises(ContractError, match="Bogus"):
        tx.set_values("TCU_Status", {"Bogus": 1})
    with pytest.raises(ContractError, match="INV_Status"):
        tx.set_values("INV_Status", {})


def test_due_never_raises_on_a_broken_clock(codec: Codec) -> None:
    tx = CyclicTx(codec, ["TCU_Status"])
    assert tx.due(float("nan")) == []
    assert tx.due(float("inf")) == []
    assert len(tx.due(0.0)) == 1
