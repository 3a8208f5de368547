"""A stand-in TCU for the tester commands' tests: TCU_Status on the virtual bus every 10 ms."""

from __future__ import annotations

import threading
import time

import can

from can_io.codec import Codec
from tcu.types import FaultCode, ShiftPhase


def tcu_reporting(
    channel: str, states: list[tuple[float, int, ShiftPhase, FaultCode]]
) -> threading.Thread:
    """A thread sending TCU_Status for 1 s, each (gear, phase, fault) from its time (s)."""

    def send() -> None:
        codec = Codec()
        with can.Bus(interface="virtual", channel=channel, receive_own_messages=False) as bus:
            start = time.monotonic()
            while (elapsed := time.monotonic() - start) < 1.0:
                _, gear, phase, fault = [s for s in states if s[0] <= elapsed][-1]
                values = {"CurrentGear": gear, "ShiftPhase": phase, "FaultCode": fault}
                bus.send(codec.encode("TCU_Status", values))
                time.sleep(0.01)

    return threading.Thread(target=send, daemon=True)
