"""What the co-simulation puts out for each single-shift case is what it put out before: every
frame of its candump log (time, identifier, data, direction, in order) and every KPI, against
``single_shift_outputs.json`` beside this file.

A refactoring must leave all of it unchanged. A change that means to alter the shift
regenerates the file on purpose and says so in its commit::

    .venv/bin/python tests/integration/test_single_shift_outputs.py --write
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

import pytest

from cosim.run import CosimScenario, run_cosim
from tcu.config import STRATEGY_NAMES

EXPECTED_PATH = Path(__file__).with_name("single_shift_outputs.json")
CASES = [
    f"{direction}-{synchronizer}-{strategy}"
    for direction in ("up", "down")
    for synchronizer in ("spring", "cone")
    for strategy in STRATEGY_NAMES
]


def outputs(case: str, directory: Path) -> dict[str, object]:
    """The case's frames (their count and digest) and its phases and KPIs, each number as
    ``repr`` writes it (exact, NaN included)."""
    direction, synchronizer, strategy = case.split("-", 2)
    scenario = CosimScenario.single_shift(
        downshift=direction == "down", synchronizer=synchronizer, strategy=strategy
    )
    log = directory / f"{case}.log"
    result = run_cosim(scenario, log_path=log)
    # "(time) channel frame direction": the channel is a fresh name per run
    frames = [
        " ".join(field for index, field in enumerate(line.split(" ")) if index != 1)
        for line in log.read_text().splitlines()
        if line
    ]
    return {
        "frames": len(frames),
        "frames_sha256": hashlib.sha256("\n".join(frames).encode()).hexdigest(),
        "phases": [f"{change.time_s!r} {change.phase.name}" for change in result.phases],
        "shifts": [
            {key: repr(value) for key, value in shift.metrics.as_dict().items()}
            for shift in result.shifts
        ],
    }


@pytest.fixture(scope="module")
def expected() -> dict[str, dict[str, object]]:
    return json.loads(EXPECTED_PATH.read_text())


def test_every_case_has_its_expected_outputs(expected: dict[str, object]) -> None:
    assert sorted(expected) == sorted(CASES)


@pytest.mark.parametrize("case", CASES)
def test_the_single_shift_puts_out_what_it_did(
    case: str, expected: dict[str, dict[str, object]], tmp_path: Path
) -> None:
    ours = outputs(case, tmp_path)
    theirs = expected[case]
    assert ours["phases"] == theirs["phases"]
    assert ours["shifts"] == theirs["shifts"]
    assert (ours["frames"], ours["frames_sha256"]) == (theirs["frames"], theirs["frames_sha256"])


def _write() -> None:
    with tempfile.TemporaryDirectory() as directory:
        table = {case: outputs(case, Path(directory)) for case in CASES}
    EXPECTED_PATH.write_text(json.dumps(table, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(table)} cases to {EXPECTED_PATH}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--write"]:
        sys.exit(f"usage: {sys.argv[0]} --write  (regenerates {EXPECTED_PATH.name} on purpose)")
    _write()
