"""Bus factory: one configured python-can channel per logical bus, from configuration.

Logical buses are ``act`` (private shift-actuator bus) and ``pt`` (powertrain). Each maps to
a :class:`BusConfig` with python-can's own keys (``interface``, ``channel``, ``bitrate``,
``fd``, ``data_bitrate``, ``receive_own_messages`` and interface-specific extras), so the
same values work with ``can.Bus(...)``, python-can's tools and cantools' ``-b/-c/-B`` options.
By default both logical buses share one ``virtual`` channel. Logical buses whose
(interface, channel) are equal share one opened bus object.
"""

from __future__ import annotations

import errno
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import can

from can_io.codec import ALL_BUSES, LOGICAL_BUSES, Codec

DEFAULT_INTERFACE = "virtual"
IN_PROCESS_INTERFACES = ("virtual", "memory")
"""Interfaces whose channels reach only the process that opened them: python-can's ``virtual``
and this project's ``memory`` (can_io/memory_bus.py, the lockstep co-simulation's)."""
DEFAULT_CHANNEL = "spring_amt"
DEFAULT_BITRATE_BIT_S = 1_000_000
"""Default nominal bitrate of both logical buses (see docs/can-contract.md, bus load)."""


class BusOpenError(RuntimeError):
    """A bus could not be opened or configured; the text is one line for the user."""


ExtraValue = str | int | float | bool


@dataclass(frozen=True)
class BusConfig:
    """One python-can channel. Keys are python-can's ``can.Bus`` keyword arguments."""

    interface: str = DEFAULT_INTERFACE
    channel: str = DEFAULT_CHANNEL
    bitrate: int = DEFAULT_BITRATE_BIT_S
    fd: bool = False
    data_bitrate: int | None = None
    """CAN FD data-phase bitrate; only with ``fd``."""
    receive_own_messages: bool = False
    extra: Mapping[str, ExtraValue] = field(default_factory=dict)
    """Further interface-specific keyword arguments (e.g. ``tty_baudrate`` for slcan)."""

    def __post_init__(self) -> None:
        if not isinstance(self.interface, str) or not self.interface:
            raise BusOpenError("bus config: interface must be a non-empty string")
        if self.interface not in can.interfaces.VALID_INTERFACES:
            known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
            raise BusOpenError(
                f"bus config: unknown interface {self.interface!r} (python-can knows: {known})"
            )
        if not isinstance(self.channel, str) or not self.channel:
            raise BusOpenError("bus config: channel must be a non-empty string")
        if isinstance(self.bitrate, bool) or not isinstance(self.bitrate, int) or self.bitrate <= 0:
            raise BusOpenError(
                f"bus config: bitrate must be a positive integer, got {self.bitrate!r}"
            )
        if self.data_bitrate is not None:
            if not self.fd:
                raise BusOpenError("bus config: data_bitrate needs fd = true")
            if isinstance(self.data_bitrate, bool) or not isinstance(self.data_bitrate, int):
                raise BusOpenError("bus config: data_bitrate must be a positive integer")
            if self.data_bitrate <= 0:
                raise BusOpenError("bus config: data_bitrate must be a positive integer")
        reserved = {f.name for f in fields(self)} - {"extra"}
        clash = sorted(set(self.extra) & reserved)
        if clash:
            raise BusOpenError(f"bus config: extra repeats the key(s) {', '.join(clash)}")

    @property
    def key(self) -> tuple[str, str]:
        """Identity of the physical channel: logical buses with equal keys share one bus."""
        return (self.interface, self.channel)

    def bus_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for ``can.Bus``."""
        kwargs: dict[str, Any] = {
            "interface": self.interface,
            "channel": self.channel,
            "bitrate": self.bitrate,
            "receive_own_messages": self.receive_own_messages,
        }
        if self.fd:
            kwargs["fd"] = True
            if self.data_bitrate is not None:
                kwargs["data_bitrate"] = self.data_bitrate
        kwargs.update(self.extra)
        return kwargs

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], where: str = "bus") -> BusConfig:
        """Build from a config table; unknown keys are errors naming the key."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(mapping) - known)
        if unknown:
            raise BusOpenError(
                f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(known))})"
            )
        values = dict(mapping)
        if "channel" in values and isinstance(values["channel"], int):
            values["channel"] = str(values["channel"])  # kvaser/pcan numeric channels
        try:
            return cls(**values)
        except BusOpenError as exc:
            raise BusOpenError(str(exc).replace("bus config", where, 1)) from None
        except TypeError as exc:
            raise BusOpenError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class BusesConfig:
    """Channel of each logical bus. Default: both on one shared ``virtual`` channel."""

    act: BusConfig = field(default_factory=BusConfig)
    pt: BusConfig = field(default_factory=BusConfig)

    def __post_init__(self) -> None:
        if self.act.key == self.pt.key and self.act != self.pt:
            raise BusOpenError(
                "buses: act and pt share channel "
                f"{self.act.channel!r} on {self.act.interface!r} but differ in other settings"
            )

    def for_bus(self, logical_bus: str) -> BusConfig:
        if logical_bus == "act":
            return self.act
        if logical_bus == "pt":
            return self.pt
        raise BusOpenError(f"unknown logical bus {logical_bus!r} (known: act, pt)")

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> BusesConfig:
        """From ``{"act": {...}, "pt": {...}}``; a missing bus gets the defaults."""
        unknown = sorted(set(mapping) - set(LOGICAL_BUSES))
        if unknown:
            raise BusOpenError(
                f"buses: unknown logical bus(es) {', '.join(unknown)} (known: act, pt)"
            )
        buses: dict[str, BusConfig] = {}
        for name in LOGICAL_BUSES:
            table = mapping.get(name, {})
            if not isinstance(table, Mapping):
                raise BusOpenError(f"buses.{name}: must be a table")
            buses[name] = BusConfig.from_mapping(table, where=f"buses.{name}")
        return cls(**buses)

    @classmethod
    def shared(cls, bus: BusConfig) -> BusesConfig:
        """Both logical buses on one channel."""
        return cls(act=bus, pt=bus)


