"""The simulated shift actuator's side of the safety contract (docs/hardware.md): SAFE_STOP on
the TCU's silence, and out of it again on the commands of a TCU that starts afresh."""

from __future__ import annotations

from can_io.codec import Codec
from can_io.contract import ActuatorState
from plant_sim.nodes import DriveScenario, PlantNodes
from plant_sim.params import load_params
from plant_sim.plant import Plant

DT_S = 0.001


def _nodes() -> tuple[Codec, PlantNodes]:
    codec = Codec()
    plant = Plant(load_params(), "spring", initial_gear=1, vehicle_speed_m_s=8.0)
    return codec, PlantNodes(codec, plant, DriveScenario(), record=False)


def _command(codec: Codec, counter: int):  # type: ignore[no-untyped-def]
    values = {"ShiftActuatorEnable": 0, "ShiftForceRequest_N": 0.0}
    return codec.encode("TCU_ShiftCmd", values, counter=counter % 16)


def test_a_restarted_tcus_commands_take_the_actuator_out_of_safe_stop() -> None:
    codec, nodes = _nodes()
    now_s = 0.0
    for tick in range(50):  # the first TCU, counting from 7
        nodes.receive([_command(codec, 7 + tick)], now_s)
        nodes.tick(now_s, DT_S)
        now_s += DT_S
    assert nodes.actuator_state == ActuatorState.READY
    for _ in range(40):  # it dies: silence beyond the 10 ms command timeout
        nodes.tick(now_s, DT_S)
        now_s += DT_S
    assert nodes.actuator_state == ActuatorState.SAFE_STOP
    states = []
    for tick in range(20):  # the restarted TCU, its counter from 0 again
        nodes.receive([_command(codec, tick)], now_s)
        nodes.tick(now_s, DT_S)
        states.append(nodes.actuator_state)
        now_s += DT_S
    # out of SAFE_STOP within a few frames, well inside the TCU's start-up wait
    assert ActuatorState.SAFE_STOP not in states[5:]
    assert states[-1] == ActuatorState.READY


def test_the_actuator_starts_in_init_and_is_ready_with_a_valid_position_before_any_command() -> (
    None
):
    codec, nodes = _nodes()
    assert nodes.actuator_state == ActuatorState.INIT
    frames = nodes.tick(0.0, DT_S)
    status = [f for f in frames if f.arbitration_id == codec.message("SAC_Status").frame_id]
    assert status and codec.decode_payload("SAC_Status", status[0].data)["ActuatorState"] == 1
    for tick in range(1, 30):  # no TCU yet: no force, and no SAFE_STOP for a silence never broken
        nodes.tick(tick * DT_S, DT_S)
        assert nodes.actuator_state == ActuatorState.READY
