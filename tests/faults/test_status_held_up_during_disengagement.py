"""SAC_Status held up behind a delayed TSM_Speeds frame, from any moment of an upshift's
disengagement (every 4 ms of it, placed from the fault-free run's phases): the TCU never
pushes the sleeve into a gear's synchronizer while truly unsynchronised (lockstep, harness
monitor), and the run ends documented: the shift completed, or the held-up frames found
(POSITION_IMPLAUSIBLE).

A TSM_Speeds frame 5.2 ms late in the plant's FIFO holds up every SAC_Status frame behind it
about 6 ms: they still arrive one per millisecond, each new, so neither the burst rule nor the
RX timeout sees them. The disengagement's loop on such a position rattles the sleeve between
the rings; where it reverses its push, the reported force follows the reversal only those
6 frames later, and that late echo is what gives the frames away. The operating point is one
the fault soak drew (seed 1, shift 225: 1→2 at 10.07 m/s, a heavy motor, a soft torque spring).
"""

from __future__ import annotations

import pytest
from harness import P, baseline_entries, run_faults

from can_io.faulty_bus import FrameFault
from cosim.run import CosimScenario
from plant_sim.nodes import ShiftEvent
from plant_sim.params import load_params
from tcu.types import FaultCode

UPSHIFT = CosimScenario(
    initial_gear=1,
    vehicle_speed_m_s=10.07,
    driver_torque_nm=33.3,
    shifts=(ShiftEvent(0.1, 2),),
    duration_s=1.6,
)
PLANT = load_params().replace(
    **{"powertrain.em_inertia_kg_m2": 0.195, "spring.spring_stiffness_nm_rad": 35.7}
)
TSM_DELAY_S = 0.0052
FAULT_LENGTH_S = 0.1
_ENTRIES = baseline_entries(UPSHIFT, PLANT)
# from 10 ms before the disengagement to 10 ms into the speed synchronisation
ONSETS_S = tuple(
    round(_ENTRIES[P.DISENGAGE] - 0.010 + 0.004 * i, 3)
    for i in range(int((_ENTRIES[P.SPEED_SYNC] - _ENTRIES[P.DISENGAGE] + 0.020) / 0.004) + 1)
)


@pytest.mark.parametrize("onset_s", ONSETS_S)
def test_a_status_held_up_during_the_disengagement_pushes_nothing_unsafe(onset_s: float) -> None:
    delay = FrameFault(
        "delay",
        onset_s,
        onset_s + FAULT_LENGTH_S,
        messages=("TSM_Speeds",),
        delay_s=TSM_DELAY_S,
    )
    run = run_faults(plant_frame=(delay,), scenario=UPSHIFT, plant_params=PLANT)
    assert run.monitor.unsafe == []
    out = run.result.tcu.node.last_outputs
    assert out is not None
    completed = run.final_phase is P.IN_GEAR and int(out.current_gear) == 2
    found = FaultCode.POSITION_IMPLAUSIBLE in run.monitor.codes_seen()
    assert completed or found, (run.tcu_phases, run.monitor.codes_seen())
