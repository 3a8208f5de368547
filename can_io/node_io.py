"""One CAN node's traffic, owned once for both services: its buses, the frames it sends
through them, the log of what it received and sent, and in lockstep its barrier port.

A service gives each tick's frames to :meth:`NodeIo.exchange` with its node's step (receive
those frames, return the frames to send); the order within a tick (log what came, step, stamp,
send, log what went) is the same for every node, so their logs read alike.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import can

from can_io.bus import (
    BusesConfig,
    FrameRouter,
    distinct_buses,
    drain,
    open_buses,
    shutdown_buses,
)
from can_io.codec import Codec
from can_io.faulty_bus import FaultyBus, FrameFault, wrap_buses
from can_io.lockstep import LockstepConfig, LockstepPort
from can_io.service_support import log_channel_of, logged, own_echo_ids, without_echoes
from can_io.trafficlog import TrafficLog

NodeStep = Callable[[list[can.Message]], list[can.Message]]


class NodeIo:
    """The buses of the nodes ``names`` (opened here: a bad bus or an unwritable log fails
    at construction, with the buses released), their log and, with ``lockstep`` given, their
    port to the lockstep barrier."""

    def __init__(
        self,
        codec: Codec,
        names: Sequence[str],
        buses: BusesConfig,
        *,
        now_s: Callable[[], float],
        lockstep: LockstepConfig | None = None,
        log_path: Path | None = None,
        log_channel: str | None = None,
        frame_faults: Sequence[FrameFault] = (),
        on_peer_lost: Callable[[str], None] | None = None,
    ) -> None:
        self.codec = codec
        self._echo_ids = own_echo_ids(codec, names, buses)
        self.buses = open_buses(buses)
        # fault injection (tests, bench scenarios): what the node sends passes a FaultyBus
        self.faulty_buses: list[FaultyBus] = (
            wrap_buses(self.buses, frame_faults, codec, now_s) if frame_faults else []
        )
        self.log: TrafficLog | None = None
        self.port: LockstepPort | None = None
        try:
            self.router = FrameRouter(codec, self.buses)
            if log_path is not None:
                self.log = TrafficLog(
                    log_path, default_channel=log_channel or log_channel_of(buses)
                )
            if lockstep is not None:
                self.port = LockstepPort(
                    codec, list(names), self.buses, lockstep, on_peer_lost=on_peer_lost
                )
        except Exception:
            self.close()
            raise

    @property
    def lockstep(self) -> bool:
        return self.port is not None

    def pending(self) -> list[can.Message]:
        """Every frame waiting on the buses (real time: in lockstep the port hands them over)."""
        frames: list[can.Message] = []
        for bus in distinct_buses(self.buses):
            frames.extend(drain(bus))
        return frames

    def exchange(self, frames: list[can.Message], now_s: float, step: NodeStep) -> None:
        """One tick's traffic: ``frames`` (this node's own echoes dropped) to ``step``, and
        what it returns onto the buses; both logged."""
        frames = without_echoes(frames, self._echo_ids)
        if self.log is not None:
            for frame in frames:
                self._log(frame, now_s, sent=False)
        out = step(frames)
        if self.port is not None:
            for frame in out:
                frame.timestamp = now_s
        self.send(out, now_s)

    def send(self, frames: list[can.Message], now_s: float) -> None:
        """``frames`` onto their buses, logged."""
        self.router.send(frames)
        if self.log is not None:
            for frame in frames:
                self._log(frame, now_s, sent=True)

    def _log(self, frame: can.Message, now_s: float, *, sent: bool) -> None:
        assert self.log is not None
        self.log.write(logged(frame, now_s, lockstep=self.port is not None, sent=sent))

    def close(self) -> None:
        """Flush the log, release the buses."""
        if self.log is not None:
            self.log.close()
        shutdown_buses(self.buses)
