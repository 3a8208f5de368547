"""The output guard as a backstop against faults in the TCU's own software, and the RX error
hysteresis against intermittent corruption, in lockstep co-simulation.

The catalogue (test_fault_catalogue.py) injects faults into the bus and the plant; the core then
never *produces* a force while the actuator is disabled or the position invalid, a motor
request in a zero-torque phase or a torque beyond its limit, so those guard rules are never
exercised there. Here the software of the TCU itself is made faulty on the live core of a
running TCU service (from ``start_s`` of simulated time, by replacing attributes, never by
editing the source):

* **force path stuck**: the command the core hands to its output guard carries a fixed force in
  every cycle, whatever the phase or the validity of the position (the core's own gates sit
  in front of its strategies, so a faulty strategy alone never reaches the guard with an
  invalid position: the fault is injected at the core→guard interface);
* **motor never switched off**: where the core would command the inverter OFF, the command
  asks for the driver's torque in TORQUE mode (a torque path that ignores the phase);
* **runaway torque ramp**: the core's torque ramp never stops at its goal.

What counts is what went onto the bus: every TCU_ShiftCmd / TCU_MotorCmd the plant received
is paired with the TCU's phase and position validity in the tick that sent it (lockstep: the
plant holds after tick k what the TCU sent in tick k-1; the pairing is checked against the
TCU's own outputs in every test). The harness Monitor runs alongside.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from harness import CONFIG, LATENCY_S, ZERO_TORQUE_PHASES, Monitor, P, at_phase

from can_io.faulty_bus import FrameFault
from can_io.rx import DEFAULT_ERROR_THRESHOLD
from cosim.run import CosimResult, CosimScenario, run_cosim
from plant_sim.service import PlantService
from tcu.core import TcuCore
from tcu.safety.guard import Command, Measured
from tcu.service import TcuService
from tcu.types import FaultCode, MotorMode, ShiftPhase, TcuOutputs

F = FaultCode
LIMITS = CONFIG.limits
FORCE_LSB_N = 0.1  # DBC resolution of ShiftForceRequest_N
TORQUE_LSB_NM = 0.01  # DBC resolution of MotorTorqueRequest_Nm
IN_GEAR_1 = CosimScenario(shifts=(), duration_s=0.4)


# ---------------------------------------------------------------- software faults
@dataclass
class SoftwareFault:
    """A fault in the TCU's software, installed on the live core after its tick at ``start_s``
    (s), so it acts from the next tick on."""

    start_s: float
    install: Callable[[TcuCore], None]
    installed_s: float | None = None


def _corrupt_guard_inputs(core: TcuCore, corrupt: Callable[[dict[str, Any]], None]) -> None:
    """Alter the command the core hands to its output guard; the guard's code is untouched."""
    real_check = core.guard.check

    def check(phase: ShiftPhase, measured: Measured, command: Command, dt_s: float) -> Any:
        fields = command._asdict()
        corrupt(fields)
        return real_check(phase, measured, Command(**fields), dt_s)

    core.guard.check = check  # type: ignore[method-assign]


def stuck_force(force_n: float) -> Callable[[TcuCore], None]:
    """The core's force path commands ``force_n`` (N, + towards gear 2) in every cycle."""

    def install(core: TcuCore) -> None:
        def corrupt(command: dict[str, Any]) -> None:
            command["force_n"] = force_n

        _corrupt_guard_inputs(core, corrupt)

    return install


def motor_never_off(torque_nm: float) -> Callable[[TcuCore], None]:
    """Where the core commands the inverter OFF, ask for ``torque_nm`` (N·m) in TORQUE mode."""

    def install(core: TcuCore) -> None:
        def corrupt(command: dict[str, Any]) -> None:
            if command["mode"] is MotorMode.OFF:
                command["mode"] = MotorMode.TORQUE
                command["torque_nm"] = torque_nm

        _corrupt_guard_inputs(core, corrupt)

    return install


