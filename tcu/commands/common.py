"""Options shared by the commands that open a bus (same names as python-can's tools)."""

from __future__ import annotations

import argparse
from pathlib import Path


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
