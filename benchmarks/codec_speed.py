"""Codec speed: frames/s of decode + RX supervision and of encode + E2E, vs plain cantools.

The receive stream is the TCU's input mix (SAC_Status, INV_Status, TSM_Speeds, VCU_Request,
VCU_Vehicle) with in-sequence counters; the transmit mix is TCU_ShiftCmd, TCU_MotorCmd,
TCU_Status. Baselines: plain ``cantools`` ``decode_message``/``encode_message`` of the same
frames, without and with cantools' own AUTOSAR profile-2 CRC helpers. Single thread; each
variant is repeated and reported as median with its min/max spread.

Standalone: ``.venv/bin/python -m benchmarks.codec_speed [--quick]``
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import cantools
import cantools.database
from cantools.autosar.end_to_end import apply_profile2_crc, check_profile2_crc

from benchmarks.report import (
    BenchResult,
    paired_ratio,
    ratio,
    repeated,
    run_standalone,
    single,
)
from can_io import Codec, RxSupervisor

RX_MESSAGES = ["SAC_Status", "INV_Status", "TSM_Speeds", "VCU_Request", "VCU_Vehicle"]
TX_MESSAGES = ["TCU_ShiftCmd", "TCU_MotorCmd", "TCU_Status"]
TX_VALUES: dict[str, dict[str, float]] = {
    "TCU_ShiftCmd": {"ShiftForceRequest_N": 150.0, "ShiftActuatorEnable": 1},
    "TCU_MotorCmd": {"MotorModeRequest": 2, "MotorSpeedRequest_rad_s": 420.0},
    "TCU_Status": {"ShiftPhase": 4, "CurrentGear": 1, "TargetGear": 2},
}


def can_frame_bits(data_bytes: int, worst_case_stuffing: bool) -> int:
    """Bits on the wire of one classic CAN data frame with an 11-bit identifier.

    SOF 1 + identifier 11 + RTR 1 + IDE 1 + r0 1 + DLC 4 + data 8·n + CRC 15 are stuffed (one
    stuff bit after five equal bits; worst case one per four bits after the first:
    ⌊(34 + 8n − 1) / 4⌋); CRC delimiter 1 + ACK 2 + EOF 7 + intermission 3 are not.
    """
    stuffed = 34 + 8 * data_bytes
    stuff_bits = (stuffed - 1) // 4 if worst_case_stuffing else 0
    return stuffed + stuff_bits + 13


def bus_limit_frames_s(bitrate_bit_s: float, data_bytes: int, worst_case_stuffing: bool) -> float:
    """Most frames per second one classic CAN channel can carry back to back."""
    return bitrate_bit_s / can_frame_bits(data_bytes, worst_case_stuffing)


def contract_frames_s(codec: Codec) -> float:
    """Frames per second the DBC's cyclic messages put on the bus (SIM_* frames left out)."""
    return sum(
        1.0 / spec.cycle_time_s
        for spec in codec.messages.values()
        if spec.cycle_time_s and not spec.name.startswith("SIM_")
    )


def _rates(frames: int, repeats: int, work: Callable[[], None]) -> list[float]:
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        rates.append(frames / (time.perf_counter() - start))
    return rates


