"""Lockstep co-simulation over CAN: simulated time advances only when every peer finished.

Each node, after its tick ``k``, sends ``SIM_TickDone(NodeId, k)`` on every channel it uses.
Before tick ``k + 1`` it waits until every expected peer node has sent ``SIM_TickDone(k)``.
Frames from a peer node are attributed by their identifier (the DBC sender) and split at that
peer's ``SIM_TickDone`` markers, so tick ``k + 1`` consumes exactly the frames the peers sent in
their tick ``k`` — whatever the process speeds, the scheduling or the interleaving on the
wire. A frame of a peer is always consumed one tick after it was sent: one tick of transport
delay, the same in one process on python-can's ``virtual`` bus and in two processes on
``vcan0``. This holds because CAN and SocketCAN keep the order of frames from one sender.

Frames from nodes that do not take part (a tester, ``cansend``) are delivered with the next
tick that sees them; their timing is not reproducible, by nature.

Start-up: a node waiting for its first tick (or calling :meth:`LockstepPort.announce`)
sends ``SIM_TickDone(NodeId, HELLO_TICK)`` (the marker for "tick -1") every
``hello_period_s`` until every peer was heard.
A peer silent for longer than ``peer_timeout_s`` (wall time) is declared lost and no longer
waited for, so the surviving node keeps simulating and its RX supervision reacts to the
silence in simulated time.
"""

from __future__ import annotations

import contextlib
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

import can

from can_io.bus import distinct_buses, drain
from can_io.codec import Codec

TICK_DONE_MESSAGE = "SIM_TickDone"
HELLO_TICK = 0xFFFFFFFF
"""``TickIndex`` of the start-up marker; it stands for tick -1."""


class LockstepError(RuntimeError):
    """Lockstep could not start (no peer appeared in time); one line for the user."""


@dataclass(frozen=True)
class LockstepConfig:
    """Lockstep barrier settings.

    ``peers``: the DBC node names this node waits for (e.g. the TCU waits for SAC, INV, TSM
    and VCU). ``startup_timeout_s``: wall time to wait for every peer at start.
    ``peer_timeout_s``: wall time a peer may stay silent before it is declared lost.
    """

    peers: tuple[str, ...]
    # generous: a process starting on an emulated CPU (the vcan VM) spends minutes in its
    # imports and the plant's first compilation (more than 120 s beside other work), and its
    # peer waits for it all that time; the services say at start how long they wait
    startup_timeout_s: float = 300.0
    peer_timeout_s: float = 5.0
    hello_period_s: float = 0.05

    def __post_init__(self) -> None:
        for name, value in (
            ("startup_timeout_s", self.startup_timeout_s),
            ("peer_timeout_s", self.peer_timeout_s),
            ("hello_period_s", self.hello_period_s),
        ):
            if not value > 0.0:
                raise ValueError(f"lockstep.{name} must be > 0 s (got {value!r})")


class _PeerStream:
    """The frames one peer node sent, split into ticks by its SIM_TickDone markers."""

    __slots__ = ("done_ticks", "frames", "last_heard_s", "lost")

    def __init__(self) -> None:
        # (tick index of the marker that closes the segment, frames of that segment)
        self.done_ticks: deque[tuple[int, list[can.Message]]] = deque()
        self.frames: list[can.Message] = []
        self.last_heard_s: float | None = None
        self.lost = False


