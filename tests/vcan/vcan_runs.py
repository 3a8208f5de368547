"""Helpers for the two-process tests on vcan0: start the real CLIs, read candump logs through
the real ``cantools decode`` command, split lockstep traffic into ticks.

Nothing here asserts; the test modules do (``fail_with`` only reports a failure they found).
"""

from __future__ import annotations

import contextlib
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import NoReturn

import pytest

from can_io.codec import Codec

PROJECT_DIR = Path(__file__).resolve().parents[2]
DBC_PATH = PROJECT_DIR / "dbc" / "spring_amt.dbc"
BIN_DIR = Path(sys.executable).parent
POLL_INTERVAL_S = 0.05

TICK_DONE_ID = 0x7E1
HELLO_TICK = 0xFFFFFFFF


class ServiceProcess:
    """One service started by its real command line, stdout and stderr into files."""

    def __init__(self, name: str, argv: Sequence[str], folder: Path) -> None:
        self.name = name
        self.argv = list(argv)
        self.stdout_path = folder / f"{name}.out"
        self.stderr_path = folder / f"{name}.err"
        with self.stdout_path.open("wb") as out, self.stderr_path.open("wb") as err:
            self.process = subprocess.Popen(
                self.argv, stdout=out, stderr=err, stdin=subprocess.DEVNULL, cwd=PROJECT_DIR
            )
        self.started_s = time.monotonic()

    def stdout(self) -> str:
        return self.stdout_path.read_text(errors="replace")

    def stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def wait_for_output(self, text: str, timeout_s: float) -> bool:
        """True once ``text`` is on stdout; False when the process ended or time ran out."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.stdout():
                return True
            if self.process.poll() is not None:
                return text in self.stdout()
            time.sleep(POLL_INTERVAL_S)
        return False

    def wait(self, timeout_s: float) -> int:
        """The exit status; kills the process and raises TimeoutError when it overruns."""
        try:
            return self.process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise TimeoutError(
                f"{self.name} did not finish within {timeout_s:g} s\n"
                f"stdout: {self.stdout()[-2000:]}\nstderr: {self.stderr()[-2000:]}"
            ) from None

    def interrupt(self, timeout_s: float) -> int:
        """SIGINT (a clean stop), then wait; killed if it does not end in time."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
        return self.wait(timeout_s)

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.process.wait(timeout=30)

    def describe(self) -> str:
        return (
            f"{' '.join(self.argv)}\n--- stdout\n{self.stdout()[-3000:]}\n"
            f"--- stderr\n{self.stderr()[-3000:]}"
        )


def cli(name: str) -> str:
    """The project's console script ``name`` beside this interpreter (.venv/bin)."""
    return str(BIN_DIR / name)


def fail_with(message: str, *processes: ServiceProcess) -> NoReturn:
    """Fail the test with ``message`` and each process's command line, stdout and stderr."""
    pytest.fail(message + "\n" + "\n".join(p.describe() for p in processes), pytrace=False)


def lockstep_args(folder: Path, config_text: str, channel: str, duration_s: float) -> list[str]:
    """The arguments ``plant-sim run`` and ``tcu run`` share in a lockstep run on SocketCAN
    ``channel``: the service config ``config_text`` (written to ``folder/lockstep.toml``) and
    the simulated duration."""
    config_path = folder / "lockstep.toml"
    config_path.write_text(config_text)
    return [
        "--config",
        str(config_path),
        "--interface",
        "socketcan",
        "--channel",
        channel,
        "--time-mode",
        "lockstep",
        "--duration",
        str(duration_s),
    ]


# ----------------------------------------------------------------------------- decoding
@dataclass(frozen=True)
class DecodedFrame:
    """One line of ``cantools decode --single-line --no-decode-choices`` output."""

    timestamp_s: float
    channel: str
    frame_id: int
    data: bytes
    message: str | None
    """DBC message name; None for a frame the DBC does not know."""
    signals: dict[str, float] = field(default_factory=dict)


_LINE = re.compile(
    r"^\((?P<ts>[0-9.]+)\)\s+(?P<channel>\S+)\s+(?P<id>[0-9A-Fa-f]+)#(?P<data>[0-9A-Fa-f]*)"
    r"(?:\s+::\s+(?P<decoded>.*))?$"
)
_DECODED = re.compile(r"^(?P<name>\w+)\((?P<body>.*)\)$")


