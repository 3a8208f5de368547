"""``tcu busload``: each message's share of the bus and the total, from the DBC cycle times."""

from __future__ import annotations

import argparse
from pathlib import Path

from can_io import DEFAULT_BITRATE_BIT_S, DEFAULT_DBC_PATH, Codec, ContractError, compute_busload
from can_io.busload import BUSLOAD_LIMIT_FRACTION
from can_io.command_line import UserError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bitrate",
        type=int,
        default=DEFAULT_BITRATE_BIT_S,
        metavar="N",
        help=f"nominal bitrate in bit/s (default {DEFAULT_BITRATE_BIT_S})",
    )
    parser.add_argument(
        "--dbc",
        type=Path,
        default=DEFAULT_DBC_PATH,
        metavar="PATH",
        help="DBC file (default: the project's contract)",
    )


def run(args: argparse.Namespace) -> int:
    bitrate = int(args.bitrate)
    if bitrate <= 0:
        raise UserError(f"--bitrate must be a positive number of bit/s, got {bitrate}")
    try:
        codec = Codec(args.dbc)
    except ContractError as exc:
        raise UserError(str(exc)) from None
    report = compute_busload(codec, bitrate)
    print(report.format())
    if report.total_fraction > BUSLOAD_LIMIT_FRACTION:
        print(
            f"warning: total {report.total_fraction:.1%} exceeds the "
            f"{BUSLOAD_LIMIT_FRACTION:.0%} design limit at {bitrate} bit/s"
        )
    return 0
