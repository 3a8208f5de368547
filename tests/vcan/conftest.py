"""Fixtures for tests on a real SocketCAN interface (vcan0 by default).

Every test in tests/vcan/ gets the ``vcan`` marker and needs a usable vcan0: an AF_CAN raw
socket must bind to it and it must be up. Where there is none (a kernel without CAN, as on the
development machines), the tests skip with the reason; with ``TCU_REQUIRE_VCAN=1`` (set by
deploy/vm/test-vcan.sh inside the CI virtual machine) a missing vcan0 fails the tests instead,
so that run can never pass by skipping. ``TCU_VCAN_CHANNEL`` chooses another interface.

Fixtures for later tests:

* ``vcan_channel`` -> str: the interface name, checked usable.
* ``candump_capture`` -> callable ``start(channel=None, receive_buffer_bytes=None) ->
  CandumpCapture``: runs the real
  ``candump -L`` in the background into a temporary file; ``capture.stop()`` ends it cleanly
  and returns the log path (candump's own log format, for CanutilsLogReader, canplayer and
  ``cantools decode``). Every capture still running is stopped at teardown. ``start`` returns
  once candump's socket is bound (read from /proc/net/can/rcvlist_all); ``stop`` sends one end
  marker frame (extended ID 0x1FFFFFFF, outside the DBC) and waits until candump has logged it,
  so every frame sent before ``stop()`` is in the log; the marker's line is removed.
* ``socketcan_bus`` -> can.BusABC: a python-can SocketCAN bus on the interface.
* ``module_candump_capture`` -> the same factory as ``candump_capture``, for module-scoped
  fixtures (one long run shared by several tests); captures end at the module's teardown.
* ``plant_kernel_cached`` -> None: the plant's compiled kernel is in numba's cache for this
  CPU before a test starts ``plant-sim`` and times it (compiling under the guest's emulated
  CPU takes minutes, and the first service run would pay it inside its bounds).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import struct
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import can
import pytest

VCAN_DIR = Path(__file__).resolve().parent
REQUIRE_ENV = "TCU_REQUIRE_VCAN"
CHANNEL_ENV = "TCU_VCAN_CHANNEL"
DEFAULT_CHANNEL = "vcan0"
IFF_UP = 0x1

# Generous bounds: inside the CI virtual machine (software-emulated CPU) process start-up is
# 15-20x slower than on a host.
PROCESS_TIMEOUT_S = 60.0
CAPTURE_READY_TIMEOUT_S = 20.0
POLL_INTERVAL_S = 0.02

# candump reads one frame per wake-up and drops what is still queued when it is interrupted,
# so stop() first sends this end marker (an extended ID, outside the DBC's 11-bit space) and
# waits for candump to log it: then every frame sent before stop() is in the log. The marker's
# line is removed from the log. Other receivers on the bus do see this one frame.
END_MARKER_CAN_ID = 0x1FFFFFFF
END_MARKER_DATA = b"END"
CAN_EFF_FLAG = 0x80000000
CAN_FRAME_FORMAT = "=IB3x8s"

# The kernel lists every CAN receiver (one per bound raw socket without filters) here.
RECEIVER_LIST_PATH = Path("/proc/net/can/rcvlist_all")


def vcan_required() -> bool:
    return os.environ.get(REQUIRE_ENV, "") == "1"


def configured_channel() -> str:
    return os.environ.get(CHANNEL_ENV, DEFAULT_CHANNEL)


@cache
def vcan_problem(channel: str) -> str | None:
    """Why ``channel`` cannot be used for SocketCAN tests, or None when it can."""
    if not hasattr(socket, "AF_CAN"):
        return "this Python has no socket.AF_CAN"
    try:
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as sock:
            sock.bind((channel,))
    except OSError as error:
        return (
            f"no usable {channel}: binding an AF_CAN raw socket failed ({error}); this kernel "
            "has no SocketCAN/vcan: run `deploy/vm/run-in-vm -- .venv/bin/pytest tests/vcan`"
            f" or bring it up with deploy/vcan/setup-vcan.sh"
        )
    flags_path = Path("/sys/class/net", channel, "flags")
    try:
        flags = int(flags_path.read_text(), 16)
    except (OSError, ValueError) as error:
        return f"cannot read {flags_path}: {error}"
    if not flags & IFF_UP:
        return f"{channel} exists but is down: `ip link set up {channel}`"
    for tool in ("candump", "cansend"):
        if shutil.which(tool) is None:
            return f"`{tool}` not found: install can-utils"
    return None


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    # This hook sees the whole session's items: mark only those collected from this folder.
    marker = pytest.mark.vcan
    for item in items:
        if VCAN_DIR in item.path.parents:
            item.add_marker(marker)


def require_channel(channel: str) -> str:
    """Skip the test (fail it under TCU_REQUIRE_VCAN=1) unless ``channel`` is usable."""
    problem = vcan_problem(channel)
    if problem is not None:
        if vcan_required():
            pytest.fail(f"{REQUIRE_ENV}=1 but {problem}", pytrace=False)
        pytest.skip(problem)
    return channel


@pytest.fixture(scope="session")
def vcan_channel() -> str:
    """The SocketCAN interface for the test (vcan0 unless TCU_VCAN_CHANNEL says otherwise)."""
    return require_channel(configured_channel())


@pytest.fixture(autouse=True)
def _require_vcan(vcan_channel: str) -> None:
    """Every test here needs the interface, whether or not it asks for it by name."""


def receiver_count(channel: str) -> int:
    """Receivers registered on ``channel`` (rows naming it in /proc/net/can/rcvlist_all)."""
    return sum(
        1 for line in RECEIVER_LIST_PATH.read_text().splitlines() if line.split()[:1] == [channel]
    )


@dataclass
class CandumpCapture:
    """A running ``candump -L CHANNEL > path``; ``stop()`` returns the finished log."""

    channel: str
    path: Path
    process: subprocess.Popen[bytes]
    _stopped: bool = False

    def wait_until_capturing(
        self, receivers_before: int, timeout_s: float = CAPTURE_READY_TIMEOUT_S
    ) -> None:
        """Block until candump's socket is bound: from then on no frame on the bus is missed.

        Readiness is read from the kernel's receiver list rather than by sending probe frames,
        so the bus carries only what the test sends.
        """
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(
                    f"candump exited with {self.process.returncode} before capturing: "
                    + self.path.with_suffix(".err").read_text(errors="replace").strip()
                )
            if receiver_count(self.channel) > receivers_before:
                return
            time.sleep(POLL_INTERVAL_S)
        raise TimeoutError(f"candump on {self.channel} did not start within {timeout_s} s")

    def stop(self) -> Path:
        """Drain and end candump; return the log's path (the end marker line removed)."""
        if self._stopped:
            return self.path
        self._stopped = True
        marker_tail = f"{END_MARKER_CAN_ID:08X}#{END_MARKER_DATA.hex().upper()}"
        if self.process.poll() is None:
            self._send_end_marker()
            deadline = time.monotonic() + PROCESS_TIMEOUT_S
            while marker_tail not in self.path.read_text(errors="replace"):
                if time.monotonic() > deadline or self.process.poll() is not None:
                    break
                time.sleep(POLL_INTERVAL_S)
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout=PROCESS_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=PROCESS_TIMEOUT_S)
        lines = self.path.read_text().splitlines(keepends=True)
        if not any(marker_tail in line for line in lines):
            raise RuntimeError(f"candump on {self.channel} did not log the end marker")
        self.path.write_text("".join(line for line in lines if marker_tail not in line))
        return self.path

    def _send_end_marker(self) -> None:
        frame = struct.pack(
            CAN_FRAME_FORMAT,
            END_MARKER_CAN_ID | CAN_EFF_FLAG,
            len(END_MARKER_DATA),
            END_MARKER_DATA.ljust(8, b"\0"),
        )
        with socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW) as sock:
            sock.bind((self.channel,))
            sock.send(frame)