def parse_cantools_line(line: str) -> DecodedFrame:
    """Parse one output line; raises ValueError on anything unexpected."""
    match = _LINE.match(line.strip())
    if match is None:
        raise ValueError(f"not a cantools decode line: {line!r}")
    decoded = match.group("decoded")
    name: str | None = None
    signals: dict[str, float] = {}
    if decoded is not None:
        message = _DECODED.match(decoded.strip())
        if message is not None:
            name = message.group("name")
            for item in message.group("body").split(", "):
                signal_name, _, value = item.partition(": ")
                signals[signal_name.strip()] = float(value.split()[0])
    return DecodedFrame(
        timestamp_s=float(match.group("ts")),
        channel=match.group("channel"),
        frame_id=int(match.group("id"), 16),
        data=bytes.fromhex(match.group("data")),
        message=name,
        signals=signals,
    )


def cantools_decode(log_path: Path, timeout_s: float) -> list[DecodedFrame]:
    """Decode a candump -L log with the real ``cantools decode`` command line."""
    with log_path.open("rb") as log:
        result = subprocess.run(
            [cli("cantools"), "decode", "--single-line", "--no-decode-choices", str(DBC_PATH)],
            stdin=log,
            capture_output=True,
            text=True,
            check=True,
            timeout=timeout_s,
        )
    return [parse_cantools_line(line) for line in result.stdout.splitlines() if line.strip()]


# ----------------------------------------------------------------------------- lockstep ticks
@dataclass(frozen=True)
class TickedFrame:
    """A frame with the sender's lockstep tick it was sent in (None: after its last marker)."""

    frame: DecodedFrame
    sender: str
    tick: int | None


def sender_of(codec: Codec) -> dict[int, str]:
    """DBC sender node of every contract frame id."""
    return {spec.frame_id: spec.senders[0] for spec in codec.messages.values() if spec.senders}


def node_names(codec: Codec) -> dict[int, str]:
    """NodeId value -> node name, from the SIM_TickDone value table."""
    for spec_signal in codec.message("SIM_TickDone").signals:
        if spec_signal.name == "NodeId":
            return {int(value): str(label) for value, label in spec_signal.choices.items()}
    raise LookupError("SIM_TickDone has no NodeId table")


def assign_ticks(frames: Iterable[DecodedFrame], codec: Codec) -> list[TickedFrame]:
    """Attribute each contract frame to the tick its sender sent it in.

    A node sends its frames of tick k, then ``SIM_TickDone(node, k)``; frames after its marker
    k - 1 (or after its start-up markers, for k = 0) belong to tick k. Frames after the last
    marker (the TCU's safe-stop frames at close) get ``tick=None``. SIM_TickDone frames and
    frames of unknown senders are left out.
    """
    senders = sender_of(codec)
    names = node_names(codec)
    next_tick: dict[str, int] = {}
    pending: dict[str, list[DecodedFrame]] = {}
    out: list[TickedFrame] = []
    for frame in frames:
        if frame.frame_id == TICK_DONE_ID:
            node = names.get(int(frame.signals["NodeId"]), "UNKNOWN")
            index = int(frame.signals["TickIndex"])
            if index == HELLO_TICK:
                continue
            out.extend(TickedFrame(f, node, index) for f in pending.pop(node, []))
            next_tick[node] = index + 1
            continue
        sender = senders.get(frame.frame_id)
        if sender is None:
            continue
        pending.setdefault(sender, []).append(frame)
    for node, rest in pending.items():
        out.extend(TickedFrame(f, node, None) for f in rest)
    return out


def median(values: Sequence[float]) -> float:
    ordered = sorted(values)
    middle = len(ordered) // 2
    if len(ordered) % 2:
        return ordered[middle]
    return 0.5 * (ordered[middle - 1] + ordered[middle])


def counter_breaks(counters: Sequence[int]) -> list[tuple[int, int, int]]:
    """(index, previous, this) wherever an alive counter does not advance by 1 mod 16."""
    return [
        (index, counters[index - 1], counters[index])
        for index in range(1, len(counters))
        if (counters[index] - counters[index - 1]) % 16 != 1
    ]
