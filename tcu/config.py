"""Typed, frozen TCU calibration loaded from TOML.

Every section is a frozen dataclass; each numeric field declares its allowed range and unit in
its metadata, and each section validates itself on construction, so a configuration built in
code is checked exactly like one read from a file. Unknown keys and out-of-range values raise
:class:`TcuConfigError` with a one-line message naming the dotted key and the allowed range.

``load_config(None)`` returns the defaults; ``tcu/data/tcu_default.toml`` lists every key with
its default value and unit.
"""

from __future__ import annotations

import dataclasses
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from tcu.config_base import (
    RPM_TO_RAD_S,
    _choice,
    _num,
    _Section,
)
from tcu.config_base import TcuConfigError as TcuConfigError
from tcu.config_driveline import DrivelineConfig, TorqueShapingConfig
from tcu.config_strategy import (
    DISENGAGE_STRATEGY_NAMES as DISENGAGE_STRATEGY_NAMES,
)
from tcu.config_strategy import STRATEGY_NAMES as STRATEGY_NAMES
from tcu.config_strategy import ConstantForceConfig as ConstantForceConfig
from tcu.config_strategy import DisengageDualPiConfig as DisengageDualPiConfig
from tcu.config_strategy import DualPiConfig as DualPiConfig
from tcu.config_strategy import ForceProfileConfig as ForceProfileConfig
from tcu.config_strategy import FuzzyDualPiConfig as FuzzyDualPiConfig
from tcu.config_strategy import PiPositionConfig as PiPositionConfig
from tcu.config_strategy import StrategyConfig as StrategyConfig


@dataclass(frozen=True, slots=True)
class SchedulerConfig(_Section):
    """Real-time executive settings (periods in s)."""

    SECTION: ClassVar[str] = "scheduler"
    base_period_s: float = _num(0.001, 1e-5, 1.0, "s")
    # sleep until this long before a deadline, then busy-wait the rest on perf_counter_ns
    spin_window_s: float = _num(200e-6, 0.0, 0.01, "s")
    # SCHED_FIFO priority; 0 leaves the default scheduler
    realtime_priority: int = _num(0, 0, 99, "")
    # CPU to pin the loop to; -1 leaves the affinity alone
    cpu_affinity: int = _num(-1, -1, 1023, "")
    # gc.freeze() + gc.disable() before the loop
    gc_freeze: bool = False
    # Linux timer slack of the loop thread (ns); 0 leaves the default (50 µs)
    timer_slack_ns: int = _num(0, 0, 1_000_000, "ns")
    overrun_policy: str = _choice("skip", ("skip", "resync"))
    stats_window: int = _num(100_000, 100, 10_000_000, "samples")


@dataclass(frozen=True, slots=True)
class GeometryConfig(_Section):
    """The TCU's own calibration of the gearbox geometry (positions in m, ratios -)."""

    SECTION: ClassVar[str] = "geometry"
    # defaults: the gearbox of the shipped plant parameters (plant_sim/data/default_params.toml)
    gear1_ratio: float = _num(2.4, 1.0, 20.0, "")
    gear2_ratio: float = _num(1.2, 0.3, 20.0, "")
    # sleeve position where a gear is fully engaged (gear 1 at -x, gear 2 at +x)
    sleeve_engaged_position_m: float = _num(0.010, 0.001, 0.03, "m")
    # |x| beyond this counts as engaged
    engaged_threshold_m: float = _num(0.0095, 0.0005, 0.03, "m")
    # |x| within this counts as neutral
    neutral_window_m: float = _num(0.0005, 0.00005, 0.01, "m")
    # |x| from which the synchronizer's teeth can hold the sleeve (its first contact, the
    # guide-ring roofs, is at 1.1 mm in the shipped plant); short of it nothing does
    first_contact_m: float = _num(0.0008, 0.0, 0.03, "m")
    # |x| beyond this is physically impossible (sensor fault)
    travel_max_m: float = _num(0.012, 0.001, 0.05, "m")

    def _check(self) -> None:
        if not self.gear1_ratio > self.gear2_ratio:
            raise TcuConfigError(
                f"geometry.gear1_ratio = {self.gear1_ratio!r} must be larger than "
                f"geometry.gear2_ratio = {self.gear2_ratio!r}"
            )
        if not self.neutral_window_m < self.engaged_threshold_m:
            raise TcuConfigError(
                f"geometry.neutral_window_m must be below geometry.engaged_threshold_m "
                f"({self.engaged_threshold_m!r} m)"
            )
        if not self.engaged_threshold_m <= self.sleeve_engaged_position_m:
            raise TcuConfigError(
                f"geometry.engaged_threshold_m must be at most "
                f"geometry.sleeve_engaged_position_m ({self.sleeve_engaged_position_m!r} m)"
            )
        if not self.sleeve_engaged_position_m < self.travel_max_m:
            raise TcuConfigError(
                f"geometry.travel_max_m must exceed geometry.sleeve_engaged_position_m "
                f"({self.sleeve_engaged_position_m!r} m)"
            )


