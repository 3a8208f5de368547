"""``plant-sim experiment NAME --phase-band N``: every point also at N initial tooth phases,
with each figure's [min, median, max] over them in the rows and the table."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from plant_sim.driver import RPM, run_engagement
from plant_sim.params import load_params
from spring_amt_tcu.cli import plant_sim_main as main
from studies.experiments import PHASE_PARAMETER, phase_fractions, run_sweep
from studies.measured import load_measured


def _json_rows(capsys: pytest.CaptureFixture[str], *args: str) -> list[dict[str, object]]:
    assert main(["experiment", *args, "--json", "--workers", "1"]) == 0
    rows: list[dict[str, object]] = json.loads(capsys.readouterr().out)
    return rows


def test_phases_are_spread_evenly_from_the_gap_centre_to_the_tooth_tip() -> None:
    assert phase_fractions(2) == (0.0, 1.0)
    assert phase_fractions(5) == (0.0, 0.25, 0.5, 0.75, 1.0)


def test_each_row_carries_the_band_of_its_runs_over_the_phases(
    capsys: pytest.CaptureFixture[str],
) -> None:
    rows = _json_rows(capsys, "force", "--values", "250", "--phase-band", "3")
    (row,) = rows
    assert row["phase_band_phases"] == 3
    # the same engagement run alone at each phase
    t_s = []
    jerk = []
    for fraction in (0.0, 0.5, 1.0):
        params = load_params().replace(
            **{"powertrain.em_inertia_kg_m2": 0.12, PHASE_PARAMETER: fraction}
        )
        metrics = run_engagement(params, "spring", 30 * RPM, 250.0).metrics
        t_s.append(metrics.t_s_s)
        jerk.append(metrics.jerk_max_m_s3)
    assert row["phase_band_engaged"] == 3
    assert row["t_s_band_s"] == pytest.approx(sorted(t_s))
    assert row["jerk_band_m_s3"] == pytest.approx(sorted(jerk))
    # the row's own figures stay those of the calibrated phase
    assert isinstance(row["t_s_s"], float)
    assert min(t_s) <= row["t_s_s"] <= max(t_s)


def test_the_table_shows_the_bands(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["experiment", "inertia", "--values", "0.13", "--phase-band", "2", "--workers", "1"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "band: min / median / max over 2 initial tooth phases" in out
    assert "2 of 2" in out
    assert "(1 points, 3 runs in" in out


def test_a_rerun_takes_every_phase_run_from_the_results_file(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    results = tmp_path / "band.jsonl"
    argv = ["experiment", "force", "--values", "150", "--phase-band", "2", "--workers", "1"]
    assert main([*argv, "--results", str(results)]) == 0
    assert "(0 taken from it, 3 run now)" in capsys.readouterr().out
    assert main([*argv, "--results", str(results)]) == 0
    assert "(3 taken from it, 0 run now)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["force", "--phase-band", "1"], "--phase-band must be within [2, 64], got 1"),
        (["force", "--phase-band", "65"], "--phase-band must be within [2, 64], got 65"),
        (["compare", "--phase-band", "3"], "--phase-band applies to the engagement experiments"),
        (["controllers", "--phase-band", "3"], "--phase-band does not apply"),
    ],
)
def test_a_bad_phase_band_is_a_one_line_error(
    capsys: pytest.CaptureFixture[str], argv: list[str], message: str
) -> None:
    assert main(["experiment", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err
    assert len(err.splitlines()) == 1


@pytest.mark.parametrize(("table", "experiment"), [("T5", "inertia"), ("T6", "force")])
def test_every_engaging_time_of_tables_5_and_6_lies_inside_its_phase_band(
    table: str, experiment: str
) -> None:
    # the phase at engagement start is a condition the paper does not print: whatever the
    # fit of the other figures, each printed t_s must be one the model reaches at some phase
    cells = {
        row.note: row.value
        for row in load_measured()
        if row.table == table and row.metric == "t_s_s"
    }
    outcome = run_sweep(experiment, load_params(), workers=2, phase_band=5)
    assert len(outcome.rows) == len(cells) == 5
    for row, (note, printed_s) in zip(outcome.rows, cells.items(), strict=True):
        low_s, _, high_s = row["t_s_band_s"]
        assert low_s <= printed_s <= high_s, (note, printed_s, row["t_s_band_s"])
