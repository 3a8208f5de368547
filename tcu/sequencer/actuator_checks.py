"""Whether SAC_Status tells the truth about the sleeve: the checks the sequencer runs on it in
every cycle (a position frozen under a push, a force the TCU did not command, a push echoed
late, a position step the velocities cannot make). Each keeps its own timers and history; the
sequencer raises POSITION_IMPLAUSIBLE on any of them (docs/faults.md)."""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING

from tcu.config import TcuConfig
from tcu.sequencer.force_echo import ForceEcho
from tcu.types import TIME_EPS_S, ShiftPhase, TcuInputs

if TYPE_CHECKING:
    from tcu.sequencer.readings import Validity

P = ShiftPhase
# phases in which the shift force moves a free sleeve (no blocker holds it back)
FREE_MOVE_PHASES = frozenset({P.DISENGAGE, P.SAFE_NEUTRAL})


class ActuatorChecks:
    """The actuator signal's plausibility checks, with their state."""

    def __init__(self, config: TcuConfig) -> None:
        self.config = config
        # frozen position under force (see position_frozen_under_force)
        self.frozen_impulse_n_s = 0.0
        self.frozen_frames = 0
        self._frozen_reference_m: float | None = None
        self.sleeve_broke_away = False
        # the still episode began with a reading that stopped without slowing down
        self.frozen_after_dead_stop = False
        self._frozen_last_reading: tuple[float, float] | None = None
        self._frozen_since_reading_s = 0.0
        # modelled actuator force (see more_force_than_commanded) and its recent values
        self.force_model_n = 0.0
        self._force_history: deque[tuple[float, float]] = deque()
        self._force_clock_s = 0.0
        self.force_excess_s = 0.0
        self.force_echo = ForceEcho(
            config.sequencer.force_echo_threshold_n, config.sequencer.force_echo_max_frames
        )
        # last fresh (position, velocity) and the time since it, for the step check
        self._last_reading: tuple[float, float] | None = None
        self._since_reading_s = 0.0

    def phase_entered(self) -> None:
        """A phase begins: what the frozen-position check learnt of the sleeve is the old one's."""
        self.sleeve_broke_away = False
        self.frozen_after_dead_stop = False

    def position_frozen_under_force(
        self,
        phase: ShiftPhase,
        position_distrusted: bool,
        inputs: TcuInputs,
        valid: Validity,
        dt_s: float,
        force_command_n: float = 0.0,
    ) -> bool:
        """True when the sleeve is pushed but its position reading does not move.

        In DISENGAGE and SAFE_NEUTRAL no blocker holds the sleeve against the push: fresh readings
        that stay within ``sequencer.frozen_position_tolerance_m`` of each other, with the
        reported velocity within ``frozen_position_velocity_max_m_s``, in two frames at least,
        while the reported force (counted from ``frozen_position_free_force_min_n`` where the
        sleeve is free, from ``frozen_position_force_min_n`` elsewhere) adds up to
        ``frozen_position_impulse_free_n_s`` short of ``geometry.first_contact_m``
        (``..._end_stop_n_s`` beyond it, among the synchronizer's teeth, whose flanks a wound
        guide ring presses, and at the end stop, where breaking away is slow) mean a frozen
        sensor; a loop on a frozen reading pushes the sleeve across neutral into the other
        gear. Once the sleeve has been measured leaving towards neutral faster than
        ``frozen_position_breakaway_speed_m_s`` in the phase, a push towards neutral counts
        against the free impulse short of ``frozen_position_breakaway_free_m`` too: the tips
        of the chamfers it has left hold nothing on its way out (their teeth can). Only
        fresh SAC_Status frames count (``actuator_age_s`` < dt), so lost frames (held values)
        are left to the RX timeout. Not in ENGAGE, where a blocker legitimately holds the
        sleeve still; short of first contact any reported force counts, beyond it only a
        force in the direction of the TCU's command.
        """
        cfg = self.config.sequencer
        if phase not in FREE_MOVE_PHASES or not valid.actuator or position_distrusted:
            self._frozen_reference_m = None
            self.frozen_impulse_n_s = 0.0
            self._frozen_last_reading = None
            return False
        self._frozen_since_reading_s += dt_s
        if not inputs.actuator_age_s < dt_s:
            return False  # no new reading this cycle: neither evidence nor counter-evidence
        x = inputs.sleeve_position_m
        if inputs.sleeve_velocity_m_s * x < -cfg.frozen_position_breakaway_speed_m_s * abs(x):
            self.sleeve_broke_away = True
        reference = self._frozen_reference_m
        still = abs(inputs.sleeve_velocity_m_s) <= cfg.frozen_position_velocity_max_m_s
        dead_stop = still and self.stopped_without_slowing(x)
        self._frozen_last_reading = (x, inputs.sleeve_velocity_m_s)
        self._frozen_since_reading_s = 0.0
        if (
            reference is None
            or not abs(x - reference) <= cfg.frozen_position_tolerance_m
            or not still
        ):
            self._frozen_reference_m = x if still else None
            self.frozen_after_dead_stop = dead_stop
            self.frozen_impulse_n_s = 0.0
            self.frozen_frames = 0
            return False
        force_n = abs(inputs.shift_force_actual_n)
        # short of the synchronizer nothing holds the sleeve, whichever way the force acts;
        # beyond, only the push the TCU commands counts: a force left over from before
        # (pressing the sleeve into a blocker it was engaging) legitimately holds it still
        short_of_contact = abs(x) < self.config.geometry.first_contact_m
        pushing = inputs.shift_force_actual_n * force_command_n > 0.0
        # among the teeth (a wound guide ring's flanks) and at the end stop breaking away
        # takes a firm push and longer, unless the sleeve has already left them
        towards_neutral = force_command_n * x < 0.0
        free = (
            short_of_contact
            or self.frozen_after_dead_stop
            or (
                self.sleeve_broke_away
                and towards_neutral
                and abs(x) < cfg.frozen_position_breakaway_free_m
            )
        )
        force_min_n = (
            cfg.frozen_position_free_force_min_n if free else cfg.frozen_position_force_min_n
        )
        if (pushing or short_of_contact) and force_n >= force_min_n:
            self.frozen_impulse_n_s += force_n * dt_s
            self.frozen_frames += 1
        needed_n_s = (
            cfg.frozen_position_impulse_free_n_s
            if free
            else cfg.frozen_position_impulse_end_stop_n_s
        )
        return self.frozen_frames >= 2 and self.frozen_impulse_n_s >= needed_n_s

    def stopped_without_slowing(self, x_m: float) -> bool:
        """True when the previous fresh reading moved faster than
        ``frozen_position_dead_stop_speed_m_s`` and this one, at rest, still lies more than
        ``frozen_position_dead_stop_travel`` of that velocity's travel over the time between
        them (+ ``position_step_jitter_s``) further on: a sleeve stopped by teeth slows
        within the frame, a sensor freezing on a moving sleeve shows it at full speed to the
        end."""
        cfg = self.config.sequencer
        last = self._frozen_last_reading
        if last is None:
            return False
        x0_m, v0_m_s = last
        if not abs(v0_m_s) > cfg.frozen_position_dead_stop_speed_m_s:
            return False
        span_s = self._frozen_since_reading_s + cfg.position_step_jitter_s
        travelled_m = (x_m - x0_m) * math.copysign(1.0, v0_m_s)
        return travelled_m > cfg.frozen_position_dead_stop_travel * abs(v0_m_s) * span_s

    def more_force_than_commanded(
        self,
        phase: ShiftPhase,
        inputs: TcuInputs,
        valid: Validity,
        force_command_n: float,
        dt_s: float,
    ) -> bool:
        """True when SAC_Status keeps reporting a force the TCU did not command.

        The commands through a first-order lag of ``sequencer.actuator_lag_s`` model the force
        the actuator should report; its range over ``force_envelope_s`` (and zero) allows for
        the transport. A reported force outside that range by ``force_excess_tolerance_n``
        (more than commanded, or against every command) in fresh
        frames for ``force_excess_time_s`` means the frame shows an older state than the
        commands (frames delayed, e.g. replaying a push the TCU has since stopped) or an
        actuator pushing on its own: either way its position cannot close a loop. Checked
        outside INIT and FAULT_LATCHED (the TCU commands nothing there). In SAFE_NEUTRAL a
        reported |force| below the model's smallest |value| over the envelope by the same
        tolerance counts too (frames older than the push): elsewhere a weak or jammed actuator
        is left to the phase timeouts and their limp reaction.
        """
        cfg = self.config.sequencer
        lag_s = cfg.actuator_lag_s
        if math.isfinite(force_command_n):
            alpha = 1.0 if lag_s <= 0.0 else 1.0 - math.exp(-dt_s / lag_s)
            self.force_model_n += (force_command_n - self.force_model_n) * alpha
        self._force_clock_s += dt_s
        history = self._force_history
        history.append((self._force_clock_s, self.force_model_n))
        while history[0][0] < self._force_clock_s - cfg.force_envelope_s:
            history.popleft()
        if phase is P.INIT or phase is P.FAULT_LATCHED or not valid.actuator:
            self.force_excess_s = 0.0
            return False
        if not inputs.actuator_age_s < dt_s:
            return False  # no new frame: held values are the RX timeout's business
        reported_n = inputs.shift_force_actual_n
        tolerance_n = cfg.force_excess_tolerance_n
        modelled = [value for _, value in history]
        # less force than commanded (down to none) is not excess: a weak actuator
        lowest_n = min(0.0, min(modelled))
        highest_n = max(0.0, max(modelled))
        excess = not (lowest_n - tolerance_n <= reported_n <= highest_n + tolerance_n)
        # in SAFE_NEUTRAL also less force than commanded: frames older than the push (or an
        # actuator not following); stopping the loop is the safe reaction to either there
        deficit = phase is P.SAFE_NEUTRAL and abs(reported_n) < (
            min(abs(value) for value in modelled) - tolerance_n
        )
        if not (excess or deficit):
            self.force_excess_s = 0.0
            return False
        self.force_excess_s += dt_s
        return self.force_excess_s >= cfg.force_excess_time_s - TIME_EPS_S

    def force_echo_late(
        self, phase: ShiftPhase, inputs: TcuInputs, valid: Validity, dt_s: float
    ) -> bool:
        """True when SAC_Status echoed the start or the reversal of a push only after more
        than ``sequencer.force_echo_max_frames`` fresh frames (see :mod:`.force_echo`): its
        values, the position among them, are older than they look. In DISENGAGE, whose loop
        on a free sleeve such a delay makes unstable (elsewhere an actuator building its force
        slowly, against a blocker or weakened, echoes late as well)."""
        if phase is not P.DISENGAGE or not valid.actuator:
            self.force_echo.reset()
            return False
        fresh = inputs.actuator_age_s < dt_s
        return self.force_echo.update(self.force_model_n, inputs.shift_force_actual_n, fresh)

    def position_step_implausible(
        self,
        phase: ShiftPhase,
        position_distrusted: bool,
        inputs: TcuInputs,
        valid: Validity,
        dt_s: float,
    ) -> bool:
        """True when the position moved between two fresh frames by more than the reported
        velocities allow.

        With v0, v1 the velocities of the two frames and T the time between them (+-
        ``position_step_jitter_s``), the sleeve moved by at least min(v0, v1)·T and at most
        max(v0, v1)·T (an impact only slows it), give or take ``a·T²/2`` of the push alone
        (``position_step_accel_max_m_s2``) and ``position_step_tolerance_m``; with both
        readings within ``position_step_bounce_span_m`` of neutral (between the rings, where
        a fast sleeve bounces off both in one frame) by at most max(|v0|, |v1|)·T either way,
        give or take the same. Outside INIT
        and FAULT_LATCHED; restarts after a break or once the position is distrusted.
        """
        cfg = self.config.sequencer
        if phase is P.INIT or phase is P.FAULT_LATCHED or not valid.actuator or position_distrusted:
            self._last_reading = None
            return False
        self._since_reading_s += dt_s
        if not inputs.actuator_age_s < dt_s:
            return False
        x1, v1 = inputs.sleeve_position_m, inputs.sleeve_velocity_m_s
        last, elapsed_s = self._last_reading, self._since_reading_s
        self._last_reading = (x1, v1)
        self._since_reading_s = 0.0
        if last is None:
            return False
        x0, v0 = last
        t_short_s = max(0.0, elapsed_s - cfg.position_step_jitter_s)
        t_long_s = elapsed_s + cfg.position_step_jitter_s
        slack_m = cfg.position_step_accel_max_m_s2 * t_long_s**2 / 2.0 + (
            cfg.position_step_tolerance_m
        )
        if max(abs(x0), abs(x1)) < cfg.position_step_bounce_span_m:
            # between the rings: bounces off both within the frame reverse it
            reach_m = max(abs(v0), abs(v1)) * t_long_s + slack_m
            return not abs(x1 - x0) <= reach_m  # also NaN
        v_low, v_high = min(v0, v1), max(v0, v1)
        low_m = min(v_low * t_short_s, v_low * t_long_s) - slack_m
        high_m = max(v_high * t_short_s, v_high * t_long_s) + slack_m
        return not low_m <= x1 - x0 <= high_m  # also NaN