def start_candump(
    channel: str, path: Path, receive_buffer_bytes: int | None = None
) -> CandumpCapture:
    """Start ``candump -L channel > path`` and return once it is capturing.

    ``receive_buffer_bytes``: candump's socket receive buffer (``-r``); a large one keeps a
    slow candump (the emulated guest) from dropping frames of a fast burst (a replay).
    """
    receivers_before = receiver_count(channel)
    buffer_args = [] if receive_buffer_bytes is None else ["-r", str(receive_buffer_bytes)]
    with path.open("wb") as log_file, path.with_suffix(".err").open("wb") as err_file:
        process = subprocess.Popen(
            ["candump", "-L", *buffer_args, channel],
            stdout=log_file,
            stderr=err_file,
            stdin=subprocess.DEVNULL,
        )
    capture = CandumpCapture(channel=channel, path=path, process=process)
    try:
        capture.wait_until_capturing(receivers_before)
    except Exception:
        process.kill()
        process.wait(timeout=PROCESS_TIMEOUT_S)
        raise
    return capture


def _end_captures(captures: list[CandumpCapture]) -> None:
    for capture in captures:
        with contextlib.suppress(Exception):
            capture.stop()
        if capture.process.poll() is None:
            capture.process.kill()
            capture.process.wait(timeout=PROCESS_TIMEOUT_S)


def _capture_factory(
    default_channel: str, folder: Path, captures: list[CandumpCapture]
) -> Callable[..., CandumpCapture]:
    def start(
        channel: str | None = None, receive_buffer_bytes: int | None = None
    ) -> CandumpCapture:
        # Another interface (vcan1, the private actuator bus in the VM) is checked like vcan0.
        channel = require_channel(channel) if channel else default_channel
        capture = start_candump(
            channel, folder / f"candump-{channel}-{len(captures)}.log", receive_buffer_bytes
        )
        captures.append(capture)
        return capture

    return start


@pytest.fixture
def candump_capture(vcan_channel: str, tmp_path: Path) -> Iterator[Callable[..., CandumpCapture]]:
    """Factory: ``start(channel=None)`` begins a real candump capture and waits until it is live."""
    captures: list[CandumpCapture] = []
    yield _capture_factory(vcan_channel, tmp_path, captures)
    _end_captures(captures)


@pytest.fixture(scope="module")
def module_candump_capture(
    vcan_channel: str, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[Callable[..., CandumpCapture]]:
    """``candump_capture`` for module-scoped fixtures; captures end at the module's teardown."""
    captures: list[CandumpCapture] = []
    yield _capture_factory(vcan_channel, tmp_path_factory.mktemp("candump"), captures)
    _end_captures(captures)


@pytest.fixture
def socketcan_bus(vcan_channel: str) -> Iterator[can.BusABC]:
    """A python-can SocketCAN bus on the test interface, shut down after the test."""
    bus = can.Bus(interface="socketcan", channel=vcan_channel, receive_own_messages=False)
    try:
        yield bus
    finally:
        bus.shutdown()


@pytest.fixture(scope="session")
def plant_kernel_cached() -> None:
    """One plant step in this process, so numba compiles the kernel for this CPU and caches
    it beside the sources (the project tree is writable in the VM); services started later
    load it from there."""
    from plant_sim.params import load_params
    from plant_sim.plant import MotorMode, Plant, PlantInputs

    plant = Plant(load_params(), "spring", initial_gear=1, vehicle_speed_m_s=10.0)
    plant.step(PlantInputs(0.0, False, MotorMode.TORQUE, 0.0), 1e-3)
