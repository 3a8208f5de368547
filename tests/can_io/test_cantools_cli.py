"""The cantools tools the docs show work on our DBC: ``cantools monitor`` starts and reads it.

(``cantools dump`` and ``cantools decode`` are exercised in test_dbc.py and test_trafficlog.py.)
``cantools monitor`` is a curses program, so it runs on a pseudo-terminal here, on python-can's
``virtual`` interface (the host has no SocketCAN), and is quit with ``q``.
"""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

from can_io import DEFAULT_DBC_PATH

VENV_BIN = Path(sys.executable).parent


def test_cantools_monitor_starts_on_our_dbc_and_quits() -> None:
    master, slave = pty.openpty()
    env = dict(os.environ, TERM="xterm", LINES="40", COLUMNS="120")
    process = subprocess.Popen(
        [str(VENV_BIN / "cantools"), "monitor", "-i", "virtual", "-c", "monitor_test",
         str(DEFAULT_DBC_PATH)],
        stdin=slave, stdout=slave, stderr=slave, env=env, close_fds=True,
    )  # fmt: skip
    os.close(slave)
    output = b""
    try:
        deadline = time.monotonic() + 30.0
        while b"Received:" not in output and time.monotonic() < deadline:
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    output += os.read(master, 4096)
                except OSError:  # the program ended and closed the terminal
                    break
            if process.poll() is not None:
                break
        assert b"Received:" in output, output[-2000:]
        assert b"Traceback" not in output
        assert b"Received: 0, Discarded: 0, Errors: 0" in output
        os.write(master, b"q")
        assert process.wait(timeout=10) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
        os.close(master)