@dataclass(frozen=True, slots=True)
class LimitsConfig(_Section):
    """Absolute command limits (N, N·m, rad/s)."""

    SECTION: ClassVar[str] = "limits"
    shift_force_max_n: float = _num(300.0, 1.0, 2000.0, "N")
    motor_torque_max_nm: float = _num(250.0, 1.0, 2000.0, "N·m")
    motor_speed_max_rad_s: float = _num(1200.0, 10.0, 5000.0, "rad/s")


@dataclass(frozen=True, slots=True)
class SequencerConfig(_Section):
    """Shift sequence: per-phase time budgets (s), ramps, retries, plausibility."""

    SECTION: ClassVar[str] = "sequencer"
    # the torque phases' budgets are margins: beyond them each has the time its S-curve needs
    # from the torque it starts at (torque_shaping) before TORQUE_RAMP_TIMEOUT
    torque_reduction_budget_s: float = _num(0.3, 0.001, 10.0, "s")
    # a healthy disengagement may stall among the ring teeth for 100 ms under the loop's push
    # and take 80 ms more to settle at neutral after breaking free (healthy soak, spring)
    disengage_budget_s: float = _num(0.3, 0.001, 10.0, "s")
    speed_sync_budget_s: float = _num(1.0, 0.001, 10.0, "s")
    engage_budget_s: float = _num(0.8, 0.001, 10.0, "s")
    torque_restore_budget_s: float = _num(0.5, 0.001, 10.0, "s")
    safe_neutral_budget_s: float = _num(0.5, 0.001, 10.0, "s")
    # the EM torque's rate never exceeds this (N·m/s), whatever torque_shaping allows
    torque_ramp_rate_nm_s: float = _num(1000.0, 1.0, 1e6, "N·m/s")
    # the reported EM torque within this of the torque that transmits none counts as zero
    torque_zero_tolerance_nm: float = _num(5.0, 0.0, 100.0, "N·m")
    # engagement attempts after the first (back off to neutral, re-sync, engage again)
    engage_retries: int = _num(1, 0, 10, "")
    plausibility_debounce_s: float = _num(0.02, 0.0, 1.0, "s")
    # in DISENGAGE and SAFE_NEUTRAL a sleeve pushed with at least frozen_position_force_min_n
    # of reported force moves: fresh position readings that stay within the tolerance while
    # the reported force adds up to the impulse are a frozen sensor (not debounced further).
    # Short of first contact the sleeve is free: pushed towards neutral the detent helps, and
    # the disengagement's loop holds only about 20 N on a reading frozen just outside the
    # neutral window (counted from frozen_position_free_force_min_n there). Breaking away
    # from the end stop takes a firm push (from frozen_position_force_min_n: a weak actuator
    # cannot) and is slow: nominal pushes there move it 3 um after 0.6 N*s (measured)
    frozen_position_force_min_n: float = _num(30.0, 1.0, 10000.0, "N")
    frozen_position_free_force_min_n: float = _num(12.0, 1.0, 10000.0, "N")
    frozen_position_tolerance_m: float = _num(3e-6, 0.0, 0.001, "m")
    # ... with the reported velocity within this too, in two fresh frames at least (a sleeve
    # turning round under a braking force stands still for one frame at most)
    frozen_position_velocity_max_m_s: float = _num(0.005, 0.0, 1.0, "m/s")
    frozen_position_impulse_free_n_s: float = _num(0.05, 0.001, 100.0, "N·s")
    frozen_position_impulse_end_stop_n_s: float = _num(1.5, 0.001, 100.0, "N·s")
    # a sleeve measured moving towards neutral faster than this in the phase has broken away:
    # short of frozen_position_breakaway_free_m (the rings' chamfers it has left: the shipped
    # gearbox's ring teeth begin 3.5 mm out) nothing on its way out holds it, so a push
    # towards neutral on a still reading counts against the free impulse there; further in,
    # the ring teeth can (measured: 100 ms under 200 N, spring synchronizer)
    frozen_position_breakaway_speed_m_s: float = _num(0.1, 0.0, 10.0, "m/s")
    frozen_position_breakaway_free_m: float = _num(0.0032, 0.0, 0.03, "m")
    # a reading that comes to rest in one frame from faster than dead_stop_speed, having
    # moved more than dead_stop_travel of the distance its previous velocity covers in the
    # frame (+ position_step_jitter_s), stopped without slowing down: a sensor freezing on a
    # moving sleeve. A real sleeve stopped by teeth slows within the frame (measured in the
    # healthy soak: at most 0.40 of that distance, 0.5 with constant deceleration over 1 ms
    # and no jitter); the still episode that starts there is judged with the free impulse
    frozen_position_dead_stop_speed_m_s: float = _num(0.1, 0.0, 10.0, "m/s")
    frozen_position_dead_stop_travel: float = _num(0.5, 0.0, 10.0, "")
    # SAC_Status reporting more force than was commanded, or force the other way, shows an
    # older state than the commands (frames delayed) or an actuator pushing on its own: its
    # position is not trusted. Model: the commanded force through a first-order lag of
    # actuator_lag_s; the reported force may leave the model's range over the last
    # force_envelope_s (transport, jitter, delays the loop tolerates) by
    # force_excess_tolerance_n, in fresh
    # frames for force_excess_time_s at most. Less force than commanded (a weak or jammed
    # actuator) is left to the phase timeouts, except in SAFE_NEUTRAL (below the model's
    # smallest |value| by the tolerance), where stopping the loop is safe either way.
    actuator_lag_s: float = _num(0.003, 0.0, 0.1, "s")
    force_envelope_s: float = _num(0.006, 0.001, 0.1, "s")
    force_excess_tolerance_n: float = _num(80.0, 1.0, 10000.0, "N")
    force_excess_time_s: float = _num(0.001, 0.001, 1.0, "s")
    # a push (modelled force past force_echo_threshold_n, from rest or reversed) that
    # SAC_Status echoes only after more than force_echo_max_frames fresh frames shows values
    # older than they look (frames held up on the way); an actuator reports it within a frame
    # or two
    force_echo_threshold_n: float = _num(5.0, 0.1, 1000.0, "N")
    force_echo_max_frames: int = _num(1, 1, 100, "")
    # a position reading must move as the reported velocity says: between two fresh frames
    # (dt apart, +- position_step_jitter_s) it stays within what the velocities at both ends
    # allow (impacts only slow the sleeve) plus position_step_accel_max_m_s2 (the push alone:
    # 300 N on 1.2 kg is 250 m/s^2) and position_step_tolerance_m; a step beyond (an offset
    # that appears, noise, a glitch) is POSITION_IMPLAUSIBLE. Needs SleeveVelocity measured
    # independently of SleevePosition (e.g. from the actuator's motor); a huge acceleration
    # disables it
    position_step_accel_max_m_s2: float = _num(400.0, 1.0, 1e9, "m/s²")
    position_step_jitter_s: float = _num(0.0005, 0.0, 0.01, "s")
    position_step_tolerance_m: float = _num(2e-5, 0.0, 0.01, "m")
    # ... except between the two synchronizers' rings (both readings within this of neutral):
    # a sleeve rattling between them at 3 m/s bounces off both within one frame (healthy soak,
    # spring synchronizer: +1.33 to -1.27 mm at +2.8 and +3.0 m/s), so there it may move
    # either way, as far as the faster velocity carries it (the shipped gearbox's rings meet
    # the sleeve from 1.1 mm, their chamfers end at 1.9 mm)
    position_step_bounce_span_m: float = _num(0.002, 0.0, 0.03, "m")
    # after SAC_Status was invalid (RX timeout, errors), no closed-loop force until its frames
    # have been valid this long: the reported force must first show that they are current
    actuator_resume_hold_s: float = _num(0.005, 0.0, 1.0, "s")
    # at start-up an actuator may still report SAFE_STOP for a TCU that went silent before
    # this one (a restart): INIT waits this long for it to accept our commands and leave
    # SAFE_STOP, and only then counts it as ACTUATOR_REPORTED_FAULT
    startup_safe_stop_s: float = _num(0.1, 0.0, 10.0, "s")
    # no closed-loop force on a position older than this (s; SAC_Status comes every 1 ms,
    # one frame late or lost is tolerated): frames held up behind a delayed one, or rejected
    # ones, leave the loop blind well inside the RX timeout
    position_max_age_s: float = _num(0.0015, 0.0, 1.0, "s")
    # the sleeve must stay beyond the engaged threshold this long before torque comes back
    # (a sleeve that bounces off the end stop is not engaged yet)
    engaged_hold_s: float = _num(0.005, 0.0, 0.1, "s")
    # ... and not rebounding off the end stop faster than this (m/s): a sleeve on its way
    # back out is not home, and torque on the dog flanks would then hold it short of the
    # engaged position
    engaged_rebound_max_m_s: float = _num(0.02, 0.0, 10.0, "m/s")
    # neutral is reached when the sleeve is in the neutral window no faster than this (m/s): a
    # sleeve kicked out of the old gear crosses neutral, and without the disengagement's
    # loop braking it there it runs into a synchronizer
    neutral_settle_velocity_m_s: float = _num(0.02, 0.0, 10.0, "m/s")
    # ... for this long (s): at the instant the braking turns the sleeve round it is at rest
    neutral_hold_s: float = _num(0.005, 0.0, 0.1, "s")
    # in ENGAGE, the target's |dw| beyond guard.engage_speed_difference_max_rad_s this long
    # (the guard withholds the push) starts the retry at once instead of waiting out the
    # budget; longer than the output shaft's ringing on the dogs
    sync_lost_s: float = _num(0.03, 0.001, 1.0, "s")
    # |motor/i_g - output shaft| allowed while in gear (at the output shaft)
    speed_plausibility_tolerance_rad_s: float = _num(10.0, 0.1, 1000.0, "rad/s")
    # how long a non-latching code (SHIFT_REJECTED, GUARD_LIMITED) stays visible
    transient_fault_hold_s: float = _num(0.05, 0.0, 10.0, "s")
    # dt used when the caller passes a non-finite or non-positive dt
    nominal_dt_s: float = _num(0.001, 1e-5, 0.1, "s")


