"""The same scenario as :func:`cosim.run.run_cosim`, without a bus: the TCU core and the plant
coupled directly through their I/O types, tick by tick (1 ms).

This is the reference the bus runs are compared against. With ``bus_timing=True`` (default)
it reproduces when and how values travel on the bus: each side sees the other's values one tick
late (the lockstep transport delay), each message only in the ticks its DBC cycle time sends it
(SAC_Status, TSM_Speeds and TCU_ShiftCmd every 1 ms, INV_Status and TCU_MotorCmd every 5 ms,
the VCU messages every 10 ms), each value rounded and clamped as the DBC encodes it (1 µm,
0.05 rad/s, 0.01 N·m, 0.1 N, ...), and the TCU's commands only once every input has arrived.
What remains between this run and the bus run is E2E and supervision, which have nothing to
catch in a fault-free run.

With ``bus_timing=False`` the two are coupled ideally (no delay, every value every tick): the
engagement then starts from a different residual speed difference and tooth phase, and the
synchronizer's response to those is strongly nonlinear, so its KPIs are not a 5 % reference.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Protocol, TypeVar

from can_io.codec import Codec
from can_io.contract import number_signals, signal_values
from cosim.run import CosimScenario, with_strategy
from plant_sim.driver import metric_config
from plant_sim.metrics import ShiftMetrics, compute_metrics
from plant_sim.nodes import ShiftEvent, TraceRecorder, driver_torque_at, request_at
from plant_sim.params import PlantParams, load_params
from plant_sim.plant import Plant, PlantInputs, PlantOutputs
from tcu.config import TcuConfig
from tcu.core import TcuCore
from tcu.types import (
    ActuatorState,
    InverterState,
    ShiftPhase,
    ShiftRequest,
    TcuInputs,
    TcuOutputs,
)

TICK_S = 0.001
_T = TypeVar("_T", PlantOutputs, TcuOutputs)
_PLANT_MESSAGES = ("SAC_Status", "INV_Status", "TSM_Speeds", "VCU_Request", "VCU_Vehicle")
_TCU_MESSAGES = ("TCU_ShiftCmd", "TCU_MotorCmd")
_NO_COMMAND = PlantInputs()  # actuator disabled, motor off: what the plant does before commands
_NO_NUMBERS = ("VCU_Request",)  # its one number, the driver's demand, is the scenario's


@dataclass
class OfflineResult:
    phases: list[tuple[float, ShiftPhase]]
    shifts: list[tuple[float, int, ShiftMetrics]]
    recorder: TraceRecorder


def _cycle_ticks(codec: Codec, message_name: str) -> int:
    cycle_s = codec.message(message_name).cycle_time_s
    assert cycle_s is not None, f"{message_name} has no cycle time"
    return max(1, round(cycle_s / TICK_S))


def on_the_bus(codec: Codec, message_name: str, signals: dict[str, float]) -> dict[str, float]:
    """``signals`` of ``message_name`` as the DBC carries them (rounded to each signal's
    resolution, clamped to its range)."""
    carried = codec.as_carried(message_name, signals)
    return {name: float(carried[name]) for name in signals}


def _as_encoded(codec: Codec, message_name: str, fields: dict[str, str], values: _T) -> _T:
    """``values`` with the fields that ``message_name`` carries as the DBC carries them."""
    if not fields:
        return values
    received = on_the_bus(codec, message_name, signal_values(fields, values))
    changes: dict[str, Any] = {field: received[signal] for signal, field in fields.items()}
    return replace(values, **changes)


class RequestPlan(Protocol):
    """Shift requests that react to the TCU (the healthy soak's driver): what the VCU sends
    in VCU_Request at a time, told what the TCU answered in every tick, and when to stop."""

    def request_at(self, time_s: float) -> int: ...

    def observe(self, now_s: float, outputs: TcuOutputs) -> None: ...

    @property
    def done(self) -> bool: ...

    @property
    def events(self) -> list[ShiftEvent]: ...


def _tcu_inputs(
    seen: dict[str, tuple[float, PlantOutputs]],
    scenario: CosimScenario,
    driver_torque_nm: Callable[[float], float],
    now_s: float,
    plan: RequestPlan | None = None,
) -> TcuInputs:
    sac = seen["SAC_Status"][1]
    inv = seen["INV_Status"][1]
    tsm = seen["TSM_Speeds"][1]
    request_time_s, _ = seen["VCU_Request"]
    request = (
        plan.request_at(request_time_s) if plan else request_at(scenario.shifts, request_time_s)
    )
    vehicle = seen["VCU_Vehicle"][1]
    return TcuInputs(
        time_s=now_s,
        sleeve_position_m=sac.sleeve_position_m,
        sleeve_velocity_m_s=sac.sleeve_velocity_m_s,
        shift_force_actual_n=sac.shift_force_actual_n,
        actuator_state=ActuatorState.ACTIVE,
        actuator_valid=True,
        motor_speed_rad_s=inv.motor_speed_rad_s,
        motor_torque_nm=inv.motor_torque_nm,
        inverter_state=InverterState.TORQUE,
        inverter_valid=True,
        output_shaft_speed_rad_s=tsm.output_shaft_speed_rad_s,
        speed_valid=True,
        driver_torque_demand_nm=driver_torque_nm(request_time_s),
        shift_request=ShiftRequest(request),
        vehicle_speed_m_s=vehicle.vehicle_speed_m_s,
        vehicle_accel_m_s2=vehicle.vehicle_accel_m_s2,
        vehicle_valid=True,
        # sent one tick before it is seen (the lockstep transport delay): fresh at age 0
        actuator_age_s=max(0.0, now_s - seen["SAC_Status"][0] - TICK_S),
        inverter_age_s=max(0.0, now_s - seen["INV_Status"][0] - TICK_S),
    )


def _plant_inputs(shift: TcuOutputs | None, motor: TcuOutputs | None) -> PlantInputs:
    return PlantInputs(
        shift_force_request_n=(
            shift.shift_force_request_n if shift and shift.shift_actuator_enable else 0.0
        ),
        shift_actuator_enable=bool(shift and shift.shift_actuator_enable),
        motor_mode=int(motor.motor_mode) if motor else _NO_COMMAND.motor_mode,
        motor_torque_request_nm=motor.motor_torque_request_nm if motor else 0.0,
        motor_speed_request_rad_s=motor.motor_speed_request_rad_s if motor else 0.0,
    )


def run_offline(
    scenario: CosimScenario,
    calibration: TcuConfig | None = None,
    plant_params: PlantParams | None = None,
    *,
    bus_timing: bool = True,
    plan: RequestPlan | None = None,
    idle_dog_phase_fraction: float = 0.0,
) -> OfflineResult:
    """Run ``scenario`` with the TCU core and the plant coupled directly (no CAN).

    ``plan``: shift requests that react to the TCU instead of ``scenario.shifts`` (the run
    ends early once the plan is done; ``shifts`` are then the plan's requests).
    ``idle_dog_phase_fraction``: where the idle gear's dog teeth stand at the start
    (:class:`plant_sim.plant.Plant`)."""
    codec = Codec()
    # each message's plain numbers, by the field of PlantOutputs / TcuOutputs they come from
    plant_numbers = {
        name: {} if name in _NO_NUMBERS else number_signals(codec, name) for name in _PLANT_MESSAGES
    }
    tcu_numbers = {name: number_signals(codec, name) for name in _TCU_MESSAGES}
    params = plant_params or load_params()
    core = TcuCore(with_strategy(calibration or TcuConfig(), scenario.strategy))
    plant = Plant(
        params,
        synchronizer=scenario.synchronizer,
        initial_gear=scenario.initial_gear,
        vehicle_speed_m_s=scenario.vehicle_speed_m_s,
        motor_torque_nm=scenario.driver_torque_nm,
        idle_dog_phase_fraction=idle_dog_phase_fraction,
    )

    def driver_nm(time_s: float) -> float:
        """The driver's demand as VCU_Request carries it at ``time_s``."""
        demand = driver_torque_at(scenario.driver_torque_nm, scenario.torque_steps, time_s)
        return on_the_bus(codec, "VCU_Request", {"DriverTorqueDemand_Nm": demand})[
            "DriverTorqueDemand_Nm"
        ]

    plant_cycles = {name: _cycle_ticks(codec, name) for name in _PLANT_MESSAGES}
    tcu_cycles = {name: _cycle_ticks(codec, name) for name in _TCU_MESSAGES}
    recorder = TraceRecorder()
    phases: list[tuple[float, ShiftPhase]] = []
    outputs = plant.outputs()
    # what each side has received so far: message -> (send time, values)
    tcu_seen: dict[str, tuple[float, PlantOutputs]] = {}
    plant_seen: dict[str, TcuOutputs] = {}
    in_flight_to_tcu: dict[str, tuple[float, PlantOutputs]] = {}
    in_flight_to_plant: dict[str, TcuOutputs] = {}
    in_flight_to_plant_previous: dict[str, TcuOutputs] = {}
    commands_from: int | None = None
    ticks = round(scenario.duration_s / TICK_S)
    for k in range(ticks):
        now_s = k * TICK_S
        # --- the TCU's tick: what the plant sent in the previous tick has arrived
        if bus_timing:
            tcu_seen.update(in_flight_to_tcu)
            in_flight_to_tcu = {}
        else:
            tcu_seen = {name: (now_s, outputs) for name in _PLANT_MESSAGES}
        if len(tcu_seen) == len(_PLANT_MESSAGES):
            commands = core.step(_tcu_inputs(tcu_seen, scenario, driver_nm, now_s, plan), TICK_S)
            if commands_from is None:
                commands_from = k
            if plan is not None:
                plan.observe(now_s, commands)
        else:
            commands = None  # INIT: no valid inputs yet, no command frames
        if commands is not None and (not phases or phases[-1][1] is not commands.phase):
            phases.append((now_s, commands.phase))
        if commands is not None and commands_from is not None:
            for name, cycle in tcu_cycles.items():
                if not bus_timing:
                    plant_seen[name] = commands
                elif (k - commands_from) % cycle == 0:
                    in_flight_to_plant[name] = _as_encoded(codec, name, tcu_numbers[name], commands)
        # --- the plant's tick: what the TCU sent in the previous tick has arrived
        if bus_timing:
            plant_seen.update(in_flight_to_plant_previous)
        inputs = _plant_inputs(plant_seen.get("TCU_ShiftCmd"), plant_seen.get("TCU_MotorCmd"))
        if k == 0:
            plant.apply_inputs(inputs)
            outputs = plant.outputs()
        else:
            outputs = plant.step(inputs, TICK_S)
        recorder.append(outputs)
        for name, cycle in plant_cycles.items():
            if k % cycle == 0:
                encoded = _as_encoded(codec, name, plant_numbers[name], outputs)
                in_flight_to_tcu[name] = (now_s, encoded)
        in_flight_to_plant_previous, in_flight_to_plant = in_flight_to_plant, {}
        if plan is not None and plan.done:
            break
    shifts: list[tuple[float, int, ShiftMetrics]] = []
    events = list(plan.events if plan is not None else scenario.shifts)
    config = metric_config(params)
    for index, event in enumerate(events):
        end_s = events[index + 1].at_s if index + 1 < len(events) else plant.time_s
        trace = recorder.trace(event.at_s, end_s)
        if len(trace.time_s) >= 10:
            shifts.append((event.at_s, event.gear, compute_metrics(trace, event.gear, config)))
    return OfflineResult(phases=phases, shifts=shifts, recorder=recorder)
