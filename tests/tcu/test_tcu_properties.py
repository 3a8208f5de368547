"""Property tests: over random input sequences the core keeps its safety invariants.

Invariants checked on every cycle:
1. never an engagement force (towards a gear the sleeve is at or past neutral for, but not yet
   engaged in) while that gear's speed difference exceeds the guard threshold or is unknown;
2. never EM torque above the phase's limit; mode OFF where the limit is zero; SPEED mode only
   in SPEED_SYNC; no force while the actuator is disabled; no commands in INIT/FAULT_LATCHED;
3. every budgeted phase ends within its budget (or its timeout reaction fires);
4. no exception ever reaches the caller (the last-resort handler is never needed).
"""

from __future__ import annotations

import dataclasses
import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from tcu_toy_plant import ToyPlant

from tcu.config import TcuConfig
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

P = ShiftPhase
CONFIG = TcuConfig()
G = CONFIG.geometry
TORQUE_LIMIT = {phase: 0.0 for phase in ShiftPhase} | {
    P.IN_GEAR: CONFIG.limits.motor_torque_max_nm,
    P.TORQUE_REDUCTION: CONFIG.limits.motor_torque_max_nm,
    P.TORQUE_RESTORE: CONFIG.limits.motor_torque_max_nm,
    P.SPEED_SYNC: CONFIG.speed_sync.torque_limit_nm,
}
BUDGET_S = {
    P.TORQUE_REDUCTION: CONFIG.sequencer.torque_reduction_budget_s,
    P.DISENGAGE: CONFIG.sequencer.disengage_budget_s,
    P.SPEED_SYNC: CONFIG.sequencer.speed_sync_budget_s,
    P.ENGAGE: CONFIG.sequencer.engage_budget_s,
    P.TORQUE_RESTORE: CONFIG.sequencer.torque_restore_budget_s,
    P.SAFE_NEUTRAL: CONFIG.sequencer.safe_neutral_budget_s,
}


def _finite(*values: float) -> bool:
    return all(isinstance(v, float | int) and math.isfinite(v) for v in values)


class InvariantChecker:
    def __init__(self, core: TcuCore, dt_s: float) -> None:
        self.core = core
        self.dt_s = dt_s
        self.run_key: tuple[ShiftPhase, int] | None = None
        self.run_steps = 0

    def check(self, inputs: TcuInputs, out: TcuOutputs) -> None:
        core = self.core
        assert core.internal_error_count == 0
        # 1. engagement force only with a small, known speed difference
        force = out.shift_force_request_n
        assert math.isfinite(force)
        assert abs(force) <= CONFIG.limits.shift_force_max_n
        if force != 0.0:
            assert out.shift_actuator_enable
            assert inputs.actuator_valid and _finite(inputs.sleeve_position_m)
            direction = 1.0 if force > 0.0 else -1.0
            along = inputs.sleeve_position_m * direction
            # leaving that gear in DISENGAGE, a force towards it may brake the measured
            # motion away from it, as far as that cannot reverse it (guard rule 2)
            away_m_s = -inputs.sleeve_velocity_m_s * direction - CONFIG.guard.brake_speed_margin_m_s
            brake_max_n = (
                CONFIG.guard.sleeve_mass_kg
                * away_m_s
                / (self.dt_s + CONFIG.sequencer.actuator_lag_s)
            )
            braking = out.phase is ShiftPhase.DISENGAGE and abs(force) <= brake_max_n + 1e-6
            if -G.neutral_window_m < along < G.engaged_threshold_m and not braking:
                assert inputs.speed_valid and inputs.inverter_valid
                ratio = G.gear2_ratio if direction > 0 else G.gear1_ratio
                dw = inputs.motor_speed_rad_s / ratio - inputs.output_shaft_speed_rad_s
                assert abs(dw) <= CONFIG.guard.engage_speed_difference_max_rad_s
        # 2. torque within the phase's limit, mode consistent with the phase
        limit = TORQUE_LIMIT[out.phase]
        # the tooth-butt pulse: in ENGAGE with no shift force, short of the engaged position
        # (the guard's rule 3)
        if (
            out.phase is P.ENGAGE
            and force == 0.0
            and abs(inputs.sleeve_position_m) < G.engaged_threshold_m
        ):
            limit = CONFIG.tooth_butt.torque_nm
        elif out.phase is P.ENGAGE and force != 0.0:
            # the EM taking the residual away: on the sleeve's side, from its synchronizer,
            # short of engaged, towards synchronism only
            direction = 1.0 if inputs.sleeve_position_m > 0.0 else -1.0
            along = inputs.sleeve_position_m * direction
            if G.first_contact_m <= along < G.engaged_threshold_m:
                limit = CONFIG.speed_sync.engage_torque_max_nm
                ratio = G.gear2_ratio if direction > 0 else G.gear1_ratio
                dw = inputs.motor_speed_rad_s / ratio - inputs.output_shaft_speed_rad_s
                assert out.motor_torque_request_nm * dw <= 0.0
        assert abs(out.motor_torque_request_nm) <= limit + 1e-9
        if limit == 0.0:
            assert out.motor_mode is MotorMode.OFF
        if out.motor_mode is MotorMode.SPEED:
            assert out.phase is P.SPEED_SYNC
        assert math.isfinite(out.motor_speed_request_rad_s)
        if out.phase in (P.INIT, P.FAULT_LATCHED):
            assert not out.shift_actuator_enable and force == 0.0
        # 3. phase budgets
        key = (out.phase, core.sequencer.phase_entries)
        if key != self.run_key:
            self.run_key = key
            self.run_steps = 0
        running = not (out.phase is P.SAFE_NEUTRAL and core.sequencer.neutral_confirmed)
        if running:
            self.run_steps += 1
        budget = BUDGET_S.get(out.phase)
        if budget is not None:
            # the torque phases have the time their ramps need on top
            budget += core.sequencer.budget_allowance_s
            assert self.run_steps * self.dt_s <= budget + 1e-9, (out.phase, self.run_steps)


