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
    with pytest.raises(UserError, match=r"--duration of at least 2\.6 s"):
        demo._scenario(parsed("--duration", "1", "--shift-every", "1"))


def test_a_shift_requested_every_second_engages_every_time_and_ends_in_gear(
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = demo.run(parsed("--duration", "9", "--shift-every", "1", "--json"))
    document = json.loads(capsys.readouterr().out)
    assert code == 0
    assert len(document["shifts"]) == 7
    assert all(shift["engaged"] for shift in document["shifts"])
    assert document["final"] == {"phase": "IN_GEAR", "fault_code": "NONE", "engaged_gear": 2}
    codes = {entry["fault_code"] for entry in document["fault_codes"]}
    assert "SHIFT_REJECTED" not in codes
