"""``tcu shift GEAR``: request a shift by hand (one TESTER_ShiftRequest frame)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass

import can

from can_io.codec import Codec
from tcu.commands.common import (
    add_bus_options,
    check_wait,
    open_tester_bus,
    send_tester_frame,
)
from tcu.types import FaultCode, ShiftPhase

# after the first report of the gear: how long IN_GEAR must hold without a fault code for the
# shift to count as done (a fault found just after engagement shows within a few frames)
SETTLE_S = 0.2
# a clipped command is reported, not latched: it does not undo a shift
HARMLESS_CODES = (FaultCode.NONE, FaultCode.GUARD_LIMITED)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gear", type=int, choices=(1, 2), help="gear to shift to")
    add_bus_options(parser)
    parser.add_argument(
        "--wait",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for TCU_Status to report the gear engaged, then "
        f"{SETTLE_S:g} s more for IN_GEAR to hold without a fault code (exit 1 if not)",
    )


def run(args: argparse.Namespace) -> int:
    check_wait(args.wait)
    channel, codec, bus = open_tester_bus(args)
    try:
        frame = codec.encode("TESTER_ShiftRequest", {"RequestedGear": args.gear})
        send_tester_frame(bus, channel, frame, f"TESTER_ShiftRequest gear {args.gear}")
        if args.wait <= 0:
            return 0
        verdict = wait_for_gear(bus, codec, args.gear, args.wait)
        print(verdict.message)
        return 0 if verdict.done else 1
    finally:
        bus.shutdown()


@dataclass(frozen=True)
class Verdict:
    done: bool
    message: str


def wait_for_gear(
    bus: can.BusABC,
    codec: Codec,
    gear: int,
    wait_s: float,
    settle_s: float = SETTLE_S,
    clock: Callable[[], float] = time.monotonic,
) -> Verdict:
    """Read TCU_Status until ``gear`` is reported IN_GEAR (within ``wait_s``) and stays so,
    without a fault code, for ``settle_s``."""
    status_id = codec.message("TCU_Status").frame_id
    deadline = clock() + wait_s
    engaged_at: float | None = None
    while True:
        now = clock()
        if engaged_at is not None and now >= engaged_at + settle_s:
            return Verdict(True, f"TCU reports gear {gear} engaged, held {settle_s:g} s")
        if engaged_at is None and now >= deadline:
            return Verdict(False, f"TCU did not report gear {gear} engaged within {wait_s:g} s")
        received = bus.recv(timeout=0.05)
        if received is None or received.arbitration_id != status_id:
            continue
        decoded = codec.decode(received)
        if decoded is None:
            continue
        values = decoded[1]
        in_gear = (
            int(values["CurrentGear"]) == gear and int(values["ShiftPhase"]) == ShiftPhase.IN_GEAR
        )
        fault = int(values["FaultCode"])
        if engaged_at is None:
            if in_gear and fault in HARMLESS_CODES:
                engaged_at = clock()
            continue
        if not in_gear or fault not in HARMLESS_CODES:
            after_ms = (clock() - engaged_at) * 1e3
            phase = _name(ShiftPhase, int(values["ShiftPhase"]))
            return Verdict(
                False,
                f"TCU reported gear {gear} engaged, then {phase} with fault code "
                f"{_name(FaultCode, fault)} {after_ms:.0f} ms later",
            )


def _name(enum: type[ShiftPhase] | type[FaultCode], value: int) -> str:
    try:
        return enum(value).name
    except ValueError:
        return str(value)
