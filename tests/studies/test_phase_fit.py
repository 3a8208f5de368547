"""``plant-sim calibrate --fit-phase``: each engagement row's initial tooth phase, fitted from
its measured t_s as a condition of the row, reported per row, never a parameter."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from plant_sim.driver import RPM, run_engagement
from plant_sim.params import load_params
from spring_amt_tcu.cli import plant_sim_main as main
from studies import calibration as cal
from studies import measured
from studies.experiments import PHASE_PARAMETER
from studies.phase_fit import fit_phases

HEADER = "table,synchronizer,run,speed_difference_rpm,shift_force_n,overrides,metric,value,fit,note"


def _t_s_at(fraction: float, force_n: float = 200.0) -> float:
    params = load_params().replace(**{PHASE_PARAMETER: fraction})
    return run_engagement(params, "spring", 30 * RPM, force_n).metrics.t_s_s


def _data(tmp_path: Path, *lines: str) -> Path:
    path = tmp_path / "bench.csv"
    path.write_text("\n".join((HEADER, *lines)) + "\n")
    return path


def test_a_row_measured_at_a_known_phase_gets_that_phase_back(tmp_path: Path) -> None:
    measured_s = _t_s_at(0.3)
    rows = measured.load_measured(
        _data(tmp_path, f"bench,spring,engagement,30,200,,t_s_s,{measured_s:.6f},1,at 0.3")
    )
    (fitted,) = fit_phases(load_params(), rows, workers=1).values()
    assert fitted.bracketed
    # t_s is recorded every 0.1 ms: the phase is known to about a hundredth
    assert fitted.fraction == pytest.approx(0.3, abs=0.01)
    (cell,) = cal.evaluate(load_params(), rows, workers=1, phases={rows[0].condition_key(): fitted})
    assert cell.model == pytest.approx(measured_s, rel=0.005)
    assert cell.phase is fitted


def test_a_row_that_declares_its_phase_keeps_it(tmp_path: Path) -> None:
    rows = measured.load_measured(
        _data(
            tmp_path,
            f"bench,spring,engagement,30,200,{PHASE_PARAMETER}=0.9,t_s_s,0.1,1,declared",
            "bench,spring,whole_shift,30,150,,jerk_engagement_max_m_s3,6.0,1,no phase",
        )
    )
    assert fit_phases(load_params(), rows, workers=1) == {}


def test_an_unreachable_t_s_gets_the_nearest_phase_marked_so(tmp_path: Path) -> None:
    rows = measured.load_measured(_data(tmp_path, "bench,spring,engagement,30,200,,t_s_s,0.01,1,x"))
    (fitted,) = fit_phases(load_params(), rows, workers=1).values()
    assert not fitted.bracketed
    assert 0.0 <= fitted.fraction <= 1.0


def test_with_fitted_phases_every_engaging_time_of_tables_5_and_6_is_within_5_percent() -> None:
    rows = [r for r in measured.load_measured() if r.table in ("T5", "T6")]
    phases = fit_phases(load_params(), rows, workers=2)
    cells = cal.evaluate(load_params(), rows, workers=2, phases=phases)
    t_s = [c for c in cells if c.row.metric == "t_s_s"]
    assert len(t_s) == 10
    for cell in t_s:
        assert cell.phase is not None and cell.phase.bracketed, cell.row.note
        assert abs(cell.error) <= 0.05, (cell.row.table, cell.row.note, cell.error)


def test_the_report_labels_each_fitted_phase_and_the_written_set_keeps_its_own(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    measured_s = _t_s_at(0.3)
    data = _data(tmp_path, f"bench,spring,engagement,30,200,,t_s_s,{measured_s:.6f},1,at 0.3")
    assert main(["calibrate", "--report-only", "--fit-phase", "--data", str(data)]) == 0
    out = capsys.readouterr().out
    assert "fitted" in out
    assert "fitted as a condition of the row" in out
    written = tmp_path / "fitted.toml"
    argv = ["calibrate", "--fit-phase", "--data", str(data), "--workers", "1"]
    argv += ["--free", "sleeve.axial_damping_n_s_m:100:200", "--max-evaluations", "1"]
    assert main([*argv, "--write", str(written)]) == 0
    table = tomllib.loads(written.read_text())
    assert table["meta"]["tooth_phase"] == "fitted per row (a condition)"
    assert table["sleeve"]["initial_phase_fraction"] == load_params().sleeve.initial_phase_fraction
