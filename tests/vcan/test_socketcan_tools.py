"""python-can on a real SocketCAN vcan interface, checked against the real can-utils tools.

These pin what the later two-process tests rely on: frames python-can sends reach other
sockets (candump), frames other programs send (cansend) reach python-can, candump's log
format reads back with python-can's CanutilsLogReader, and the project DBC decodes that log
with the real `cantools decode` command.
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import cantools
import pytest

# The candump_capture fixture (conftest.py) returns CandumpCapture objects: .stop() -> Path.
CandumpCapture = Any

PROJECT_DIR = Path(__file__).resolve().parents[2]
# Process start-up inside the CI virtual machine is 15-20x slower than on a host.
PROCESS_TIMEOUT_S = 60.0
DBC_PATH = PROJECT_DIR / "dbc" / "spring_amt.dbc"
RECV_TIMEOUT_S = 10.0

# Distinct shapes: an 11-bit ID, a 29-bit ID, an empty frame, a full 8-byte payload.
FRAMES = (
    can.Message(arbitration_id=0x123, data=bytes.fromhex("DEADBEEF"), is_extended_id=False),
    can.Message(arbitration_id=0x1ABCDE01, data=bytes(range(8)), is_extended_id=True),
    can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False),
)


def frame_key(message: can.Message) -> tuple[int, bool, bytes]:
    return (message.arbitration_id, message.is_extended_id, bytes(message.data))


def read_candump_log(path: Path) -> list[can.Message]:
    return list(can.CanutilsLogReader(path))


def test_python_can_frames_are_captured_by_candump(
    socketcan_bus: can.BusABC,
    candump_capture: Callable[..., CandumpCapture],
    vcan_channel: str,
) -> None:
    capture = candump_capture()
    for message in FRAMES:
        socketcan_bus.send(message, timeout=RECV_TIMEOUT_S)
    log_path = capture.stop()

    captured = read_candump_log(log_path)
    assert [frame_key(m) for m in captured] == [frame_key(m) for m in FRAMES]
    assert all(m.channel == vcan_channel for m in captured)
    # Timestamps are the kernel's receive times: present and in sending order.
    timestamps = [m.timestamp for m in captured]
    assert timestamps == sorted(timestamps)
    assert timestamps[0] > 0


def test_cansend_frame_is_received_by_python_can(
    socketcan_bus: can.BusABC, vcan_channel: str
) -> None:
    subprocess.run(
        ["cansend", vcan_channel, "0B0#0102030405060708"],
        check=True,
        timeout=PROCESS_TIMEOUT_S,
    )
    received = socketcan_bus.recv(timeout=RECV_TIMEOUT_S)
    assert received is not None, "no frame from cansend within the timeout"
    assert frame_key(received) == (0x0B0, False, bytes(range(1, 9)))
    assert received.channel == vcan_channel


def test_cansend_extended_and_remote_frames(socketcan_bus: can.BusABC, vcan_channel: str) -> None:
    for frame in ("1F334455#1122", "321#R"):
        subprocess.run(["cansend", vcan_channel, frame], check=True, timeout=PROCESS_TIMEOUT_S)
    extended = socketcan_bus.recv(timeout=RECV_TIMEOUT_S)
    remote = socketcan_bus.recv(timeout=RECV_TIMEOUT_S)
    assert extended is not None and remote is not None
    assert frame_key(extended) == (0x1F334455, True, b"\x11\x22")
    assert remote.arbitration_id == 0x321 and remote.is_remote_frame


def encode_frame(db: cantools.database.Database, name: str, values: dict[str, float]) -> bytes:
    return bytes(db.encode_message(name, values, strict=True))


SHIFT_CMD_VALUES = {
    "TCU_ShiftCmd_CRC": 0x5A,
    "TCU_ShiftCmd_Counter": 7,
    "ShiftActuatorEnable": 1,
    "ShiftForceRequest_N": -150.0,
}
SAC_STATUS_VALUES = {
    "SAC_Status_CRC": 0xC3,
    "SAC_Status_Counter": 12,
    "ActuatorState": 2,
    "SleevePosition_m": 0.008,
    "SleeveVelocity_m_s": -0.25,
    "ShiftForceActual_N": 149.5,
}


def test_dbc_frames_round_trip_through_candump_and_cantools_decode(
    socketcan_bus: can.BusABC,
    candump_capture: Callable[..., CandumpCapture],
) -> None:
    db = cantools.database.load_file(DBC_PATH)
    sent = {
        "TCU_ShiftCmd": encode_frame(db, "TCU_ShiftCmd", SHIFT_CMD_VALUES),
        "SAC_Status": encode_frame(db, "SAC_Status", SAC_STATUS_VALUES),
    }
    capture = candump_capture()
    for name, data in sent.items():
        frame_id = db.get_message_by_name(name).frame_id
        socketcan_bus.send(can.Message(arbitration_id=frame_id, data=data, is_extended_id=False))
    log_path = capture.stop()

    # python-can reads the log back bit-exact, and the DBC decodes it to the values sent.
    captured = read_candump_log(log_path)
    assert [bytes(m.data) for m in captured] == list(sent.values())
    decoded = [db.decode_message(m.arbitration_id, m.data, decode_choices=False) for m in captured]
    assert decoded[0] == pytest.approx(SHIFT_CMD_VALUES)
    assert decoded[1] == pytest.approx(SAC_STATUS_VALUES)

    # The real command-line decoder, as an operator would run it on a capture.
    cantools_cli = Path(sys.executable).with_name("cantools")
    result = subprocess.run(
        [str(cantools_cli), "decode", "--single-line", "--no-decode-choices", str(DBC_PATH)],
        stdin=log_path.open("rb"),
        capture_output=True,
        text=True,
        check=True,
        timeout=PROCESS_TIMEOUT_S,
    )
    lines = result.stdout.splitlines()
    assert len(lines) == 2, result.stdout
    assert "TCU_ShiftCmd(" in lines[0]
    assert "ShiftForceRequest_N: -150.0 N" in lines[0]
    assert "TCU_ShiftCmd_Counter: 7" in lines[0]
    assert "SAC_Status(" in lines[1]
    assert "SleevePosition_m: 0.008 m" in lines[1]
    assert "ActuatorState: 2" in lines[1]


def test_captures_on_two_interfaces_see_only_their_own_bus(
    candump_capture: Callable[..., CandumpCapture], vcan_channel: str
) -> None:
    """The VM brings up vcan1 for a private actuator bus: it must be a separate bus."""
    private_channel = "vcan1"
    shared = candump_capture()
    private = candump_capture(private_channel)
    for channel, frame in ((vcan_channel, "0A0#01"), (private_channel, "0B0#02")):
        subprocess.run(["cansend", channel, frame], check=True, timeout=PROCESS_TIMEOUT_S)
    shared_frames = read_candump_log(shared.stop())
    private_frames = read_candump_log(private.stop())
    assert [frame_key(m) for m in shared_frames] == [(0x0A0, False, b"\x01")]
    assert [frame_key(m) for m in private_frames] == [(0x0B0, False, b"\x02")]
    assert private_frames[0].channel == private_channel


def test_setup_vcan_is_idempotent_on_an_interface_that_is_up(vcan_channel: str) -> None:
    setup = PROJECT_DIR / "deploy" / "vcan" / "setup-vcan.sh"
    for _ in range(2):
        result = subprocess.run(
            [str(setup), vcan_channel], capture_output=True, text=True, timeout=PROCESS_TIMEOUT_S
        )
        assert result.returncode == 0, result.stderr
        assert result.stdout.strip() == f"setup-vcan.sh: {vcan_channel} is up (vcan)"
