"""Options shared by the commands that open a bus (same names as python-can's tools), and
the bus a tester command sends on."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import can

    from can_io.codec import Codec


def add_bus_options(parser: argparse.ArgumentParser) -> None:
    """``--config``, ``--interface``, ``--channel``, ``--bitrate``."""
    parser.add_argument(
        "--config",
        type=Path,
        help="service TOML: [buses.act]/[buses.pt], [service] and the calibration "
        "sections (see deploy/config/)",
    )
    parser.add_argument(
        "--interface",
        help="python-can interface for both logical buses (virtual, socketcan, pcan, "
        "kvaser, slcan, ...); overrides the config",
    )
    parser.add_argument(
        "--channel", help="channel for both logical buses (e.g. vcan0, can0); overrides the config"
    )
    parser.add_argument(
        "--bitrate",
        type=int,
        help="nominal bitrate in bit/s (default 1000000); overrides the config",
    )


def open_tester_bus(args: argparse.Namespace) -> tuple[str, Codec, can.BusABC]:
    """The powertrain bus a tester command (``tcu shift``, ``tcu clear-faults``) sends on, from
    ``--config`` and the bus options: (channel name, codec, open bus). The in-process virtual
    bus is refused, since no TCU in another process hears it."""
    from can_io.bus import BusOpenError, open_bus
    from can_io.codec import Codec, ContractError
    from tcu.cli import UserError
    from tcu.service import ServiceConfigError, load_service_config, with_bus_overrides

    try:
        config = with_bus_overrides(
            load_service_config(args.config), args.interface, args.channel, args.bitrate
        )
        if config.buses.pt.interface == "virtual":
            raise UserError(
                "the virtual bus reaches only this process, so no TCU can hear the request: "
                "give the bus the TCU runs on, e.g. --interface socketcan --channel vcan0 "
                '(README, "Two processes")'
            )
        codec = Codec()
        bus = open_bus(config.buses.pt)
    except (ServiceConfigError, BusOpenError, ContractError) as exc:
        raise UserError(str(exc)) from None
    return config.buses.pt.channel, codec, bus
