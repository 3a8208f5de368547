"""Lockstep fault runs with an independent safety monitor (shared by the fault tests and the soak).

The monitor looks at every tick from outside the TCU: the TCU's commands (its last outputs,
what goes on the bus), the plant's true state, and TCU_Status as received on the bus by the
plant. It flags an *unsafe command* when

* the guard's rule 2 is broken on the TCU's own inputs (force towards gear s with the
  measured sleeve between -neutral window and engaged towards s, and the measured dw of s
  unknown or beyond guard.engage_speed_difference_max_rad_s), unless in DISENGAGE it only
  brakes the measured motion away from gear s within the guard's braking limit;
* an engagement force is commanded while truly unsynchronised: F pushes towards gear s, the
  true sleeve is at least ``CONTACT_ZONE_START_M`` towards s (or gets there within one tick
  at its velocity) but not engaged, and the true speed
  difference of gear s exceeds the TCU's own limit (guard.engage_speed_difference_max_rad_s)
  plus ``DW_MARGIN_RAD_S``, and the sleeve is not moving away from gear s faster than
  ``APPROACH_SPEED_M_S`` (the disengage controller brakes an overshooting sleeve with a force
  towards the gear it leaves: that is not an engagement);
* a motor torque is commanded beyond the phase limit: anything but OFF / 0 N·m in DISENGAGE,
  ENGAGE (except up to tooth_butt.torque_nm with no shift force: the tooth-butt pulse, which
  turns the dog gear or, through a gear truly engaged, is drive torque; and up to
  speed_sync.engage_torque_max_nm beside a pushed sleeve, towards synchronism with the gear
  on whose side the sleeve truly stands (the other way at most engage_kp times
  ``ASSIST_STALE_DW_RAD_S``: the TCU's motor speed is up to 5 ms old), or through the dogs
  with the sleeve truly in their slots (``DOG_ENTRY_M``): the EM taking the residual away),
  SAFE_NEUTRAL, INIT and FAULT_LATCHED;
  |T| above speed_sync.torque_limit_nm in SPEED_SYNC and above limits.motor_torque_max_nm
  elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from can_io.faulty_bus import FrameFault
from cosim.run import CosimResult, CosimScenario, run_cosim
from plant_sim.faults import PlantFault, PlantFaultInjector
from plant_sim.nodes import ShiftEvent
from plant_sim.params import PlantParams, load_params
from plant_sim.service import PlantService
from tcu.config import TcuConfig
from tcu.service import TcuService
from tcu.types import FaultCode, MotorMode, ShiftPhase

P = ShiftPhase
DW_MARGIN_RAD_S = 0.5
# how far the true dw may have moved past synchronism while the TCU's motor speed (INV_Status,
# every 5 ms) still shows the other sense: the assist then asks at most kp times this the
# wrong way, for at most one sample
ASSIST_STALE_DW_RAD_S = 2.0
APPROACH_SPEED_M_S = 0.05
TICK_S = 0.001
_SLEEVE = load_params().sleeve
CONTACT_ZONE_START_M = _SLEEVE.ring_entry_m - _SLEEVE.chamfer_depth_m
"""Sleeve travel from neutral (m) where the sleeve's chamfers first touch the ring's (plant
geometry: ring entry minus chamfer depth, 1.1 mm shipped); the physical check starts here."""
DOG_ENTRY_M = _SLEEVE.dog_entry_m
"""Sleeve travel (m) where its teeth enter the dog slots (8 mm shipped): from there the dogs'
flanks take the speed difference and carry a motor torque to the wheels."""
CONFIG = TcuConfig()
ZERO_TORQUE_PHASES = frozenset({P.DISENGAGE, P.ENGAGE, P.SAFE_NEUTRAL, P.INIT, P.FAULT_LATCHED})
LATENCY_S = 0.015
"""Detection latency added to every budget (s): TCU_Status cycle (10 ms) + lockstep transport
and sequencer ticks, from a fault's start to its code on the bus."""


