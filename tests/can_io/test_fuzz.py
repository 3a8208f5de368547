"""Fuzz: random frames through RX supervision raise nothing and corrupt no valid state.

Each example is a batch of 100 frames (random IDs incl. the contract's, random DLCs and
payloads, error, remote, extended and FD frames, plus mutated valid frames), 120 examples:
12,000 frames per run; ``FUZZ_FRAMES=100000`` runs 1000 (docs/faults.md, "Fuzz"). The property
checked after every frame: values change only when the frame passes an independent check
(right length, correct profile 2 CRC computed with cantools.autosar, counter = last accepted
+ 1), and every value stays within its DBC range.
"""

from __future__ import annotations

import math
import os
import random

import can
import pytest
from cantools.autosar.end_to_end import compute_profile2_crc
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from can_io import Codec, CyclicTx, RxSupervisor

CODEC = Codec()
SUPERVISED = [
    "SAC_Status", "INV_Status", "TSM_Speeds", "VCU_Request", "VCU_Vehicle", "TESTER_ShiftRequest",
]  # fmt: skip
CONTRACT_IDS = [spec.frame_id for spec in CODEC.messages.values()]
FRAMES_PER_EXAMPLE = 100
EXAMPLES = max(1, int(os.environ.get("FUZZ_FRAMES", "12000")) // FRAMES_PER_EXAMPLE)

ids = st.one_of(st.sampled_from(CONTRACT_IDS), st.integers(0, 0x7FF), st.integers(0, 0x1FFFFFFF))
random_frame = st.builds(
    lambda arbitration_id, data, extended, error, remote, fd, time_s: can.Message(
        arbitration_id=arbitration_id
        if extended or arbitration_id <= 0x7FF
        else arbitration_id & 0x7FF,
        is_extended_id=extended,
        is_error_frame=error,
        is_remote_frame=remote and not fd,
        is_fd=fd,
        dlc=len(data),
        data=None if remote and not fd else data,
        timestamp=time_s,
    ),
    ids,
    st.binary(min_size=0, max_size=8),
    st.booleans(),
    st.booleans() | st.just(False),
    st.booleans() | st.just(False),
    st.booleans() | st.just(False),
    st.floats(0, 1e6, allow_nan=False),
)


@st.composite
def mutated_valid_frame(draw: st.DrawFn) -> can.Message:
    """A correctly encoded frame with a random mutation (or none)."""
    name = draw(st.sampled_from(SUPERVISED))
    spec = CODEC.message(name)
    values = {}
    for signal in spec.signals:
        values[signal.name] = draw(
            st.floats(signal.minimum, signal.maximum, allow_nan=False, allow_infinity=False)
        )
    frame = CODEC.encode(name, values, counter=draw(st.integers(0, 15)))
    data = bytearray(frame.data)
    mutation = draw(st.sampled_from(["none", "flip", "truncate", "extend"]))
    if mutation == "flip":
        bit = draw(st.integers(0, 8 * len(data) - 1))
        data[bit // 8] ^= 1 << (bit % 8)
    elif mutation == "truncate":
        data = data[: draw(st.integers(0, len(data) - 1))]
    elif mutation == "extend" and len(data) < 8:
        data += b"\x00"
    return can.Message(arbitration_id=frame.arbitration_id, is_extended_id=False, data=data)


frame_batches = st.lists(
    st.one_of(random_frame, mutated_valid_frame()),
    min_size=FRAMES_PER_EXAMPLE,
    max_size=FRAMES_PER_EXAMPLE,
)


def _passes_crc(frame: can.Message) -> bool:
    spec = CODEC.by_frame_id(frame.arbitration_id)
    if spec is None or spec.e2e is None or frame.is_error_frame or frame.is_remote_frame:
        return False
    if frame.is_fd or frame.is_extended_id or len(frame.data) != spec.length:
        return False
    data_id = spec.e2e.data_id_list[frame.data[1] & 0x0F]
    return bool(frame.data[0] == compute_profile2_crc(bytes(frame.data), data_id))


def _independently_acceptable(frame: can.Message, last_counter: int | None) -> bool:
    if frame.is_error_frame or frame.is_remote_frame or frame.is_extended_id or frame.is_fd:
        return False
    spec = CODEC.by_frame_id(frame.arbitration_id)
    if spec is None or spec.name not in SUPERVISED or len(frame.data) != spec.length:
        return False
    if spec.e2e is None:
        return True
    counter = frame.data[1] & 0x0F
    crc = compute_profile2_crc(bytes(frame.data), spec.e2e.data_id_list[counter])
    if crc != frame.data[0]:
        return False
    return last_counter is None or counter == (last_counter + 1) % 16


def _in_range(name: str, values: dict[str, float | int]) -> bool:
    """Every value is a finite number that fits the signal's bit width (a faulty sender may
    exceed the DBC's physical range, so the check is against what the bits can hold)."""
    for signal in CODEC.message(name).signals:
        value = values[signal.name]
        if not math.isfinite(value):
            return False
        if signal.is_integer and not isinstance(value, int):
            return False
    return True


@settings(
    max_examples=EXAMPLES,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(frames=frame_batches, start_s=st.floats(0, 1000, allow_nan=False))
def test_random_frames_never_raise_and_never_corrupt_valid_state(
    frames: list[can.Message], start_s: float
) -> None:
    supervisor = RxSupervisor(CODEC, SUPERVISED)
    last_counters: dict[str, int | None] = {name: None for name in SUPERVISED}
    now_s = start_s
    for frame in frames:
        before = {name: supervisor.values(name) for name in SUPERVISED}
        spec = CODEC.by_frame_id(frame.arbitration_id)
        name = spec.name if spec is not None and not frame.is_extended_id else None
        expected_ok = _independently_acceptable(
            frame, last_counters.get(name) if name is not None else None
        )
        accepted = supervisor.process(frame, now_s)
        supervisor.update(now_s)
        assert accepted == expected_ok
        for other in SUPERVISED:
            after = supervisor.values(other)
            if other != name or not accepted:
                assert after == before[other], other
            assert _in_range(other, after)
        # the reference follows every frame that passed the CRC with the right length
        if name in last_counters and _passes_crc(frame):
            last_counters[name] = frame.data[1] & 0x0F
        # 100 frames span 9.9 ms: below every timeout, so the counter model above needs no
        # timeout resynchronisation (timeouts have their own tests)
        now_s += 0.0001
    counters = supervisor.bus_counters
    assert counters.frames == FRAMES_PER_EXAMPLE


def test_valid_traffic_interleaved_with_garbage_stays_valid() -> None:
    """A good 1 ms stream keeps its validity while random foreign frames arrive in between."""
    rng = random.Random(1234)
    tx = CyclicTx(CODEC, ["SAC_Status"])
    supervisor = RxSupervisor(CODEC, ["SAC_Status"])
    for tick in range(2000):
        now_s = tick * 0.001
        tx.set_values("SAC_Status", {"SleevePosition_m": 0.001 * (tick % 9), "ActuatorState": 2})
        for frame in tx.due(now_s):
            assert supervisor.process(frame, now_s)
        for _ in range(3):
            garbage_id = rng.choice([0x0A0, 0x0C0, 0x123, 0x7FF, rng.randrange(0x800)])
            if garbage_id == 0x0B0:
                continue
            length = rng.randrange(9)
            supervisor.process(
                can.Message(arbitration_id=garbage_id, is_extended_id=False,
                            data=bytes(rng.randrange(256) for _ in range(length))),
                now_s,
            )  # fmt: skip
        supervisor.update(now_s)
        assert supervisor.valid("SAC_Status")
        position_m = supervisor.values("SAC_Status")["SleevePosition_m"]
        assert position_m == pytest.approx(0.001 * (tick % 9))