@dataclass(frozen=True, slots=True)
class SpeedSyncConfig(_Section):
    """EM active speed synchronisation (paper Section 3.2 step 3, Fig. 8).

    The EM brings the speed difference dw = motor/i_target - output shaft (rad/s at the output
    shaft) not to zero but to a small residual ``residual_rad_s`` that the synchronizer removes
    (the paper engages "with a small speed difference", 30 rpm, eliminated by the torque
    spring; the default is 45 rpm, see the field). The residual's sign is the shift's natural
    one: + towards gear 2 (upshift, the dog gear turns faster than the sleeve), - towards gear
    1, flipped when driving backwards.
    SPEED_SYNCED: dw in the target's sense between ``residual_min_rad_s`` and the target
    (widened by ``tolerance_rad_s`` beyond it) for ``hold_s`` (a normal shift comes from beyond
    the target, and one that overshoots towards zero still counts; a retry, whose engagement
    took the speed difference away, is brought back first: engaging without it butts). An
    abort to the old gear takes anything between zero and the target, widened by the tolerance
    (the EM may be what failed; that gear is about synchronous already, and a butt there is
    resolved in ENGAGE).
    ``mode = "torque"``: the TCU's PI on dw - target requests a torque; ``mode =
    "time-optimal"``: the motor's whole torque, then a ramp down at ``torque_rate_max_nm_s``
    that ends at the target (tcu/control/speed_sync.py); ``mode = "speed"``: the
    TCU requests the motor speed i_target * (output shaft + target) and the inverter closes
    the loop.
    """

    SECTION: ClassVar[str] = "speed_sync"
    mode: str = _choice("torque", ("torque", "time-optimal", "speed"))
    # 45 rpm: the paper's 30 rpm plus margin: the shipped plant's spring synchronizer needs
    # at least ~25 rpm when the sleeve reaches the guide ring and loses some on the way
    residual_rad_s: float = _num(45.0 * RPM_TO_RAD_S, 0.0, 50.0, "rad/s")
    tolerance_rad_s: float = _num(5.0 * RPM_TO_RAD_S, 0.01, 20.0, "rad/s")
    # the least residual an engagement starts with (the paper's 30 rpm; the shipped spring
    # synchronizer butts below about 25 rpm)
    residual_min_rad_s: float = _num(30.0 * RPM_TO_RAD_S, 0.0, 50.0, "rad/s")
    hold_s: float = _num(0.01, 0.0, 1.0, "s")
    # PI: time constant of the approach J·i/kp: 16 ms through gear 2, 32 ms through gear 1
    kp_nm_per_rad_s: float = _num(12.0, 0.0, 1e4, "N·m/(rad/s)")
    ki_nm_per_rad: float = _num(60.0, 0.0, 1e5, "N·m/rad")
    # the motor's whole torque (limits.motor_torque_max_nm): nothing but the motor's inertia
    # is on it in neutral, and its inverter cuts it to its power limit at speed
    torque_limit_nm: float = _num(250.0, 0.0, 2000.0, "N·m")
    # time-optimal: the motor torque's rate limit (N·m/s), up and down: the whole torque in
    # 10 ms, about the inverter's own response (in neutral no wheel feels it)
    torque_rate_max_nm_s: float = _num(25000.0, 100.0, 1e6, "N·m/s")
    # time-optimal: how long after the request the speed shows its effect (the motor speed's
    # age, up to 5 ms at INV_Status's cycle, the inverter's lag, a cycle); the approach's
    # proportional end has its crossover at 1/approach_delay_s; at 12 ms the demo's shifts
    # pass their target by at most 1.7 rad/s and settle in the proportional end
    approach_delay_s: float = _num(0.012, 0.001, 0.1, "s")
    # PI: the integral is held while the reported torque falls short of the request by more than
    # this (N·m): the inverter is at its own (power) limit
    torque_shortfall_nm: float = _num(10.0, 0.0, 2000.0, "N·m")
    # ENGAGE, once the sleeve has reached the synchronizer (geometry.first_contact_m) and is
    # pushed: the EM takes the residual away with it, -engage_kp·dw within
    # ±engage_torque_max_nm (kp 0: off). What the motor removes the synchronizer does not
    # pass to the wheels: on a downshift it must otherwise turn 4x the inertia an upshift
    # does (the motor side through gear 1) and its jerk is the shift's largest
    engage_kp_nm_per_rad_s: float = _num(3.0, 0.0, 1e3, "N·m/(rad/s)")
    engage_torque_max_nm: float = _num(40.0, 0.0, 2000.0, "N·m")
    # no help within this of synchronism: the motor speed is up to 5 ms old (INV_Status) and
    # on the dog chamfers dw moves about 2 rad/s in that time, so near zero its sense may be
    # stale; a larger deadband leaves more of the residual to the synchronizer (1 rad/s: the
    # grid's spring downshift median 9.7 -> 11.5 m/s³)
    engage_deadband_rad_s: float = _num(0.3, 0.0, 50.0, "rad/s")
    # how far from neutral the sleeve has come before the EM helps, per target gear (m). Into
    # gear 2 the help waits until the sleeve is through the guide ring (3.5 mm on the shipped
    # gearbox): taken away earlier, the speed difference the spring synchronizer needs to open
    # its ring is missing and the sleeve butts on the dog chamfers (the grid's spring upshifts:
    # 7 -> 9 of 9 points within 10 m/s³ at every phase, 80 ms quicker at the median). Into
    # gear 1 the synchronizer turns four times the inertia and needs the help from the start
    engage_assist_from_gear1_m: float = _num(0.0008, 0.0, 0.03, "m")
    engage_assist_from_gear2_m: float = _num(0.004, 0.0, 0.03, "m")


