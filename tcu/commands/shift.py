"""``tcu shift GEAR``: request a shift by hand (one TESTER_ShiftRequest frame)."""

from __future__ import annotations

import argparse
import time

import can

from can_io.bus import BusOpenError, open_bus
from can_io.codec import Codec, ContractError
from tcu.cli import UserError
from tcu.commands.common import add_bus_options
from tcu.service import ServiceConfigError, load_service_config, with_bus_overrides

NAME = "shift"
HELP = (
    "request gear 1 or 2 from a running TCU by sending one TESTER_ShiftRequest frame "
    "(same as: cansend vcan0 300#02)"
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gear", type=int, choices=(1, 2), help="gear to shift to")
    add_bus_options(parser)
    parser.add_argument(
        "--wait",
        type=float,
        default=0.0,
        metavar="S",
        help="wait up to S seconds for TCU_Status to report the gear engaged (exit 1 if not)",
    )


def run(args: argparse.Namespace) -> int:
    try:
        config = with_bus_overrides(
            load_service_config(args.config), args.interface, args.channel, args.bitrate
        )
        codec = Codec()
        bus = open_bus(config.buses.pt)
    except (ServiceConfigError, BusOpenError, ContractError) as exc:
        raise UserError(str(exc)) from None
    try:
        frame = codec.encode("TESTER_ShiftRequest", {"RequestedGear": args.gear})
        try:
            bus.send(frame, timeout=1.0)
        except can.CanError as exc:
            raise UserError(f"cannot send on {config.buses.pt.channel}: {exc}") from None
        print(f"sent TESTER_ShiftRequest gear {args.gear} on {config.buses.pt.channel}")
        if args.wait <= 0:
            return 0
        status_id = codec.message("TCU_Status").frame_id
        deadline = time.monotonic() + args.wait
        while time.monotonic() < deadline:
            received = bus.recv(timeout=0.05)
            if received is None or received.arbitration_id != status_id:
                continue
            decoded = codec.decode(received)
            if decoded is None:
                continue
            values = decoded[1]
            if int(values["CurrentGear"]) == args.gear and int(values["ShiftPhase"]) == 1:
                print(f"TCU reports gear {args.gear} engaged")
                return 0
        print(f"TCU did not report gear {args.gear} engaged within {args.wait:g} s")
        return 1
    finally:
        bus.shutdown()
