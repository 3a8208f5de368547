"""TCU_Health's RxFaultCount (what it counts and what it does not) and the tester frames the
node takes itself."""

from __future__ import annotations

import can

from can_io.codec import Codec
from tcu.config import TcuConfig
from tcu.node import INPUT_MESSAGES, TcuNode
from tcu.types import FaultCode

DT_S = 0.001


def _health_rx_fault_count(codec: Codec, frames: list[can.Message]) -> int:
    values = [codec.decode_payload("TCU_Health", f.data)["RxFaultCount"] for f in frames]
    assert values
    return int(values[-1])


def _run(node: TcuNode, codec: Codec, ticks: int, extra: list[can.Message]) -> list[can.Message]:
    """``ticks`` cycles; ``extra`` arrives 5 ms before the end (the last TCU_Health is sent
    after it, before the bus falls silent for its timeout)."""
    health_id = codec.message("TCU_Health").frame_id
    sent = []
    for tick in range(ticks):
        now_s = tick * DT_S
        node.receive(extra if tick == ticks - 6 else [], now_s)
        sent += [f for f in node.tick(now_s, DT_S) if f.arbitration_id == health_id]
    return sent


def test_a_tcu_starting_before_its_peers_counts_no_rx_fault() -> None:
    codec = Codec()
    node = TcuNode(codec, TcuConfig())
    health = _run(node, codec, 201, [])
    # every input timed out once without ever arriving: start-up, not faults
    assert node.rx_startup_timeouts() == len(INPUT_MESSAGES) + 1  # and the bus itself
    assert node.rx_fault_count() == 0
    assert _health_rx_fault_count(codec, health) == 0


def test_frames_with_no_place_in_the_contract_are_counted_in_rx_fault_count() -> None:
    codec = Codec()
    node = TcuNode(codec, TcuConfig())
    ignored = [
        can.Message(arbitration_id=0x555, data=b"\x00"),
        can.Message(arbitration_id=0xB0, is_extended_id=True, data=bytes(8)),
        can.Message(arbitration_id=0xB0, is_remote_frame=True, dlc=8),
    ]
    health = _run(node, codec, 201, ignored)
    assert node.rx_fault_count() == 3
    assert _health_rx_fault_count(codec, health) == 3


def _clear_frame(codec: Codec, clear: int = 1) -> can.Message:
    return codec.encode("TESTER_ClearFaults", {"ClearLatchedFaults": clear})


def test_a_tester_clear_frame_releases_a_code_latched_at_start_up() -> None:
    codec = Codec()
    node = TcuNode(codec, TcuConfig())
    node.core.sequencer.latched_fault = FaultCode.ACTUATOR_REPORTED_FAULT  # latched in INIT
    node.receive([_clear_frame(codec, 0)], 0.0)
    assert node.core.sequencer.latched_fault is FaultCode.ACTUATOR_REPORTED_FAULT
    node.receive([_clear_frame(codec)], 0.0)
    assert node.core.sequencer.latched_fault is FaultCode.NONE
    assert (node.clears_done, node.clears_refused) == (1, 0)
    assert node.rx_fault_count() == 0  # a tester frame is not an unknown one
