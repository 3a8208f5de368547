"""The in-process ``memory`` channel behaves as python-can's ``virtual`` one where the project
relies on it: every other bus on the channel gets each frame once, in order, as sent; blocking
receives wake on arrival; a closed bus says so."""

from __future__ import annotations

import threading
import time
import uuid

import can
import pytest

from can_io.bus import BusConfig, open_bus


def _channel() -> str:
    return f"test-{uuid.uuid4().hex}"


def _frame(frame_id: int, data: bytes = b"\x01\x02") -> can.Message:
    return can.Message(arbitration_id=frame_id, data=bytearray(data), is_extended_id=False)


def test_python_can_opens_it_by_name_through_the_project_s_bus_config() -> None:
    bus = open_bus(BusConfig(interface="memory", channel=_channel()))
    try:
        assert isinstance(bus, can.BusABC)
    finally:
        bus.shutdown()


def test_every_other_bus_on_the_channel_gets_every_frame_in_order_and_the_sender_none() -> None:
    channel = _channel()
    sender, first, second = (can.Bus(interface="memory", channel=channel) for _ in range(3))
    other = can.Bus(interface="memory", channel=_channel())
    try:
        for frame_id in range(1, 6):
            sender.send(_frame(frame_id))
        for receiver in (first, second):
            got = [receiver.recv(timeout=0.0) for _ in range(6)]
            assert [f.arbitration_id for f in got[:5] if f is not None] == [1, 2, 3, 4, 5]
            assert got[5] is None
            assert all(f.is_rx and f.channel == channel for f in got[:5] if f is not None)
        assert sender.recv(timeout=0.0) is None
        assert other.recv(timeout=0.0) is None
    finally:
        for bus in (sender, first, second, other):
            bus.shutdown()


def test_a_sender_that_reuses_its_buffer_does_not_change_what_was_received() -> None:
    channel = _channel()
    sender, receiver = (can.Bus(interface="memory", channel=channel) for _ in range(2))
    try:
        frame = _frame(0x100, b"\xaa\xbb")
        sender.send(frame)
        frame.data[0] = 0x00
        frame.timestamp = 99.0
        got = receiver.recv(timeout=0.0)
        assert got is not None and bytes(got.data) == b"\xaa\xbb" and got.timestamp == 0.0
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_receive_own_messages_echoes_to_the_sender_too() -> None:
    bus = can.Bus(interface="memory", channel=_channel(), receive_own_messages=True)
    try:
        bus.send(_frame(7))
        got = bus.recv(timeout=0.0)
        assert got is not None and got.arbitration_id == 7
    finally:
        bus.shutdown()


def test_a_blocking_receive_wakes_when_a_frame_arrives_from_another_thread() -> None:
    channel = _channel()
    sender, receiver = (can.Bus(interface="memory", channel=channel) for _ in range(2))
    try:
        timer = threading.Timer(0.05, lambda: sender.send(_frame(9)))
        timer.start()
        started = time.monotonic()
        got = receiver.recv(timeout=30.0)
        timer.join()
        assert got is not None and got.arbitration_id == 9
        assert time.monotonic() - started < 20.0  # woke on arrival, not at the timeout
        assert receiver.recv(timeout=0.01) is None  # and times out when nothing comes
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_drain_gives_what_waits_in_order_with_the_filters_applied() -> None:
    channel = _channel()
    sender = can.Bus(interface="memory", channel=channel)
    receiver = can.Bus(
        interface="memory", channel=channel, can_filters=[{"can_id": 0x10, "can_mask": 0x7F0}]
    )
    try:
        for frame_id in (0x11, 0x20, 0x12, 0x1F):
            sender.send(_frame(frame_id))
        assert [f.arbitration_id for f in receiver.drain()] == [0x11, 0x12, 0x1F]
        assert receiver.drain() == []
    finally:
        sender.shutdown()
        receiver.shutdown()


def test_a_closed_bus_refuses_to_send_or_receive_and_leaves_the_channel() -> None:
    channel = _channel()
    closed, listener = (can.Bus(interface="memory", channel=channel) for _ in range(2))
    closed.shutdown()
    try:
        with pytest.raises(can.CanOperationError):
            closed.send(_frame(1))
        with pytest.raises(can.CanOperationError):
            closed.recv(timeout=0.0)
        sender = can.Bus(interface="memory", channel=channel)
        sender.send(_frame(2))
        got = listener.recv(timeout=0.0)
        assert got is not None and got.arbitration_id == 2
        sender.shutdown()
    finally:
        listener.shutdown()