def run(quick: bool) -> list[BenchResult]:
    started = time.perf_counter()
    n, repeats = (2_000, 1) if quick else (40_000, 5)
    codec = Codec()
    db: Any = cantools.database.load_file(str(codec.path))

    stream = [codec.encode(RX_MESSAGES[i % 5], {}, counter=(i // 5) % 16) for i in range(n)]
    payloads = [(f.arbitration_id, bytes(f.data)) for f in stream]
    data_ids = {
        spec.frame_id: spec.e2e.data_id_list
        for spec in codec.messages.values()
        if spec.e2e is not None
    }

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
        if supervisor.counters("SAC_Status").faults:
            raise RuntimeError("codec benchmark: the in-sequence stream was flagged faulty")

    full_values = {}
    for name, values in TX_VALUES.items():
        merged = {s.name: s.initial for s in codec.message(name).signals}
        merged.update(values)
        full_values[name] = merged
    order = [TX_MESSAGES[i % 3] for i in range(n)]
    tx_ids = {name: codec.message(name).e2e.data_id_list for name in TX_MESSAGES}  # type: ignore[union-attr]

    def plain_encode() -> None:
        for name in order:
            db.encode_message(name, full_values[name])

    def plain_encode_and_crc() -> None:
        for i, name in enumerate(order):
            values = full_values[name]
            counter = i % 16
            values[f"{name}_Counter"] = counter
            payload = db.encode_message(name, values)
            apply_profile2_crc(payload, tx_ids[name][counter])

    def ours_encode() -> None:
        for i, name in enumerate(order):
            codec.encode(name, TX_VALUES[name], counter=i % 16)

    unit = "frames/s"
    variants = {
        "rx_plain": plain_decode,
        "rx_crc": plain_decode_and_crc,
        "rx_ours": ours_supervise,
        "tx_plain": plain_encode,
        "tx_crc": plain_encode_and_crc,
        "tx_ours": ours_encode,
    }
    rates: dict[str, list[float]] = {key: [] for key in variants}
    for _ in range(repeats):  # interleaved: one pass of every variant, then the next pass
        for key, work in variants.items():
            rates[key] += _rates(n, 1, work)
    rx_plain = repeated("rx: cantools decode_message", "baseline", rates["rx_plain"], unit)
    rx_crc = repeated(
        "rx: cantools decode_message + check_profile2_crc", "baseline", rates["rx_crc"], unit
    )
    rx_ours = repeated(
        "rx: can_io RxSupervisor.process (decode+DLC+CRC+counter)", "ours", rates["rx_ours"], unit
    )
    tx_plain = repeated("tx: cantools encode_message", "baseline", rates["tx_plain"], unit)
    tx_crc = repeated(
        "tx: cantools encode_message + apply_profile2_crc", "baseline", rates["tx_crc"], unit
    )
    tx_ours = repeated(
        "tx: can_io Codec.encode (clamp+encode+E2E+can.Message)", "ours", rates["tx_ours"], unit
    )
    limits = [
        single(
            f"limit: 8-byte frames at {rate // 1000} kbit/s, {label}",
            "reference",
            bus_limit_frames_s(rate, 8, worst),
            unit,
            note=f"{can_frame_bits(8, worst)} bits per frame",
        )
        for rate in (500_000, 1_000_000)
        for worst, label in ((False, "no stuffing"), (True, "worst-case stuffing"))
    ]
    limits.append(
        single("contract traffic: all cyclic DBC messages", "info", contract_frames_s(codec), unit)
    )
    result = BenchResult(
        name="codec",
        title="codec: decode + supervise and encode + E2E, one thread",
        baseline="plain cantools decode_message / encode_message of the same frames "
        "(and with cantools' profile-2 CRC helpers)",
        method=f"{n} frames per pass, {repeats} interleaved passes of every variant; value = "
        "median frames/s, min/max = spread",
        figures=[rx_plain, rx_crc, rx_ours, tx_plain, tx_crc, tx_ours, *limits],
        ratios=[
            paired_ratio(
                "rx: cantools decode / ours (overhead)",
                rates["rx_plain"],
                rates["rx_ours"],
                "= our time per frame / plain cantools; 1 = no overhead",
            ),
            paired_ratio(
                "rx: cantools decode+CRC / ours",
                rates["rx_crc"],
                rates["rx_ours"],
                "= our time per frame / cantools doing the same CRC check; > 1: ours slower",
            ),
            paired_ratio(
                "tx: cantools encode / ours (overhead)",
                rates["tx_plain"],
                rates["tx_ours"],
                "= our time per frame / plain cantools; 1 = no overhead",
            ),
            paired_ratio(
                "tx: cantools encode+CRC / ours",
                rates["tx_crc"],
                rates["tx_ours"],
                "= our time per frame / cantools doing the same CRC; > 1: ours slower",
            ),
            ratio(
                "rx: ours / 500 kbit/s limit (8 bytes, no stuffing)",
                rx_ours.value,
                limits[0].value,
                "how many fully loaded 500 kbit/s buses one core can supervise",
            ),
            ratio(
                "tx: ours / 1 Mbit/s limit (8 bytes, no stuffing)",
                tx_ours.value,
                limits[2].value,
                "how many fully loaded 1 Mbit/s buses one core can fill",
            ),
        ],
        notes=[
            "ours also does what plain decode does not: DLC, CRC and alive-counter checks, "
            "validity and timeout bookkeeping (rx); clamping, NaN handling, counter and CRC, "
            "can.Message construction (tx)"
        ],
    )
    result.wall_s = time.perf_counter() - started
    return [result]


def main() -> int:
    return run_standalone(run, __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