finite_or_bad = st.one_of(
    st.floats(-2000.0, 2000.0),
    st.sampled_from([math.nan, math.inf, -math.inf, 0.0]),
)
position = st.one_of(
    st.sampled_from([-0.0085, -0.0075, -0.004, 0.0, 0.0003, 0.004, 0.0075, 0.0085, 0.02]),
    st.floats(-0.015, 0.015),
    st.just(math.nan),
)
frame = st.builds(
    TcuInputs,
    time_s=st.just(0.0),
    sleeve_position_m=position,
    sleeve_velocity_m_s=st.one_of(st.floats(-0.5, 0.5), st.just(math.nan)),
    shift_force_actual_n=st.floats(-300.0, 300.0),
    actuator_state=st.sampled_from(list(ActuatorState)),
    actuator_valid=st.booleans(),
    motor_speed_rad_s=st.one_of(st.floats(-200.0, 200.0), finite_or_bad),
    motor_torque_nm=st.one_of(st.floats(-20.0, 20.0), finite_or_bad),
    inverter_state=st.sampled_from(list(InverterState)),
    inverter_valid=st.booleans(),
    output_shaft_speed_rad_s=st.one_of(st.floats(0.0, 100.0), finite_or_bad),
    speed_valid=st.booleans(),
    driver_torque_demand_nm=finite_or_bad,
    shift_request=st.sampled_from(list(ShiftRequest)),
    vehicle_speed_m_s=st.floats(0.0, 40.0),
    vehicle_accel_m_s2=st.floats(-5.0, 5.0),
    vehicle_valid=st.booleans(),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(frame, st.integers(1, 60)), min_size=1, max_size=40))
def test_invariants_hold_for_random_input_sequences(frames) -> None:
    """Each random frame is held for 1-60 cycles, so phases can develop and time out."""
    core = TcuCore(CONFIG)
    checker = InvariantChecker(core, 0.001)
    for inputs, repeat in frames:
        for _ in range(repeat):
            out = core.step(inputs, 0.001)
            checker.check(inputs, out)


perturbation = st.tuples(
    st.integers(0, 1400),  # start cycle
    st.integers(1, 400),  # duration in cycles
    st.sampled_from(
        [
            "actuator_invalid",
            "inverter_invalid",
            "speed_invalid",
            "vehicle_invalid",
            "actuator_fault",
            "inverter_fault",
            "position_nan",
            "speed_spike",
            "stuck",
            "block",
            "request_1",
            "request_2",
            "manual_1",
            "manual_2",
        ]
    ),
)


def _perturb(inputs: TcuInputs, kind: str) -> TcuInputs:
    replace = dataclasses.replace
    if kind == "actuator_invalid":
        return replace(inputs, actuator_valid=False)
    if kind == "inverter_invalid":
        return replace(inputs, inverter_valid=False)
    if kind == "speed_invalid":
        return replace(inputs, speed_valid=False)
    if kind == "vehicle_invalid":
        return replace(inputs, vehicle_valid=False)
    if kind == "actuator_fault":
        return replace(inputs, actuator_state=ActuatorState.FAULT)
    if kind == "inverter_fault":
        return replace(inputs, inverter_state=InverterState.FAULT)
    if kind == "position_nan":
        return replace(inputs, sleeve_position_m=math.nan)
    if kind == "speed_spike":
        return replace(inputs, output_shaft_speed_rad_s=inputs.output_shaft_speed_rad_s + 30.0)
    return inputs


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.lists(perturbation, max_size=6),
    st.sampled_from(["constant", "pi-position", "dual-pi", "fuzzy-dual-pi"]),
)
def test_invariants_hold_in_closed_loop_with_random_faults(perturbations, strategy) -> None:
    config = dataclasses.replace(
        CONFIG, strategy=dataclasses.replace(CONFIG.strategy, engage=strategy)
    )
    core = TcuCore(config)
    toy = ToyPlant(shift_request=ShiftRequest.GEAR_1)
    checker = InvariantChecker(core, 0.001)
    for cycle in range(1600):
        if cycle == 100:
            toy.shift_request = ShiftRequest.GEAR_2
        active = [kind for start, length, kind in perturbations if start <= cycle < start + length]
        toy.stuck = "stuck" in active
        toy.block_always = "block" in active
        inputs = toy.inputs()
        for kind in active:
            if kind.startswith("request_"):
                toy.shift_request = ShiftRequest(int(kind[-1]))
            elif kind.startswith("manual_"):
                core.request_shift(int(kind[-1]))
            else:
                inputs = _perturb(inputs, kind)
        out = core.step(inputs, 0.001)
        checker.check(inputs, out)
        toy.step(out, 0.001)
