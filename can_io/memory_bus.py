"""An in-process CAN channel for runs inside one process (``interface = "memory"``).

python-can's ``virtual`` interface deep-copies every frame for every receiver and stamps it
with the wall time; in a lockstep co-simulation that copy is the largest single cost of the
CAN path. Here a sent frame is copied once, shallowly (its payload as new bytes, so a sender
that reuses its buffer cannot change what was received), and the one copy is queued for every
other bus object on the channel; receivers must not modify what they receive, which holds for
every reader in this project (supervision, lockstep, logs). Everything else is the
``can.BusABC`` interface: the same code runs on SocketCAN, a real interface or this.

Delivery is reliable and ordered per channel, as on ``virtual``; a blocking ``recv`` waits on
a condition variable, so threads (the real-time demo) work as well. The channel name is any
string; channels are per process and vanish with their last bus.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import can

_channels: dict[str, list[MemoryBus]] = {}
_channels_lock = threading.Lock()


class MemoryBus(can.BusABC):
    """One connection to an in-process channel (see the module docstring)."""

    def __init__(
        self,
        channel: Any = "memory-0",
        receive_own_messages: bool = False,
        preserve_timestamps: bool = True,
        **kwargs: Any,
    ) -> None:
        super().__init__(channel=channel, receive_own_messages=receive_own_messages, **kwargs)
        self.channel_id = str(channel)
        self.channel_info = f"in-process channel {self.channel_id}"
        self.receive_own_messages = receive_own_messages
        self.preserve_timestamps = preserve_timestamps
        self._queue: deque[can.Message] = deque()
        self._arrived = threading.Condition(threading.Lock())
        self._open = True
        with _channels_lock:
            self._peers = _channels.setdefault(self.channel_id, [])
            self._peers.append(self)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        received = can.Message(
            timestamp=msg.timestamp if self.preserve_timestamps else time.time(),
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            is_remote_frame=msg.is_remote_frame,
            is_error_frame=msg.is_error_frame,
            channel=self.channel_id,
            dlc=msg.dlc,
            data=bytes(msg.data),
            is_fd=msg.is_fd,
            is_rx=True,
            bitrate_switch=msg.bitrate_switch,
            error_state_indicator=msg.error_state_indicator,
        )
        for peer in self._peers:
            if peer is self and not self.receive_own_messages:
                continue
            peer._deliver(received)

    def _deliver(self, frame: can.Message) -> None:
        self._queue.append(frame)
        if self._arrived_waiters:
            with self._arrived:
                self._arrived.notify()

    _arrived_waiters = 0

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if not self._open:
            raise can.CanOperationError("Cannot operate on a closed bus")
        queue = self._queue
        if queue:
            return queue.popleft(), False
        if timeout == 0.0:
            return None, False
        with self._arrived:
            self._arrived_waiters += 1
            try:
                if not queue:
                    self._arrived.wait(timeout)
            finally:
                self._arrived_waiters -= 1
        return (queue.popleft(), False) if queue else (None, False)

    def drain(self) -> list[can.Message]:
        """Every frame waiting now, in order: what ``recv(timeout=0)`` would give one by one,
        filters applied, in one call."""
        queue = self._queue
        frames = []
        while queue:
            frame = queue.popleft()
            if self._matches_filters(frame):
                frames.append(frame)
        return frames

    def shutdown(self) -> None:
        super().shutdown()
        if self._open:
            self._open = False
            with _channels_lock:
                self._peers.remove(self)
                if not self._peers:
                    _channels.pop(self.channel_id, None)
