"""The sensors against what the sequencer knows: a sleeve position outside the travel or not
showing the engaged gear, a speed difference an engaged gear cannot have, an output-shaft speed
that jumps. Debounced by ``sequencer.plausibility_debounce_s``; the speed jump is held until
the faults are cleared (the signal is not trusted after it)."""

from __future__ import annotations

from tcu.config import TcuConfig
from tcu.sequencer.readings import Validity, gear_from_position
from tcu.types import TIME_EPS_S, FaultCode, Gear, ShiftPhase, TcuInputs

P = ShiftPhase

# phases in which the engaged gear is known and must match the sleeve position and the speeds
_IN_GEAR_PHASES = frozenset({P.IN_GEAR, P.TORQUE_REDUCTION, P.TORQUE_RESTORE})

OUTPUT_SPEED_STEP_MAX_RAD_S = 40.0
"""Largest plausible change of the output-shaft speed between two TSM readings (1 ms apart;
sized when they were 5 ms apart, which it still covers). The vehicle itself changes it by
< 3 rad/s in 5 ms (30 m/s² at the wheels), but the light sleeve/hub/output shaft rings by up to
14.5 rad/s per 5 ms when the sleeve leaves a gear (co-simulation, every strategy and
synchronizer); 40 rad/s keeps a margin of 2.7 and still sees a speed signal lost above about
2.7 m/s."""


class SensorPlausibility:
    """The plausibility checks of the position and speed readings, with their debounce."""

    def __init__(self, config: TcuConfig) -> None:
        self.geometry = config.geometry
        self.sequencer = config.sequencer
        self.implausible_s = 0.0
        self.speed_jumped = False
        self._last_output_speed_rad_s: float | None = None

    def check(
        self,
        phase: ShiftPhase,
        engaged_gear: Gear,
        inputs: TcuInputs,
        valid: Validity,
        engaged_dw_rad_s: float,
        dt_s: float,
    ) -> FaultCode:
        """The code of an implausibility that has lasted the debounce time, else NONE.

        ``engaged_dw_rad_s``: the engaged gear's speed difference (NaN: unknown)."""
        self._watch_output_speed(inputs, valid)
        implausible = self._implausibility(phase, engaged_gear, inputs, valid, engaged_dw_rad_s)
        if implausible is FaultCode.NONE:
            self.implausible_s = 0.0
            return FaultCode.NONE
        self.implausible_s += dt_s
        if self.implausible_s >= self.sequencer.plausibility_debounce_s - TIME_EPS_S:
            return implausible
        return FaultCode.NONE

    def phase_entered(self) -> None:
        self.implausible_s = 0.0

    def _watch_output_speed(self, inputs: TcuInputs, valid: Validity) -> None:
        """A step of the output-shaft speed between two readings larger than
        :data:`OUTPUT_SPEED_STEP_MAX_RAD_S` is a sensor fault, in any phase: a lost speed
        signal during a synchronisation would otherwise be synchronised to."""
        if not valid.speed:
            self._last_output_speed_rad_s = None
            return
        speed = inputs.output_shaft_speed_rad_s
        last = self._last_output_speed_rad_s
        if last is not None and abs(speed - last) > OUTPUT_SPEED_STEP_MAX_RAD_S:
            self.speed_jumped = True  # held until clear_faults: the signal is not trusted
        self._last_output_speed_rad_s = speed

    def _implausibility(
        self,
        phase: ShiftPhase,
        engaged_gear: Gear,
        inputs: TcuInputs,
        valid: Validity,
        engaged_dw_rad_s: float,
    ) -> FaultCode:
        if self.speed_jumped and phase is not P.FAULT_LATCHED:
            return FaultCode.SPEED_IMPLAUSIBLE
        if phase is P.FAULT_LATCHED or not valid.actuator:
            return FaultCode.NONE
        g = self.geometry
        if abs(inputs.sleeve_position_m) > g.travel_max_m:
            return FaultCode.POSITION_IMPLAUSIBLE
        if phase in _IN_GEAR_PHASES:
            measured = gear_from_position(
                inputs.sleeve_position_m, g.engaged_threshold_m, g.neutral_window_m
            )
            if measured is not engaged_gear:
                return FaultCode.POSITION_IMPLAUSIBLE
            if abs(engaged_dw_rad_s) > self.sequencer.speed_plausibility_tolerance_rad_s:
                return FaultCode.SPEED_IMPLAUSIBLE
        return FaultCode.NONE