@dataclass(frozen=True, slots=True)
class ToothButtConfig(_Section):
    """Tooth-on-tooth contact in ENGAGE: detected from the measured stroke, resolved by turning
    the dog gear under a relieved sleeve, then pushed again.

    A butt: the sleeve has travelled at least ``geometry.first_contact_m`` towards the target
    (short of it nothing but a jammed actuator stops it), its travel has stayed within
    ``advance_m`` for ``stall_time_s`` while the engagement force (≥ ``force_min_n``)
    pushes towards the target, and the speed difference is within
    ``speed_difference_max_rad_s`` of zero and has changed by at most ``speed_change_max_rad_s``
    meanwhile: nothing turns the teeth apart (with more, the relative rotation brings a gap
    within a tooth pitch; a synchronizer that is still removing it is synchronising, not
    butting). Resolution: no shift force for ``relief_s``, then
    ``torque_nm`` of EM torque for ``pulse_s`` in the sense of the synchronisation target (it
    turns the dog gear against the sleeve and, on a spring synchronizer, winds the spring the
    way that opens the slots), then
    the engagement strategy pushes again from the measured state and the ENGAGE budget starts
    anew. A pulse that has not changed dw by
    ``probe_speed_change_min_rad_s`` within ``probe_s`` ends there (the dog gear is coupled to
    the wheels); after two such pulses in a row (both senses) no more. A butt found with a
    speed difference of at least ``through_slip_min_rad_s`` left in the target's sense is a
    ring the synchronizer cannot index (on a downshift the motor's drag can hold a cone's
    last slip: the cone's torque and the drag balance): its pulse turns the dog gear the other
    way, through synchronism. At most ``attempts`` per
    entry of ENGAGE; the budget timeout and its retry follow.
    ``attempts = 0`` turns the resolution off. A push stalled for ``stall_time_s`` under less
    than ``force_min_n`` (a loop near its target creeping against friction in the dog slots)
    goes on with at least ``stall_push_force_n`` (then, still stalled, it is judged as above).
    """

    SECTION: ClassVar[str] = "tooth_butt"
    attempts: int = _num(3, 0, 20, "")
    advance_m: float = _num(5e-5, 1e-6, 0.005, "m")
    # longer than the shipped plant's wait on the dog chamfers (about 25 ms at 30 rpm)
    stall_time_s: float = _num(0.035, 0.001, 1.0, "s")
    force_min_n: float = _num(100.0, 0.0, 10000.0, "N")
    # a push stalled as long under less than force_min_n goes on with at least this
    stall_push_force_n: float = _num(150.0, 0.0, 10000.0, "N")
    speed_difference_max_rad_s: float = _num(1.0, 0.0, 100.0, "rad/s")
    # ... and changing by less than this meanwhile (a cone removes its last rad/s at about
    # 14 rad/s^2, 0.5 rad/s in the stall time; DBC resolution 0.05 rad/s)
    speed_change_max_rad_s: float = _num(0.2, 0.0, 100.0, "rad/s")
    relief_s: float = _num(0.008, 0.0, 0.5, "s")
    pulse_s: float = _num(0.03, 0.0, 0.5, "s")
    # a pulse after which dw has not changed by this much within probe_s ends there: the dog
    # gear is coupled to the wheels (50 N·m turn a free input side by 1.5 rad/s or more in
    # 20 ms, four INV_Status samples)
    probe_s: float = _num(0.02, 0.0, 0.5, "s")
    probe_speed_change_min_rad_s: float = _num(0.2, 0.0, 100.0, "rad/s")
    torque_nm: float = _num(50.0, 0.0, 500.0, "N·m")
    # measured in the healthy soak: cones held at their blocking position with 0.31-0.37
    # rad/s left, butts on the dog teeth within 0.05 of zero or beyond it (twice the DBC's
    # noise here)
    through_slip_min_rad_s: float = _num(0.2, 0.0, 100.0, "rad/s")


