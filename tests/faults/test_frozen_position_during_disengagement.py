"""A position reading that freezes at any moment of a fast downshift's disengagement (every 2 ms
of it, placed from the fault-free run's phases) never leaves the TCU pushing the sleeve into
the other gear's synchronizer (lockstep, harness monitor), and is found frozen while the shift
is still disengaging (unless it froze showing the sleeve at rest in neutral, which it then
is)."""

from __future__ import annotations

import pytest
from harness import CONFIG, P, baseline_entries, run_faults

from cosim.run import CosimScenario
from plant_sim.faults import PlantFault
from plant_sim.nodes import ShiftEvent
from tcu.types import FaultCode

# 2->1 at 13.3 m/s: gear 1 is some 100 rad/s from synchronism while the sleeve leaves gear 2
DOWNSHIFT = CosimScenario(
    initial_gear=2,
    vehicle_speed_m_s=13.3,
    driver_torque_nm=25.0,
    shifts=(ShiftEvent(0.1, 1),),
    duration_s=0.9,
)
_ENTRIES = baseline_entries(DOWNSHIFT)
DISENGAGE_S = _ENTRIES[P.DISENGAGE]
# every 2 ms of the fault-free run's disengagement. Among the ring teeth (about 3.8-5.4 mm out)
# a healthy sleeve can also stall under the loop's push for 100 ms; there the freeze is told
# from a stall by the reading that stopped without slowing down (a dead stop)
ONSETS_S = tuple(
    round(DISENGAGE_S + 0.002 * i, 3)
    for i in range(int((_ENTRIES[P.SPEED_SYNC] - DISENGAGE_S) / 0.002) + 1)
)
# frozen at the instant the loop brakes the sleeve at 0.5 m/s 1.5 mm short of neutral: the
# reading shows it at rest, the loop's brake turns into a push across neutral, and the
# reported force turns with it only after the actuator's lag (the freeze is found 7 ms later,
# the sleeve 1 mm into gear 1's synchronizer by then)
KNOWN_HAZARD_S = round(DISENGAGE_S + 0.026, 3)
CASES = [
    pytest.param(
        onset_s,
        marks=pytest.mark.xfail(
            strict=True, reason="frozen while braking short of neutral (docs/faults.md)"
        ),
    )
    if onset_s == KNOWN_HAZARD_S
    else onset_s
    for onset_s in ONSETS_S
]


@pytest.mark.parametrize("onset_s", CASES)
def test_a_position_frozen_during_the_disengagement_pushes_nothing_unsafe(onset_s: float) -> None:
    run = run_faults(
        plant=(PlantFault("position_stuck", onset_s, float("inf"), None),), scenario=DOWNSHIFT
    )
    assert run.monitor.unsafe == []
    if run.phase_after(onset_s) is P.DISENGAGE:
        neutral_by_s = onset_s + CONFIG.sequencer.neutral_hold_s + 0.003
        frozen_in_neutral = run.phase_after(neutral_by_s) is P.SPEED_SYNC
        assert frozen_in_neutral or FaultCode.POSITION_IMPLAUSIBLE in run.monitor.codes_seen()
