"""FaultyBus unit tests: each frame fault kind alters exactly what it says, SIM_* untouched."""

from __future__ import annotations

import contextlib
import uuid

import can
import pytest

from can_io.codec import Codec
from can_io.faulty_bus import FaultyBus, FrameFault, FrameFaultError
from can_io.rx import RxSupervisor

CODEC = Codec()


def _pair(faults: list[FrameFault]) -> tuple[FaultyBus, can.BusABC, list[float]]:
    channel = f"fb-{uuid.uuid4().hex[:8]}"
    clock = [0.0]
    sender = FaultyBus(
        can.Bus(interface="virtual", channel=channel), faults, CODEC, lambda: clock[0]
    )
    receiver = can.Bus(interface="virtual", channel=channel)
    return sender, receiver, clock


def _frame() -> can.Message:
    return CODEC.encode("SAC_Status", {"ActuatorState": 1, "SleevePosition_m": -0.0095})


def _received(bus: can.BusABC) -> list[can.Message]:
    out = []
    while (frame := bus.recv(timeout=0.0)) is not None:
        out.append(frame)
    return out


def _send_ticks(sender: FaultyBus, clock: list[float], ticks: int) -> list[can.Message]:
    sent = []
    for k in range(ticks):
        clock[0] = k * 0.001
        frame = CODEC.encode("SAC_Status", {"ActuatorState": 1}, counter=k % 16)
        sent.append(frame)
        with contextlib.suppress(can.CanOperationError):
            sender.send(frame)
    return sent


def test_burst_drop_loses_exactly_max_frames_in_the_window() -> None:
    sender, receiver, clock = _pair(
        [FrameFault("drop", 0.003, messages=("SAC_Status",), max_frames=4)]
    )
    try:
        _send_ticks(sender, clock, 10)
        assert len(_received(receiver)) == 6
        assert sender.injected["drop"] == 4
        assert sender.first_injection_s["drop"] == pytest.approx(0.003)
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_sim_frames_pass_a_total_silence() -> None:
    sender, receiver, _clock = _pair([FrameFault("silence", 0.0)])
    try:
        sender.send(CODEC.encode("SIM_TickDone", {"NodeId": 2, "TickIndex": 7}))
        sender.send(_frame())
        (only,) = _received(receiver)
        assert only.arbitration_id == CODEC.message("SIM_TickDone").frame_id
    finally:
        sender.shutdown()
        receiver.shutdown()


@pytest.mark.parametrize(
    ("kind", "crc_ok", "extra"),
    [
        ("corrupt", False, {}),
        ("masquerade", False, {}),
        ("counter_jump", True, {"counter_jump": 5}),
    ],
)
def test_payload_faults_break_or_keep_e2e_as_documented(
    kind: str, crc_ok: bool, extra: dict[str, int]
) -> None:
    sender, receiver, _ = _pair([FrameFault(kind, 0.0, **extra)])  # type: ignore[arg-type]
    try:
        original = _frame()
        sender.send(original)
        (got,) = _received(receiver)
        assert CODEC.check_e2e("SAC_Status", got.data) is crc_ok
        if kind == "counter_jump":
            assert (got.data[1] & 0x0F) == ((original.data[1] & 0x0F) + 5) % 16
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_repeat_delay_and_dlc() -> None:
    faults = [
        FrameFault("repeat", 0.0, 0.001),
        FrameFault("delay", 0.001, 0.002, delay_s=0.005),
        FrameFault("wrong_dlc", 0.002, 0.003, dlc=3),
    ]
    sender, receiver, clock = _pair(faults)
    try:
        for k in range(10):
            clock[0] = k * 0.001
            sender.send(_frame())
        got = _received(receiver)
        # tick 0 twice, tick 1 delayed to tick 6, tick 2 short, ticks 3..9
        assert len(got) == 11
        assert [len(f.data) for f in got].count(3) == 1
        assert bytes(got[0].data) == bytes(got[1].data)
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_every_frames_makes_a_fault_intermittent_on_its_own_messages_only() -> None:
    """``every_frames=5, altered_frames=3``: of every 5 matching frames in the window the
    first 3 are corrupted, 2 pass; frames of other messages pass and do not count."""
    sender, receiver, clock = _pair(
        [FrameFault("corrupt", 0.002, messages=("SAC_Status",), every_frames=5, altered_frames=3)]
    )
    try:
        for k in range(14):
            clock[0] = k * 0.001
            sender.send(CODEC.encode("SAC_Status", {"ActuatorState": 1}, counter=k % 16))
            sender.send(CODEC.encode("INV_Status", {"InverterState": 1}, counter=k % 16))
        got = _received(receiver)
        sac = [f for f in got if f.arbitration_id == CODEC.message("SAC_Status").frame_id]
        inv = [f for f in got if f.arbitration_id == CODEC.message("INV_Status").frame_id]
        good = [k for k, f in enumerate(sac) if CODEC.check_e2e("SAC_Status", f.data)]
        # ticks 0, 1 before the window; then 2-4 bad, 5-6 good, 7-9 bad, 10-11 good, 12-13 bad
        assert good == [0, 1, 5, 6, 10, 11]
        # at a supervised receiver the first good frame after a bad run is a counter error
        rx = RxSupervisor(CODEC, ("SAC_Status",))
        for k, f in enumerate(sac):
            rx.process(f, k * 0.001)
        assert rx.counters("SAC_Status").accepted == 4  # ticks 0, 1, 6, 11
        assert all(CODEC.check_e2e("INV_Status", f.data) for f in inv) and len(inv) == 14
        assert sender.injected["corrupt"] == 8
        with pytest.raises(FrameFaultError, match=r"fault\.every_frames"):
            FrameFault("corrupt", 0.0, every_frames=1)
        with pytest.raises(FrameFaultError, match=r"fault\.altered_frames"):
            FrameFault("corrupt", 0.0, every_frames=4, altered_frames=4)
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_bus_off_raises_and_reports_an_error_frame_then_recovers() -> None:
    sender, receiver, clock = _pair([FrameFault("bus_off", 0.0, 0.002)])
    try:
        with pytest.raises(can.CanOperationError):
            sender.send(_frame())
        clock[0] = 0.003
        sender.send(_frame())
        got = _received(receiver)
        assert got[0].is_error_frame
        assert len(got) == 2
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_babble_floods_and_starves_lower_priority_frames() -> None:
    sender, receiver, _ = _pair([FrameFault("babble", 0.0, babble_id=0x001, flood_frames=3)])
    try:
        sender.send(_frame())
        got = _received(receiver)
        assert [f.arbitration_id for f in got] == [0x001] * 3
        rx = RxSupervisor(CODEC, ("SAC_Status",))
        for f in got:
            rx.process(f, 0.0)
        assert not rx.valid("SAC_Status")
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_bad_definitions_fail_loudly_naming_the_field() -> None:
    with pytest.raises(FrameFaultError, match=r"fault\.kind"):
        FrameFault("explode", 0.0)
    with pytest.raises(FrameFaultError, match=r"fault\.delay_s"):
        FrameFault("delay", 0.0)
    with pytest.raises(FrameFaultError, match=r"fault\.messages"):
        FaultyBus(
            can.Bus(interface="virtual", channel="x"),
            [FrameFault("drop", 0.0, messages=("NOPE",))],
            CODEC,
        )