def runaway_ramp(core: TcuCore) -> None:
    """The core's torque shaper keeps rising at its rate, past its goal (a lost saturation)."""
    shaper = core.shaper

    def update(goal_nm: float, rate_max_nm_s: float, dt_s: float) -> float:
        shaper.value += rate_max_nm_s * dt_s
        return shaper.value

    shaper.update = update  # type: ignore[method-assign]


# ---------------------------------------------------------------- what went onto the bus
@dataclass(frozen=True)
class Received:
    """One command frame as the plant received it, with the TCU's state in the sending tick."""

    sent_s: float
    phase: ShiftPhase
    position_valid: bool
    values: dict[str, Any]


@dataclass
class BusObserver:
    """``on_tick``: installs the software faults when due, runs the harness Monitor and
    records every command frame the plant received, paired with the TCU tick that sent it."""

    faults: Sequence[SoftwareFault] = ()
    monitor: Monitor = field(default_factory=Monitor)
    shift_cmds: list[Received] = field(default_factory=list)
    motor_cmds: list[Received] = field(default_factory=list)
    pairing_errors: int = 0
    _sending: tuple[float, ShiftPhase, bool, TcuOutputs] | None = None
    _counts: dict[str, int] = field(default_factory=dict)

    def __call__(self, tcu: TcuService, plant: PlantService) -> None:
        now_s = tcu.now_s()
        for fault in self.faults:
            if fault.installed_s is None and now_s + 1e-9 >= fault.start_s:
                fault.install(tcu.node.core)
                fault.installed_s = now_s
        self.monitor(tcu, plant)
        rx = plant.nodes.rx
        if self._sending is not None:
            sent_s, phase, position_valid, outputs = self._sending
            for name, frames in (
                ("TCU_ShiftCmd", self.shift_cmds),
                ("TCU_MotorCmd", self.motor_cmds),
            ):
                count = rx.update_count(name)
                if count == self._counts.get(name, 0):
                    continue
                self._counts[name] = count
                values = rx.values(name)
                frames.append(Received(sent_s, phase, position_valid, values))
                self._check_pairing(name, values, outputs)
        out = tcu.node.last_outputs
        seen = tcu.node.last_inputs
        if out is not None and seen is not None:
            self._sending = (now_s, out.phase, seen.actuator_valid, out)

    def _check_pairing(self, name: str, values: dict[str, Any], outputs: TcuOutputs) -> None:
        if name == "TCU_ShiftCmd":
            force_error_n = values["ShiftForceRequest_N"] - outputs.shift_force_request_n
            same = abs(force_error_n) <= FORCE_LSB_N
        else:
            torque_error_nm = values["MotorTorqueRequest_Nm"] - outputs.motor_torque_request_nm
            same = int(values["MotorModeRequest"]) == int(outputs.motor_mode)
            same = same and abs(torque_error_nm) <= TORQUE_LSB_NM
        if not same:
            self.pairing_errors += 1

    def codes_on_bus_after(self, time_s: float) -> set[FaultCode]:
        return {code for at_s, code in self.monitor.bus_codes if at_s >= time_s}


def run(
    scenario: CosimScenario,
    faults: Sequence[SoftwareFault] = (),
    plant_frame: Sequence[FrameFault] = (),
) -> tuple[CosimResult, BusObserver]:
    observer = BusObserver(faults)
    result = run_cosim(scenario, plant_frame_faults=plant_frame, on_tick=observer)
    for fault in faults:
        assert fault.installed_s is not None, "software fault never installed"
    assert observer.pairing_errors == 0, "bus frames not paired with the tick that sent them"
    return result, observer


