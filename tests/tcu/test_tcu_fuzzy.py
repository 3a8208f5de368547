"""Fuzzy gain scheduling: membership, rule tables, at-most-four rules, defuzzification."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from tcu.control.fuzzy import (
    DELTA_KI_RULES,
    DELTA_KP_RULES,
    SETS,
    FuzzyGainScheduler,
    FuzzySet,
    fired_rules,
    infer,
    membership,
    quantise,
)

# The reconstructed tables exactly as printed in READING-NOTES.md (rows e, columns de/dt).
READING_NOTES_DELTA_KP = """
| NB | Z | Z | NM | NM | NM | NB | NB |
| NM | PS | Z | NS | NM | NM | NM | NB |
| NS | PS | PS | Z | NS | NS | NM | NM |
| Z | PM | PM | PS | Z | NS | NM | NM |
| PS | PM | PM | PM | PS | Z | NS | NS |
| PM | PB | PB | PM | PS | PS | Z | NS |
| PB | PB | PB | PM | PM | PS | Z | Z |
"""
READING_NOTES_DELTA_KI = """
| NB | NB | NB | NM | NM | NS | Z | Z |
| NM | NB | NB | NM | NS | NS | Z | Z |
| NS | NB | NM | NS | NS | Z | PS | PS |
| Z | NM | NM | NS | Z | PS | PM | PM |
| PS | NM | NS | Z | PS | PS | PM | PB |
| PM | Z | Z | PS | PS | PM | PB | PB |
| PB | Z | Z | PS | PM | PM | PB | PB |
"""
ORDER = ["NB", "NM", "NS", "Z", "PS", "PM", "PB"]


def parse(table: str) -> dict[tuple[str, str], str]:
    cells = {}
    for line in table.strip().splitlines():
        row = [c.strip() for c in line.strip().strip("|").split("|")]
        for column, value in zip(ORDER, row[1:], strict=True):
            cells[(row[0], column)] = value
    return cells


@pytest.mark.parametrize(
    ("rules", "text"),
    [(DELTA_KP_RULES, READING_NOTES_DELTA_KP), (DELTA_KI_RULES, READING_NOTES_DELTA_KI)],
    ids=["delta_kp_table7", "delta_ki_table8"],
)
def test_every_rule_cell_matches_the_reading_notes(rules, text) -> None:
    expected = parse(text)
    assert len(expected) == 49
    for i, e_name in enumerate(ORDER):
        for j, ec_name in enumerate(ORDER):
            assert rules[i][j].name == expected[(e_name, ec_name)], (e_name, ec_name)


def test_sets_peak_at_the_integers() -> None:
    assert [int(s) for s in SETS] == [-3, -2, -1, 0, 1, 2, 3]


@pytest.mark.parametrize(
    ("fuzzy_set", "x", "degree"),
    [
        (FuzzySet.Z, 0.0, 1.0),
        (FuzzySet.Z, 0.25, 0.75),
        (FuzzySet.PS, 0.25, 0.25),
        (FuzzySet.PS, 1.5, 0.5),
        (FuzzySet.PM, 1.5, 0.5),
        (FuzzySet.PB, 2.4, 0.4),
        (FuzzySet.PB, 3.0, 1.0),
        (FuzzySet.NB, -3.5, 1.0),  # outer sets saturate
        (FuzzySet.NB, -2.2, 0.2),
        (FuzzySet.NM, 0.0, 0.0),
        (FuzzySet.NS, -1.0, 1.0),
        (FuzzySet.NS, -1.9, pytest.approx(0.1)),
    ],
)
def test_membership_degrees(fuzzy_set: FuzzySet, x: float, degree: float) -> None:
    assert membership(fuzzy_set, x) == pytest.approx(degree)


@given(st.floats(-3.0, 3.0))
def test_memberships_form_a_partition_of_unity(x: float) -> None:
    degrees = [membership(s, x) for s in SETS]
    assert math.isclose(sum(degrees), 1.0)
    assert sum(d > 0 for d in degrees) <= 2


@given(st.floats(-10.0, 10.0), st.floats(-10.0, 10.0))
def test_at_most_four_rules_fire(e: float, ec: float) -> None:
    rules = fired_rules(quantise(e, 1.0), quantise(ec, 1.0))
    assert 1 <= len(rules) <= 4
    assert math.isclose(sum(strength for _, _, strength in rules), 1.0)


def test_four_rules_fire_between_grid_points() -> None:
    assert len(fired_rules(1.5, -0.5)) == 4
    assert len(fired_rules(1.0, -0.5)) == 2
    assert len(fired_rules(1.0, 2.0)) == 1


@pytest.mark.parametrize(
    ("e_q", "ec_q", "delta_kp", "delta_ki"),
    [
        # e: PS 0.5, PM 0.5; de/dt: NS 0.5, Z 0.5; four rules at 0.25 each
        # ΔKp: PM(2) PS(1) PM(2) PS(1) -> 1.5; ΔKi: Z(0) PS(1) PS(1) PS(1) -> 0.75
        (1.5, -0.5, 1.5, 0.75),
        # e: Z 0.75, PS 0.25; de/dt: PM 1 -> ΔKp NM(-2)·0.75 + NS(-1)·0.25; ΔKi PM, PM
        (0.25, 2.0, -1.75, 2.0),
        # saturated corner: e PB, de/dt NB -> ΔKp PB, ΔKi Z
        (3.0, -3.0, 3.0, 0.0),
        # centre: Z, Z -> Z, Z
        (0.0, 0.0, 0.0, 0.0),
        # e: NM 0.5, NS 0.5; de/dt: PS 1 -> ΔKp NM, NS -> -1.5; ΔKi NS, Z -> -0.5
        (-1.5, 1.0, -1.5, -0.5),
    ],
)
def test_defuzzified_output_at_chosen_points(
    e_q: float, ec_q: float, delta_kp: float, delta_ki: float
) -> None:
    assert infer(DELTA_KP_RULES, e_q, ec_q) == pytest.approx(delta_kp)
    assert infer(DELTA_KI_RULES, e_q, ec_q) == pytest.approx(delta_ki)


def test_quantisation_and_scale_factors() -> None:
    scheduler = FuzzyGainScheduler(ke=0.5, kec=0.02, kup=0.01, kui=0.002)
    # e = 3 mm -> 1.5, de/dt = -25 mm/s -> -0.5: the first point above
    delta_kp, delta_ki = scheduler.deltas(3.0, -25.0)
    assert delta_kp == pytest.approx(0.015)
    assert delta_ki == pytest.approx(0.0015)
    # inputs beyond the domain saturate
    assert scheduler.deltas(100.0, -1e6) == pytest.approx((0.03, 0.0))


def test_quantise_clips_and_handles_non_finite() -> None:
    assert quantise(10.0, 1.0) == 3.0
    assert quantise(-10.0, 1.0) == -3.0
    assert quantise(float("nan"), 1.0) == 0.0
    assert quantise(float("inf"), 1.0) == 3.0
