"""The two saturations Table 10 does not print, fitted to the paper's own shift-motor work.

Table 9 prints the strategies' gains but neither the force the PI position loop may ask nor
the sleeve velocity the dual loops may target (Section 5: "as the velocity of the sleeve
approaches the allowable value, the shift force is reduced"). Read in mm, m/s and N, the gains
saturate both: 120 N/mm at an 8.5 mm error is 1 kN, and the outer loop's 0.066 (m/s)/mm asks
0.56 m/s. Whatever limits a loop decides how hard it pushes through the chamfer phases, and so
its work W and its jerk.

W is the figure that pins them without the jerk model: a constant force F does W = F * travel,
so the paper's 3.134 J at 250 N says the travel was 12.5 mm, and its closed loops' 1.58 /
0.93 / 0.81 J say they pushed with a mean of 126 / 74 / 64 N over it. So each saturation is
fitted to one W ratio, against the constant force's W on the same plant (the travel differs):

* the PI position loop's force limit to W(PI) / W(constant) = 1.5774 / 3.1340;
* one allowable velocity, shared by the dual-loop PI and the dual-loop fuzzy PI (one sleeve,
  one actuator), to W(dual PI) / W(constant) = 0.9282 / 3.1340.

The fuzzy loop's W, every t_s and every jerk are then predictions, not fits.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

from tcu.config import TcuConfig

PAPER_WORK_J = {"constant": 3.1340, "pi-position": 1.5774, "dual-pi": 0.9282}
FORCE_LIMIT_MIN_N = 20.0  # up to the calibration's actuator limit: no loop asks more
VELOCITY_LIMIT_RANGE_M_S = (0.02, 2.0)
BISECTIONS = 14

WorkOf = Callable[[str, TcuConfig], float]


@dataclass(frozen=True)
class FittedSaturations:
    pi_position_force_limit_n: float
    velocity_limit_m_s: float
    # the W ratio each fit reached, against the paper's
    pi_position_work_ratio: float
    dual_pi_work_ratio: float

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


def paper_work_ratio(strategy: str) -> float:
    return PAPER_WORK_J[strategy] / PAPER_WORK_J["constant"]


def with_force_limit(calibration: TcuConfig, force_limit_n: float) -> TcuConfig:
    limits = dataclasses.replace(calibration.limits, shift_force_max_n=force_limit_n)
    return dataclasses.replace(calibration, limits=limits)


def with_velocity_limit(calibration: TcuConfig, velocity_limit_m_s: float) -> TcuConfig:
    strategy = calibration.strategy
    strategy = dataclasses.replace(
        strategy,
        dual_pi=dataclasses.replace(strategy.dual_pi, velocity_limit_m_s=velocity_limit_m_s),
        fuzzy_dual_pi=dataclasses.replace(
            strategy.fuzzy_dual_pi, velocity_limit_m_s=velocity_limit_m_s
        ),
    )
    return dataclasses.replace(calibration, strategy=strategy)


def calibration_for(strategy: str, calibration: TcuConfig, fitted: FittedSaturations) -> TcuConfig:
    """The calibration ``strategy`` runs with under the fitted saturations."""
    if strategy == "pi-position":
        return with_force_limit(calibration, fitted.pi_position_force_limit_n)
    if strategy in ("dual-pi", "fuzzy-dual-pi"):
        return with_velocity_limit(calibration, fitted.velocity_limit_m_s)
    return calibration


def bisect_limit(
    ratio_at: Callable[[float], float], goal: float, low: float, high: float
) -> tuple[float, float]:
    """The limit in [low, high] at which ``ratio_at`` (rising with the limit; NaN where the
    sleeve never engages, counted as too low) meets ``goal``, and the ratio it gives."""

    def below(value: float) -> bool:
        ratio = ratio_at(value)
        return not ratio >= goal  # NaN: too weak to engage

    for _ in range(BISECTIONS):
        middle = math.sqrt(low * high)
        if below(middle):
            low = middle
        else:
            high = middle
    return high, ratio_at(high)


def fit_saturations(work_of: WorkOf, calibration: TcuConfig) -> FittedSaturations:
    """Fit both saturations; ``work_of(strategy, calibration)`` runs one engagement and gives
    its W in J (NaN if it does not engage)."""
    constant_work_j = work_of("constant", calibration)
    if not math.isfinite(constant_work_j) or constant_work_j <= 0.0:
        raise ValueError("the constant force does not engage: nothing to scale the fit by")

    def pi_ratio(force_limit_n: float) -> float:
        return work_of("pi-position", with_force_limit(calibration, force_limit_n)) / (
            constant_work_j
        )

    def dual_ratio(velocity_limit_m_s: float) -> float:
        return work_of("dual-pi", with_velocity_limit(calibration, velocity_limit_m_s)) / (
            constant_work_j
        )

    force_limit_n, pi_reached = bisect_limit(
        pi_ratio,
        paper_work_ratio("pi-position"),
        FORCE_LIMIT_MIN_N,
        calibration.limits.shift_force_max_n,
    )
    velocity_limit_m_s, dual_reached = bisect_limit(
        dual_ratio, paper_work_ratio("dual-pi"), *VELOCITY_LIMIT_RANGE_M_S
    )
    return FittedSaturations(force_limit_n, velocity_limit_m_s, pi_reached, dual_reached)