@dataclass(frozen=True, slots=True)
class GuardConfig(_Section):
    """Output guard (independent re-check of every command)."""

    SECTION: ClassVar[str] = "guard"
    # no force towards a not-yet-engaged gear while |dw| of that gear exceeds this
    engage_speed_difference_max_rad_s: float = _num(60.0 * RPM_TO_RAD_S, 0.01, 200.0, "rad/s")
    # the motor and output-shaft speeds are each extrapolated from their last two samples over
    # the sample age plus one cycle; the motor speed (INV_Status every 5 ms) at most this far
    dw_prediction_max_s: float = _num(0.006, 0.0, 0.1, "s")
    # the output-shaft speed (TSM_Speeds every 1 ms) at most this far; a reading unchanged
    # this long is steady (its old rate is no longer extrapolated)
    output_speed_prediction_max_s: float = _num(0.002, 0.0, 0.1, "s")
    # outside DISENGAGE a push out of the other gear's side may not carry the sleeve across
    # neutral: coast prediction with a sleeve lighter and a coast longer than the shipped
    # plant's (1.4 kg; m/c = 13 ms)
    sleeve_mass_kg: float = _num(1.2, 0.01, 100.0, "kg")
    coast_time_s: float = _num(0.015, 0.0, 1.0, "s")
    # a motor speed older than this (INV_Status frames lost: the values held) leaves dw
    # unknown: no engagement force (INV_Status every 5 ms; one frame lost is tolerated)
    motor_speed_age_max_s: float = _num(0.0125, 0.001, 1.0, "s")
    # in DISENGAGE a braking force towards an unsynchronised gear stops the sleeve's measured
    # motion away from it down to this speed, never further: the velocity is a cycle old and
    # the sleeve may already be turning round
    brake_speed_margin_m_s: float = _num(0.05, 0.0, 10.0, "m/s")


