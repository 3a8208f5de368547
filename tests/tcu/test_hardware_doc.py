"""docs/hardware.md's sleeve positions are the calibration's: an actuator built to the doc is
counted as engaged and in neutral by the TCU."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tcu.config import TcuConfig

DOC = (Path(__file__).resolve().parents[2] / "docs" / "hardware.md").read_text(encoding="utf-8")
GEOMETRY = TcuConfig().geometry


def _mm(pattern: str) -> float:
    match = re.search(pattern, " ".join(DOC.split()))
    assert match, pattern
    return float(match.group(1)) * 1e-3


def test_the_engaged_positions_are_the_calibrations_end_stops() -> None:
    assert _mm(r"gear 2 engaged at \+([\d.]+) mm") == pytest.approx(
        GEOMETRY.sleeve_engaged_position_m
    )
    assert _mm(r"gear 1 at -([\d.]+) mm") == pytest.approx(GEOMETRY.sleeve_engaged_position_m)


def test_the_engaged_and_neutral_thresholds_are_the_calibrations() -> None:
    assert _mm(r"engaged from ±([\d.]+) mm") == pytest.approx(GEOMETRY.engaged_threshold_m)
    assert _mm(r"in neutral within ±([\d.]+) mm") == pytest.approx(GEOMETRY.neutral_window_m)
