"""Pieces both CAN services (the TCU and the plant) need around their loops.

Command-line bus overrides, TOML reading with one-line errors, SIGINT/SIGTERM handling and the
simulated-time stamping of logged frames in lockstep.
"""

from __future__ import annotations

import contextlib
import signal
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import can

from can_io.bus import BusConfig, BusesConfig


def read_toml(path: str | Path, error: type[Exception]) -> dict[str, Any]:
    """Parse a TOML file; unreadable files and syntax errors raise ``error`` (one line)."""
    try:
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except OSError as exc:
        raise error(f"cannot read config file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"config file {path}: TOML syntax error: {exc}") from None
    except UnicodeDecodeError:
        raise error(f"config file {path}: not a TOML file (not UTF-8 text)") from None


def override_buses(
    buses: BusesConfig,
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
) -> BusesConfig:
    """``--interface/--channel/--bitrate`` applied to both logical buses (command line wins).

    A channel or interface given on the command line puts both logical buses on it.
    """
    if interface is None and channel is None and bitrate is None:
        return buses

    def patch(bus: BusConfig) -> BusConfig:
        return replace(
            bus,
            interface=interface or bus.interface,
            channel=channel or bus.channel,
            bitrate=bitrate or bus.bitrate,
        )

    act, pt = patch(buses.act), patch(buses.pt)
    if channel is not None or interface is not None:
        pt = replace(pt, channel=act.channel, interface=act.interface)
    return BusesConfig(act=act, pt=pt)


@contextlib.contextmanager
def stop_on_signals(stop: Callable[[], None]) -> Iterator[None]:
    """SIGINT/SIGTERM call ``stop`` (the loop ends after its tick) while inside the block.

    Only the main thread can install handlers; elsewhere (tests, the in-process demo's threads)
    this does nothing.
    """
    previous: dict[signal.Signals, Any] = {}
    try:
        for signum in (signal.SIGINT, signal.SIGTERM):
            previous[signum] = signal.signal(signum, lambda _s, _f: stop())
    except ValueError:  # not the main thread
        pass
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler if handler is not None else signal.SIG_DFL)


def stamped(frame: can.Message, time_s: float) -> can.Message:
    """A copy of ``frame`` stamped with ``time_s`` (simulated time in lockstep, so that two
    runs write identical logs)."""
    return can.Message(
        timestamp=time_s,
        arbitration_id=frame.arbitration_id,
        is_extended_id=frame.is_extended_id,
        is_remote_frame=frame.is_remote_frame,
        is_error_frame=frame.is_error_frame,
        dlc=frame.dlc,
        data=frame.data,
    )


def in_process_bus_note(buses: BusesConfig) -> str | None:
    """A line for the log when a bus is python-can's ``virtual`` one: it reaches only the
    process that opened it, so a service started on it in another terminal never meets this
    one."""
    if "virtual" not in (buses.act.interface, buses.pt.interface):
        return None
    return (
        "note: the virtual bus reaches only this process; for a peer in another process use "
        "--interface socketcan --channel vcan0, or udp_multicast where the kernel has no CAN "
        '(README, "Two processes")'
    )
