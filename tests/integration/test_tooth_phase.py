"""Whole shifts from every tooth phase: the TCU's handling of where the teeth meet.

The idle gear's dog teeth (with its ring) start a fraction of a tooth pitch behind the sleeve
teeth; the shift then meets the synchronizer at a tooth phase set by that fraction, so the
sweep 0..1 covers every phase once. At the TCU's residual each engagement must complete: a
butt is resolved, never a fault.
"""

from __future__ import annotations

import dataclasses

import pytest

from cosim.offline import run_offline
from cosim.run import CosimScenario
from tcu.types import ShiftPhase

PHASES = [round(0.05 * k, 2) for k in range(20)]  # 0 .. 0.95; 1.0 is phase 0 again


@pytest.mark.parametrize("downshift", [False, True], ids=["up", "down"])
@pytest.mark.parametrize("synchronizer", ["spring", "cone"])
@pytest.mark.parametrize("phase", PHASES)
def test_the_engagement_completes_from_every_tooth_phase(
    phase: float, synchronizer: str, downshift: bool
) -> None:
    single = CosimScenario.single_shift(downshift=downshift, synchronizer=synchronizer)
    scenario = dataclasses.replace(single, duration_s=2.0)  # the cone's downshift is slow
    result = run_offline(scenario, idle_dog_phase_fraction=phase)
    ((_, gear, metrics),) = result.shifts
    phases = [p for _, p in result.phases]
    assert metrics.engaged, phases
    assert phases[-1] is ShiftPhase.IN_GEAR, phases
    assert ShiftPhase.SAFE_NEUTRAL not in phases
    engage_entries = sum(1 for p in phases if p is ShiftPhase.ENGAGE)
    assert engage_entries == 1, f"engagement retried: {phases}"
    last = result.recorder.last()
    assert last is not None and last.engaged_gear == gear