class LockstepPort:
    """The lockstep barrier of one or more DBC nodes played by one process.

    ``own_nodes`` are the DBC node names this process plays (a ``SIM_TickDone`` is sent for
    each), ``buses`` the logical-bus mapping from :func:`can_io.bus.open_buses`.
    """

    def __init__(
        self,
        codec: Codec,
        own_nodes: Sequence[str],
        buses: Mapping[str, can.BusABC],
        config: LockstepConfig,
        *,
        wall_clock_s: Callable[[], float] = time.monotonic,
        poll_timeout_s: float = 0.0005,
        on_peer_lost: Callable[[str], None] | None = None,
    ) -> None:
        self._codec = codec
        spec = codec.message(TICK_DONE_MESSAGE)
        self._tick_done_id = spec.frame_id
        node_ids = self._node_id_table(codec)
        unknown = [n for n in (*own_nodes, *config.peers) if n not in node_ids]
        if unknown:
            raise LockstepError(
                f"lockstep: unknown node name(s) {', '.join(unknown)} "
                f"(the DBC's NodeId table has {', '.join(sorted(node_ids))})"
            )
        if set(own_nodes) & set(config.peers):
            raise LockstepError("lockstep: a node cannot be its own peer")
        self._own_ids = tuple(node_ids[n] for n in own_nodes)
        self._peer_by_id = {node_ids[n]: n for n in config.peers}
        self._config = config
        self._buses = distinct_buses(buses)
        self._wall_clock_s = wall_clock_s
        self._poll_timeout_s = poll_timeout_s
        self._on_peer_lost = on_peer_lost
        # sender node name of every contract frame id, to attribute frames to peers
        self._sender_of: dict[int, str] = {}
        for message in codec.messages.values():
            if message.senders:
                self._sender_of[message.frame_id] = message.senders[0]
        # one stream per (peer, channel): frame order is kept per sender *and* channel only
        self._streams: dict[str, list[_PeerStream]] = {
            n: [_PeerStream() for _ in self._buses] for n in config.peers
        }
        self._foreign: list[can.Message] = []
        self._started = False
        self._next_tick = 0
        self.wait_s_total = 0.0
        """Wall time spent waiting for peers (a measure of how much the peers hold us back)."""

    @staticmethod
    def _node_id_table(codec: Codec) -> dict[str, int]:
        spec = codec.message(TICK_DONE_MESSAGE)
        for signal in spec.signals:
            if signal.name == "NodeId":
                return {label: value for value, label in signal.choices.items()}
        raise LockstepError(f"lockstep: {TICK_DONE_MESSAGE} has no NodeId signal with a table")

    @property
    def lost_peers(self) -> tuple[str, ...]:
        return tuple(name for name, streams in self._streams.items() if streams[0].lost)

    def begin_tick(self, tick: int) -> list[can.Message]:
        """Wait until every live peer finished ``tick - 1``; return the frames to consume.

        The frames are ordered deterministically: peer by peer in the order of ``peers``,
        each in the order it sent them, then frames of non-participating senders.
        Raises :class:`LockstepError` only at start-up when a peer never appears.
        """
        if tick != self._next_tick:
            raise ValueError(f"lockstep: expected tick {self._next_tick}, got {tick}")
        if not self._started:
            self._handshake()
            self._started = True
        wanted = tick - 1
        waited_from = self._wall_clock_s()
        while True:
            self._poll()
            missing = [
                name
                for name, streams in self._streams.items()
                if not streams[0].lost and not all(self._has_done(s, wanted) for s in streams)
            ]
            if not missing:
                break
            now = self._wall_clock_s()
            for name in missing:
                streams = self._streams[name]
                heard = max(
                    (s.last_heard_s for s in streams if s.last_heard_s is not None),
                    default=waited_from,
                )
                if now - max(heard, waited_from) > self._config.peer_timeout_s:
                    for stream in streams:
                        stream.lost = True
                    if self._on_peer_lost is not None:
                        self._on_peer_lost(name)
        self.wait_s_total += self._wall_clock_s() - waited_from
        frames: list[can.Message] = []
        for streams in self._streams.values():
            for stream in streams:
                frames.extend(self._take_until(stream, wanted))
        frames.extend(self._foreign)
        self._foreign = []
        self._next_tick = tick + 1
        return frames

    def announce(self) -> None:
        """Send the start-up marker now, without waiting.

        Several ports driven from one thread (the in-process demo) announce first, so that
        none of them blocks in its first :meth:`begin_tick` waiting for a peer that has not
        run yet.
        """
        self._send_markers(HELLO_TICK)

    def end_tick(self, tick: int) -> None:
        """Tell the peers this process finished ``tick`` (one marker per own node)."""
        self._send_markers(tick)

    def _send_markers(self, tick: int) -> None:
        for node_id in self._own_ids:
            frame = self._codec.encode(TICK_DONE_MESSAGE, {"NodeId": node_id, "TickIndex": tick})
            for bus in self._buses:
                # a full queue: the peer times us out, as it would on a real bus
                with contextlib.suppress(Exception):
                    bus.send(frame)

    def _handshake(self) -> None:
        started = self._wall_clock_s()
        next_hello = started
        while True:
            now = self._wall_clock_s()
            if now >= next_hello:
                self._send_markers(HELLO_TICK)
                next_hello = now + self._config.hello_period_s
            self._poll()
            silent = [
                name
                for name, streams in self._streams.items()
                if any(s.last_heard_s is None for s in streams)
            ]
            if not silent:
                # one more marker so that a peer which started after our last one hears us
                self._send_markers(HELLO_TICK)
                return
            if now - started > self._config.startup_timeout_s:
                raise LockstepError(
                    f"lockstep: no frame from {', '.join(silent)} within "
                    f"{self._config.startup_timeout_s:g} s; is the peer process running on "
                    "the same channel(s)?"
                )

    def _poll(self) -> None:
        """Read what has arrived on every channel (waiting at most a short poll timeout for
        the first frame of a channel where none waits)."""
        for channel, bus in enumerate(self._buses):
            frames = drain(bus)
            if not frames:
                try:
                    first = bus.recv(timeout=self._poll_timeout_s)
                except Exception:  # a bus error: the peer timeout handles lasting trouble
                    first = None
                if first is None:
                    continue
                frames = [first, *drain(bus)]
            now = self._wall_clock_s()
            for frame in frames:
                self._accept(frame, channel, now)

    def _accept(self, frame: can.Message, channel: int, now: float) -> None:
        if frame.is_error_frame or frame.is_remote_frame or frame.is_extended_id:
            self._foreign.append(frame)
            return
        if frame.arbitration_id == self._tick_done_id:
            decoded = self._codec.decode(frame)
            if decoded is None:
                return
            _, values = decoded
            peer = self._peer_by_id.get(int(values["NodeId"]))
            if peer is None:
                return  # our own marker echoed, or a node we do not wait for
            stream = self._streams[peer][channel]
            stream.last_heard_s = now
            index = int(values["TickIndex"])
            marker = -1 if index == HELLO_TICK else index
            if marker == -1 and (stream.done_ticks or stream.frames):
                return  # a late start-up marker of a peer that already runs
            stream.done_ticks.append((marker, stream.frames))
            stream.frames = []
            return
        sender = self._sender_of.get(frame.arbitration_id)
        streams = self._streams.get(sender) if sender is not None else None
        if streams is None:
            self._foreign.append(frame)
            return
        stream = streams[channel]
        stream.last_heard_s = now
        stream.frames.append(frame)

    @staticmethod
    def _has_done(stream: _PeerStream, tick: int) -> bool:
        return any(done >= tick for done, _ in stream.done_ticks)

    @staticmethod
    def _take_until(stream: _PeerStream, tick: int) -> Iterable[can.Message]:
        taken: list[can.Message] = []
        while stream.done_ticks and stream.done_ticks[0][0] <= tick:
            taken.extend(stream.done_ticks.popleft()[1])
        if stream.lost:
            # a lost peer's remaining frames are delivered as they come
            taken.extend(stream.frames)
            stream.frames = []
        return taken
