"""Table 10 with the TCU's own shift-force strategies driving the plant (studies.controllers)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from plant_sim.driver import run_engagement
from plant_sim.params import load_params
from spring_amt_tcu.cli import plant_sim_main
from studies import controllers as ctl
from tcu.config import TcuConfig


@pytest.fixture(scope="module")
def runs() -> dict[str, ctl.ControllerRun]:
    params, calibration = load_params(), TcuConfig()
    return {s: ctl.run_controller_engagement(s, params, calibration) for s in ctl.PAPER_TABLE_10}


def test_every_strategy_engages_from_neutral(runs) -> None:
    for name, run in runs.items():
        assert run.metrics.engaged, name
        assert 0.05 < run.metrics.t_s_s < 0.3, (name, run.metrics.t_s_s)


def test_the_constant_strategy_is_the_section_4_run_at_its_force(runs) -> None:
    """250 N from the calibration, through the TCU's loop: the same engagement as the plant's
    own constant-force driver, up to the bus rounding and the hold force after engagement."""
    reference = run_engagement(load_params(), "spring", 30 * np.pi / 30, 250.0).metrics
    assert runs["constant"].metrics.t_s_s == pytest.approx(reference.t_s_s, rel=0.02)
    assert np.max(runs["constant"].trace.shift_force_n) == pytest.approx(250.0, abs=1.0)


def test_closed_loop_strategies_follow_the_measured_sleeve(runs) -> None:
    limit_n = TcuConfig().limits.shift_force_max_n
    for name in ("pi-position", "dual-pi", "fuzzy-dual-pi"):
        force = np.asarray(runs[name].trace.shift_force_n)
        position = np.asarray(runs[name].trace.sleeve_position_m)
        assert np.max(force) == pytest.approx(limit_n, rel=0.02), name  # saturates early on
        # and eases off as the sleeve nears the engaged position
        near = (position > 0.0085) & (position < 0.0095)
        assert np.min(force[near]) < 0.8 * limit_n, name
    for name in ("dual-pi", "fuzzy-dual-pi"):  # the velocity loop brakes a sleeve running ahead
        assert np.min(runs[name].trace.shift_force_n) < 0.0, name
    # past the engaged threshold every strategy hands over to the hold force
    hold_n = TcuConfig().strategy.hold_force_n
    for run in runs.values():
        assert run.trace.shift_force_n[-1] == pytest.approx(hold_n, abs=1.0)


def test_orderings_compare_ours_with_the_papers() -> None:
    rows = [
        {
            "strategy": s,
            "t_s_s": t,
            "paper_t_s_s": t,
            "jerk_max_m_s3": j,
            "work_j": w,
            "paper_jerk_max_m_s3": pj,
            "paper_work_j": pw,
        }
        for s, t, j, w, pj, pw in (
            ("constant", 0.08, 6.0, 3.0, 6.08, 3.13),
            ("pi-position", 0.09, 7.0, 1.5, 5.72, 1.58),
        )
    ]
    order = ctl.orderings(rows)
    assert order["work_j"]["match"]
    assert not order["jerk_max_m_s3"]["match"]
    assert order["jerk_max_m_s3"]["ours"] == ["pi-position", "constant"]


def test_the_command_prints_table_10_with_errors(capsys) -> None:
    assert plant_sim_main(["experiment", "controllers", "--json"]) == 0
    document = json.loads(capsys.readouterr().out)
    assert [r["strategy"] for r in document["rows"]] == list(ctl.PAPER_TABLE_10)
    for row in document["rows"]:
        paper = ctl.PAPER_TABLE_10[row["strategy"]]
        assert row["paper_work_j"] == paper[2]
        assert row["error_work_j"] == pytest.approx(row["work_j"] / paper[2] - 1.0)
    assert set(document["orderings"]) == {"t_s_s", "jerk_max_m_s3", "work_j"}


def test_options_of_the_sweeps_are_refused(capsys) -> None:
    assert plant_sim_main(["experiment", "controllers", "--workers", "2"]) == 2
    assert "--workers does not apply to the controllers experiment" in capsys.readouterr().err


def test_a_scheduler_from_the_environment_does_not_block_the_experiment(
    monkeypatch, capsys
) -> None:
    monkeypatch.setenv("PLANT_SIM_SCHEDULER", "tcp://127.0.0.1:9")
    assert plant_sim_main(["experiment", "controllers", "--json"]) == 0
    capsys.readouterr()


@pytest.fixture(scope="module")
def fitted_document() -> dict:
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert plant_sim_main(["experiment", "controllers", "--fit-saturations", "--json"]) == 0
    return json.loads(out.getvalue())


def test_fitted_saturations_meet_the_papers_work_ratios_below_the_actuator_limit(
    fitted_document,
) -> None:
    fitted = fitted_document["fitted_saturations"]
    assert fitted["pi_position_work_ratio"] == pytest.approx(1.5774 / 3.1340, rel=0.01)
    assert fitted["dual_pi_work_ratio"] == pytest.approx(0.9282 / 3.1340, rel=0.01)
    assert 20.0 < fitted["pi_position_force_limit_n"] < TcuConfig().limits.shift_force_max_n
    assert 0.02 < fitted["velocity_limit_m_s"] < TcuConfig().strategy.dual_pi.velocity_limit_m_s


def test_with_the_fitted_saturations_jerk_and_work_fall_from_constant_to_the_dual_loops(
    fitted_document,
) -> None:
    rows = {r["strategy"]: r for r in fitted_document["rows"]}
    for metric in ("jerk_max_m_s3", "work_j"):
        assert rows["constant"][metric] > rows["pi-position"][metric] > rows["dual-pi"][metric], (
            metric
        )
        # the fuzzy loop ties with the dual loop: both ride the same velocity limit until the
        # dogs have entered, where their outer gains would first differ
        assert rows["fuzzy-dual-pi"][metric] == pytest.approx(rows["dual-pi"][metric], rel=0.01)


@pytest.mark.parametrize("phase", [0.0, 0.5, 1.0])
def test_the_fitted_jerk_order_holds_at_other_tooth_phases(fitted_document, phase) -> None:
    from plant_sim.params import with_overrides
    from studies.controller_saturations import FittedSaturations, calibration_for

    fitted = FittedSaturations(**fitted_document["fitted_saturations"])
    params = with_overrides(
        load_params(),
        {
            "spring.spring_stiffness_nm_rad": ctl.SPRING_STIFFNESS_NM_RAD,
            "sleeve.initial_phase_fraction": phase,
        },
    )
    jerk = {
        name: ctl.run_controller_engagement(
            name, params, calibration_for(name, TcuConfig(), fitted)
        ).metrics.jerk_max_m_s3
        for name in ("constant", "pi-position", "dual-pi")
    }
    assert jerk["constant"] > jerk["pi-position"] > jerk["dual-pi"], jerk


def test_the_fit_finds_the_limit_where_a_rising_ratio_meets_its_goal() -> None:
    from studies.controller_saturations import bisect_limit

    # NaN below 0.05 (the sleeve would not engage), then rising
    def ratio(limit: float) -> float:
        return float("nan") if limit < 0.05 else limit / 2.0

    limit, reached = bisect_limit(ratio, 0.1, 0.02, 2.0)
    assert limit == pytest.approx(0.2, rel=1e-3)
    assert reached == pytest.approx(0.1, rel=1e-3)


def test_fit_saturations_is_refused_by_the_sweeps(capsys) -> None:
    assert plant_sim_main(["experiment", "force", "--fit-saturations"]) == 2
    assert "--fit-saturations applies only to the controllers experiment" in (
        capsys.readouterr().err
    )
