"""Table 10 with the TCU's own shift-force strategies driving the plant (cosim.controllers)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from cosim import controllers as ctl
from plant_sim.cli import main as plant_sim_main
from plant_sim.driver import run_engagement
from plant_sim.params import load_params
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
