"""Codec speed: frames/s of decode + RX supervision and of encode + E2E, vs plain cantools.

Run: ``.venv/bin/python benchmarks/codec_speed.py [--frames N]``. Reports figures, asserts
nothing. Single thread (one core). The frame stream is the TCU's receive mix (SAC_Status,
INV_Status, TSM_Speeds, VCU_Request, VCU_Vehicle) with in-sequence counters.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import cantools
import cantools.database
from cantools.autosar.end_to_end import apply_profile2_crc, check_profile2_crc

from can_io import Codec, RxSupervisor

RX_MESSAGES = ["SAC_Status", "INV_Status", "TSM_Speeds", "VCU_Request", "VCU_Vehicle"]
TX_MESSAGES = ["TCU_ShiftCmd", "TCU_MotorCmd", "TCU_Status"]


def _rate(label: str, frames: int, work: Callable[[], None]) -> float:
    start = time.perf_counter()
    work()
    elapsed_s = time.perf_counter() - start
    rate = frames / elapsed_s
    print(f"{label:<58} {rate:>10,.0f} frames/s  ({1e6 / rate:6.2f} us/frame)")
    return rate


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=100_000)
    args = parser.parse_args()
    n = int(args.frames)
    codec = Codec()
    db = cantools.database.load_file(str(codec.path))

    # pre-built RX stream with in-sequence counters per message
    stream = []
    for i in range(n):
        name = RX_MESSAGES[i % len(RX_MESSAGES)]
        stream.append(codec.encode(name, {}, counter=(i // len(RX_MESSAGES)) % 16))
    payloads = [(f.arbitration_id, bytes(f.data)) for f in stream]
    data_ids = {
        spec.frame_id: spec.e2e.data_id_list
        for spec in codec.messages.values()
        if spec.e2e is not None
    }

    print(f"{n} frames per run, one thread\n")
    print("receive")

    def plain_decode() -> None:
        for frame_id, data in payloads:
            db.decode_message(frame_id, data)

    def plain_decode_and_crc() -> None:
        for frame_id, data in payloads:
            db.decode_message(frame_id, data)
            check_profile2_crc(data, data_ids[frame_id][data[1] & 0x0F])

    def ours_supervise() -> None:
        supervisor = RxSupervisor(codec, RX_MESSAGES)
        now_s = 0.0
        for frame in stream:
            supervisor.process(frame, now_s)
            now_s += 0.0002
        supervisor.update(now_s)
        assert supervisor.counters("SAC_Status").faults == 0

    _rate("plain cantools decode_message (choices, no E2E)", n, plain_decode)
    _rate("plain cantools decode_message + check_profile2_crc", n, plain_decode_and_crc)
    _rate("can_io RxSupervisor.process (decode + DLC/CRC/counter)", n, ours_supervise)

    print("\ntransmit")
    tx_values = {
        "TCU_ShiftCmd": {"ShiftForceRequest_N": 150.0, "ShiftActuatorEnable": 1},
        "TCU_MotorCmd": {"MotorModeRequest": 2, "MotorSpeedRequest_rad_s": 420.0},
        "TCU_Status": {"ShiftPhase": 4, "CurrentGear": 1, "TargetGear": 2},
    }
    full_values = {}
    for name, values in tx_values.items():
        spec = codec.message(name)
        merged = {s.name: s.initial for s in spec.signals}
        merged.update(values)
        full_values[name] = merged
    order = [TX_MESSAGES[i % len(TX_MESSAGES)] for i in range(n)]

    def plain_encode() -> None:
        for name in order:
            db.encode_message(name, full_values[name])

    def plain_encode_and_crc() -> None:
        for i, name in enumerate(order):
            values = full_values[name]
            counter = i % 16
            values[f"{name}_Counter"] = counter
            payload = db.encode_message(name, values)
            apply_profile2_crc(payload, codec.message(name).e2e.data_id_list[counter])  # type: ignore[union-attr]

    def ours_encode() -> None:
        for i, name in enumerate(order):
            codec.encode(name, tx_values[name], counter=i % 16)

    _rate("plain cantools encode_message (strict, no E2E)", n, plain_encode)
    _rate("plain cantools encode_message + apply_profile2_crc", n, plain_encode_and_crc)
    _rate("can_io Codec.encode (clamp + encode + E2E + can.Message)", n, ours_encode)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
