"""Soak: random shifts with random catalogue faults (tests/faults/soak.py).

CI runs ``SOAK_CI_SHIFTS`` shifts; the full count is the ``slow`` test, run only when asked
for: ``SOAK_SHIFTS=2000 .venv/bin/pytest -m slow tests/faults/test_soak.py`` or directly
``.venv/bin/python tests/faults/soak.py --shifts 2000 --seed 1``.
"""

from __future__ import annotations

import os

import pytest
from soak import soak

SOAK_CI_SHIFTS = 12


def _check(shifts: int, seed: int) -> None:
    summary = soak(shifts, seed)
    report = summary.as_dict()
    assert summary.shifts == shifts
    assert summary.unhandled_exceptions == 0, report["failures"]
    assert summary.unsafe_shifts == 0, report["failures"]
    assert summary.undocumented == 0, report["failures"]
    assert summary.completed + summary.documented_reaction == shifts


def test_soak_ci_count() -> None:
    _check(SOAK_CI_SHIFTS, seed=7)


@pytest.mark.slow
@pytest.mark.timeout(7200)
def test_soak_full_count() -> None:
    if "SOAK_SHIFTS" not in os.environ:
        pytest.skip("full soak (about 6 min per 1000 shifts): run with SOAK_SHIFTS=2000")
    _check(int(os.environ.get("SOAK_SHIFTS", "2000")), seed=int(os.environ.get("SOAK_SEED", "1")))
