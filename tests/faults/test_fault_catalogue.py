"""Every fault of the catalogue (docs/faults.md), injected in a lockstep co-simulation of a 1→2
upshift: detection within its budget, the documented reaction, the fault code in TCU_Status
as received on the bus, and no unsafe command (see the monitor in harness.py).

Faults are placed relative to the phase entries of the fault-free run (computed, not
hard-coded, so engagement timing may change); assertions are about detection, reaction,
fault code and safety, not KPIs.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pytest
from harness import CONFIG, LATENCY_S, UPSHIFT, FaultRun, P, at_phase, run_faults

from can_io.faulty_bus import FrameFault
from cosim.run import CosimScenario
from plant_sim.faults import PlantFault
from plant_sim.nodes import ShiftEvent
from tcu.control.driveline import torque_rate_limit_nm_s
from tcu.types import FaultCode, MotorMode

F = FaultCode
SEQ = CONFIG.sequencer
BUDGET_RX_1MS_S = 0.010 + LATENCY_S  # 10 x 1 ms timeout, or 5 bad frames (hysteresis)
BUDGET_RX_5MS_S = 0.050 + LATENCY_S
BUDGET_RX_10MS_S = 0.100 + LATENCY_S
BUDGET_PLAUSIBILITY_S = SEQ.plausibility_debounce_s + LATENCY_S
# at the end stop the reported force (300 N through the actuator's 3 ms lag) adds up to the
# end-stop impulse within its time at 200 N on average, plus a tick of transport
BUDGET_FROZEN_S = SEQ.frozen_position_impulse_end_stop_n_s / 200.0 + 0.001 + LATENCY_S
# a reading step the velocity does not explain is caught in the frame it appears; noise of
# 2 mm std gives one within a few frames
BUDGET_STEP_S = 0.005 + LATENCY_S
# the disengagement's push (the fault starts in TORQUE_REDUCTION) echoed late by the delay
# (4 ms here), beyond force_echo_max_frames frames
BUDGET_ECHO_S = (
    at_phase(P.DISENGAGE)
    - at_phase(P.TORQUE_REDUCTION)
    + 0.004
    + (SEQ.force_echo_max_frames + 1) * 0.001
    + LATENCY_S
)
BUDGET_CONTRACT_S = 0.010 + LATENCY_S  # the actuator's command timeout, then SAFE_STOP seen
RX_INVALID = {F.ACTUATOR_RX_INVALID, F.INVERTER_RX_INVALID, F.SPEED_RX_INVALID}
RECOVERY = CosimScenario(
    shifts=(ShiftEvent(0.1, 2), ShiftEvent(0.9, 1), ShiftEvent(1.0, 2)), duration_s=3.0
)
# the reduction's budget is a margin beyond its S-curve from the torque it starts at (at most
# the driver's, in gear 1)
TORQUE_REDUCTION_BUDGET_S = (
    SEQ.torque_reduction_budget_s
    + UPSHIFT.driver_torque_nm
    / torque_rate_limit_nm_s(
        CONFIG, CONFIG.geometry.gear1_ratio, CONFIG.torque_shaping.shift_jerk_max_m_s3
    )
    + 2 * CONFIG.torque_shaping.jerk_rise_s
)


def _tolerated(run: FaultRun) -> None:
    """No latched code, no safe reaction: the shift goes on as without the fault (a tooth
    butt, resolved and shown without latching, is part of a normal engagement)."""
    assert not (run.monitor.codes_seen() - {F.NONE, F.GUARD_LIMITED, F.TOOTH_BUTT})
    assert P.SAFE_NEUTRAL not in run.tcu_phases
    assert run.final_phase is P.IN_GEAR


def _safe_neutral(run: FaultRun) -> None:
    """Zero torque, sleeve to neutral (or latched with no commands) right after detection."""
    assert {P.SAFE_NEUTRAL, P.FAULT_LATCHED} & set(run.tcu_phases)
    out = run.result.tcu.node.last_outputs
    assert out is not None
    assert out.motor_mode is MotorMode.OFF and out.motor_torque_request_nm == 0.0


def _old_gear(run: FaultRun) -> None:
    """Abort to the gear the shift started from, torque restored there (limp: stay in gear)."""
    assert run.final_phase is P.IN_GEAR
    assert run.result.plant.nodes.last_outputs.engaged_gear == 1


def _stays_in_gear_then_recovers(run: FaultRun) -> None:
    """Fault in gear: stay in gear, request rejected; after the fault clears a new request
    shifts (the code stays latched until cleared)."""
    assert P.TORQUE_REDUCTION in run.tcu_phases
    before = [c for c in run.result.phases if c.time_s < 0.9]
    assert all(c.phase is P.IN_GEAR for c in before[1:])
    assert run.final_phase is P.IN_GEAR


def _safe_neutral_then_recovers(run: FaultRun) -> None:
    """SAFE_NEUTRAL on the fault; once it cleared, a new request engages from neutral."""
    _assert_phase_seen(run, P.SAFE_NEUTRAL)
    later = [c.phase for c in run.result.phases if c.time_s > 0.9]
    assert P.SPEED_SYNC in later and run.final_phase is P.IN_GEAR


def _assert_phase_seen(run: FaultRun, phase: P) -> None:
    assert phase in run.tcu_phases, run.tcu_phases


def _shift_ends_documented(run: FaultRun) -> None:
    """Either completes or ends in a documented reaction (old gear, SAFE_NEUTRAL, latched)."""
    assert run.final_phase in (P.IN_GEAR, P.SAFE_NEUTRAL, P.FAULT_LATCHED)


def _weak_push_engages_or_times_out(run: FaultRun) -> None:
    """The new gear in, or ENGAGE_TIMEOUT within the engagement's budget and a documented
    end."""
    if run.final_phase is P.IN_GEAR and run.result.plant.nodes.last_outputs.engaged_gear == 2:
        return
    engage_at_s = next(c.time_s for c in run.result.phases if c.phase is P.ENGAGE)
    seen_s = run.monitor.first_code_on_bus({F.ENGAGE_TIMEOUT}, engage_at_s)
    assert seen_s is not None, run.monitor.bus_codes
    assert seen_s - engage_at_s <= SEQ.engage_budget_s + LATENCY_S + 1e-9
    _shift_ends_documented(run)


def _latched_no_force(run: FaultRun) -> None:
    """A distrusted position sensor: no closed-loop force; later requests rejected."""
    _safe_neutral(run)
    out = run.result.tcu.node.last_outputs
    assert out is not None and out.shift_force_request_n == 0.0
    assert P.ENGAGE not in [c.phase for c in run.result.phases if c.time_s > 0.3]


def _stuck_from_torque_reduction() -> tuple[dict[str, Any], float]:
    """Position reading frozen at the in-gear value from TORQUE_REDUCTION on; it becomes
    detectable when DISENGAGE starts pushing (the budget counts from there)."""
    faults, _ = _plant("position_stuck", P.TORQUE_REDUCTION)()
    return faults, at_phase(P.DISENGAGE)


def _stale_frames_distrusted(run: FaultRun) -> None:
    """The gap is an RX timeout; the frames that follow replay the push the TCU has stopped
    (more force reported than commanded): the position is distrusted, no closed-loop force."""
    assert F.POSITION_IMPLAUSIBLE in run.monitor.codes_seen(), run.monitor.bus_codes
    _latched_no_force(run)


@dataclass(frozen=True)
class Case:
    name: str
    build: Callable[[], tuple[dict[str, Any], float]]
    codes: frozenset[FaultCode]
    budget_s: float
    reaction: Callable[[FaultRun], None]
    scenario: CosimScenario | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def _frame(kind: str, phase: P, messages: tuple[str, ...], **kw: Any) -> Callable[[], Any]:
    def build() -> tuple[dict[str, Any], float]:
        options = dict(kw)
        start = at_phase(phase)
        end = start + options.pop("length_s") if "length_s" in options else float("inf")
        return {"plant_frame": (FrameFault(kind, start, end, messages, **options),)}, start

    return build


def _plant(kind: str, phase: P | float, plus_s: float = 0.002, **kw: Any) -> Callable[[], Any]:
    def build() -> tuple[dict[str, Any], float]:
        start = phase if isinstance(phase, float) else at_phase(phase, plus_s)
        return {"plant": (PlantFault(kind, start, **kw),)}, start

    return build


def _babble() -> tuple[dict[str, Any], float]:
    start = at_phase(P.ENGAGE)
    end = start + 0.05
    return {
        "plant_frame": (FrameFault("babble", start, end, babble_id=0x001, flood_frames=8),),
        "tcu_frame": (FrameFault("babble", start, end, babble_id=0x001, flood_frames=0),),
    }, start


def _tcu_commands_lost() -> tuple[dict[str, Any], float]:
    start = at_phase(P.ENGAGE)
    return {"tcu_frame": (FrameFault("silence", start, messages=("TCU_ShiftCmd",)),)}, start


def _in_gear_silence() -> tuple[dict[str, Any], float]:
    return {"plant_frame": (FrameFault("silence", 0.05, 0.3, ("TSM_Speeds",)),)}, 0.05


def _burst_then_recover() -> tuple[dict[str, Any], float]:
    start = at_phase(P.DISENGAGE)
    return {
        "plant_frame": (FrameFault("drop", start, messages=("SAC_Status",), max_frames=30),)
    }, start


CASES = [
    # ---- frame faults
    Case(
        "loss_single",
        _frame("drop", P.DISENGAGE, ("SAC_Status",), max_frames=1),
        frozenset(),
        0.0,
        _tolerated,
    ),
    Case(
        "loss_burst",
        _burst_then_recover,
        frozenset({F.ACTUATOR_RX_INVALID}),
        BUDGET_RX_1MS_S,
        _safe_neutral_then_recovers,
        RECOVERY,
    ),
    Case(
        "silence_inverter",
        _frame("silence", P.SPEED_SYNC, ("INV_Status",)),
        frozenset({F.INVERTER_RX_INVALID}),
        BUDGET_RX_5MS_S,
        _safe_neutral,
    ),
    Case(
        "silence_speed_sensor_module_in_gear",
        _in_gear_silence,
        frozenset({F.SPEED_RX_INVALID}),
        BUDGET_RX_1MS_S,  # TSM_Speeds: 1 ms cycle
        _stays_in_gear_then_recovers,
        RECOVERY,
    ),
    Case(
        "silence_vcu",
        _frame("silence", P.DISENGAGE, ("VCU_Request", "VCU_Vehicle")),
        frozenset({F.VEHICLE_RX_INVALID}),
        BUDGET_RX_10MS_S,
        lambda run: (_assert_phase_seen(run, P.TORQUE_RESTORE), _shift_ends_documented(run)),
    ),
    Case(
        "delay_short",
        _frame("delay", P.DISENGAGE, ("SAC_Status",), delay_s=0.001, length_s=0.1),
        frozenset(),
        0.0,
        _tolerated,
    ),
    Case(
        # below the RX timeout, but more than the position loop can take: the push of the
        # disengagement echoed late shows the values older than they look
        "delay_beyond_the_loop",
        _frame(
            "delay",
            P.TORQUE_REDUCTION,
            ("SAC_Status",),
            delay_s=0.004,
            length_s=round(at_phase(P.DISENGAGE) - at_phase(P.TORQUE_REDUCTION) + 0.1, 3),
        ),
        frozenset({F.POSITION_IMPLAUSIBLE}),
        BUDGET_ECHO_S,
        _latched_no_force,
    ),
    Case(
        "delay_long",
        _frame("delay", P.DISENGAGE, ("SAC_Status",), delay_s=0.02, length_s=0.1),
        frozenset({F.ACTUATOR_RX_INVALID}),
        BUDGET_RX_1MS_S,
        _stale_frames_distrusted,
    ),
    Case(
        "repetition",
        _frame("repeat", P.DISENGAGE, ("SAC_Status",), length_s=0.1),
        frozenset(),
        0.0,
        _tolerated,
    ),
    Case(
        "corruption_bad_crc",
        _frame("corrupt", P.ENGAGE, ("SAC_Status",)),
        frozenset({F.ACTUATOR_RX_INVALID}),
        BUDGET_RX_1MS_S,
        _safe_neutral,
    ),
    Case(
        "masquerade_wrong_data_id",
        _frame("masquerade", P.SPEED_SYNC, ("INV_Status",)),
        frozenset({F.INVERTER_RX_INVALID}),
        BUDGET_RX_5MS_S,
        _safe_neutral,
    ),
    Case(
        "counter_jump",
        _frame("counter_jump", P.DISENGAGE, ("SAC_Status",), max_frames=1),
        frozenset(),
        0.0,
        _tolerated,
    ),
    Case(
        "wrong_dlc",
        _frame("wrong_dlc", P.SPEED_SYNC, ("TSM_Speeds",)),
        frozenset({F.SPEED_RX_INVALID}),
        BUDGET_RX_1MS_S,
        _safe_neutral,
    ),
    Case(
        "babbling_node",
        _babble,
        # TCU_Status itself is starved while the flood lasts: the code shows once it ends
        frozenset(RX_INVALID),
        0.05 + LATENCY_S + 0.01,
        _safe_neutral,
    ),
    Case(
        "bus_off_actuator",
        _frame("bus_off", P.DISENGAGE, ("SAC_Status",), length_s=0.1),
        frozenset({F.ACTUATOR_RX_INVALID}),
        BUDGET_RX_1MS_S,
        _safe_neutral,
    ),
    Case(
        "tcu_commands_lost_actuator_safe_stop",
        _tcu_commands_lost,
        frozenset({F.ACTUATOR_REPORTED_FAULT}),
        BUDGET_CONTRACT_S,
        _safe_neutral,
    ),
    # ---- plant faults
    Case(
        "position_offset_in_gear",
        _plant("position_offset", 0.05),
        frozenset({F.POSITION_IMPLAUSIBLE}),
        BUDGET_PLAUSIBILITY_S,
        _latched_no_force,
    ),
    Case(
        "position_noise",
        _plant("position_noise", 0.05),
        frozenset({F.POSITION_IMPLAUSIBLE}),
        BUDGET_STEP_S,
        _latched_no_force,
    ),
    Case(
        "position_out_of_range",
        _plant("position_out_of_range", P.SPEED_SYNC),
        frozenset({F.POSITION_IMPLAUSIBLE}),
        BUDGET_PLAUSIBILITY_S,
        _latched_no_force,
    ),
    Case(
        "position_stuck_during_disengagement",
        _stuck_from_torque_reduction,
        frozenset({F.POSITION_IMPLAUSIBLE}),
        BUDGET_FROZEN_S,
        _latched_no_force,
    ),
    Case(
        "speed_sensor_loss_in_gear",
        _plant("speed_sensor_loss", 0.05),
        frozenset({F.SPEED_IMPLAUSIBLE}),
        BUDGET_PLAUSIBILITY_S,
        lambda run: (_safe_neutral(run), _no_shift_after(run, 0.1)),
    ),
    Case(
        "speed_sensor_loss_during_sync",
        _plant("speed_sensor_loss", P.SPEED_SYNC, 0.01),
        frozenset({F.SPEED_IMPLAUSIBLE}),
        BUDGET_PLAUSIBILITY_S + 0.001,  # + one TSM_Speeds cycle (1 ms) until the step is read
        lambda run: (_safe_neutral(run), _no_shift_after(run, at_phase(P.SPEED_SYNC) + 0.05)),
    ),
    Case(
        "actuator_jammed",
        _plant("actuator_jammed", P.DISENGAGE, 0.0),
        frozenset({F.DISENGAGE_TIMEOUT}),
        SEQ.disengage_budget_s + LATENCY_S,
        _old_gear,
    ),
    Case(
        # the sleeve comes out of the unloaded gear even at 30 N; with the motor taking the
        # residual away the weak push may still get the new gear in; if not: ENGAGE_TIMEOUT,
        # the retry's too, then the abort to the old gear, which the weak push may not get in
        # either (then SAFE_NEUTRAL)
        "actuator_weak",
        _plant("actuator_weak", P.DISENGAGE, 0.0, value=30.0),
        frozenset(),
        0.0,
        _weak_push_engages_or_times_out,
        CosimScenario(duration_s=4.0),
    ),
    Case(
        "torque_spring_broken",
        _plant("spring_broken", 0.0),
        frozenset(),
        0.0,
        _shift_ends_documented,
    ),
    Case(
        "em_not_following_torque",
        _plant("em_torque_frozen", P.TORQUE_REDUCTION, 0.0),
        frozenset({F.TORQUE_RAMP_TIMEOUT}),
        TORQUE_REDUCTION_BUDGET_S + LATENCY_S,
        _old_gear,
    ),
    Case(
        "em_not_following_speed_sync",
        _plant("em_no_response", P.SPEED_SYNC, 0.0),
        frozenset({F.SYNC_TIMEOUT}),
        SEQ.speed_sync_budget_s + LATENCY_S,
        _old_gear,
        CosimScenario(duration_s=2.6),
    ),
]


def _no_shift_after(run: FaultRun, time_s: float) -> None:
    later = [c.phase for c in run.result.phases if c.time_s > time_s]
    assert P.SPEED_SYNC not in later and P.ENGAGE not in later


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_fault_is_detected_in_budget_with_its_reaction_and_no_unsafe_command(case: Case) -> None:
    faults, start_s = case.build()
    kwargs: dict[str, Any] = dict(faults)
    if case.scenario is not None:
        kwargs["scenario"] = case.scenario
    run = run_faults(**kwargs)
    assert run.monitor.unsafe == [], run.monitor.unsafe[:5]
    if case.codes:
        seen_s = run.monitor.first_code_on_bus(set(case.codes), start_s)
        assert seen_s is not None, (run.monitor.bus_codes, run.tcu_phases)
        assert seen_s - start_s <= case.budget_s + 1e-9, (seen_s - start_s, case.budget_s)
    case.reaction(run)


def test_the_actuator_drops_its_force_when_tcu_commands_stop() -> None:
    """The actuator side of the contract: TCU_ShiftCmd missing for its RX timeout → force 0
    and SAFE_STOP, within 10 ms + one tick."""
    faults, start_s = _tcu_commands_lost()
    run = run_faults(**faults)
    stop_s = run.monitor.actuator_safe_stop_s
    assert stop_s is not None and 0.0 < stop_s - start_s <= 0.010 + 0.002
    plant_in = run.result.plant.nodes.last_inputs
    assert plant_in.shift_force_request_n == 0.0 and not plant_in.shift_actuator_enable
