"""Shift records: one JSON line per shift, flushed per shift, readable after SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from harness import P, at_phase, run_faults

from plant_sim.faults import PlantFault
from tcu.records import read_records

REPO = Path(__file__).resolve().parents[2]

_CHILD = """
import sys
from pathlib import Path
from cosim.run import CosimScenario, run_cosim
from plant_sim.nodes import ShiftEvent
shifts = tuple(ShiftEvent(0.1 + 0.8 * k, 2 if k % 2 == 0 else 1) for k in range(200))
run_cosim(CosimScenario(shifts=shifts, duration_s=160.0), record_path=Path(sys.argv[1]))
"""


def test_a_completed_and_an_aborted_shift_are_recorded(tmp_path: Path) -> None:
    path = tmp_path / "shifts.jsonl"
    run_faults(record_path=path)
    start = at_phase(P.TORQUE_REDUCTION, 0.0)
    run_faults(plant=(PlantFault("em_torque_frozen", start),), record_path=path)
    first, second = read_records(path)
    assert first["outcome"] == "completed" and first["from_gear"] == 1
    assert first["target_gear"] == 2 and first["final_gear"] == 2
    assert [name for name, _ in first["phases"]][:5] == [
        "TORQUE_REDUCTION",
        "DISENGAGE",
        "SPEED_SYNC",
        "ENGAGE",
        "TORQUE_RESTORE",
    ]
    assert first["duration_s"] > 0 and set(first["phase_durations_s"]) >= {"ENGAGE"}
    assert second["outcome"] == "old_gear" and "TORQUE_RAMP_TIMEOUT" in second["faults"]


def test_records_survive_sigkill_of_the_service(tmp_path: Path) -> None:
    """A real process running TCU and plant in lockstep is SIGKILLed mid-run; every shift
    finished before the kill is in the file, complete, at most the one in progress lost."""
    path = tmp_path / "shifts.jsonl"
    child = subprocess.Popen(
        [sys.executable, "-c", _CHILD, str(path)],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and child.poll() is None:
            if path.exists() and len(path.read_text().splitlines()) >= 3:
                break
            time.sleep(0.05)  # a real process: poll its output on the wall clock
        assert child.poll() is None, child.stderr.read() if child.stderr else ""
        os.kill(child.pid, signal.SIGKILL)
        child.wait(timeout=10)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait(timeout=10)
        if child.stderr is not None:
            child.stderr.close()
    assert child.returncode == -signal.SIGKILL
    lines = path.read_text().splitlines()
    records = read_records(path)
    assert len(records) >= 3
    assert len(records) >= len(lines) - 1  # at most one torn line
    assert [r["shift"] for r in records] == list(range(1, len(records) + 1))
    for index, record in enumerate(records):
        assert record["target_gear"] == (2 if index % 2 == 0 else 1)
        assert record["outcome"] in ("completed", "old_gear", "safe_neutral", "fault_latched")
