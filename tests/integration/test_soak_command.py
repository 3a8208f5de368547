"""``tcu soak``: the healthy soak's report, its resume, replay and its errors."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from spring_amt_tcu.cli import tcu_main as main
from studies.soak import SoakPlan, draw_episode, failure_of
from tcu.types import FaultCode, Gear, MotorMode, ShiftPhase, TcuOutputs


def _outputs(phase: ShiftPhase, gear: Gear, code: FaultCode = FaultCode.NONE) -> TcuOutputs:
    return TcuOutputs(
        shift_actuator_enable=True,
        shift_force_request_n=0.0,
        motor_mode=MotorMode.OFF,
        motor_torque_request_nm=0.0,
        motor_speed_request_rad_s=0.0,
        phase=phase,
        current_gear=gear,
        target_gear=gear,
        fault_code=code,
        shift_count=0,
    )


def test_the_plan_requests_the_next_gear_only_after_in_gear_and_records_what_it_saw() -> None:
    episode = draw_episode(3, 2, "spring")
    plan = SoakPlan(episode)
    first = plan.events[0]
    start = Gear(episode.initial_gear)
    assert plan.request_at(first.at_s - 0.001) == 0 and plan.request_at(first.at_s) == first.gear
    plan.observe(first.at_s, _outputs(ShiftPhase.TORQUE_REDUCTION, start))
    plan.observe(first.at_s + 0.1, _outputs(ShiftPhase.ENGAGE, start, FaultCode.TOOTH_BUTT))
    plan.observe(first.at_s + 0.2, _outputs(ShiftPhase.ENGAGE, start, FaultCode.ENGAGE_TIMEOUT))
    assert len(plan.events) == 1  # not in gear yet: no next request
    plan.observe(first.at_s + 0.5, _outputs(ShiftPhase.IN_GEAR, Gear(first.gear)))
    assert len(plan.events) == 2
    assert plan.events[1].at_s == pytest.approx(first.at_s + 0.5 + episode.delays_s[1])
    watch = plan.watches[0]
    assert watch.tooth_butts == 1 and watch.codes == {"ENGAGE_TIMEOUT"}
    assert watch.in_gear_s == pytest.approx(0.5) and watch.reached_gear == first.gear


def test_a_shift_with_a_latched_fault_or_another_gear_is_a_failure() -> None:
    ok = {
        "in_gear_s": 0.6,
        "gear": 2,
        "reached_gear": 2,
        "codes": [],
        "phases": [],
        "engaged": True,
    }
    assert failure_of(ok) is None
    assert failure_of({**ok, "codes": ["ENGAGE_TIMEOUT"]}) == "fault ENGAGE_TIMEOUT"
    assert "gear 1" in str(failure_of({**ok, "reached_gear": 1}))
    assert "SAFE_NEUTRAL" in str(failure_of({**ok, "phases": ["SAFE_NEUTRAL"]}))
    assert "not back IN_GEAR" in str(failure_of({**ok, "in_gear_s": None}))


def test_soak_reports_every_shift_and_a_rerun_resumes_from_its_results(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    results = tmp_path / "soak.jsonl"
    args = ["soak", "--shifts", "4", "--per-episode", "2", "--workers", "1", "--json"]
    status = main([*args, "--results", str(results)])
    summary = json.loads(capsys.readouterr().out)
    assert summary["shifts"] == 4
    assert status == (0 if not summary["failures"] else 1)
    assert summary["completed"] + len(summary["failures"]) == 4
    assert len(results.read_text().splitlines()) == 2  # one line per episode
    rerun = main([*args, "--results", str(results)])
    assert json.loads(capsys.readouterr().out) == summary and rerun == status
    assert len(results.read_text().splitlines()) == 2  # nothing ran again


def test_soak_refuses_an_unwritable_results_file_before_it_runs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    status = main(["soak", "--shifts", "4", "--results", str(tmp_path / "no" / "dir" / "r")])
    err = capsys.readouterr().err
    assert status == 2 and err.startswith("tcu soak: error: cannot write --results")
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("bad", [["--shifts", "0"], ["--per-episode", "0"], ["--workers", "0"]])
def test_soak_refuses_bad_counts_in_one_line(
    bad: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["soak", *bad]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tcu soak: error:") and len(err.strip().splitlines()) == 1


def test_after_a_shift_that_did_not_happen_the_plan_requests_the_other_gear_anew() -> None:
    episode = draw_episode(4, 3, "spring")
    plan = SoakPlan(episode)
    first = plan.events[0]
    start = Gear(episode.initial_gear)
    plan.observe(first.at_s, _outputs(ShiftPhase.TORQUE_REDUCTION, start))
    plan.observe(first.at_s + 1.0, _outputs(ShiftPhase.IN_GEAR, start))  # aborted: old gear
    # VCU_Request goes to NONE, then asks for the same gear again (an edge the TCU sees)
    assert plan.events[1].gear == 0 and plan.events[1].at_s == pytest.approx(first.at_s + 1.0)
    again = plan.events[2]
    assert again.gear == first.gear and again.at_s >= first.at_s + 1.0 + 0.02 - 1e-9
    assert plan.request_at(first.at_s + 1.005) == 0
