"""Options shared by the commands that open a bus (same names as python-can's tools), and
the bus a tester command sends on."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

from can_io.command_line import UserError

if TYPE_CHECKING:
    import can

    from can_io.codec import Codec
    from can_io.scheduler import SchedulerStats

# a real-time run whose ticks came this late missed the 1 ms deadlines the input timeouts
# (10 cycles of the 1 ms messages) are sized for
LATE_TICK_S = 0.005


def check_wait(wait_s: float) -> None:
    """``--wait S``: a finite number of seconds, 0 or more (NaN would wait for ever)."""
    if not (math.isfinite(wait_s) and wait_s >= 0.0):
        raise UserError(f"--wait must be a number of seconds, 0 or more, got {wait_s}")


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
    from can_io.bus import IN_PROCESS_INTERFACES, BusOpenError, open_bus
    from can_io.codec import Codec, ContractError
    from tcu.service import ServiceConfigError, load_service_config, with_bus_overrides

    try:
        config = with_bus_overrides(
            load_service_config(args.config), args.interface, args.channel, args.bitrate
        )
        if config.buses.pt.interface in IN_PROCESS_INTERFACES:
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


def late_run_note(stats: SchedulerStats, rx_faults: int, base_period_s: float) -> str | None:
    """What a real-time run that did not get the CPU in time should say, or None: the ticks
    that came late, what that did to the inputs, and what helps."""
    if stats.overruns == 0 and stats.missed_ticks == 0 and stats.lateness_max_s < LATE_TICK_S:
        return None
    return (
        f"{stats.overruns} of {stats.ticks} ticks overran their {base_period_s * 1e3:g} ms "
        f"period and {stats.missed_ticks} were missed (worst lateness "
        f"{stats.lateness_max_s * 1e3:.1f} ms), with {rx_faults} RX faults: this process did "
        "not get the CPU in time, and late ticks time the inputs out. Run it at real-time "
        "priority: as root `chrt -f 20 COMMAND`, or `realtime_priority = 20` under "
        '[scheduler] in the config (README, "Two processes")'
    )


def send_tester_frame(bus: can.BusABC, channel: str, frame: can.Message, what: str) -> None:
    """Send one tester frame, saying so; a send that fails is a one-line error."""
    import can

    try:
        bus.send(frame, timeout=1.0)
    except can.CanError as exc:
        raise UserError(f"cannot send on {channel}: {exc}") from None
    print(f"sent {what} on {channel}")
