"""Receive supervision: per-message validity from timeouts, E2E checks and DLC checks.

Shape after opendbc's CANParser. Per supervised message:

* **Timeout**: the message is stale when no *accepted* frame arrived for
  ``timeout_cycles`` (default 10) × its DBC cycle time; event messages never time out.
* **CRC** (profile 2, data ID chosen by the counter): a frame with a bad CRC is counted and
  never updates values or the counter reference. A frame of another message sent with this
  identifier (masquerade) fails here because its data IDs differ.
* **Counter**: delta = (counter − last accepted counter) mod 16. 1 is good. 0 is a
  *repetition*, 2..``max_delta_counter`` (default 3) a *loss*, anything else a *wrong
  sequence*. A frame with a counter error is counted and not used; the reference moves to
  its counter so that the next in-sequence frame is accepted again.
* **DLC**: a frame whose length differs from the DBC is counted and not used.
* **Error level** (hysteresis): +1 per rejected frame (CRC, counter, DLC), −1 per accepted
  frame, held in 0..2 × ``error_threshold``. The message is invalid while the level is
  ≥ ``error_threshold`` (default 5), so after a burst it takes threshold + 1 good frames
  in a row before the message is valid again.
* **Valid** = at least one accepted frame, not timed out, error level below threshold.

Bus level: ``bus_ok`` is False when no frame at all arrived for ``bus_timeout_s``.
Error frames, remote frames, extended identifiers and unknown identifiers are counted and
ignored. Time is injected (``now_s`` from the caller's clock); nothing here reads a clock,
and :meth:`RxSupervisor.process` and :meth:`RxSupervisor.update` never raise.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from math import isfinite

import can

from can_io import e2e
from can_io.codec import Codec, ContractError, MessageSpec, SignalValue

DEFAULT_TIMEOUT_CYCLES = 10.0
DEFAULT_ERROR_THRESHOLD = 5
DEFAULT_MAX_DELTA_COUNTER = 3


@dataclass(frozen=True)
class RxCounters:
    """Counts of one supervised message since start (frames unless stated)."""

    accepted: int = 0
    crc_errors: int = 0
    counter_repetitions: int = 0
    counter_losses: int = 0
    counter_sequence_errors: int = 0
    dlc_errors: int = 0
    timeouts: int = 0
    """Transitions into the timed-out state of a message that had arrived before."""
    startup_timeouts: int = 0
    """A message that had not arrived yet when its timeout ran out (at most 1: a node
    starting before its peers), not a fault."""

    @property
    def faults(self) -> int:
        """All failures of this message (everything except ``accepted`` and the start-up
        timeout)."""
        return (
            self.crc_errors
            + self.counter_repetitions
            + self.counter_losses
            + self.counter_sequence_errors
            + self.dlc_errors
            + self.timeouts
        )


@dataclass(frozen=True)
class BusRxCounters:
    """Counts of everything a supervisor saw, supervised or not."""

    frames: int = 0
    unknown_ids: int = 0
    """Frames whose identifier is not supervised here (incl. extended identifiers)."""
    error_frames: int = 0
    remote_frames: int = 0
    bus_timeouts: int = 0
    """The bus falling silent after frames had arrived."""
    bus_startup_timeouts: int = 0
    """No frame at all yet when the bus timeout ran out (a node starting first), not a fault."""

    @property
    def ignored(self) -> int:
        """Frames not used because the contract has no place for them: unknown and extended
        identifiers, remote frames, error frames."""
        return self.unknown_ids + self.error_frames + self.remote_frames


class _MessageState:
    __slots__ = (
        "accepted",
        "check",
        "counter_losses",
        "counter_repetitions",
        "counter_sequence_errors",
        "crc_errors",
        "decode",
        "dlc_errors",
        "error_level",
        "has_value",
        "last_accepted_s",
        "last_counter",
        "length",
        "spec",
        "startup_timeouts",
        "timed_out",
        "timeout_s",
        "timeouts",
        "values",
    )

    def __init__(self, spec: MessageSpec, codec: Codec, timeout_cycles: float) -> None:
        self.spec = spec
        self.decode = codec.decoder(spec.name)
        self.length = spec.length
        self.check = (
            e2e.make_checker(spec.length, spec.e2e.data_id_list) if spec.e2e is not None else None
        )
        self.timeout_s = (
            timeout_cycles * spec.cycle_time_s if spec.cycle_time_s is not None else math.inf
        )
        self.values: dict[str, SignalValue] = {s.name: s.initial for s in spec.signals}
        self.has_value = False
        self.last_accepted_s = -math.inf
        self.last_counter: int | None = None
        self.error_level = 0
        self.timed_out = False
        self.accepted = 0
        self.crc_errors = 0
        self.counter_repetitions = 0
        self.counter_losses = 0
        self.counter_sequence_errors = 0
        self.dlc_errors = 0
        self.timeouts = 0
        self.startup_timeouts = 0


class RxSupervisor:
    """Supervises the messages a node receives and holds their last valid values.

    ``rx_message_names``: messages to supervise (unknown names raise
    :class:`~can_io.codec.ContractError` here, at construction). ``bus_timeout_s`` defaults
    to ``timeout_cycles`` × the shortest cycle time among them (0.1 s if none is cyclic).
    """

    def __init__(
        self,
        codec: Codec,
        rx_message_names: Iterable[str],
        *,
        timeout_cycles: float = DEFAULT_TIMEOUT_CYCLES,
        error_threshold: int = DEFAULT_ERROR_THRESHOLD,
        max_delta_counter: int = DEFAULT_MAX_DELTA_COUNTER,
        bus_timeout_s: float | None = None,
    ) -> None:
        if not timeout_cycles > 0:
            raise ContractError(f"timeout_cycles must be > 0, got {timeout_cycles}")
        if error_threshold < 1:
            raise ContractError(f"error_threshold must be >= 1, got {error_threshold}")
        if not 1 <= max_delta_counter <= 14:
            raise ContractError(f"max_delta_counter must be in 1..14, got {max_delta_counter}")
        specs = codec.messages_named(rx_message_names)
        self._states = {spec.name: _MessageState(spec, codec, timeout_cycles) for spec in specs}
        self._by_id = {state.spec.frame_id: state for state in self._states.values()}
        self._error_threshold = error_threshold
        self._error_level_cap = 2 * error_threshold
        self._max_delta_counter = max_delta_counter
        cycles = [s.cycle_time_s for s in specs if s.cycle_time_s is not None]
        if bus_timeout_s is None:
            bus_timeout_s = timeout_cycles * min(cycles) if cycles else 0.1
        if not bus_timeout_s > 0:
            raise ContractError(f"bus_timeout_s must be > 0, got {bus_timeout_s}")
        self.bus_timeout_s = bus_timeout_s
        self._start_s: float | None = None
        self._last_frame_s = -math.inf
        self._bus_seen = False
        self._bus_timed_out = False
        self._frames = 0
        self._unknown_ids = 0
        self._error_frames = 0
        self._remote_frames = 0
        self._bus_timeouts = 0
        self._bus_startup_timeouts = 0

    # ----------------------------------------------------------------- loop calls
    def process(self, frame: can.Message, now_s: float) -> bool:
        """Take one received frame at time ``now_s``; True when it updated values.

        A frame with a non-finite ``now_s`` is dropped (counted with the unknown frames).

        Never raises, whatever the frame holds.
        """
        try:
            # one function, no helper calls on the path of a good frame: every received
            # frame runs it
            self._frames += 1
            if not isfinite(now_s):  # a broken clock must not poison the timestamps
                self._unknown_ids += 1
                return False
            if self._start_s is None:
                self._start_s = now_s
            if frame.is_error_frame:
                self._error_frames += 1
                return False
            self._last_frame_s = now_s
            self._bus_seen = True
            self._bus_timed_out = False
            if frame.is_remote_frame:
                self._remote_frames += 1
                return False
            state = None if frame.is_extended_id else self._by_id.get(frame.arbitration_id)
            if state is None:
                self._unknown_ids += 1
                return False
            data = frame.data
            length = state.length
            if data is None or frame.dlc != length or len(data) != length or frame.is_fd:
                state.dlc_errors += 1
                self._reject(state)
                return False
            check = state.check
            if check is not None:
                if not check(data):
                    state.crc_errors += 1
                    self._reject(state)
                    return False
                counter = data[1] & 0x0F
                last = state.last_counter
                state.last_counter = counter
                if last is not None and (counter - last) & 0x0F != 1:
                    delta = (counter - last) & 0x0F
                    if delta == 0:
                        state.counter_repetitions += 1
                    elif delta <= self._max_delta_counter:
                        state.counter_losses += 1
                    else:
                        state.counter_sequence_errors += 1
                    self._reject(state)
                    return False
            state.values = state.decode(data)
            state.has_value = True
            state.accepted += 1
            state.last_accepted_s = now_s
            state.timed_out = False
            if state.error_level:
                state.error_level -= 1
            return True
        except Exception:  # a malformed object must not stop the loop; count and drop it
            self._unknown_ids += 1
            return False

    def _reject(self, state: _MessageState) -> None:
        if state.error_level < self._error_level_cap:
            state.error_level += 1

    def update(self, now_s: float) -> None:
        """Apply timeouts at time ``now_s``; call once per scheduler tick. Never raises."""
        if not math.isfinite(now_s):
            return
        if self._start_s is None:
            self._start_s = now_s
        start_s = self._start_s
        for state in self._states.values():
            reference_s = state.last_accepted_s if state.has_value else start_s
            if not state.timed_out and now_s - reference_s > state.timeout_s:
                state.timed_out = True
                if state.has_value:
                    state.timeouts += 1
                else:
                    state.startup_timeouts += 1
                # the next frame after a gap starts a new sequence: no counter error for it
                state.last_counter = None
        bus_reference_s = self._last_frame_s if self._last_frame_s > -math.inf else start_s
        if not self._bus_timed_out and now_s - bus_reference_s > self.bus_timeout_s:
            self._bus_timed_out = True
            if self._bus_seen:
                self._bus_timeouts += 1
            else:
                self._bus_startup_timeouts += 1

    # ----------------------------------------------------------------- application reads
    def _state(self, message_name: str) -> _MessageState:
        state = self._states.get(message_name)
        if state is None:
            raise ContractError(
                f"CAN message {message_name!r} is not supervised here "
                f"(supervised: {', '.join(self._states)})"
            )
        return state

    @property
    def message_names(self) -> tuple[str, ...]:
        return tuple(self._states)

    def valid(self, message_name: str) -> bool:
        """True when the message's values are fresh and trustworthy."""
        state = self._state(message_name)
        return state.has_value and not state.timed_out and state.error_level < self._error_threshold

    def latest(self, message_name: str) -> Mapping[str, SignalValue]:
        """The values of the last accepted frame (initial values before the first one), not
        copied: each accepted frame brings a new mapping and never changes an old one, so it
        can be read without a copy every tick. Values persist when the message becomes
        invalid; check :meth:`valid`."""
        return self._state(message_name).values

    def values(self, message_name: str) -> dict[str, SignalValue]:
        """Physical values of the last accepted frame (initial values before the first one).

        Values persist when the message becomes invalid; check :meth:`valid`.
        """
        return dict(self._state(message_name).values)

    def update_count(self, message_name: str) -> int:
        """Accepted frames so far; a change tells an event message arrived."""
        return self._state(message_name).accepted

    def last_update_s(self, message_name: str) -> float | None:
        """Time of the last accepted frame, ``None`` before the first one."""
        state = self._state(message_name)
        return state.last_accepted_s if state.has_value else None

    def error_level(self, message_name: str) -> int:
        """Current hysteresis level (0 = clean)."""
        return self._state(message_name).error_level

    def counters(self, message_name: str) -> RxCounters:
        state = self._state(message_name)
        return RxCounters(**{f.name: getattr(state, f.name) for f in fields(RxCounters)})

    @property
    def bus_ok(self) -> bool:
        """True once a frame arrived, False again while none arrives for ``bus_timeout_s``."""
        return self._bus_seen and not self._bus_timed_out

    @property
    def bus_counters(self) -> BusRxCounters:
        return BusRxCounters(
            frames=self._frames,
            unknown_ids=self._unknown_ids,
            error_frames=self._error_frames,
            remote_frames=self._remote_frames,
            bus_timeouts=self._bus_timeouts,
            bus_startup_timeouts=self._bus_startup_timeouts,
        )

    def total_faults(self) -> int:
        """All supervision failures of all supervised messages plus bus timeouts (not the
        start-up timeouts of messages that had not arrived yet)."""
        return self._bus_timeouts + sum(self.counters(name).faults for name in self._states)
