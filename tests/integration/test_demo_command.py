"""`tcu demo --shift-every`: the requests it schedules, and repeated shifting on the bus."""

from __future__ import annotations

import argparse
import json

import pytest

from cosim import demo
from tcu.cli import UserError


def parsed(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    demo.add_arguments(parser)
    return parser.parse_args(list(argv))


def test_requests_alternate_gears_and_leave_the_last_one_room_to_complete() -> None:
    scenario = demo._scenario(parsed("--duration", "21", "--shift-every", "1"))
    times_s = [event.at_s for event in scenario.shifts]
    assert times_s[0] == pytest.approx(0.1)
    assert times_s[-1] <= 21 - demo.SHIFT_ROOM_S
    assert times_s[-1] + 1.0 > 21 - demo.SHIFT_ROOM_S  # no room left for one more
    assert [event.gear for event in scenario.shifts[:3]] == [2, 1, 2]


def test_a_run_too_short_for_any_shift_is_refused_with_the_duration_it_needs() -> None:
    with pytest.raises(UserError, match=r"--duration of at least 3\.1 s"):
        demo._scenario(parsed("--duration", "1", "--shift-every", "1"))


def test_a_shift_requested_every_second_engages_every_time_and_ends_in_gear(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ("--duration", "9", "--shift-every", "1")
    requested = len(demo._scenario(parsed(*argv)).shifts)
    code = demo.run(parsed(*argv, "--json"))
    document = json.loads(capsys.readouterr().out)
    assert code == 0
    assert requested >= 5 and len(document["shifts"]) == requested
    assert all(shift["engaged"] for shift in document["shifts"])
    last_gear = document["shifts"][-1]["target_gear"]
    assert document["final"] == {
        "phase": "IN_GEAR",
        "fault_code": "NONE",
        "engaged_gear": last_gear,
    }
    codes = {entry["fault_code"] for entry in document["fault_codes"]}
    assert "SHIFT_REJECTED" not in codes


def test_the_operating_point_is_the_one_asked_for() -> None:
    scenario = demo._scenario(parsed("--vehicle-speed", "15", "--driver-torque", "100"))
    assert (scenario.vehicle_speed_m_s, scenario.driver_torque_nm) == (15.0, 100.0)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (("--vehicle-speed", "0"), r"--vehicle-speed must be in \[1, 30\] m/s, got 0"),
        (("--vehicle-speed", "nan"), r"--vehicle-speed must be in"),
        (("--driver-torque", "-5"), r"--driver-torque must be in \[0, 250\] N·m, got -5"),
        (("--tip-in", "--shift-every", "1"), r"--tip-in and --tip-out run without shifts"),
        (("--tip-out", "--duration", "0.6"), r"need --duration of at least 1 s"),
    ],
)
def test_an_operating_point_out_of_range_is_refused_in_one_line(
    argv: tuple[str, ...], message: str
) -> None:
    with pytest.raises(UserError, match=message):
        demo._scenario(parsed(*argv))


def test_a_tip_in_steps_the_drivers_torque_in_gear_without_a_shift() -> None:
    scenario = demo._scenario(parsed("--tip-in", "--driver-torque", "80"))
    assert scenario.shifts == () and scenario.driver_torque_nm == 0.0
    assert [(s.at_s, s.torque_nm) for s in scenario.torque_steps] == [(demo.TIP_AT_S, 80.0)]
    scenario = demo._scenario(parsed("--tip-out"))
    assert scenario.driver_torque_nm == 60.0
    assert [s.torque_nm for s in scenario.torque_steps] == [0.0]


def test_tip_in_and_tip_out_exclude_each_other() -> None:
    with pytest.raises(SystemExit):
        parsed("--tip-in", "--tip-out")


def test_a_run_that_ends_before_the_shift_is_requested_is_refused() -> None:
    with pytest.raises(UserError, match=r"ends before the shift is requested at 0\.1 s"):
        demo._scenario(parsed("--duration", "0.05"))


def test_a_tip_in_requests_no_shift_and_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert demo.run(parsed("--tip-in", "--json")) == 0
    assert json.loads(capsys.readouterr().out)["shifts"] == []


def test_a_shift_that_did_not_engage_exits_1_and_says_which(
    capsys: pytest.CaptureFixture[str],
) -> None:
    # 0.3 s: requested at 0.1 s, still in torque reduction when the run ends
    assert demo.run(parsed("--duration", "0.3", "--json")) == 1
    captured = capsys.readouterr()
    assert json.loads(captured.out)["shifts"][0]["engaged"] is False
    assert "1 of 1 requested shifts did not engage" in captured.err
    assert "to gear 2, requested at 0.100 s" in captured.err


@pytest.mark.parametrize(
    ("option", "path", "message"),
    [
        ("--log", "capture.txt", "unsupported suffix '.txt'"),
        ("--log", "/proc/capture.log", "cannot write log file /proc/capture.log"),
        ("--plot", "shift.jpgg", "the plot is a PNG"),
        ("--plot", "/proc/shift.png", "cannot write plot /proc/shift.png"),
    ],
)
def test_an_output_that_cannot_be_written_is_refused_before_the_run(
    option: str, path: str, message: str, tmp_path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def no_run(*args: object, **kwargs: object) -> None:
        raise AssertionError("the run started")

    monkeypatch.setattr(demo, "run_cosim", no_run)
    target = path if path.startswith("/") else str(tmp_path / path)
    with pytest.raises(UserError, match=message):
        demo.run(parsed(option, target))
    assert not list(tmp_path.iterdir())  # nothing left behind
