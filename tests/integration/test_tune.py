"""Robust tuning of a shift-force strategy (studies/tune*.py): objective, resume, the calibration it
writes, and that calibration over the bus."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cosim.offline import run_offline
from cosim.run import CosimScenario, run_cosim
from plant_sim.params import load_params
from spring_amt_tcu.cli import plant_sim_main
from studies import tune, tune_report, tune_space
from studies.sweep_store import ResultStore
from tcu.config import TcuConfig, TcuConfigError, config_from_mapping, load_config


def _run(jerk: float, t_s: float, engaged: bool = True) -> dict:
    return {"jerk_max_m_s3": jerk, "t_s_s": t_s, "command_to_engaged_s": t_s, "engaged": engaged}


def test_the_objective_rewards_less_jerk_and_punishes_a_slower_engagement() -> None:
    fuzzy = [_run(10.0, 0.13), _run(8.0, 0.13)]
    constant = [_run(9.0, 0.10), _run(9.0, 0.10)]
    same = tune.objective_terms(fuzzy, fuzzy, constant)
    assert same["jerk_ratio"] == pytest.approx(1.0)
    assert same["lateness"] == pytest.approx(0.3)  # 30 % slower than constant force
    better = tune.objective_terms([_run(5.0, 0.10), _run(4.0, 0.09)], fuzzy, constant)
    assert better["objective"] == pytest.approx(0.5)
    missed = tune.objective_terms(
        [_run(5.0, 0.10), _run(math.nan, math.nan, False)], fuzzy, constant
    )
    assert missed["not_engaged"] == 0.5
    assert missed["objective"] > better["objective"] + tune.NOT_ENGAGED_PENALTY * 0.5 - 1e-9


def test_weights_decide_each_conditions_share_of_the_objective() -> None:
    fuzzy = [_run(10.0, 0.13), _run(10.0, 0.13)]
    reference = [_run(9.0, 0.10), _run(9.0, 0.13)]
    runs = [_run(5.0, 0.10), _run(10.0, 0.13)]  # half the jerk on the first, equal on the second
    assert tune.objective_terms(runs, fuzzy, reference)["jerk_ratio"] == pytest.approx(0.75)
    weighted = tune.objective_terms(runs, fuzzy, reference, [3.0, 1.0])
    assert weighted["jerk_ratio"] == pytest.approx((3 * 0.5 + 1.0) / 4)
    with pytest.raises(ValueError, match="1 weights for 2 runs"):
        tune.objective_terms(runs, fuzzy, reference, [1.0])


def test_the_nominal_point_carries_its_share_and_is_timed_against_constant_force() -> None:
    conditions = tune.sample_conditions(6, seed=2)
    points, weights, references = tune.objective_points(conditions, 0.25)
    assert points[0] == tune.NOMINAL_CONDITION and points[1:] == conditions
    assert weights[0] / sum(weights) == pytest.approx(0.25)
    assert weights[1:] == [1.0] * 6
    assert references == ["constant"] + ["fuzzy"] * 6
    alone = tune.objective_points(conditions, 0.0)
    assert alone == (conditions, [1.0] * 6, ["fuzzy"] * 6)
    for share in (1.0, -0.1, math.nan):
        with pytest.raises(ValueError, match="nominal share"):
            tune.objective_points(conditions, share)


def test_the_p95_counts_a_missed_engagement_as_the_worst_jerk() -> None:
    engaged = [_run(float(j), 0.1) for j in range(1, 101)]
    assert tune_report.p95_jerk(engaged) == pytest.approx(np.percentile(range(1, 101), 95))
    # misses (their jerk is low: they never reached the dog slots) count as the worst: four
    # in 100 push the percentile up, five make it infinite
    four = engaged[:96] + [_run(0.5, math.nan, False)] * 4
    assert math.isfinite(tune_report.p95_jerk(four))
    assert tune_report.p95_jerk(four) > tune_report.p95_jerk(engaged[:96])
    assert tune_report.p95_jerk(engaged[:95] + [_run(0.5, math.nan, False)] * 5) == math.inf
    assert math.isnan(tune_report.p95_jerk([]))


def test_gains_outside_the_calibration_ranges_are_refused() -> None:
    with pytest.raises(TcuConfigError, match=r"strategy\.dual_pi\.velocity_limit_m_s"):
        tune_space.with_gains(TcuConfig(), "dual-pi", {"velocity_limit_m_s": 50.0})


def test_the_force_profile_is_searched_at_the_calibrations_breakpoints() -> None:
    base = TcuConfig()
    section, bounds = tune_space.searched("force-profile", base)
    assert section == "force_profile"
    assert list(bounds) == [
        f"force_n[{i}]" for i in range(len(base.strategy.force_profile.travel_mm))
    ]
    assert all(b.lo == 0.0 and b.hi == base.limits.shift_force_max_n for b in bounds.values())
    shaped = tune_space.with_gains(base, "force-profile", {"force_n[0]": 120.0, "force_n[9]": 40.0})
    assert shaped.strategy.force_profile.force_n[0] == 120.0
    assert shaped.strategy.force_profile.force_n[9] == 40.0
    assert shaped.strategy.force_profile.force_n[1:9] == base.strategy.force_profile.force_n[1:9]
    assert tune_space.gains_of_calibration(shaped, "force-profile")["force_n[9]"] == 40.0
    # a calibration with other breakpoints is searched at those
    three = config_from_mapping(
        {"strategy": {"force_profile": {"travel_mm": [0, 4, 9], "force_n": [1, 2, 3]}}}
    )
    assert list(tune_space.searched("force-profile", three)[1]) == [
        "force_n[0]",
        "force_n[1]",
        "force_n[2]",
    ]
    with pytest.raises(TcuConfigError, match=r"strategy\.force_profile\.force_n\[2\] = 5000"):
        tune_space.with_gains(three, "force-profile", {"force_n[2]": 5000.0})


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


def test_validate_0_skips_the_random_conditions_but_reports_the_nominal_point(capsys) -> None:
    argv = ["tune", "constant", "--conditions", "1", "--generations", "1", "--population", "5"]
    assert plant_sim_main([*argv, "--validate", "0", "--workers", "1", "--json"]) == 0
    acceptance = json.loads(capsys.readouterr().out)["acceptance"]
    assert set(acceptance["nominal"]) == {"tuned", "fuzzy", "constant"}
    assert acceptance["nominal"]["constant"]["engaged"]
    assert acceptance["validation_conditions"] == 0
    assert "validation_p95_jerk" not in acceptance
    assert plant_sim_main([*argv, "--validate", "0", "--workers", "1"]) == 0
    text = capsys.readouterr().out
    assert "jerk tuned / fuzzy" in text and "random conditions" not in text
    assert "1 conditions and the nominal point (50% of the objective)" in text
    assert plant_sim_main([*argv, "--validate", "0", "--workers", "1", "--nominal-share", "0"]) == 0
    assert "of the objective)" not in capsys.readouterr().out  # left out of the objective


def test_bad_arguments_are_one_line_errors(capsys, tmp_path: Path) -> None:
    assert plant_sim_main(["tune", "dual-pi", "--conditions", "0"]) == 2
    assert "--conditions must be >= 1" in capsys.readouterr().err
    assert plant_sim_main(["tune", "dual-pi", "--seed", "-1"]) == 2
    assert "--seed must be >= 0" in capsys.readouterr().err
    assert plant_sim_main(["tune", "dual-pi", "--nominal-share", "1"]) == 2
    assert "--nominal-share must be in [0, 1), got 1.0" in capsys.readouterr().err
    # an unwritable output is refused before the tuning runs, not after it
    missing = tmp_path / "no" / "such" / "dir" / "tuned.toml"
    assert plant_sim_main(["tune", "dual-pi", "--write", str(missing)]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert plant_sim_main(["tune", "dual-pi", "--params", str(tmp_path)]) == 2
    assert "cannot read parameter file" in capsys.readouterr().err


SHIPPED_TUNED = (
    Path(tune.__file__).resolve().parent.parent / "tcu" / "data" / "force_profile_tuned.toml"
)


def test_the_shipped_tuned_profile_does_what_the_model_results_page_reports() -> None:
    """The tuned profile of docs/model-results.md, rerun: at the nominal point as fast as
    constant force (t_s; from the command within 0.1 ms, one record step, on the plant with
    the driveline damping refitted after the tuning) with 0.90 x the fuzzy dual-loop PI's
    jerk, short of the 0.85 target; over the 200 validation conditions of
    `plant-sim tune --seed 1` every engagement completes, the 95th percentile of max |jerk| is
    below the fuzzy controller's, and the slowest engagement takes longer than the TCU's
    engage budget of the day (the caveat the docs report)."""
    tuned = load_config(SHIPPED_TUNED)
    assert tuned.strategy.engage == "force-profile"
    base = TcuConfig()
    params = load_params()
    with tune.Evaluator(workers=2) as evaluator:
        nominal, validation = tune_report.acceptance_runs(
            "force-profile", tuned, base, params, evaluator, validate=200, seed=1
        )
    report = tune_report.acceptance_report(nominal, validation)
    nominal_runs = report["nominal"]
    assert nominal_runs["tuned"]["t_s_s"] <= nominal_runs["constant"]["t_s_s"], nominal_runs
    assert (
        nominal_runs["tuned"]["command_to_engaged_s"]
        <= nominal_runs["constant"]["command_to_engaged_s"] + 1.5e-4
    ), nominal_runs
    assert report["nominal_jerk_ratio_to_fuzzy"] == pytest.approx(0.899, abs=0.005)
    assert not report["nominal_jerk_at_most_0.85_fuzzy"]
    assert report["validation_engaged"] == {"tuned": 200, "fuzzy": 200}
    p95 = report["validation_p95_jerk"]
    assert report["validation_p95_jerk_below_fuzzy"]
    assert p95["tuned"] == pytest.approx(19.89, abs=0.05)
    assert p95["fuzzy"] == pytest.approx(22.75, abs=0.05)
    slowest = report["validation_slowest_engagement_s"]
    # beyond the 0.3 s engage budget of the day (docs/model-results.md), inside today's
    assert slowest["tuned"] > 0.3 > slowest["fuzzy"]
    assert slowest["tuned"] < base.sequencer.engage_budget_s


def test_the_shipped_tuned_profile_gives_its_offline_kpis_over_the_bus() -> None:
    calibration = load_config(SHIPPED_TUNED)
    for scenario in (CosimScenario.single_shift(), CosimScenario.single_shift(downshift=True)):
        on_bus = run_cosim(scenario, calibration).shifts[0].metrics
        offline = run_offline(scenario, calibration).shifts[0][2]
        assert on_bus.engaged and offline.engaged
        for name in ("t_s_s", "jerk_max_m_s3", "work_j", "t_p_s"):
            assert getattr(on_bus, name) == pytest.approx(getattr(offline, name), rel=0.05), name