@dataclass(frozen=True, slots=True)
class TcuConfig(_Section):
    """Complete TCU calibration."""

    SECTION: ClassVar[str] = ""
    scheduler: SchedulerConfig = field(default_factory=SchedulerConfig)
    geometry: GeometryConfig = field(default_factory=GeometryConfig)
    limits: LimitsConfig = field(default_factory=LimitsConfig)
    sequencer: SequencerConfig = field(default_factory=SequencerConfig)
    speed_sync: SpeedSyncConfig = field(default_factory=SpeedSyncConfig)
    tooth_butt: ToothButtConfig = field(default_factory=ToothButtConfig)
    strategy: StrategyConfig = field(default_factory=StrategyConfig)
    guard: GuardConfig = field(default_factory=GuardConfig)
    driveline: DrivelineConfig = field(default_factory=DrivelineConfig)
    torque_shaping: TorqueShapingConfig = field(default_factory=TorqueShapingConfig)

    def _check(self) -> None:
        sync = self.speed_sync
        if sync.residual_min_rad_s > sync.residual_rad_s:
            raise TcuConfigError(
                "speed_sync.residual_min_rad_s must be at most speed_sync.residual_rad_s "
                f"({sync.residual_rad_s:g} rad/s)"
            )
        if (
            self.guard.engage_speed_difference_max_rad_s
            < sync.residual_rad_s + sync.tolerance_rad_s
        ):
            raise TcuConfigError(
                "guard.engage_speed_difference_max_rad_s must be at least "
                "speed_sync.residual_rad_s + speed_sync.tolerance_rad_s "
                f"({sync.residual_rad_s + sync.tolerance_rad_s:g} rad/s)"
            )
        if self.tooth_butt.torque_nm > self.speed_sync.torque_limit_nm:
            raise TcuConfigError(
                "tooth_butt.torque_nm must be at most speed_sync.torque_limit_nm "
                f"({self.speed_sync.torque_limit_nm:g} N·m)"
            )
        if self.speed_sync.torque_limit_nm > self.limits.motor_torque_max_nm:
            raise TcuConfigError(
                "speed_sync.torque_limit_nm must be at most limits.motor_torque_max_nm "
                f"({self.limits.motor_torque_max_nm:g} N·m)"
            )
        if sync.engage_torque_max_nm > sync.torque_limit_nm:
            raise TcuConfigError(
                "speed_sync.engage_torque_max_nm must be at most speed_sync.torque_limit_nm "
                f"({sync.torque_limit_nm:g} N·m)"
            )


