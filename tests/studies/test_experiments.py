"""Experiments, calibration data and the command line; the paper's trends (Tables 2-6)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from plant_sim.params import load_params
from spring_amt_tcu.cli import plant_sim_main as main
from studies import calibration as cal
from studies import measured
from studies.experiments import run_sweep


@pytest.fixture(scope="module")
def params():
    return load_params()


def _col(rows, key):
    return np.array([r[key] for r in rows], dtype=float)


def test_experiment_json_rows(capsys) -> None:
    assert main(["experiment", "force", "--values", "150,250", "--json", "--workers", "1"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["value"] for r in rows] == [150.0, 250.0]
    for r in rows:
        for key in ("t_s_s", "t_p_s", "jerk_max_m_s3", "work_j"):
            assert isinstance(r[key], float) and r[key] > 0


def test_experiment_writes_csv_and_png(tmp_path: Path, capsys) -> None:
    assert (
        main(
            [
                "experiment",
                "inertia",
                "--values",
                "0.13,0.17",
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "Table 5" in out
    assert (tmp_path / "inertia.csv").read_text().count("\n") == 3
    assert (tmp_path / "inertia.png").stat().st_size > 10_000
    assert len(list(tmp_path.glob("inertia_*_trace.csv"))) == 2


def test_force_trend(params) -> None:
    rows = run_sweep("force", params).rows
    ts, jerk = _col(rows, "t_s_s"), _col(rows, "jerk_max_m_s3")
    assert np.all(np.diff(ts) < 0), ts  # force up -> t_s down
    assert np.all(np.diff(jerk) > 0), jerk  # force up -> jerk up


def test_stiffness_trend(params) -> None:
    rows = run_sweep("stiffness", params, values=(30.0, 40.0, 50.0, 60.0)).rows
    ts, jerk = _col(rows, "t_s_s"), _col(rows, "jerk_max_m_s3")
    assert np.all(np.diff(ts) > 0), ts  # stiffness up -> t_s up
    assert np.all(np.diff(jerk) < 0), jerk  # stiffness up -> jerk down


def test_speed_difference_trend(params) -> None:
    rows = run_sweep("speed-diff", params, values=(30.0, 40.0, 60.0, 90.0, 120.0)).rows
    ts, jerk = _col(rows, "t_s_s"), _col(rows, "jerk_max_m_s3")
    assert np.all(np.diff(ts[:4]) < 0), ts  # dw up -> t_s down ...
    assert np.all(np.diff(jerk[:4]) > 0), jerk  # ... and jerk up
    assert ts[4] > ts[3]  # too large: the sleeve bounces back, t_s rises again (jerk stays high)
    assert jerk[4] > jerk[1]


def test_inertia_jerk_trend(params) -> None:
    rows = run_sweep("inertia", params).rows
    assert np.all(np.diff(_col(rows, "jerk_max_m_s3")) > 0)  # inertia up -> jerk up


@pytest.mark.xfail(
    strict=True,
    reason="known model deviation: t_s falls with EM inertia at one fixed tooth phase (the "
    "wound torque spring opens the dog slots sooner); by the time-scaling identity no lightly "
    "damped engagement from fixed conditions can rise as Table 5 does; with the phase fitted "
    "per row it does (test_phase_fit.py); see docs/model.md",
)
def test_inertia_engaging_time_trend(params) -> None:
    rows = run_sweep("inertia", params).rows
    assert np.all(np.diff(_col(rows, "t_s_s")) > 0)


def test_spring_beats_traditional(params) -> None:
    rows = {r["synchronizer"]: r for r in run_sweep("compare", params).rows}
    spring, cone = rows["spring"], rows["cone"]
    assert spring["t_s_s"] < cone["t_s_s"]
    assert spring["t_p_s"] < cone["t_p_s"]
    assert spring["jerk_engagement_max_m_s3"] < cone["jerk_engagement_max_m_s3"]
    # and over the whole shift, Table 2's figure (Fig. 11)
    assert spring["jerk_max_m_s3"] < cone["jerk_max_m_s3"]


def test_measured_data_parses_and_bad_rows_name_the_line(tmp_path: Path) -> None:
    rows = measured.load_measured()
    assert sum(r.fit for r in rows) == 22
    assert {r.table for r in rows} == {"T2", "T5", "T6", "T10"}
    header = ",".join(measured.COLUMNS)
    bad = tmp_path / "bench.csv"
    bad.write_text(f"# bench\n{header}\nB1,spring,engagement,30,150,,t_s_xx,0.1,1,x\n")
    with pytest.raises(measured.DataError, match=r"line 2.*metric"):
        measured.load_measured(bad)
    bad.write_text(f"{header}\nB1,spring,engagement,30,150,sleeve.mass_kg=-1,t_s_s,0.1,1,x\n")
    with pytest.raises(measured.DataError, match=r"sleeve\.mass_kg"):
        measured.load_measured(bad)


def test_calibration_fits_a_users_bench_data(tmp_path: Path, params) -> None:
    """Synthetic bench data made with more sleeve damping: the fit recovers it."""
    from plant_sim.params import with_overrides

    true = with_overrides(params, {"sleeve.axial_damping_n_s_m": 400.0})
    header = ",".join(measured.COLUMNS)
    lines = [header]
    probe = [
        measured.MeasuredRow("B", "spring", "engagement", 60.0, f, (), "t_s_s", 1.0, True, "")
        for f in (150.0, 250.0)
    ]
    for c in cal.evaluate(true, probe, workers=1):
        lines.append(f"B,spring,engagement,60,{c.row.shift_force_n:g},,t_s_s,{c.model:.6f},1,x")
    data = tmp_path / "bench.csv"
    data.write_text("\n".join(lines) + "\n")
    rows = measured.load_measured(data)
    res = cal.fit(
        params,
        rows,
        [cal.FreeParameter("sleeve.axial_damping_n_s_m", 50.0, 700.0)],
        workers=1,
        max_evaluations=25,
    )
    assert res.cost_end < 0.02
    assert res.values["sleeve.axial_damping_n_s_m"] == pytest.approx(400.0, rel=0.15)
    assert all(math.isfinite(c.error) for c in res.cells)


def test_calibrate_report_prints_every_cell(capsys) -> None:
    assert main(["calibrate", "--report-only", "--workers", "2"]) == 0
    out = capsys.readouterr().out
    assert out.count("%") >= 22 and "within +-20 %" in out


def test_calibrate_jerk_cutoff_is_one_setting_and_bad_values_are_one_line(capsys) -> None:
    assert main(["calibrate", "--report-only", "--workers", "1", "--jerk-cutoff-hz", "20"]) == 0
    low = capsys.readouterr().out
    assert main(["calibrate", "--report-only", "--workers", "1"]) == 0
    default = capsys.readouterr().out
    assert low != default  # the cutoff reaches every jerk cell
    assert main(["calibrate", "--report-only", "--jerk-cutoff-hz", "900"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "cutoff_hz" in err


def test_calibration_passes_the_scheduler_to_the_runner(monkeypatch, params) -> None:
    seen = []
    real = cal.map_points

    def spy(specs, workers=None, progress=None, executor=None, *, store=None, scheduler=None):
        seen.append(scheduler)
        return real(specs, 1)

    monkeypatch.setattr(cal, "map_points", spy)
    rows = [r for r in measured.load_measured() if r.table == "T6" and r.metric == "t_s_s"][:1]
    cells = cal.evaluate(params, rows, workers=1, scheduler="tcp://cluster:8786")
    assert seen == ["tcp://cluster:8786"]
    assert math.isfinite(cells[0].model)