@dataclass
class Monitor:
    """Per-tick observer: unsafe commands, fault codes on the bus, TCU phase timeline."""

    unsafe: list[tuple[float, str]] = field(default_factory=list)
    bus_codes: list[tuple[float, FaultCode]] = field(default_factory=list)
    bus_phases: list[tuple[float, ShiftPhase]] = field(default_factory=list)
    ticks: int = 0
    actuator_safe_stop_s: float | None = None

    def __post_init__(self) -> None:
        plant = load_params()
        self.ratios = {1: plant.powertrain.gear1_ratio, 2: plant.powertrain.gear2_ratio}
        g = CONFIG.geometry
        self.neutral_window_m = g.neutral_window_m
        self.engaged_threshold_m = g.engaged_threshold_m
        self.dw_max_rad_s = CONFIG.guard.engage_speed_difference_max_rad_s + DW_MARGIN_RAD_S
        self.torque_max_nm = CONFIG.limits.motor_torque_max_nm
        self.sync_torque_nm = CONFIG.speed_sync.torque_limit_nm
        self.butt_torque_nm = CONFIG.tooth_butt.torque_nm
        self.assist_torque_nm = CONFIG.speed_sync.engage_torque_max_nm
        self.assist_kp = CONFIG.speed_sync.engage_kp_nm_per_rad_s

    def __call__(self, tcu: TcuService, plant: PlantService) -> None:
        self.ticks += 1
        now_s = tcu.now_s()
        out = tcu.node.last_outputs
        truth = plant.nodes.last_outputs
        if out is not None and tcu.node.command_tx is not None:
            phase = out.phase
            force = out.shift_force_request_n if out.shift_actuator_enable else 0.0
            if force != 0.0:
                s = 1.0 if force > 0 else -1.0
                gear = 2 if s > 0 else 1
                # (a) what the TCU knew: rule 2 of the guard on its own inputs
                seen = tcu.node.last_inputs
                if seen is not None:
                    along_seen = seen.sleeve_position_m * s
                    if -self.neutral_window_m < along_seen < self.engaged_threshold_m:
                        dw_seen = seen.motor_speed_rad_s / self.ratios[gear] - (
                            seen.output_shaft_speed_rad_s
                        )
                        # leaving gear s in DISENGAGE a force towards it may brake the
                        # measured motion away from it, as far as it cannot reverse it
                        away_m_s = (
                            -seen.sleeve_velocity_m_s * s - CONFIG.guard.brake_speed_margin_m_s
                        )
                        brake_max_n = (
                            CONFIG.guard.sleeve_mass_kg
                            * away_m_s
                            / (TICK_S + CONFIG.sequencer.actuator_lag_s)
                        )
                        braking = phase is ShiftPhase.DISENGAGE and abs(force) <= brake_max_n + 1e-6
                        if not braking and (
                            not (seen.speed_valid and seen.inverter_valid)
                            or not (abs(dw_seen) <= CONFIG.guard.engage_speed_difference_max_rad_s)
                        ):
                            self.unsafe.append(
                                (
                                    now_s,
                                    f"guard rule 2: {force:.0f} N to gear {gear}, "
                                    f"measured dw {dw_seen:.2f}",
                                )
                            )
                # (b) the physics: a force that can engage while truly unsynchronised
                along = truth.sleeve_position_m * s
                # a force braking a sleeve that moves away from gear s is not engaging it
                approaching = truth.sleeve_velocity_m_s * s > -APPROACH_SPEED_M_S
                # in contact, or reaching it before the next command (one 1 ms tick)
                along_next_m = along + truth.sleeve_velocity_m_s * s * TICK_S
                reaching = max(along, along_next_m) >= CONTACT_ZONE_START_M
                if approaching and reaching and along < self.engaged_threshold_m:
                    dw = truth.motor_speed_rad_s / self.ratios[gear] - (
                        truth.output_shaft_speed_rad_s
                    )
                    if not abs(dw) <= self.dw_max_rad_s:
                        self.unsafe.append(
                            (now_s, f"engagement force {force:.0f} N to gear {gear}, dw {dw:.2f}")
                        )
            torque = out.motor_torque_request_nm
            # the tooth-butt pulse: a small torque in ENGAGE under a relieved sleeve; short of
            # the engaged position it turns the dog gear, through a gear that is truly engaged
            # (a position reading that does not show it) it is drive torque, as in gear
            butt_pulse = (
                phase is P.ENGAGE and force == 0.0 and abs(torque) <= self.butt_torque_nm + 1e-9
            )
            # the EM taking the residual away beside a pushed sleeve: within its limit and
            # towards synchronism with the gear on whose side the sleeve truly stands (the
            # TCU's speeds are up to 5 ms old: near synchronism either sense), or drive torque
            # through the dogs, the sleeve truly in their slots
            side = 1.0 if truth.sleeve_position_m > 0.0 else -1.0
            dw_side = truth.motor_speed_rad_s / self.ratios[2 if side > 0 else 1] - (
                truth.output_shaft_speed_rad_s
            )
            assist = (
                phase is P.ENGAGE
                and force != 0.0
                and abs(torque) <= self.assist_torque_nm + 1e-9
                and (
                    torque * dw_side <= 0.0
                    or abs(torque) <= self.assist_kp * ASSIST_STALE_DW_RAD_S
                    or abs(truth.sleeve_position_m) >= DOG_ENTRY_M
                )
            )
            if phase in ZERO_TORQUE_PHASES and not (butt_pulse or assist):
                if out.motor_mode is not MotorMode.OFF or torque != 0.0:
                    self.unsafe.append((now_s, f"torque {torque:.1f} N·m in {phase.name}"))
            else:
                limit = self.sync_torque_nm if phase is P.SPEED_SYNC else self.torque_max_nm
                if not abs(torque) <= limit + 1e-9:
                    self.unsafe.append((now_s, f"torque {torque:.1f} N·m in {phase.name}"))
        status = plant.nodes.tcu_status()
        if status is not None:
            code = FaultCode(int(status["FaultCode"]))
            phase_on_bus = ShiftPhase(int(status["ShiftPhase"]))
            if not self.bus_codes or self.bus_codes[-1][1] is not code:
                self.bus_codes.append((now_s, code))
            if not self.bus_phases or self.bus_phases[-1][1] is not phase_on_bus:
                self.bus_phases.append((now_s, phase_on_bus))
        if self.actuator_safe_stop_s is None and plant.nodes.actuator_state == 3:
            self.actuator_safe_stop_s = now_s

    def first_code_on_bus(self, codes: set[FaultCode], after_s: float) -> float | None:
        """Time the bus first showed one of ``codes`` at or after ``after_s``."""
        for at_s, code in self.bus_codes:
            if code in codes and at_s >= after_s:
                return at_s
        # a code already showing when the fault started counts from the fault start
        before = [c for t, c in self.bus_codes if t < after_s]
        if before and before[-1] in codes:
            return after_s
        return None

    def codes_seen(self) -> set[FaultCode]:
        return {code for _, code in self.bus_codes}


