"""Tooth on tooth in ENGAGE: the stall watch that finds a butt, and its resolution.

A sleeve that stalls under a firm push short of engaged, with the dog gear nearly synchronous
and its speed difference steady, stands tooth on tooth. The resolution relieves the push
(``relief_s``) and lets the motor turn the dog gear by a pulse (``pulse_s``), every second
attempt the other way; the pulse's probe tells a dog gear that does not turn (coupled to the
wheels) from one that does. Then a new push begins with a fresh stall watch. The sequencer owns
one of these and asks it each ENGAGE cycle (``tooth_butt`` in the calibration).
"""

from __future__ import annotations

import math

from tcu.config import TcuConfig
from tcu.types import TIME_EPS_S


class ToothButt:
    """The tooth-butt state of one ENGAGE phase."""

    def __init__(self, config: TcuConfig) -> None:
        self.config = config.tooth_butt
        self.first_contact_m = config.geometry.first_contact_m
        # resolutions left in this ENGAGE, the time into the current one (None: pushing), the
        # butts found and the pushes begun (the core re-seeds the strategy on a change)
        self.attempts_left = 0
        self.resolving_s: float | None = None
        self.count = 0
        self.push_count = 0
        # the stall watch: reference travel (m), time stalled, time stalled as a butt, the
        # speed difference the butt watch started from, and whether this push is boosted
        # (stalled under a weak push)
        self._stall_reference: float | None = None
        self.stall_s = 0.0
        self.butt_s = 0.0
        self._butt_dw_rad_s = 0.0
        self.push_boost = False
        # the butt being resolved was found with slip left in the target's sense
        self.through = False
        # the pulse's probe: dw at its start, whether dw has answered, pulses that did not
        self._pulse_dw_rad_s: float | None = None
        self._pulse_responded = False
        self._coupled_pulses = 0

    @property
    def stage(self) -> str | None:
        """``"relief"`` or ``"pulse"`` while a tooth butt is being resolved, else None."""
        if self.resolving_s is None:
            return None
        return "relief" if self.resolving_s < self.config.relief_s else "pulse"

    @property
    def reversed(self) -> bool:
        """The current resolution turns the dog gear against the synchronisation target's
        sense: every second attempt in an ENGAGE (the first way did not free the teeth), and
        any attempt on a butt found with slip left in that sense (through synchronism)."""
        alternate = (self.config.attempts - self.attempts_left) % 2 == 0
        return self.through or alternate

    def phase_entered(self, engage: bool) -> None:
        """A phase begins: ENGAGE gets the calibrated attempts, every other phase none."""
        self.attempts_left = self.config.attempts if engage else 0
        self.resolving_s = None
        self._coupled_pulses = 0
        self.restart_stall_watch()

    def begin_resolution(self) -> None:
        """The sequencer reacts to a butt: relieve, then pulse."""
        self.attempts_left -= 1
        self.count += 1
        self.resolving_s = 0.0
        self._pulse_dw_rad_s = None
        self._pulse_responded = False

    def restart_stall_watch(self) -> None:
        self._stall_reference = None
        self.stall_s = 0.0
        self.butt_s = 0.0
        self.push_boost = False

    def detect(
        self,
        direction: float,
        position_m: float,
        actuator_valid: bool,
        force_command_n: float,
        dw_rad_s: float,
        target_rad_s: float,
        dt_s: float,
    ) -> bool:
        """True when the sleeve stands tooth on tooth.

        ``direction``: +1 towards gear 2; ``dw_rad_s`` the target gear's speed difference and
        ``target_rad_s`` the synchronisation's target (NaN: unknown). A stall under less than
        ``force_min_n`` is not a butt: it sets ``push_boost`` (the core then pushes with at
        least ``stall_push_force_n`` for the rest of the push). Also runs a resolution in
        progress: when relief and pulse are over, a new push begins (``push_count``) with a
        fresh stall watch.
        """
        tb = self.config
        dw = dw_rad_s
        if self.resolving_s is not None:
            self._resolve(self.resolving_s + dt_s, dw)
            return False
        travel_m = direction * position_m
        reference = self._stall_reference
        if (
            not actuator_valid
            or not direction * force_command_n > 0.0
            or travel_m < self.first_contact_m
            or reference is None
            or abs(travel_m - reference) > tb.advance_m
        ):
            # moving, not pushed towards the target or not yet at a blocking position
            self._stall_reference = travel_m
            self.stall_s = 0.0
            self.butt_s = 0.0
            return False
        self.stall_s += dt_s
        if direction * force_command_n < tb.force_min_n:
            # stalled under a weak push (a loop near its target, against friction in the
            # slots): push firmly for the rest of this push, then judge
            self.butt_s = 0.0
            self.push_boost = self.push_boost or self.stall_s >= tb.stall_time_s - TIME_EPS_S
            return False
        if (
            self.attempts_left <= 0
            or not abs(dw) <= tb.speed_difference_max_rad_s
            or self.butt_s == 0.0
            or not abs(dw - self._butt_dw_rad_s) <= tb.speed_change_max_rad_s
        ):
            # a speed difference that turns the teeth apart, or one a synchronizer is still
            # removing (a cone's last part), is not a butt (NaN: unknown); watch anew
            self._butt_dw_rad_s = dw
            self.butt_s = dt_s if abs(dw) <= tb.speed_difference_max_rad_s else 0.0
            return False
        self.butt_s += dt_s
        if self.butt_s < tb.stall_time_s - TIME_EPS_S:
            return False
        self.through = (
            math.isfinite(target_rad_s)
            and dw * math.copysign(1.0, target_rad_s) >= tb.through_slip_min_rad_s
        )
        return True

    def _resolve(self, resolving_s: float, dw: float) -> None:
        """One cycle of the relief and the pulse (``resolving_s`` into them), and the probe of
        whether the pulse turns the dog gear."""
        tb = self.config
        self.resolving_s = resolving_s
        pulse_s = resolving_s - tb.relief_s
        if pulse_s <= 0.0 or self._pulse_dw_rad_s is None:
            self._pulse_dw_rad_s = dw  # the speed difference the pulse starts from
        elif abs(dw - self._pulse_dw_rad_s) >= tb.probe_speed_change_min_rad_s:
            self._pulse_responded = True
        coupled = pulse_s >= tb.probe_s - TIME_EPS_S and not self._pulse_responded
        if coupled:
            # the dog gear did not turn: it is coupled to the wheels (engaged, with a position
            # reading that does not show it, or a ring at its limiter); after both senses
            # failed no more pulses in this ENGAGE
            self._coupled_pulses += 1
            if self._coupled_pulses >= 2:
                self.attempts_left = 0
        elif self._pulse_responded:
            self._coupled_pulses = 0
        if coupled or resolving_s >= tb.relief_s + tb.pulse_s - TIME_EPS_S:
            self.resolving_s = None
            self.push_count += 1
            self.restart_stall_watch()
