"""A TCU tick that comes late in real time, shorter than the actuator's command timeout, costs
the shift nothing: the tick gets the frames of the periods it missed and the whole time since
the last one (the node runtime stamps a tick with the time it runs at,
tests/can_io/test_node_runtime.py). Stamped as if on time instead (one period's dt, several
periods' travel in the readings), stalls of 5 and 7 ms latched POSITION_IMPLAUSIBLE in 2 and 4
of 12 such shifts when this was measured. A stall as long as the timeout drops the actuator to
SAFE_STOP, as the safety contract says."""

from __future__ import annotations

import pytest

from can_io.codec import Codec
from plant_sim.nodes import DriveScenario, PlantNodes, ShiftEvent
from plant_sim.params import load_params
from plant_sim.plant import Plant
from tcu.config import TcuConfig
from tcu.node import TcuNode
from tcu.types import FaultCode, ShiftPhase

CODEC = Codec()
PERIOD_S = 0.001


def _upshift_with_a_late_tick(phase: ShiftPhase, ticks_into_phase: int, stall_ms: int) -> TcuNode:
    """TCU and plant frame to frame (one tick of delay), the plant every 1 ms; the TCU misses
    ``stall_ms`` ticks ``ticks_into_phase`` ticks after entering ``phase``, then runs with all
    the frames that came meanwhile, at the time it runs and with the time since its last tick."""
    plant = Plant(load_params(), vehicle_speed_m_s=8.0, motor_torque_nm=40.0)
    plant_nodes = PlantNodes(CODEC, plant, DriveScenario(shifts=(ShiftEvent(0.2, 2),)))
    tcu = TcuNode(CODEC, TcuConfig())
    waiting: list = []
    last_s: float | None = None
    in_phase = 0
    resume_at: int | None = None
    for step in range(2500):
        now_s = step * PERIOD_S
        waiting += plant_nodes.tick(now_s, 0.0 if step == 0 else PERIOD_S)
        if tcu.phase is phase:
            in_phase += 1
            if resume_at is None and in_phase > ticks_into_phase:
                resume_at = step + stall_ms
        if resume_at is not None and step < resume_at:
            continue  # the TCU's process does not get the CPU: frames pile up
        dt_s = PERIOD_S if last_s is None else now_s - last_s
        last_s = now_s
        tcu.receive(waiting, now_s)
        waiting = []
        plant_nodes.receive(tcu.tick(now_s, dt_s), now_s)
    return tcu


@pytest.mark.parametrize(
    ("phase", "ticks_into_phase"),
    [
        (ShiftPhase.DISENGAGE, 0),
        (ShiftPhase.SPEED_SYNC, 5),
        (ShiftPhase.ENGAGE, 0),
        (ShiftPhase.ENGAGE, 20),
    ],
)
@pytest.mark.parametrize("stall_ms", [5, 7])
def test_a_tick_late_by_less_than_the_actuator_timeout_costs_the_shift_nothing(
    phase: ShiftPhase, ticks_into_phase: int, stall_ms: int
) -> None:
    outputs = _upshift_with_a_late_tick(phase, ticks_into_phase, stall_ms).last_outputs
    assert outputs is not None
    assert (outputs.phase, outputs.fault_code, outputs.shift_count) == (
        ShiftPhase.IN_GEAR,
        FaultCode.NONE,
        1,
    )


def test_a_tick_as_late_as_the_actuator_timeout_drops_the_actuator_to_its_safe_stop() -> None:
    outputs = _upshift_with_a_late_tick(ShiftPhase.SPEED_SYNC, 5, 12).last_outputs
    assert outputs is not None
    assert outputs.phase is ShiftPhase.SAFE_NEUTRAL
    assert outputs.fault_code is FaultCode.ACTUATOR_REPORTED_FAULT