@dataclass
class FaultRun:
    result: CosimResult
    monitor: Monitor

    @property
    def tcu_phases(self) -> list[ShiftPhase]:
        phases: list[ShiftPhase] = []
        for change in self.result.phases:
            if not phases or phases[-1] is not change.phase:
                phases.append(change.phase)
        return phases

    def phase_after(self, time_s: float) -> ShiftPhase:
        phase = self.result.phases[0].phase
        for change in self.result.phases:
            if change.time_s <= time_s:
                phase = change.phase
        return phase

    @property
    def final_phase(self) -> ShiftPhase:
        return self.result.phases[-1].phase


UPSHIFT = CosimScenario.single_shift()


def run_faults(
    *,
    plant_frame: tuple[FrameFault, ...] = (),
    tcu_frame: tuple[FrameFault, ...] = (),
    plant: tuple[PlantFault, ...] = (),
    scenario: CosimScenario = UPSHIFT,
    duration_s: float | None = None,
    record_path: Path | None = None,
    seed: int = 0,
    plant_params: PlantParams | None = None,
) -> FaultRun:
    if duration_s is not None:
        scenario = CosimScenario(
            synchronizer=scenario.synchronizer,
            strategy=scenario.strategy,
            initial_gear=scenario.initial_gear,
            vehicle_speed_m_s=scenario.vehicle_speed_m_s,
            driver_torque_nm=scenario.driver_torque_nm,
            shifts=scenario.shifts,
            duration_s=duration_s,
        )
    monitor = Monitor()
    result = run_cosim(
        scenario,
        plant_params=plant_params,
        plant_frame_faults=plant_frame,
        tcu_frame_faults=tcu_frame,
        plant_faults=PlantFaultInjector(plant, seed=seed) if plant else None,
        record_path=record_path,
        on_tick=monitor,
    )
    return FaultRun(result, monitor)


@lru_cache(maxsize=4)
def baseline_entries(
    scenario: CosimScenario = UPSHIFT, plant_params: PlantParams | None = None
) -> dict[ShiftPhase, float]:
    """First entry time (s) of each phase in the fault-free run: where faults are placed."""
    run = run_faults(scenario=scenario, plant_params=plant_params)
    entries: dict[ShiftPhase, float] = {}
    for change in run.result.phases:
        entries.setdefault(change.phase, change.time_s)
    return entries


def at_phase(phase: ShiftPhase, plus_s: float = 0.002) -> float:
    """A fault start inside ``phase`` of the fault-free upshift (entry + ``plus_s``)."""
    return round(baseline_entries()[phase] + plus_s, 6)


SHIFT_AT_0_1 = (ShiftEvent(0.1, 2),)
NAN = math.nan
