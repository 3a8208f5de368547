"""With the shipped parameters and the default tooth phase, every jerk the paper prints
(Tables 2, 5 and 6) is met within 20 %, and Table 5's jerk rises with inertia."""

from __future__ import annotations

import itertools

import pytest

from plant_sim.params import load_params
from studies import calibration as cal
from studies import measured


@pytest.fixture(scope="module")
def jerk_cells() -> list[cal.CellReport]:
    cells = cal.evaluate(load_params(), measured.load_measured(), workers=2)
    return [c for c in cells if c.row.fit and c.row.metric.startswith("jerk")]


def test_every_printed_jerk_is_met_within_20_percent(jerk_cells) -> None:
    assert len(jerk_cells) == 12
    outside = [
        (c.row.table, c.row.synchronizer, c.row.note, f"{c.error:+.1%}")
        for c in jerk_cells
        if not abs(c.error) <= 0.20
    ]
    assert not outside


def test_table_2_compares_the_whole_shifts_maximum(jerk_cells) -> None:
    table_2 = {c.row.synchronizer: c for c in jerk_cells if c.row.table == "T2"}
    assert {c.row.metric for c in table_2.values()} == {"jerk_max_m_s3"}
    assert table_2["spring"].model < table_2["cone"].model


def test_table_5_jerk_rises_with_inertia(jerk_cells) -> None:
    table_5 = [c.model for c in jerk_cells if c.row.table == "T5"]
    assert len(table_5) == 5
    assert all(later > earlier for earlier, later in itertools.pairwise(table_5))