# ---------------------------------------------------------------- the guard as a backstop
def test_a_stuck_force_is_cut_while_the_position_is_invalid_and_once_the_actuator_is_off() -> None:
    """1→2 upshift; 2 ms into DISENGAGE the force path sticks at 150 N towards gear 1 and
    SAC_Status is lost for 30 frames. SAFE_NEUTRAL cannot reach neutral against the stuck
    force (it holds the old gear), so it ends in FAULT_LATCHED with the actuator disabled.
    While the position is invalid, and while the actuator is disabled, the bus carries 0 N."""
    stuck_n = -150.0
    start_s = at_phase(P.DISENGAGE)
    result, observer = run(
        # SAFE_NEUTRAL's budget, and 0.2 s latched
        CosimScenario(duration_s=round(start_s + CONFIG.sequencer.safe_neutral_budget_s + 0.25, 3)),
        [SoftwareFault(start_s, stuck_force(stuck_n))],
        [FrameFault("drop", start_s, messages=("SAC_Status",), max_frames=30)],
    )
    cmds = [c for c in observer.shift_cmds if c.sent_s > start_s]

    def force_n(c: Received) -> float:
        return float(c.values["ShiftForceRequest_N"])

    def enabled(c: Received) -> bool:
        return bool(c.values["ShiftActuatorEnable"])

    # the fault is live: where no guard rule objects, the stuck force reaches the bus
    allowed = [c for c in cmds if c.position_valid and enabled(c)]
    assert len(allowed) >= 100 and all(abs(force_n(c) - stuck_n) <= FORCE_LSB_N for c in allowed)
    invalid = [c for c in cmds if not c.position_valid]
    assert len(invalid) >= 10, len(invalid)
    assert [(c.sent_s, force_n(c)) for c in invalid if force_n(c) != 0.0] == []
    disabled = [c for c in cmds if not enabled(c)]
    assert {c.phase for c in disabled} == {P.FAULT_LATCHED} and len(disabled) >= 100
    assert [(c.sent_s, force_n(c)) for c in disabled if force_n(c) != 0.0] == []
    seen_s = observer.monitor.first_code_on_bus({F.ACTUATOR_RX_INVALID}, start_s)
    assert seen_s is not None and seen_s - start_s <= 0.010 + LATENCY_S + 1e-9
    assert F.DISENGAGE_TIMEOUT in observer.codes_on_bus_after(start_s)
    assert result.phases[-1].phase is P.FAULT_LATCHED
    assert result.plant.nodes.last_outputs.engaged_gear == 1  # held in the old gear
    assert observer.monitor.unsafe == [], observer.monitor.unsafe[:5]


def test_a_motor_request_in_zero_torque_phases_is_switched_off() -> None:
    """Torque path never switches the inverter off (driver's 60 N·m in TORQUE mode wherever
    the core would command OFF) from 50 ms, through a 1→2 upshift: in DISENGAGE and ENGAGE
    the bus carries OFF / 0 N·m (in ENGAGE at most the motor's own help towards synchronism,
    speed_sync.engage_torque_max_nm, or a tooth-butt pulse), GUARD_LIMITED shows in
    TCU_Status, the shift completes."""
    result, observer = run(
        CosimScenario.single_shift(), [SoftwareFault(0.05, motor_never_off(60.0))]
    )
    zero = [c for c in observer.motor_cmds if c.phase in ZERO_TORQUE_PHASES and c.sent_s > 0.05]
    assert {P.DISENGAGE, P.ENGAGE} <= {c.phase for c in zero}
    # the motor's own help towards synchronism, or a tooth-butt pulse
    engage_max_nm = max(CONFIG.speed_sync.engage_torque_max_nm, CONFIG.tooth_butt.torque_nm)

    def off(c: Any) -> bool:
        return (
            int(c.values["MotorModeRequest"]) == MotorMode.OFF
            and c.values["MotorTorqueRequest_Nm"] == 0.0
        )

    bad = [
        (c.sent_s, c.phase.name, c.values["MotorModeRequest"], c.values["MotorTorqueRequest_Nm"])
        for c in zero
        if not off(c)
        and not (c.phase is P.ENGAGE and abs(c.values["MotorTorqueRequest_Nm"]) <= engage_max_nm)
    ]
    assert any(off(c) for c in zero if c.phase is P.ENGAGE)
    assert bad == [], bad[:5]
    assert F.GUARD_LIMITED in observer.codes_on_bus_after(0.05)
    assert observer.monitor.unsafe == [], observer.monitor.unsafe[:5]
    assert result.phases[-1].phase is P.IN_GEAR
    assert result.plant.nodes.last_outputs.engaged_gear == 2


