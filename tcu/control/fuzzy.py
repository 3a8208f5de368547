"""Fuzzy gain scheduling of the outer PI loop (paper Section 5.4, tables 7 and 8).

Seven triangular sets NB NM NS Z PS PM PB on the domain {-3 … 3}, peaks at the integers, each
with half-width 1, so at most two sets of each input are non-zero and at most four rules fire.
Inputs are quantised by their own factors and clipped to [-3, 3] (the outer sets saturate).
Rule strength is the product of the two memberships (so the strengths of the firing rules sum
to 1); the output is the weighted average of the rules' output-set peaks (centre-average
defuzzification) on {-3 … 3}, then scaled by the output scale factor.

The rule tables are exactly those reconstructed in READING-NOTES.md (rows e, columns de/dt).
"""

from __future__ import annotations

import math
from enum import IntEnum


class FuzzySet(IntEnum):
    """Linguistic values; the value is the set's peak on the domain {-3 … 3}."""

    NB = -3
    NM = -2
    NS = -1
    Z = 0
    PS = 1
    PM = 2
    PB = 3


NB, NM, NS, Z, PS, PM, PB = (
    FuzzySet.NB,
    FuzzySet.NM,
    FuzzySet.NS,
    FuzzySet.Z,
    FuzzySet.PS,
    FuzzySet.PM,
    FuzzySet.PB,
)

SETS: tuple[FuzzySet, ...] = (NB, NM, NS, Z, PS, PM, PB)

# Table 7, ΔKp: DELTA_KP_RULES[e][de/dt], both indexed NB..PB
DELTA_KP_RULES: tuple[tuple[FuzzySet, ...], ...] = (
    (Z, Z, NM, NM, NM, NB, NB),  # e = NB
    (PS, Z, NS, NM, NM, NM, NB),  # e = NM
    (PS, PS, Z, NS, NS, NM, NM),  # e = NS
    (PM, PM, PS, Z, NS, NM, NM),  # e = Z
    (PM, PM, PM, PS, Z, NS, NS),  # e = PS
    (PB, PB, PM, PS, PS, Z, NS),  # e = PM
    (PB, PB, PM, PM, PS, Z, Z),  # e = PB
)

# Table 8, ΔKi
DELTA_KI_RULES: tuple[tuple[FuzzySet, ...], ...] = (
    (NB, NB, NM, NM, NS, Z, Z),  # e = NB
    (NB, NB, NM, NS, NS, Z, Z),  # e = NM
    (NB, NM, NS, NS, Z, PS, PS),  # e = NS
    (NM, NM, NS, Z, PS, PM, PM),  # e = Z
    (NM, NS, Z, PS, PS, PM, PB),  # e = PS
    (Z, Z, PS, PS, PM, PB, PB),  # e = PM
    (Z, Z, PS, PM, PM, PB, PB),  # e = PB
)

DOMAIN_MAX = 3.0


def quantise(value: float, factor: float) -> float:
    """Map a physical value onto the domain: value·factor clipped to [-3, 3] (NaN -> 0)."""
    scaled = value * factor
    if not math.isfinite(scaled):
        if math.isnan(scaled):
            return 0.0
        return DOMAIN_MAX if scaled > 0 else -DOMAIN_MAX
    if scaled > DOMAIN_MAX:
        return DOMAIN_MAX
    if scaled < -DOMAIN_MAX:
        return -DOMAIN_MAX
    return scaled


def membership(fuzzy_set: FuzzySet, x: float) -> float:
    """Degree of x (already on the domain) in a triangular set of half-width 1.

    The outer sets NB and PB saturate: x ≤ -3 is fully NB, x ≥ 3 fully PB.
    """
    peak = float(fuzzy_set)
    if fuzzy_set is FuzzySet.NB and x <= peak:
        return 1.0
    if fuzzy_set is FuzzySet.PB and x >= peak:
        return 1.0
    degree = 1.0 - abs(x - peak)
    return degree if degree > 0.0 else 0.0


def _active(x: float) -> tuple[tuple[int, float], ...]:
    """Indices (0..6) and degrees of the at most two sets with non-zero membership."""
    position = x + DOMAIN_MAX  # 0 … 6
    lower = math.floor(position)
    if lower >= 6:
        return ((6, 1.0),)
    if lower < 0:
        return ((0, 1.0),)
    upper_degree = position - lower
    if upper_degree == 0.0:
        return ((lower, 1.0),)
    return ((lower, 1.0 - upper_degree), (lower + 1, upper_degree))


def fired_rules(e_q: float, ec_q: float) -> list[tuple[int, int, float]]:
    """Rules (e index, de/dt index, strength) with non-zero strength; at most four."""
    return [
        (i, j, mu_e * mu_ec)
        for i, mu_e in _active(e_q)
        for j, mu_ec in _active(ec_q)
        if mu_e * mu_ec > 0.0
    ]


def infer(rules: tuple[tuple[FuzzySet, ...], ...], e_q: float, ec_q: float) -> float:
    """Defuzzified output on the domain [-3, 3] for quantised inputs (weighted average)."""
    numerator = 0.0
    denominator = 0.0
    for i, j, strength in fired_rules(e_q, ec_q):
        numerator += strength * float(rules[i][j])
        denominator += strength
    return numerator / denominator if denominator > 0.0 else 0.0


class FuzzyGainScheduler:
    """ΔKp, ΔKi from the position error e and its rate de/dt.

    ``ke``/``kec`` are the quantisation factors (per unit of e and de/dt); ``kup``/``kui`` the
    scale factors of the outputs (gain units per domain unit).
    """

    __slots__ = ("ke", "kec", "kui", "kup")

    def __init__(self, ke: float, kec: float, kup: float, kui: float) -> None:
        self.ke = ke
        self.kec = kec
        self.kup = kup
        self.kui = kui

    def deltas(self, error: float, error_rate: float) -> tuple[float, float]:
        """(ΔKp, ΔKi) in gain units for e and de/dt in the caller's units."""
        e_q = quantise(error, self.ke)
        ec_q = quantise(error_rate, self.kec)
        return (
            self.kup * infer(DELTA_KP_RULES, e_q, ec_q),
            self.kui * infer(DELTA_KI_RULES, e_q, ec_q),
        )
