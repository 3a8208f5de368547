"""The same scenario as :func:`cosim.run.run_cosim`, without a bus: the TCU core and the plant
coupled directly through their I/O types every 1 ms.

This is the reference the bus runs are compared against. What the bus adds, and this run
does not have: one tick (1 ms) of transport delay each way, the DBC cycle times (the motor
command and status every 5 ms, the VCU every 10 ms), and the signal resolution of the DBC.
"""

from __future__ import annotations

from dataclasses import dataclass

from cosim.run import CosimScenario, with_strategy
from plant_sim.driver import metric_config
from plant_sim.metrics import ShiftMetrics, compute_metrics
from plant_sim.nodes import TraceRecorder
from plant_sim.params import PlantParams, load_params
from plant_sim.plant import Plant, PlantInputs, PlantOutputs
from tcu.config import TcuConfig
from tcu.core import TcuCore
from tcu.types import ActuatorState, InverterState, ShiftPhase, ShiftRequest, TcuInputs

TICK_S = 0.001


@dataclass
class OfflineResult:
    phases: list[tuple[float, ShiftPhase]]
    shifts: list[tuple[float, int, ShiftMetrics]]
    recorder: TraceRecorder


def _tcu_inputs(out: PlantOutputs, scenario: CosimScenario, now_s: float) -> TcuInputs:
    request = 0
    for event in scenario.shifts:
        if event.at_s <= now_s:
            request = event.gear
    return TcuInputs(
        time_s=now_s,
        sleeve_position_m=out.sleeve_position_m,
        sleeve_velocity_m_s=out.sleeve_velocity_m_s,
        shift_force_actual_n=out.shift_force_actual_n,
        actuator_state=ActuatorState.ACTIVE,
        actuator_valid=True,
        motor_speed_rad_s=out.motor_speed_rad_s,
        motor_torque_nm=out.motor_torque_nm,
        inverter_state=InverterState.TORQUE,
        inverter_valid=True,
        output_shaft_speed_rad_s=out.output_shaft_speed_rad_s,
        speed_valid=True,
        driver_torque_demand_nm=scenario.driver_torque_nm,
        shift_request=ShiftRequest(request),
        vehicle_speed_m_s=out.vehicle_speed_m_s,
        vehicle_accel_m_s2=out.vehicle_accel_m_s2,
        vehicle_valid=True,
    )


def run_offline(
    scenario: CosimScenario,
    calibration: TcuConfig | None = None,
    plant_params: PlantParams | None = None,
) -> OfflineResult:
    """Run ``scenario`` with the TCU core and the plant coupled directly (no CAN)."""
    params = plant_params or load_params()
    core = TcuCore(with_strategy(calibration or TcuConfig(), scenario.strategy))
    plant = Plant(
        params,
        synchronizer=scenario.synchronizer,
        initial_gear=scenario.initial_gear,
        vehicle_speed_m_s=scenario.vehicle_speed_m_s,
        motor_torque_nm=scenario.driver_torque_nm,
    )
    recorder = TraceRecorder()
    phases: list[tuple[float, ShiftPhase]] = []
    outputs = plant.outputs()
    ticks = round(scenario.duration_s / TICK_S)
    for k in range(ticks):
        now_s = k * TICK_S
        commands = core.step(_tcu_inputs(outputs, scenario, now_s), TICK_S)
        if not phases or phases[-1][1] is not commands.phase:
            phases.append((now_s, commands.phase))
        outputs = plant.step(
            PlantInputs(
                shift_force_request_n=commands.shift_force_request_n,
                shift_actuator_enable=commands.shift_actuator_enable,
                motor_mode=int(commands.motor_mode),
                motor_torque_request_nm=commands.motor_torque_request_nm,
                motor_speed_request_rad_s=commands.motor_speed_request_rad_s,
            ),
            TICK_S,
        )
        recorder.append(outputs)
    shifts: list[tuple[float, int, ShiftMetrics]] = []
    events = list(scenario.shifts)
    config = metric_config(params)
    for index, event in enumerate(events):
        end_s = events[index + 1].at_s if index + 1 < len(events) else scenario.duration_s
        trace = recorder.trace(event.at_s, end_s)
        if len(trace.time_s) >= 10:
            shifts.append((event.at_s, event.gear, compute_metrics(trace, event.gear, config)))
    return OfflineResult(phases=phases, shifts=shifts, recorder=recorder)