def test_a_runaway_torque_ramp_is_held_at_the_torque_limit() -> None:
    """Torque shaper running away (at its rate past its goal) in gear from 50 ms: the bus never
    carries more than limits.motor_torque_max_nm, the limit is reached (the fault is live) and
    GUARD_LIMITED shows in TCU_Status."""
    limit_nm = LIMITS.motor_torque_max_nm
    # long enough for the in-gear rate (gear 1) to carry the torque to the limit
    in_gear_1 = CosimScenario(shifts=(), duration_s=1.2)
    _result, observer = run(in_gear_1, [SoftwareFault(0.05, runaway_ramp)])
    torques = [
        float(c.values["MotorTorqueRequest_Nm"])
        for c in observer.motor_cmds
        if c.values["MotorModeRequest"] == MotorMode.TORQUE
    ]
    assert max(abs(t) for t in torques) <= limit_nm + TORQUE_LSB_NM / 2
    assert max(torques) >= limit_nm - TORQUE_LSB_NM  # reached: the guard is what held it
    assert F.GUARD_LIMITED in observer.codes_on_bus_after(0.05)
    assert observer.monitor.unsafe == [], observer.monitor.unsafe[:5]


# ---------------------------------------------------------------- RX error hysteresis
def _frames_until_invalid(
    every_frames: int, altered_frames: int, threshold: int = DEFAULT_ERROR_THRESHOLD
) -> int:
    """Frames into the pattern (``altered_frames`` bad, the rest of ``every_frames`` good)
    until the receiver's error level reaches ``threshold`` (can_io/rx.py: +1 per rejected
    frame, -1 per accepted one; the first good frame after a bad one is rejected too, its
    counter having skipped the bad frames')."""
    level, previous_bad = 0, False
    for frame in range(1000):
        bad = frame % every_frames < altered_frames
        level = level + 1 if bad or previous_bad else max(0, level - 1)
        previous_bad = bad
        if level >= threshold:
            return frame + 1
    raise AssertionError("the level never reaches the threshold")


def test_intermittent_corruption_is_caught_by_the_error_hysteresis_not_the_timeout() -> None:
    """SAC_Status with a bad CRC in 3 of every 5 frames from DISENGAGE on. An accepted frame
    still arrives every 5 ms, well inside the 10 ms RX timeout, so only the error hysteresis
    can find it (level 5 at the 7th frame): ACTUATOR_RX_INVALID within 7 ms + LATENCY_S,
    SAFE_NEUTRAL with the motor off, no RX timeout counted, no unsafe command.

    (3 of every 4 would not do: the one good frame between bad runs fails the counter check,
    no frame is accepted, and the timeout finds it as it finds a continuous corruption.)"""
    every_frames, altered_frames = 5, 3
    cycle_s = 0.001  # SAC_Status
    start_s = at_phase(P.DISENGAGE)
    frames = _frames_until_invalid(every_frames, altered_frames)
    assert frames * cycle_s < 0.010  # before the RX timeout could fire even without frames
    budget_s = frames * cycle_s + LATENCY_S
    fault = FrameFault(
        "corrupt",
        start_s,
        messages=("SAC_Status",),
        every_frames=every_frames,
        altered_frames=altered_frames,
    )
    result, observer = run(CosimScenario.single_shift(), plant_frame=[fault])
    seen_s = observer.monitor.first_code_on_bus({F.ACTUATOR_RX_INVALID}, start_s)
    assert seen_s is not None, (observer.monitor.bus_codes, result.phases)
    assert seen_s - start_s <= budget_s + 1e-9, (seen_s - start_s, budget_s)
    counters = result.tcu.node.rx.counters("SAC_Status")
    assert counters.crc_errors > 0 and counters.timeouts == 0, counters
    assert P.SAFE_NEUTRAL in {c.phase for c in result.phases}
    out = result.tcu.node.last_outputs
    assert out is not None and out.motor_mode is MotorMode.OFF
    assert observer.monitor.unsafe == [], observer.monitor.unsafe[:5]
