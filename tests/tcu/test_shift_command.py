"""`tcu shift GEAR [--wait S]`: refuses a bus no TCU can share, and waits for the shift to
settle, not for the first gear report."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import can
import pytest
from tcu_status_stand_in import tcu_reporting

from can_io.codec import Codec
from tcu.cli import main as tcu_main
from tcu.commands.shift import wait_for_gear
from tcu.types import FaultCode, ShiftPhase

CHANNEL = "shift_command_test"


def _tcu_reporting(states: list[tuple[float, int, ShiftPhase, FaultCode]]) -> threading.Thread:
    return tcu_reporting(CHANNEL, states)


@pytest.fixture
def listener() -> Iterator[can.BusABC]:
    with can.Bus(interface="virtual", channel=CHANNEL) as bus:
        yield bus


def test_a_gear_held_without_a_fault_is_a_completed_shift(listener) -> None:
    tcu = _tcu_reporting(
        [(0.0, 1, ShiftPhase.ENGAGE, FaultCode.NONE), (0.1, 2, ShiftPhase.IN_GEAR, FaultCode.NONE)]
    )
    tcu.start()
    verdict = wait_for_gear(listener, Codec(), 2, wait_s=0.8)
    tcu.join()
    assert verdict.done, verdict.message


def test_a_fault_just_after_the_gear_report_fails_the_wait(listener) -> None:
    tcu = _tcu_reporting(
        [
            (0.0, 2, ShiftPhase.IN_GEAR, FaultCode.NONE),
            (0.04, 2, ShiftPhase.SAFE_NEUTRAL, FaultCode.ACTUATOR_RX_INVALID),
        ]
    )
    tcu.start()
    verdict = wait_for_gear(listener, Codec(), 2, wait_s=0.8)
    tcu.join()
    assert not verdict.done
    assert "SAFE_NEUTRAL with fault code ACTUATOR_RX_INVALID" in verdict.message


def test_a_gear_never_reported_fails_after_the_wait(listener) -> None:
    tcu = _tcu_reporting([(0.0, 1, ShiftPhase.IN_GEAR, FaultCode.NONE)])
    tcu.start()
    verdict = wait_for_gear(listener, Codec(), 2, wait_s=0.3)
    tcu.join()
    assert not verdict.done
    assert "did not report gear 2 engaged within 0.3 s" in verdict.message


def test_the_in_process_virtual_bus_is_refused_in_one_line(capsys) -> None:
    assert tcu_main(["shift", "2", "--interface", "virtual"]) == 2
    err = capsys.readouterr().err.strip()
    assert "reaches only this process" in err
    assert len(err.splitlines()) == 1


@pytest.mark.parametrize("command", [["shift", "2"], ["clear-faults"]])
@pytest.mark.parametrize("wait", ["nan", "inf", "-1"])
def test_a_wait_that_is_no_number_of_seconds_is_refused_before_the_bus_opens(
    capsys: pytest.CaptureFixture[str], command: list[str], wait: str
) -> None:
    # a NaN deadline would never pass: the command would wait for ever
    assert tcu_main([*command, "--interface", "virtual", "--wait", wait]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"tcu {command[0]}: error: --wait must be a number of seconds, 0 or more, " + (
        f"got {float(wait)}"
    )
