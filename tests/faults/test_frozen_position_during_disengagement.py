"""A position reading that freezes at any moment of a fast downshift's disengagement never
leaves the TCU pushing the sleeve into the other gear's synchronizer (lockstep, harness
monitor), and is found frozen while the shift is still disengaging (unless it froze showing
the sleeve at rest in neutral, which it then is)."""

from __future__ import annotations

import pytest
from harness import CONFIG, P, run_faults

from cosim.run import CosimScenario
from plant_sim.faults import PlantFault
from plant_sim.nodes import ShiftEvent
from tcu.types import FaultCode

# 2->1 at 13.3 m/s: the sleeve is kicked out of gear 2 and crosses neutral fast, and gear 1
# is some 100 rad/s from synchronism
DOWNSHIFT = CosimScenario(
    initial_gear=2,
    vehicle_speed_m_s=13.3,
    driver_torque_nm=25.0,
    shifts=(ShiftEvent(0.1, 1),),
    duration_s=0.6,
)
# among the ring teeth (about 3.8-5.4 mm out, onsets 0.14 and 0.145 s) a healthy sleeve that
# has broken away can also stall under the loop's push for 100 ms; there the freeze is told
# from a stall by the reading that stopped without slowing down (a dead stop)
ONSETS_S = tuple(round(0.12 + 0.005 * i, 3) for i in range(17))


@pytest.mark.parametrize("onset_s", ONSETS_S)
def test_a_position_frozen_during_the_disengagement_pushes_nothing_unsafe(onset_s: float) -> None:
    run = run_faults(
        plant=(PlantFault("position_stuck", onset_s, float("inf"), None),), scenario=DOWNSHIFT
    )
    assert run.monitor.unsafe == []
    if run.phase_after(onset_s) is P.DISENGAGE:
        neutral_by_s = onset_s + CONFIG.sequencer.neutral_hold_s + 0.003
        frozen_in_neutral = run.phase_after(neutral_by_s) is P.SPEED_SYNC
        assert frozen_in_neutral or FaultCode.POSITION_IMPLAUSIBLE in run.monitor.codes_seen()
