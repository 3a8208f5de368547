"""Shift-force strategies (paper Section 5, and a travel-scheduled force profile), one small
interface, selectable by name.

Unit reading of Table 9 (the paper prints no units): sleeve position error in **mm**, sleeve
velocity in **m/s**, force in **N**. With e ≈ 8.5 mm at the start of a stroke this gives
120 N/mm · 8.5 mm ≈ 1 kN (saturating) for PI position, and an outer-loop velocity target of
0.066 (m/s)/mm · 8.5 mm ≈ 0.56 m/s (clamped) with an inner-loop force of 2000 N/(m/s) · 0.1 m/s
= 200 N, the order of the 150-250 N constant forces of Sections 3.3 and 4. Reading velocity in
mm/s would make the inner loop 1000× weaker (0.2 N per 0.1 m/s), which cannot move a sleeve.

Every strategy clamps its output to ±``force_limit_n`` and uses conditional-integration
anti-windup (see :class:`tcu.control.pi.PiController`). ``reset`` seeds a strategy from the
measured state at the start of a stroke (bumpless start): integrators cleared, the travel
direction taken from the measurement, no stale set-point or error memory; the error rate
de/dt used by the fuzzy scheduler is computed from the measured sleeve velocity (de/dt = -v
for a fixed target), so there is no differentiator to seed and no first-sample spike.

Sign convention: positive force pushes towards gear 2 (positive x).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from typing import Protocol

from tcu.config_strategy import (
    ConstantForceConfig,
    DualPiConfig,
    ForceProfileConfig,
    FuzzyDualPiConfig,
    PiPositionConfig,
    StrategyConfig,
)
from tcu.control.fuzzy import DELTA_KI_RULES, DELTA_KP_RULES, fired_rules, quantise
from tcu.control.pi import PiController
from tcu.types import TIME_EPS_S

MM_PER_M = 1000.0


class ForceStrategy(Protocol):
    """Computes the shift force that moves the sleeve to a target position."""

    def reset(self, position_m: float, velocity_m_s: float, target_m: float = 0.0) -> None:
        """Start a new stroke from the measured state towards ``target_m``."""

    def update(self, target_m: float, position_m: float, velocity_m_s: float, dt_s: float) -> float:
        """Force in N (positive towards gear 2) for this step."""


def _clamp(value: float, limit: float) -> float:
    if value > limit:
        return limit
    if value < -limit:
        return -limit
    return value


class ConstantForce:
    """Open loop: ±force_n towards the target until within ``deadband_m`` (Table 9: 250 N)."""

    def __init__(self, config: ConstantForceConfig, force_limit_n: float) -> None:
        self.force_n = min(config.force_n, force_limit_n)
        self.deadband_m = config.deadband_m

    def reset(self, position_m: float, velocity_m_s: float, target_m: float = 0.0) -> None:
        """Stateless: nothing to seed."""

    def update(self, target_m: float, position_m: float, velocity_m_s: float, dt_s: float) -> float:
        error_m = target_m - position_m
        if not abs(error_m) > self.deadband_m:  # also catches NaN
            return 0.0
        return self.force_n if error_m > 0.0 else -self.force_n


class PiPositionForce:
    """F = Kp·e + Ki·∫e dt with e in mm (Table 9: Kp 120 N/mm, Ki 0.029 N/(mm·s))."""

    def __init__(self, config: PiPositionConfig, force_limit_n: float) -> None:
        self.pi = PiController(config.kp_n_per_mm, config.ki_n_per_mm_s, force_limit_n)

    def reset(self, position_m: float, velocity_m_s: float, target_m: float = 0.0) -> None:
        self.pi.reset()

    def update(self, target_m: float, position_m: float, velocity_m_s: float, dt_s: float) -> float:
        return self.pi.update((target_m - position_m) * MM_PER_M, dt_s)


class DualPiForce:
    """Outer PI: position error (mm) -> velocity target (m/s, clamped); inner PI: velocity
    error (m/s) -> force (N). Table 9: outer Kp 0.066, Ki 0.001; inner Kp 2000, Ki 0.1."""

    def __init__(self, config: DualPiConfig, force_limit_n: float) -> None:
        self.outer = PiController(
            config.outer_kp_m_s_per_mm, config.outer_ki_m_s_per_mm_s, config.velocity_limit_m_s
        )
        self.inner = PiController(config.inner_kp_n_per_m_s, config.inner_ki_n_per_m, force_limit_n)
        self.velocity_target_m_s = 0.0

    def reset(self, position_m: float, velocity_m_s: float, target_m: float = 0.0) -> None:
        self.outer.reset()
        self.inner.reset()
        self.velocity_target_m_s = 0.0

    def update(self, target_m: float, position_m: float, velocity_m_s: float, dt_s: float) -> float:
        error_mm = (target_m - position_m) * MM_PER_M
        self.velocity_target_m_s = self.outer.update(error_mm, dt_s)
        return self.inner.update(self.velocity_target_m_s - velocity_m_s, dt_s)


class FuzzyDualPiForce(DualPiForce):
    """Dual-loop PI whose outer gains are Kp0 + ΔKp and Ki0 + ΔKi from tables 7 and 8.

    e (mm) and de/dt (mm/s) are taken in the direction of travel of the stroke (multiplied by
    +1 when moving towards +x, -1 towards -x) so that an upshift and a downshift see the same
    rules; for a stroke towards gear 2 this is exactly the paper's e = target - x. Gains are
    kept non-negative.
    """

    def __init__(self, config: FuzzyDualPiConfig, force_limit_n: float) -> None:
        loops = DualPiConfig(
            outer_kp_m_s_per_mm=config.outer_kp0_m_s_per_mm,
            outer_ki_m_s_per_mm_s=config.outer_ki0_m_s_per_mm_s,
            inner_kp_n_per_m_s=config.inner_kp_n_per_m_s,
            inner_ki_n_per_m=config.inner_ki_n_per_m,
            velocity_limit_m_s=config.velocity_limit_m_s,
        )
        super().__init__(loops, force_limit_n)
        self.kp0 = config.outer_kp0_m_s_per_mm
        self.ki0 = config.outer_ki0_m_s_per_mm_s
        self.ke = config.ke_per_mm
        self.kec = config.kec_per_mm_s
        self.kup = config.kup_m_s_per_mm
        self.kui = config.kui_m_s_per_mm_s
        self.direction = 1.0
        self.delta_kp = 0.0
        self.delta_ki = 0.0

    def reset(self, position_m: float, velocity_m_s: float, target_m: float = 0.0) -> None:
        super().reset(position_m, velocity_m_s, target_m)
        self.direction = -1.0 if target_m - position_m < 0.0 else 1.0
        self.delta_kp = 0.0
        self.delta_ki = 0.0

    def update(self, target_m: float, position_m: float, velocity_m_s: float, dt_s: float) -> float:
        e_mm = self.direction * (target_m - position_m) * MM_PER_M
        de_mm_s = -self.direction * velocity_m_s * MM_PER_M
        numerator_kp = numerator_ki = denominator = 0.0
        for i, j, strength in fired_rules(quantise(e_mm, self.ke), quantise(de_mm_s, self.kec)):
            numerator_kp += strength * float(DELTA_KP_RULES[i][j])
            numerator_ki += strength * float(DELTA_KI_RULES[i][j])
            denominator += strength
        if denominator > 0.0:
            self.delta_kp = self.kup * numerator_kp / denominator
            self.delta_ki = self.kui * numerator_ki / denominator
        self.outer.kp = max(0.0, self.kp0 + self.delta_kp)
        self.outer.ki = max(0.0, self.ki0 + self.delta_ki)
        return super().update(target_m, position_m, velocity_m_s, dt_s)


class ForceProfile:
    """Force scheduled on the measured travel: F = profile(travel) towards the target, where
    travel (mm) is the sleeve's distance from neutral in the direction of the target gear.

    Linear between breakpoints, the end values beyond them (so a sleeve bounced back past
    neutral is pushed with the first value, and one past the last breakpoint with the last).
    A position-scheduled force shapes each synchronizer stage separately, e.g. a firm push
    through free travel and a soft one onto the dog chamfers; it needs the synchronizer's
    geometry (see ``strategy.force_profile``), which the PI loops do not.

    Stall boost: a force chosen soft for one stage can leave the sleeve blocked there (pushed
    back by the torque spring through the chamfers). When the travel has not passed its
    furthest point so far by ``stall_advance_mm`` for ``stall_time_s``, the force is at least
    ``stall_force_n`` until it does (``stall_force_n = 0`` turns the boost off).
    """

    def __init__(self, config: ForceProfileConfig, force_limit_n: float) -> None:
        if len(config.travel_mm) != len(config.force_n) or len(config.travel_mm) < 2:
            raise ValueError("force profile: need >= 2 breakpoints and one force per breakpoint")
        self.travel_mm = tuple(float(t) for t in config.travel_mm)
        self.force_n = tuple(min(float(f), force_limit_n) for f in config.force_n)
        self.stall_time_s = config.stall_time_s
        self.stall_force_n = min(config.stall_force_n, force_limit_n)
        self.stall_advance_mm = config.stall_advance_mm
        self.furthest_mm = -math.inf
        self.stalled_for_s = 0.0

    def reset(self, position_m: float, velocity_m_s: float, target_m: float = 0.0) -> None:
        self.furthest_mm = -math.inf
        self.stalled_for_s = 0.0

    def force_at(self, travel_mm: float) -> float:
        """The profile's force (N, >= 0) at ``travel_mm``, without the stall boost."""
        xs, fs = self.travel_mm, self.force_n
        if not travel_mm > xs[0]:  # also catches NaN: the first value, never a NaN force
            return fs[0]
        if travel_mm >= xs[-1]:
            return fs[-1]
        i = bisect.bisect_right(xs, travel_mm)
        w = (travel_mm - xs[i - 1]) / (xs[i] - xs[i - 1])
        return fs[i - 1] + w * (fs[i] - fs[i - 1])

    def update(self, target_m: float, position_m: float, velocity_m_s: float, dt_s: float) -> float:
        direction = 1.0 if target_m >= 0.0 else -1.0
        travel_mm = direction * position_m * MM_PER_M
        force_n = self.force_at(travel_mm)
        if travel_mm > self.furthest_mm + self.stall_advance_mm:  # False for NaN
            self.furthest_mm = travel_mm
            self.stalled_for_s = 0.0
        else:
            self.stalled_for_s += dt_s
            if self.stalled_for_s >= self.stall_time_s - TIME_EPS_S:
                force_n = max(force_n, self.stall_force_n)
        return direction * force_n


