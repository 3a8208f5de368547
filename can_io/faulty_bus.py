"""A python-can bus wrapper that injects frame faults on send, scheduled on simulated time.

:class:`FaultyBus` delegates to a real bus (``virtual``, ``socketcan``, ...) and alters what
*this node* sends while a :class:`FrameFault` is active. Faults act on the data frames of the
named messages only; the lockstep frames (SIM_*, identifiers 0x7E0-0x7EF) always pass
untouched, because they are simulation plumbing, not vehicle traffic: a node that goes silent
or bus-off keeps ticking the co-simulation, and its peers see the silence in simulated time.

Fault kinds (``FrameFault.kind``), each within ``[start_s, end_s)`` of the time source and on at
most ``max_frames`` frames (None: every matching frame). ``every_frames`` N makes a fault
intermittent: of every N matching frames in the window, the first ``altered_frames`` are
altered and the rest pass untouched (counted from the first matching frame; ``every_frames=5,
altered_frames=3`` alters frames 1-3, 6-8, ... and lets 4-5, 9-10, ... through), so a receiver
sees frequent errors while good frames still arrive every N cycles (not for ``babble``, which
acts on every send). A receiver with a counter check rejects the first good frame after an
altered one as a loss, so only a run of two or more good frames gets a frame accepted:

=============== ===========================================================================
``drop``        frame lost (``max_frames=1``: a single loss; ``N``: a burst of N)
``silence``     every matching frame lost (total silence of a node: name all its messages)
``delay``       frame held back and sent ``delay_s`` later (in send order)
``repeat``      frame sent twice (the receiver sees counter delta 0)
``corrupt``     one payload byte flipped, CRC left as it was (bad CRC at the receiver)
``masquerade``  right identifier, CRC computed with a wrong data ID (as a frame of another
                message with the same layout would carry)
``counter_jump`` alive counter advanced by ``counter_jump`` extra, CRC recomputed (valid E2E,
                wrong sequence)
``wrong_dlc``   payload cut or padded to ``dlc`` bytes
``babble``      this node floods the bus with ``flood_frames`` frames of identifier
                ``babble_id`` per send call; every frame of a lower priority (higher
                identifier) than ``babble_id`` sent through this wrapper loses arbitration and
                is lost. A victim node's wrapper uses the same fault with ``flood_frames=0``.
``bus_off``     the controller is bus-off: ``send`` raises ``can.CanOperationError`` for data
                frames (one error frame is put on the bus when it goes bus-off); at
                ``end_s`` it has recovered
=============== ===========================================================================

On a ``virtual`` bus there is no arbitration, so ``babble`` models its effect (lower-priority
frames lost) explicitly instead of relying on the transport. Time is injected (``time_source``,
simulated seconds); the wrapper never reads the wall clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import can

from can_io.codec import Codec
from can_io.e2e import COUNTER_BYTE_INDEX, CRC_BYTE_INDEX, profile2_crc

SIM_ID_FIRST, SIM_ID_LAST = 0x7E0, 0x7EF
"""The lockstep plumbing range; never altered by the wrapper."""

FRAME_FAULT_KINDS = (
    "drop",
    "silence",
    "delay",
    "repeat",
    "corrupt",
    "masquerade",
    "counter_jump",
    "wrong_dlc",
    "babble",
    "bus_off",
)


class FrameFaultError(ValueError):
    """A frame fault definition is wrong; the text names the field (one line)."""


@dataclass(frozen=True)
class FrameFault:
    """One frame fault on the frames of ``messages`` sent through one wrapper.

    ``start_s``/``end_s``: active window in simulated seconds (``end_s`` inf: to the end).
    ``messages``: DBC message names affected; empty means every data frame of this wrapper.
    """

    kind: str
    start_s: float
    end_s: float = math.inf
    messages: tuple[str, ...] = ()
    max_frames: int | None = None
    delay_s: float = 0.0
    counter_jump: int = 5
    dlc: int = 2
    babble_id: int = 0x001
    flood_frames: int = 8
    every_frames: int | None = None
    altered_frames: int = 1

    def __post_init__(self) -> None:
        if self.kind not in FRAME_FAULT_KINDS:
            raise FrameFaultError(
                f"fault.kind: {self.kind!r} unknown (allowed: {', '.join(FRAME_FAULT_KINDS)})"
            )
        if not (math.isfinite(self.start_s) and self.start_s >= 0.0):
            raise FrameFaultError(f"fault.start_s: must be >= 0 s, got {self.start_s}")
        if not self.end_s > self.start_s:
            raise FrameFaultError(f"fault.end_s: must be > start_s, got {self.end_s}")
        if self.max_frames is not None and self.max_frames < 1:
            raise FrameFaultError(f"fault.max_frames: must be >= 1, got {self.max_frames}")
        if self.kind == "delay" and not (math.isfinite(self.delay_s) and self.delay_s > 0.0):
            raise FrameFaultError(f"fault.delay_s: must be > 0 s, got {self.delay_s}")
        if not 1 <= self.counter_jump <= 15:
            raise FrameFaultError(f"fault.counter_jump: must be 1..15, got {self.counter_jump}")
        if not 0 <= self.dlc <= 8:
            raise FrameFaultError(f"fault.dlc: must be 0..8, got {self.dlc}")
        if not 0 <= self.babble_id < SIM_ID_FIRST:
            raise FrameFaultError(f"fault.babble_id: must be 0..0x7DF, got {self.babble_id:#x}")
        if self.flood_frames < 0:
            raise FrameFaultError(f"fault.flood_frames: must be >= 0, got {self.flood_frames}")
        if self.every_frames is not None and self.every_frames < 2:
            raise FrameFaultError(f"fault.every_frames: must be >= 2, got {self.every_frames}")
        if not 1 <= self.altered_frames < (self.every_frames or 2):
            raise FrameFaultError(
                f"fault.altered_frames: must be 1..every_frames - 1, got {self.altered_frames}"
            )

    def active(self, now_s: float) -> bool:
        return self.start_s <= now_s < self.end_s


def _is_plumbing(frame: can.Message) -> bool:
    return SIM_ID_FIRST <= frame.arbitration_id <= SIM_ID_LAST and not frame.is_extended_id


def _copy(frame: can.Message, data: bytes | bytearray | None = None) -> can.Message:
    payload = bytearray(frame.data if data is None else data)
    return can.Message(
        timestamp=frame.timestamp,
        arbitration_id=frame.arbitration_id,
        is_extended_id=frame.is_extended_id,
        is_fd=frame.is_fd,
        dlc=len(payload),
        data=payload,
        channel=frame.channel,
    )


class FaultyBus(can.BusABC):
    """Delegates to ``inner``; alters, drops, repeats or delays frames sent while a fault is
    active. Receiving is untouched. ``time_source`` gives the simulated time (s)."""

    def __init__(
        self,
        inner: can.BusABC,
        faults: Sequence[FrameFault],
        codec: Codec,
        time_source: Callable[[], float] = lambda: 0.0,
    ) -> None:
        self.inner = inner
        self.faults = tuple(faults)
        self.codec = codec
        self.time_source = time_source
        self._ids: list[frozenset[int] | None] = []
        for fault in self.faults:
            if not fault.messages:
                self._ids.append(None)
                continue
            try:
                self._ids.append(frozenset(codec.message(n).frame_id for n in fault.messages))
            except Exception as exc:
                raise FrameFaultError(f"fault.messages: {exc}") from None
        self._affected = [0] * len(self.faults)
        self._matching = [0] * len(self.faults)
        self._bus_off_reported = [False] * len(self.faults)
        self._delayed: list[tuple[float, can.Message]] = []
        self.injected: dict[str, int] = {kind: 0 for kind in FRAME_FAULT_KINDS}
        """How many frames each fault kind altered (or flood frames sent, for babble)."""
        self.first_injection_s: dict[str, float] = {}
        self.channel_info = f"faulty({getattr(inner, 'channel_info', '?')})"
        super().__init__(channel=str(getattr(inner, "channel_info", "faulty")))

    # ----------------------------------------------------------------- python-can interface
    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return self.inner.recv(timeout=timeout), False

    def shutdown(self) -> None:
        self.inner.shutdown()
        super().shutdown()

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if _is_plumbing(msg):
            self.inner.send(msg, timeout)
            return
        now_s = self.time_source()
        self._release_delayed(now_s, timeout)
        for frame in self._apply(msg, now_s):
            if self._delayed:
                # frames queue behind delayed ones: a latency that ends does not reorder
                self._delayed.append((max(now_s, self._delayed[-1][0]), frame))
            else:
                self.inner.send(frame, timeout)

    # ----------------------------------------------------------------- injection
    def _count(self, index: int, now_s: float) -> None:
        kind = self.faults[index].kind
        self._affected[index] += 1
        self.injected[kind] += 1
        self.first_injection_s.setdefault(kind, now_s)

    def _matches(self, index: int, frame: can.Message, now_s: float) -> bool:
        fault = self.faults[index]
        if not fault.active(now_s):
            return False
        if fault.max_frames is not None and self._affected[index] >= fault.max_frames:
            return False
        ids = self._ids[index]
        if ids is not None and frame.arbitration_id not in ids:
            return False
        if fault.every_frames is None:
            return True
        position = self._matching[index] % fault.every_frames
        self._matching[index] += 1
        return position < fault.altered_frames

    def _apply(self, msg: can.Message, now_s: float) -> Iterable[can.Message]:
        frames = [msg]
        for index, fault in enumerate(self.faults):
            if fault.kind == "babble" and fault.active(now_s):
                flood = [self._flood_frame(fault, msg) for _ in range(fault.flood_frames)]
                for _ in flood:
                    self._count(index, now_s)
                # lower priority than the babbler: lost in arbitration
                frames = flood + [f for f in frames if f.arbitration_id < fault.babble_id]
                continue
            if not frames or not self._matches(index, msg, now_s):
                continue
            self._count(index, now_s)
            frames = self._alter(index, fault, frames, now_s)
        return frames

    def _alter(
        self, index: int, fault: FrameFault, frames: list[can.Message], now_s: float
    ) -> list[can.Message]:
        kind = fault.kind
        if kind in ("drop", "silence"):
            return []
        if kind == "bus_off":
            if not self._bus_off_reported[index]:
                self._bus_off_reported[index] = True
                error = can.Message(arbitration_id=0, is_error_frame=True, timestamp=now_s)
                self.inner.send(error)
            raise can.CanOperationError("bus-off (injected)")
        if kind == "delay":
            last_s = self._delayed[-1][0] if self._delayed else now_s
            self._delayed.extend((max(now_s + fault.delay_s, last_s), f) for f in frames)
            return []
        if kind == "repeat":
            return [f for frame in frames for f in (frame, _copy(frame))]
        return [self._mutate(fault, frame) for frame in frames]

    def _mutate(self, fault: FrameFault, frame: can.Message) -> can.Message:
        data = bytearray(frame.data)
        if fault.kind == "wrong_dlc":
            return _copy(frame, (data + bytes(8))[: fault.dlc])
        if len(data) < 2:
            return _copy(frame)
        if fault.kind == "corrupt":
            data[-1] ^= 0x5A  # a payload byte; the CRC in byte 0 no longer matches
        else:
            spec = self.codec.by_frame_id(frame.arbitration_id)
            e2e = getattr(spec, "e2e", None)
            data_ids: Sequence[int] = tuple(getattr(e2e, "data_id_list", ())) or tuple(range(16))
            counter = data[COUNTER_BYTE_INDEX] & 0x0F
            if fault.kind == "counter_jump":
                counter = (counter + fault.counter_jump) & 0x0F
                data[COUNTER_BYTE_INDEX] = (data[COUNTER_BYTE_INDEX] & 0xF0) | counter
                data[CRC_BYTE_INDEX] = profile2_crc(data, data_ids[counter])
            else:  # masquerade: the CRC of another data ID, as another message would carry
                data[CRC_BYTE_INDEX] = profile2_crc(data, (data_ids[counter] + 0x55) & 0xFF)
        return _copy(frame, data)

    @staticmethod
    def _flood_frame(fault: FrameFault, template: can.Message) -> can.Message:
        return can.Message(
            timestamp=template.timestamp,
            arbitration_id=fault.babble_id,
            is_extended_id=False,
            data=bytes(8),
        )

    def _release_delayed(self, now_s: float, timeout: float | None) -> None:
        if not self._delayed:
            return
        # due times never decrease along the queue, so the due frames are a prefix
        count = 0
        while count < len(self._delayed) and self._delayed[count][0] <= now_s + 1e-9:
            count += 1
        due = [frame for _, frame in self._delayed[:count]]
        del self._delayed[:count]
        for frame in due:
            self.inner.send(frame, timeout)

    def status(self) -> dict[str, Any]:
        """What was injected so far (kind → frames) and when each kind first acted."""
        return {"injected": dict(self.injected), "first_injection_s": dict(self.first_injection_s)}


def wrap_buses(
    buses: dict[str, can.BusABC],
    faults: Sequence[FrameFault],
    codec: Codec,
    time_source: Callable[[], float] = lambda: 0.0,
) -> list[FaultyBus]:
    """Replace each distinct bus of a logical-bus mapping by one :class:`FaultyBus`, in place
    (logical buses that shared a bus object share its wrapper). Returns the wrappers."""
    wrappers: dict[int, FaultyBus] = {}
    for name, bus in list(buses.items()):
        wrapper = wrappers.get(id(bus))
        if wrapper is None:
            wrapper = FaultyBus(bus, faults, codec, time_source)
            wrappers[id(bus)] = wrapper
        buses[name] = wrapper
    return list(wrappers.values())
