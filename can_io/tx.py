"""Cyclic transmission driven by the DBC cycle times, from inside the caller's tick.

No thread per message (python-can's periodic tasks drift and jitter): the caller's one
fixed-rate scheduler calls :meth:`CyclicTx.due` every tick with its clock's ``now_s`` and
sends the frames it returns. Deadlines are absolute (``start_s + k × cycle``), so the
schedule does not drift; when the caller falls behind by more than one cycle the missed
slots are skipped (one frame per message per call) and counted, never sent in a burst.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import can

from can_io.codec import Codec, ContractError, MessageSpec, SignalValue

SCHEDULE_TOLERANCE_S = 1e-9
"""Slack on deadline comparisons so that a simulated clock k × dt hits slot k exactly."""


class _TxState:
    __slots__ = (
        "counter",
        "cycle_s",
        "frames_sent",
        "next_slot",
        "offset_s",
        "skipped_slots",
        "spec",
        "values",
    )

    def __init__(self, spec: MessageSpec, cycle_s: float, offset_s: float) -> None:
        self.spec = spec
        self.cycle_s = cycle_s
        self.offset_s = offset_s
        self.next_slot = 0
        self.values: dict[str, SignalValue] = {}
        self.frames_sent = 0
        self.skipped_slots = 0
        self.counter = 0


class CyclicTx:
    """Frames due per DBC cycle time, with E2E counter and CRC filled per frame.

    ``tx_message_names`` must be cyclic messages of the contract (unknown or event messages
    raise :class:`~can_io.codec.ContractError` here). ``start_s`` is the time of slot 0 of
    every message; ``offsets_s`` optionally delays a message's slots (spreads bus load).
    Signal values not set yet are the DBC initial values. Each CyclicTx keeps its own E2E
    alive counter per message (the sender owns the sequence).
    """

    def __init__(
        self,
        codec: Codec,
        tx_message_names: Iterable[str],
        *,
        start_s: float = 0.0,
        offsets_s: Mapping[str, float] | None = None,
    ) -> None:
        self._codec = codec
        offsets = dict(offsets_s or {})
        self._states: dict[str, _TxState] = {}
        for spec in codec.messages_named(tx_message_names):
            if spec.cycle_time_s is None:
                raise ContractError(
                    f"CAN message {spec.name} is an event message; encode it with Codec.encode"
                )
            offset_s = float(offsets.pop(spec.name, 0.0))
            if not 0.0 <= offset_s < spec.cycle_time_s:
                raise ContractError(
                    f"offset of {spec.name} must be in [0, {spec.cycle_time_s}) s, got {offset_s}"
                )
            self._states[spec.name] = _TxState(spec, spec.cycle_time_s, offset_s)
        if offsets:
            raise ContractError(f"offsets given for messages not sent here: {sorted(offsets)}")
        if not math.isfinite(start_s):
            raise ContractError(f"start_s must be finite, got {start_s}")
        self._start_s = float(start_s)

    def _state(self, message_name: str) -> _TxState:
        state = self._states.get(message_name)
        if state is None:
            raise ContractError(
                f"CAN message {message_name!r} is not sent here (sent: {', '.join(self._states)})"
            )
        return state

    @property
    def message_names(self) -> tuple[str, ...]:
        return tuple(self._states)

    def set_values(self, message_name: str, values: Mapping[str, Any]) -> None:
        """Set (some of) the signal values the next frames of ``message_name`` carry.

        Unknown message or signal names raise :class:`~can_io.codec.ContractError` (a
        programming error); values themselves are clamped when encoded, never rejected.
        """
        state = self._state(message_name)
        known = state.spec.signal_names
        for name in values:
            if name not in known:
                raise ContractError(
                    f"message {message_name} has no signal {name!r} (signals: {', '.join(known)})"
                )
        state.values.update(values)

    def due(self, now_s: float) -> list[can.Message]:
        """Frames whose slot has come at ``now_s`` (at most one per message). Never raises."""
        frames: list[can.Message] = []
        if not math.isfinite(now_s):  # a broken clock sends nothing rather than corrupt slots
            return frames
        elapsed_s = now_s - self._start_s + SCHEDULE_TOLERANCE_S
        for state in self._states.values():
            slot_time_s = state.offset_s + state.next_slot * state.cycle_s
            if elapsed_s < slot_time_s:
                continue
            current_slot = math.floor((elapsed_s - state.offset_s) / state.cycle_s)
            if current_slot > state.next_slot:
                state.skipped_slots += current_slot - state.next_slot
            state.next_slot = current_slot + 1
            try:
                frame = self._codec.encode(
                    state.spec.name, state.values, counter=state.counter, timestamp_s=now_s
                )
            except Exception:  # values were validated by name in set_values; never stop the loop
                continue
            state.counter = (state.counter + 1) & 0x0F
            state.frames_sent += 1
            frames.append(frame)
        return frames

    def frame_now(self, message_name: str, values: Mapping[str, Any], now_s: float) -> can.Message:
        """One frame of ``message_name`` now, outside its slots (e.g. a final safe-stop frame).

        It carries ``values`` (signals not given take their initial values, not the values
        set for the cyclic frames) and the next alive counter of the message's sequence, so a
        receiver that supervises the counter accepts it. The slots are not moved.
        """
        state = self._state(message_name)
        frame = self._codec.encode(
            state.spec.name, values, counter=state.counter, timestamp_s=now_s
        )
        state.counter = (state.counter + 1) & 0x0F
        state.frames_sent += 1
        return frame

    def frames_sent(self, message_name: str) -> int:
        return self._state(message_name).frames_sent

    def skipped_slots(self, message_name: str) -> int:
        """Slots missed because ``due`` was called late by more than one cycle."""
        return self._state(message_name).skipped_slots

    def next_due_s(self) -> float:
        """Earliest time a frame is due (for event-driven callers)."""
        return self._start_s + min(
            (s.offset_s + s.next_slot * s.cycle_s for s in self._states.values()),
            default=math.inf,
        )
