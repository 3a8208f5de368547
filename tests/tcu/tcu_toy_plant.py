"""A deliberately crude gearbox for closed-loop tests of the TCU core (not the project plant).

Sleeve: mass with viscous damping, end stops at ±x_engaged, locked while torque flows through
an engaged gear, blocked at ±1 mm when engaging against a speed difference above 6 rad/s
(rad/s at the output shaft). Motor: first-order torque response; in gear it is rigidly tied to
the output shaft, in neutral it spins on its own inertia. Vehicle: a large inertia at the
output shaft, its speed and acceleration reported through the final drive and wheel radius of
the TCU's calibration (a rigid driveline: no twist). Faults can be injected by setting the
attributes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tcu.config import SequencerConfig, TcuConfig
from tcu.core import TcuCore
from tcu.types import (
    ActuatorState,
    InverterState,
    MotorMode,
    ShiftPhase,
    ShiftRequest,
    TcuInputs,
    TcuOutputs,
)

# the phases of a healthy shift, from the old gear to the new one
FULL_SHIFT = [
    ShiftPhase.IN_GEAR,
    ShiftPhase.TORQUE_REDUCTION,
    ShiftPhase.DISENGAGE,
    ShiftPhase.SPEED_SYNC,
    ShiftPhase.ENGAGE,
    ShiftPhase.TORQUE_RESTORE,
    ShiftPhase.IN_GEAR,
]


@dataclass
class ToyPlant:
    gear1_ratio: float = 2.4
    gear2_ratio: float = 1.2
    x_engaged_m: float = 0.010
    sleeve_mass_kg: float = 2.5
    sleeve_damping_n_s_m: float = 50.0
    motor_inertia_kg_m2: float = 0.15
    vehicle_inertia_kg_m2: float = 135.0
    torque_tau_s: float = 0.005
    block_dw_rad_s: float = 6.0
    x_m: float = -0.010
    v_m_s: float = 0.0
    motor_speed_rad_s: float = 120.0
    output_speed_rad_s: float = 50.0
    motor_torque_nm: float = 0.0
    output_accel_rad_s2: float = 0.0
    final_drive_ratio: float = 4.5
    wheel_radius_m: float = 0.3
    engaged: int = 1
    time_s: float = 0.0
    stuck: bool = False  # jammed actuator: no force (it reports 0 N), the sleeve stays put
    actuator_lag_s: float = 0.003
    actuator_force_n: float = 0.0  # what the actuator delivers and reports
    block_always: bool = False  # engagement always blocked
    # tooth on tooth: a sleeve reaching 1 mm towards a gear stands there until the dog gear has
    # turned this far against it (0: no butting); released once per engagement. With
    # ``synchronised_at_contact`` the contact takes the speed difference away first (as a
    # synchronizer does), so nothing turns the teeth apart by itself
    tooth_butt_turn_rad: float = 0.0
    synchronised_at_contact: bool = False
    butt_locked: bool = False  # the dog gear cannot turn while the teeth butt (dw held at 0)
    # the speed difference the contact leaves (with ``synchronised_at_contact``): a ring held
    # with this slip in the target's sense
    contact_slip_rad_s: float = 0.0
    # Coulomb friction on a sleeve pushed into the dog slots (from 8.5 mm towards either gear)
    slot_friction_n: float = 0.0
    butt_turned_rad: float = 0.0
    butt_released: bool = False
    driver_demand_nm: float = 80.0
    shift_request: ShiftRequest = ShiftRequest.NONE

    def ratio(self, gear: int) -> float:
        return self.gear1_ratio if gear == 1 else self.gear2_ratio

    def inputs(self) -> TcuInputs:
        return TcuInputs(
            time_s=self.time_s,
            sleeve_position_m=self.x_m,
            sleeve_velocity_m_s=self.v_m_s,
            shift_force_actual_n=self.actuator_force_n,
            actuator_state=ActuatorState.ACTIVE,
            actuator_valid=True,
            motor_speed_rad_s=self.motor_speed_rad_s,
            motor_torque_nm=self.motor_torque_nm,
            inverter_state=InverterState.TORQUE,
            inverter_valid=True,
            output_shaft_speed_rad_s=self.output_speed_rad_s,
            speed_valid=True,
            driver_torque_demand_nm=self.driver_demand_nm,
            shift_request=self.shift_request,
            vehicle_speed_m_s=self.output_speed_rad_s
            * self.wheel_radius_m
            / self.final_drive_ratio,
            vehicle_accel_m_s2=self.output_accel_rad_s2
            * self.wheel_radius_m
            / self.final_drive_ratio,
            vehicle_valid=True,
        )

    def step(self, out: TcuOutputs, dt_s: float) -> None:
        self.time_s += dt_s
        # motor torque
        goal = out.motor_torque_request_nm if out.motor_mode is MotorMode.TORQUE else 0.0
        if out.motor_mode is MotorMode.SPEED:
            speed_error = out.motor_speed_request_rad_s - self.motor_speed_rad_s
            goal = max(-100.0, min(100.0, 5.0 * speed_error))
        self.motor_torque_nm += (goal - self.motor_torque_nm) * min(1.0, dt_s / self.torque_tau_s)
        if abs(self.x_m) < 0.0005:
            self.butt_released = False
            self.butt_turned_rad = 0.0
        # sleeve
        request = out.shift_force_request_n if out.shift_actuator_enable and not self.stuck else 0.0
        self.actuator_force_n += (request - self.actuator_force_n) * (
            1.0 - math.exp(-dt_s / self.actuator_lag_s)
        )
        force = self.actuator_force_n
        locked = self.stuck or (self.engaged and abs(self.motor_torque_nm) > 5.0)
        if locked:
            self.v_m_s = 0.0
        elif (
            self.slot_friction_n > 0.0
            and abs(self.x_m) >= 0.0085
            and (abs(self.v_m_s) < 1e-4 and abs(force) <= self.slot_friction_n)
        ):
            self.v_m_s = 0.0  # sticking in the slots
        else:
            if self.slot_friction_n > 0.0 and abs(self.x_m) >= 0.0085:
                force -= math.copysign(self.slot_friction_n, self.v_m_s or force)
            accel = (force - self.sleeve_damping_n_s_m * self.v_m_s) / self.sleeve_mass_kg
            self.v_m_s += accel * dt_s
            self.x_m += self.v_m_s * dt_s
        if self.x_m >= self.x_engaged_m or self.x_m <= -self.x_engaged_m:
            self.x_m = max(-self.x_engaged_m, min(self.x_engaged_m, self.x_m))
            self.v_m_s = 0.0
        if abs(self.x_m) < 0.006:
            self.engaged = 0
        locked_gear = 0
        for gear, sign in ((2, 1.0), (1, -1.0)):
            along = self.x_m * sign
            dw = self.motor_speed_rad_s / self.ratio(gear) - self.output_speed_rad_s
            approaching = self.v_m_s * sign > 0.0  # a sleeve leaving that gear is not blocked
            blocked = abs(dw) > self.block_dw_rad_s or self.block_always
            if self.tooth_butt_turn_rad > 0.0 and not self.butt_released and along > 0.000999:
                first = self.butt_turned_rad == 0.0
                if (self.synchronised_at_contact and first) or self.butt_locked:
                    slip_rad_s = sign * self.contact_slip_rad_s
                    self.motor_speed_rad_s = (self.output_speed_rad_s + slip_rad_s) * self.ratio(
                        gear
                    )
                    dw = slip_rad_s
                locked_gear = gear if self.butt_locked else 0
                self.butt_turned_rad += abs(dw) * dt_s + 1e-12
                self.butt_released = self.butt_turned_rad >= self.tooth_butt_turn_rad
                blocked = blocked or (approaching and not self.butt_released)
            if 0.001 < along < 0.006 and approaching and blocked:
                self.x_m = 0.001 * sign
                self.v_m_s = 0.0
            if along >= 0.006 and not self.engaged:
                self.engaged = gear
        # shafts
        if self.engaged:
            i = self.ratio(self.engaged)
            j_total = self.vehicle_inertia_kg_m2 + self.motor_inertia_kg_m2 * i * i
            self.output_accel_rad_s2 = self.motor_torque_nm * i / j_total
            self.output_speed_rad_s += self.output_accel_rad_s2 * dt_s
            self.motor_speed_rad_s = self.output_speed_rad_s * i
        elif locked_gear:
            self.output_accel_rad_s2 = 0.0
            self.motor_speed_rad_s = self.output_speed_rad_s * self.ratio(locked_gear)
        else:
            self.output_accel_rad_s2 = 0.0
            self.motor_speed_rad_s += self.motor_torque_nm / self.motor_inertia_kg_m2 * dt_s


def run(core: object, plant: ToyPlant, seconds: float, dt_s: float = 0.001) -> list[TcuOutputs]:
    """Closed loop for ``seconds``; returns every cycle's outputs."""
    from tcu.core import TcuCore

    assert isinstance(core, TcuCore)
    history: list[TcuOutputs] = []
    for _ in range(round(seconds / dt_s)):
        out = core.step(plant.inputs(), dt_s)
        history.append(out)
        plant.step(out, dt_s)
    return history


