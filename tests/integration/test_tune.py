"""Robust tuning of a shift-force strategy (cosim.tune): objective, resume, the calibration it
writes, and that calibration over the bus."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from cosim import tune
from cosim.offline import run_offline
from cosim.run import CosimScenario, run_cosim
from plant_sim.cli import main as plant_sim_main
from plant_sim.params import load_params
from plant_sim.sweep_store import ResultStore
from tcu.config import TcuConfig, TcuConfigError, load_config


def _run(jerk: float, t_s: float, engaged: bool = True) -> dict:
    return {"jerk_max_m_s3": jerk, "t_s_s": t_s, "engaged": engaged}


def test_the_objective_rewards_less_jerk_and_punishes_a_slower_engagement() -> None:
    fuzzy = [_run(10.0, 0.13), _run(8.0, 0.13)]
    constant = [_run(9.0, 0.10), _run(9.0, 0.10)]
    same = tune.objective_terms(fuzzy, fuzzy, constant)
    assert same["jerk_ratio"] == pytest.approx(1.0)
    assert same["t_s_lateness"] == pytest.approx(0.3)  # 30 % slower than constant force
    better = tune.objective_terms([_run(5.0, 0.10), _run(4.0, 0.09)], fuzzy, constant)
    assert better["objective"] == pytest.approx(0.5)
    missed = tune.objective_terms(
        [_run(5.0, 0.10), _run(math.nan, math.nan, False)], fuzzy, constant
    )
    assert missed["not_engaged"] == 0.5
    assert missed["objective"] > better["objective"] + tune.NOT_ENGAGED_PENALTY * 0.5 - 1e-9


def test_gains_outside_the_calibration_ranges_are_refused() -> None:
    with pytest.raises(TcuConfigError, match=r"strategy\.dual_pi\.velocity_limit_m_s"):
        tune.with_gains(TcuConfig(), "dual-pi", {"velocity_limit_m_s": 50.0})


def test_conditions_cover_their_ranges_and_apply_to_the_plant() -> None:
    conditions = tune.sample_conditions(16, seed=3)
    assert conditions == tune.sample_conditions(16, seed=3)
    for name, (lo, hi) in tune.CONDITION_RANGES.items():
        values = [c[name] for c in conditions]
        assert (
            lo <= min(values) and max(values) <= hi and max(values) - min(values) > 0.5 * (hi - lo)
        )
    p = tune.condition_params(load_params(), {"chamfer_friction": 0.1, "sleeve.mass_kg": 1.5})
    assert p.sleeve.ring_chamfer_friction == p.sleeve.dog_chamfer_friction == 0.1
    assert p.sleeve.mass_kg == 1.5


def _tune_constant(store: ResultStore | None) -> tune.TuningResult:
    with tune.Evaluator(workers=1, store=store) as evaluator:
        return tune.tune(
            "constant",
            load_params(),
            TcuConfig(),
            evaluator,
            conditions=tune.sample_conditions(2, seed=5),
            generations=1,
            population=5,
            seed=5,
        )


def test_a_tuning_run_never_ends_worse_than_it_started_and_resumes(tmp_path: Path) -> None:
    path = tmp_path / "tune.jsonl"
    first = _tune_constant(ResultStore(path))
    assert first.objective["objective"] <= first.start_objective["objective"]
    assert first.calibration.strategy.engage == "constant"
    assert first.calibration.strategy.constant.force_n == pytest.approx(first.gains["force_n"])
    assert first.shifts_run > 0
    again = _tune_constant(ResultStore(path))
    assert again.shifts_run == 0  # every shift came from the results file
    assert again.gains == first.gains


def test_the_written_calibration_loads_and_matches_over_the_bus(tmp_path: Path, capsys) -> None:
    out = tmp_path / "tuned.toml"
    argv = [
        "tune",
        "constant",
        "--conditions",
        "2",
        "--generations",
        "1",
        "--population",
        "5",
        "--validate",
        "2",
        "--workers",
        "1",
        "--write",
        str(out),
    ]
    assert plant_sim_main(argv) == 0
    assert "jerk tuned / fuzzy" in capsys.readouterr().out
    calibration = load_config(out)
    assert calibration.strategy.engage == "constant"
    # the tuned calibration, run by the TCU over the virtual bus, gives the KPIs of the
    # offline reference run (which couples TCU core and plant directly)
    scenario = CosimScenario.single_shift()
    on_bus = run_cosim(scenario, calibration).shifts[0].metrics
    offline = run_offline(scenario, calibration).shifts[0][2]
    assert on_bus.engaged and offline.engaged
    for name in ("t_s_s", "jerk_max_m_s3", "work_j", "t_p_s"):
        assert getattr(on_bus, name) == pytest.approx(getattr(offline, name), rel=0.05), name


def test_bad_arguments_are_one_line_errors(capsys, tmp_path: Path) -> None:
    assert plant_sim_main(["tune", "dual-pi", "--conditions", "0"]) == 2
    assert "--conditions must be >= 1" in capsys.readouterr().err
    assert plant_sim_main(["tune", "dual-pi", "--seed", "-1"]) == 2
    assert "--seed must be >= 0" in capsys.readouterr().err
    # an unwritable output is refused before the tuning runs, not after it
    missing = tmp_path / "no" / "such" / "dir" / "tuned.toml"
    assert plant_sim_main(["tune", "dual-pi", "--write", str(missing)]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert plant_sim_main(["tune", "dual-pi", "--params", str(tmp_path)]) == 2
    assert "cannot read parameter file" in capsys.readouterr().err
