"""The long commands draw a progress bar when stderr is a terminal: run them under a
pseudo-terminal, as a user does, not only with pipes."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def _run_on_a_terminal(argv: list[str], timeout_s: float = 600.0) -> tuple[int, str]:
    controller, terminal = pty.openpty()
    process = subprocess.Popen(
        argv, stdin=terminal, stdout=terminal, stderr=terminal, close_fds=True
    )
    os.close(terminal)
    output = bytearray()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        ready, _, _ = select.select([controller], [], [], 0.5)
        if ready:
            try:
                chunk = os.read(controller, 4096)
            except OSError:  # the terminal closed: the process is gone
                break
            if not chunk:
                break
            output += chunk
        elif process.poll() is not None:
            break
    else:
        process.kill()
        pytest.fail(f"{argv[:3]} did not finish within {timeout_s:g} s")
    os.close(controller)
    return process.wait(timeout=30), output.decode(errors="replace")


@pytest.mark.parametrize(
    "argv",
    [
        [
            "plant-sim",
            "tune",
            "constant",
            "--conditions",
            "1",
            "--generations",
            "1",
            "--population",
            "2",
            "--validate",
            "1",
            "--workers",
            "1",
        ],
        ["plant-sim", "experiment", "force", "--values", "150,250", "--workers", "1"],
        ["tcu", "soak", "--shifts", "4", "--workers", "1"],
    ],
    ids=["tune", "experiment", "soak"],
)
def test_a_command_with_a_progress_bar_runs_on_a_terminal(argv: list[str]) -> None:
    code, output = _run_on_a_terminal([str(BIN / argv[0]), *argv[1:]])
    assert "Traceback" not in output, output[-2000:]
    assert code == 0, output[-2000:]