StrategyFactory = Callable[[StrategyConfig, float], ForceStrategy]


STRATEGIES: dict[str, StrategyFactory] = {
    "constant": lambda config, limit_n: ConstantForce(config.constant, limit_n),
    "pi-position": lambda config, limit_n: PiPositionForce(config.pi_position, limit_n),
    "dual-pi": lambda config, limit_n: DualPiForce(config.dual_pi, limit_n),
    "fuzzy-dual-pi": lambda config, limit_n: FuzzyDualPiForce(config.fuzzy_dual_pi, limit_n),
    "force-profile": lambda config, limit_n: ForceProfile(config.force_profile, limit_n),
}


def make_disengage_strategy(
    name: str, config: StrategyConfig, force_limit_n: float
) -> ForceStrategy:
    """The disengagement's strategy: ``dual-pi`` with its own gains
    (``strategy.disengage_dual_pi``), the others with their shared sections."""
    if name == "dual-pi":
        return DualPiForce(config.disengage_dual_pi, force_limit_n)
    return make_strategy(name, config, force_limit_n)


def make_strategy(name: str, config: StrategyConfig, force_limit_n: float) -> ForceStrategy:
    """Build the strategy registered under ``name`` (KeyError-free: raises ValueError)."""
    try:
        factory = STRATEGIES[name]
    except KeyError:
        raise ValueError(
            f"unknown force strategy {name!r}; allowed: {', '.join(STRATEGIES)}"
        ) from None
    return factory(config, force_limit_n)
