"""Pieces both CAN services (the TCU and the plant) need around their loops.

Command-line bus overrides, TOML reading with one-line errors, SIGINT/SIGTERM handling and the
simulated-time stamping of logged frames in lockstep.
"""

from __future__ import annotations

import contextlib
import signal
import time
import tomllib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import can

from can_io.bus import IN_PROCESS_INTERFACES, BusConfig, BusesConfig
from can_io.codec import Codec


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


def stamped(frame: can.Message, time_s: float, *, sent: bool = False) -> can.Message:
    """A copy of ``frame`` for the traffic log, stamped with ``time_s`` and marked as sent or
    received (the log's channel label is the log's own, not the bus object's)."""
    return can.Message(
        timestamp=time_s,
        arbitration_id=frame.arbitration_id,
        is_extended_id=frame.is_extended_id,
        is_remote_frame=frame.is_remote_frame,
        is_error_frame=frame.is_error_frame,
        is_rx=not sent,
        dlc=frame.dlc,
        data=frame.data,
    )


def logged(frame: can.Message, now_s: float, *, lockstep: bool, sent: bool) -> can.Message:
    """The copy of ``frame`` a traffic log writes: stamped with simulated time in lockstep (two
    runs write identical logs), in real time with the wall clock, as the bus stamps what it
    receives, so that sent and received frames share one time base; marked sent or received."""
    if lockstep:
        time_s = now_s
    elif not sent and frame.timestamp > 0.0:
        time_s = float(frame.timestamp)
    else:
        time_s = time.time()
    return stamped(frame, time_s, sent=sent)


# python-can's udp_multicast cannot switch its multicast loopback off: a node receives the
# frames it sends itself
ECHOING_INTERFACES = frozenset({"udp_multicast"})


def own_echo_ids(codec: Codec, senders: Iterable[str], buses: BusesConfig) -> frozenset[int]:
    """Identifiers of the messages ``senders`` transmit, where a bus hands them back to their
    sender (empty elsewhere). The lockstep frames (SIM_*) are left to the lockstep port."""
    if not any(bus.interface in ECHOING_INTERFACES for bus in (buses.act, buses.pt)):
        return frozenset()
    return frozenset(
        codec.message(name).frame_id
        for sender in senders
        for name in codec.messages_sent_by(sender)
        if not name.startswith("SIM_")
    )


def without_echoes(frames: list[can.Message], echo_ids: frozenset[int]) -> list[can.Message]:
    """``frames`` without the node's own frames handed back by an echoing bus."""
    if not echo_ids:
        return frames
    return [f for f in frames if f.is_extended_id or f.arbitration_id not in echo_ids]


def log_channel_of(buses: BusesConfig) -> str:
    """The channel label of a traffic log: the powertrain bus's channel where it names one
    (SocketCAN's can0, udp_multicast's group), vcan0 for the in-process virtual bus (a log
    canplayer replays onto vcan0)."""
    bus = buses.pt
    if bus.interface in IN_PROCESS_INTERFACES:
        return "vcan0"
    channel = bus.channel
    if channel and all(ch.isalnum() or ch in "._-:" for ch in channel):
        return channel
    return "can0"


def in_process_bus_note(buses: BusesConfig) -> str | None:
    """A line for the log when a bus is python-can's ``virtual`` one: it reaches only the
    process that opened it, so a service started on it in another terminal never meets this
    one."""
    if not {buses.act.interface, buses.pt.interface} & set(IN_PROCESS_INTERFACES):
        return None
    return (
        "note: the virtual bus reaches only this process; for a peer in another process use "
        "--interface socketcan --channel vcan0, or udp_multicast where the kernel has no CAN "
        '(README, "Two processes")'
    )
