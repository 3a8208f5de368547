"""``tcu clear-faults``: clear a running TCU's latched fault code (one TESTER_ClearFaults
frame). The TCU honours it only with no shift in progress: in gear, in neutral held, at
start-up or latched (which restarts from INIT)."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import can

from can_io.codec import Codec
from tcu.commands.common import (
    add_bus_options,
    check_wait,
    open_tester_bus,
    send_tester_frame,
)
from tcu.sequencer.table import TRANSIENT_CODES
from tcu.types import FaultCode


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_bus_options(parser)
    parser.add_argument(
        "--wait",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for TCU_Status to show no latched fault code "
        "(exit 1 if it still shows one)",
    )


def run(args: argparse.Namespace) -> int:
    check_wait(args.wait)
    channel, codec, bus = open_tester_bus(args)
    try:
        frame = codec.encode("TESTER_ClearFaults", {"ClearLatchedFaults": 1})
        send_tester_frame(bus, channel, frame, "TESTER_ClearFaults")
        if args.wait <= 0:
            return 0
        cleared, message = wait_for_clear(bus, codec, args.wait)
        print(message)
        return 0 if cleared else 1
    finally:
        bus.shutdown()


def wait_for_clear(
    bus: can.BusABC,
    codec: Codec,
    wait_s: float,
    clock: Callable[[], float] = time.monotonic,
) -> tuple[bool, str]:
    """Read TCU_Status until it shows no latched code (within ``wait_s``)."""
    status_id = codec.message("TCU_Status").frame_id
    deadline = clock() + wait_s
    last: int | None = None
    while clock() < deadline:
        received = bus.recv(timeout=0.05)
        if received is None or received.arbitration_id != status_id:
            continue
        decoded = codec.decode(received)
        if decoded is None:
            continue
        last = int(decoded[1]["FaultCode"])
        if last == FaultCode.NONE or last in TRANSIENT_CODES:
            return True, "TCU reports no latched fault code"
    if last is None:
        return False, f"no TCU_Status within {wait_s:g} s: is the TCU running on this bus?"
    try:
        name = FaultCode(last).name
    except ValueError:
        name = str(last)
    return False, (
        f"TCU still reports {name}: a clear is honoured only with no shift in progress "
        "(in gear, in neutral held, at start-up or latched)"
    )