def _build(cls: type[Any], table: Mapping[str, Any], prefix: str) -> Any:
    names = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if key not in names:
            raise TcuConfigError(
                f"unknown key '{dotted}' (allowed in this table: {', '.join(sorted(names))})"
            )
        f = names[key]
        nested = f.default_factory if f.default_factory is not dataclasses.MISSING else None
        if nested is not None and dataclasses.is_dataclass(nested):
            if not isinstance(value, Mapping):
                raise TcuConfigError(f"'{dotted}' must be a table [{dotted}]")
            kwargs[key] = _build(nested, value, f"{dotted}.")
        elif isinstance(value, Mapping):
            raise TcuConfigError(f"'{dotted}' must be a value, not a table")
        else:
            kwargs[key] = value
    return cls(**kwargs)


def config_from_mapping(table: Mapping[str, Any]) -> TcuConfig:
    """Build a :class:`TcuConfig` from a parsed TOML document (raises TcuConfigError)."""
    config = _build(TcuConfig, table, "")
    assert isinstance(config, TcuConfig)
    return config


def load_config(path: str | Path | None = None) -> TcuConfig:
    """Load the calibration from a TOML file; ``None`` gives the defaults.

    Raises :class:`TcuConfigError` (one line, naming the key) on unknown keys, wrong types,
    out-of-range values, unreadable files and TOML syntax errors.
    """
    if path is None:
        return TcuConfig()
    try:
        with open(path, "rb") as handle:
            document = tomllib.load(handle)
    except OSError as error:
        raise TcuConfigError(f"cannot read config file {path}: {error.strerror}") from None
    except tomllib.TOMLDecodeError as error:
        raise TcuConfigError(f"{path}: invalid TOML: {error}") from None
    except UnicodeDecodeError:
        raise TcuConfigError(f"{path}: not a TOML file (not UTF-8 text)") from None
    return config_from_mapping(document)


DEFAULT_CONFIG_PATH = Path(__file__).with_name("data") / "tcu_default.toml"