def _open_error_text(config: BusConfig, exc: BaseException) -> str:
    where = f"cannot open CAN {config.interface} channel {config.channel!r}"
    if isinstance(exc, OSError):
        if exc.errno == errno.EAFNOSUPPORT:
            return f"{where}: kernel has no CAN support (AF_CAN unavailable; errno 97)"
        if exc.errno == errno.ENODEV:
            return f"{where}: no such CAN device (create or bring it up first)"
        if exc.errno in (errno.EPERM, errno.EACCES):
            return f"{where}: permission denied"
    if isinstance(exc, can.CanInterfaceNotImplementedError | ImportError | NameError):
        return f"{where}: interface driver not installed ({exc})"
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return f"{where}: {text}"


def open_bus(config: BusConfig) -> can.BusABC:
    """Open one channel; :class:`BusOpenError` with a one-line reason on failure."""
    try:
        return can.Bus(**config.bus_kwargs())
    except Exception as exc:  # python-can backends raise many types (OSError, NameError, ...)
        raise BusOpenError(_open_error_text(config, exc)) from exc


def open_buses(config: BusesConfig | None = None) -> dict[str, can.BusABC]:
    """Open the channels of both logical buses: ``{"act": bus, "pt": bus}``.

    Logical buses on the same (interface, channel) get the same bus object. On failure the
    buses already opened are shut down before :class:`BusOpenError` is raised.
    """
    config = config or BusesConfig()
    opened: dict[tuple[str, str], can.BusABC] = {}
    result: dict[str, can.BusABC] = {}
    try:
        for name in LOGICAL_BUSES:
            bus_config = config.for_bus(name)
            bus = opened.get(bus_config.key)
            if bus is None:
                bus = open_bus(bus_config)
                opened[bus_config.key] = bus
            result[name] = bus
    except BusOpenError:
        for bus in opened.values():
            bus.shutdown()
        raise
    return result


def shutdown_buses(buses: Mapping[str, can.BusABC]) -> None:
    """Shut down every distinct bus object once."""
    seen: set[int] = set()
    for bus in buses.values():
        if id(bus) not in seen:
            seen.add(id(bus))
            bus.shutdown()


def distinct_buses(buses: Mapping[str, can.BusABC]) -> list[can.BusABC]:
    """The distinct bus objects (a shared channel appears once)."""
    unique: dict[int, can.BusABC] = {}
    for bus in buses.values():
        unique.setdefault(id(bus), bus)
    return list(unique.values())


class FrameRouter:
    """Sends frames to the logical bus their message belongs to; never raises.

    A message on ``all`` (the SIM_* frames) goes once to every distinct channel.
    """

    def __init__(self, codec: Codec, buses: Mapping[str, can.BusABC]) -> None:
        missing = [name for name in LOGICAL_BUSES if name not in buses]
        if missing:
            raise BusOpenError(f"no bus for logical bus(es) {', '.join(missing)}")
        self._targets: dict[int, tuple[can.BusABC, ...]] = {}
        everywhere = tuple(distinct_buses(buses))
        for spec in codec.messages.values():
            if spec.logical_bus == ALL_BUSES:
                self._targets[spec.frame_id] = everywhere
            else:
                self._targets[spec.frame_id] = (buses[spec.logical_bus],)
        self._default = (buses["pt"],)
        self.send_errors = 0
        self.frames_sent = 0

    def send(self, frames: Iterable[can.Message]) -> int:
        """Send each frame; returns how many sends failed (also in :attr:`send_errors`)."""
        failed = 0
        for frame in frames:
            for bus in self._targets.get(frame.arbitration_id, self._default):
                try:
                    bus.send(frame)
                    self.frames_sent += 1
                except Exception:  # a full TX queue or bus-off must not stop the loop
                    failed += 1
        self.send_errors += failed
        return failed


def receive_pending(bus: can.BusABC, max_frames: int = 1000) -> list[can.Message]:
    """Frames already waiting on ``bus`` (non-blocking), at most ``max_frames``. Never raises."""
    frames: list[can.Message] = []
    try:
        while len(frames) < max_frames:
            frame = bus.recv(timeout=0.0)
            if frame is None:
                break
            frames.append(frame)
    except Exception:  # a bus error ends this poll; supervision times the messages out
        pass
    return frames


def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame already waiting on ``bus``, without waiting: in one call where the bus
    offers one (the in-process ``memory`` channel's ``drain``), else frame by frame. Never
    raises."""
    drain_all = getattr(bus, "drain", None)
    if drain_all is None:
        return receive_pending(bus)
    try:
        frames: list[can.Message] = drain_all()
    except Exception:  # a bus error ends this poll; supervision times the messages out
        return []
    return frames
