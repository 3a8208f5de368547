"""Ctrl-C on a terminal and SIGTERM end a parallel `tcu soak` (and `plant-sim experiment`) at
once: every process gone, what finished kept in the results file, a line saying so, and the
same command resumes from there."""

from __future__ import annotations

import json
import os
import pty
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

TCU = str(Path(sys.executable).with_name("tcu"))
PLANT_SIM = str(Path(sys.executable).with_name("plant-sim"))
# generous: the machine may be loaded (bounds hangs, measures nothing)
STARTUP_LIMIT_S = 180.0
EXIT_LIMIT_S = 30.0


def soak_command(results: Path) -> list[str]:
    return [TCU, "soak", "--shifts", "400", "--workers", "2", "--results", str(results)]


def experiment_command(results: Path) -> list[str]:
    # 40 points (a few seconds on 2 cores), so the signal lands mid-sweep, not as it ends
    forces = ",".join(str(force_n) for force_n in range(100, 300, 5))
    command = [PLANT_SIM, "experiment", "force", "--values", forces, "--workers", "2"]
    return [*command, "--results", str(results)]


def ctrl_c_on_a_terminal(command: list[str], results: Path, episodes: int = 1) -> tuple[int, str]:
    """Run ``command`` on a pseudo-terminal, press Ctrl-C once ``episodes`` records are kept;
    its exit status and what the terminal showed."""
    pid, fd = pty.fork()
    if pid == 0:  # the child: the command on the pseudo-terminal
        os.execv(command[0], command)
    try:
        wait_for_episodes(results, episodes)
        os.write(fd, b"\x03")  # Ctrl-C: SIGINT to the terminal's foreground group
        output = b""
        deadline = time.monotonic() + EXIT_LIMIT_S
        while time.monotonic() < deadline:
            try:
                chunk = os.read(fd, 4096)
            except OSError:
                break
            if not chunk:
                break
            output += chunk
        _, status = os.waitpid(pid, 0)
    finally:
        os.close(fd)
    return os.waitstatus_to_exitcode(status), output.decode(errors="replace")


def wait_for_episodes(results: Path, count: int = 1) -> None:
    deadline = time.monotonic() + STARTUP_LIMIT_S
    while not (results.exists() and results.read_text().count("\n") >= count):
        assert time.monotonic() < deadline, "no episode finished"
        time.sleep(0.2)


def processes_running(marker: str) -> list[int]:
    """PIDs whose command line names ``marker`` (the test's own results file)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if marker in cmdline:
            found.append(int(entry.name))
    return found


def kept_episodes(results: Path) -> int:
    lines = results.read_text().splitlines()
    assert all(json.loads(line) for line in lines)  # every kept line is a whole record
    return len(lines)


def assert_all_gone(marker: str) -> None:
    deadline = time.monotonic() + EXIT_LIMIT_S
    while processes_running(marker):
        assert time.monotonic() < deadline, f"left running: {processes_running(marker)}"
        time.sleep(0.2)


def test_sigterm_stops_every_worker_and_keeps_what_finished(tmp_path: Path) -> None:
    results = tmp_path / "term.jsonl"
    process = subprocess.Popen(
        soak_command(results), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    wait_for_episodes(results)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=EXIT_LIMIT_S)
    assert process.returncode == 143
    assert_all_gone(str(results))
    kept = kept_episodes(results)
    assert f"interrupted: {kept} episodes kept in {results}" in err
    assert "Traceback" not in err


def test_sigterm_stops_a_parallel_experiment_and_says_what_it_kept(tmp_path: Path) -> None:
    results = tmp_path / "force.jsonl"
    process = subprocess.Popen(
        experiment_command(results), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    wait_for_episodes(results)
    process.send_signal(signal.SIGTERM)
    _, err = process.communicate(timeout=EXIT_LIMIT_S)
    finished = process.returncode == 0 or (
        # ended just as the signal came: the default action, after the command's own handler
        process.returncode == -signal.SIGTERM and "interrupted" not in err
    )
    if finished:
        pytest.skip("the sweep finished before the signal")  # a fast machine: nothing to see
    assert process.returncode == 143
    assert_all_gone(str(results))
    assert f"interrupted: {kept_episodes(results)} points kept in {results}" in err
    assert "Traceback" not in err


def test_ctrl_c_on_a_terminal_stops_the_soak_and_the_same_command_resumes(
    tmp_path: Path,
) -> None:
    results = tmp_path / "tty.jsonl"
    status, text = ctrl_c_on_a_terminal(soak_command(results), results, episodes=3)
    assert status == 130
    assert_all_gone(str(results))
    kept = kept_episodes(results)
    assert f"interrupted: {kept} episodes kept in {results}" in text
    assert "Traceback" not in text
    # the same command, cut short to one episode more: what was kept is taken, not run again
    # (the two workers may have left a gap or two behind the last kept episode)
    before = results.read_text()
    resumed = subprocess.run(
        [*soak_command(results)[:3], str(4 * (kept + 1)), *soak_command(results)[4:], "--json"],
        capture_output=True,
        text=True,
        timeout=STARTUP_LIMIT_S,
    )
    summary = json.loads(resumed.stdout)
    assert summary["shifts"] == 4 * (kept + 1)
    assert results.read_text().startswith(before)
    assert kept_episodes(results) - kept <= 3 < kept + 1


def test_ctrl_c_on_a_terminal_stops_a_parallel_experiment_and_says_what_it_kept(
    tmp_path: Path,
) -> None:
    results = tmp_path / "tty-force.jsonl"
    status, text = ctrl_c_on_a_terminal(experiment_command(results), results)
    if status == 0:
        pytest.skip("the sweep finished before the signal")  # a fast machine: nothing to see
    assert status == 130, text
    assert_all_gone(str(results))
    assert f"interrupted: {kept_episodes(results)} points kept in {results}" in text
    assert "Traceback" not in text


@pytest.fixture(autouse=True)
def _no_strays(tmp_path: Path) -> None:
    yield  # type: ignore[misc]
    for pid in processes_running(str(tmp_path)):
        os.kill(pid, signal.SIGKILL)