def run_until(
    core: object, plant: ToyPlant, phase: object, limit_s: float = 3.0, dt_s: float = 0.001
) -> list[TcuOutputs]:
    """Closed loop until the core's outputs show ``phase`` (at most ``limit_s``); returns
    every cycle's outputs, the last one in ``phase``."""
    from tcu.core import TcuCore

    assert isinstance(core, TcuCore)
    history: list[TcuOutputs] = []
    for _ in range(round(limit_s / dt_s)):
        out = core.step(plant.inputs(), dt_s)
        history.append(out)
        plant.step(out, dt_s)
        if out.phase is phase:
            return history
    raise AssertionError(f"{phase} not reached within {limit_s} s; last {history[-1].phase}")


def phases(history: list[TcuOutputs]) -> list[ShiftPhase]:
    sequence: list[ShiftPhase] = []
    for out in history:
        if not sequence or sequence[-1] is not out.phase:
            sequence.append(out.phase)
    return sequence


def started(config: TcuConfig | None = None, **plant: object) -> tuple[TcuCore, ToyPlant]:
    core = TcuCore(config)
    toy = ToyPlant(**plant)  # type: ignore[arg-type]
    run(core, toy, 0.05)
    assert core.phase is ShiftPhase.IN_GEAR
    return core, toy


def without_position_step_check() -> TcuConfig:
    """The debounced checks alone: a teleported toy sleeve is also a position step."""
    return TcuConfig(sequencer=SequencerConfig(position_step_accel_max_m_s2=1e9))
