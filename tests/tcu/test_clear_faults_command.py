"""`tcu clear-faults [--wait S]`: refuses a bus no TCU can share, and says whether the TCU's
latched code went."""

from __future__ import annotations

import threading
from collections.abc import Iterator

import can
import pytest
from tcu_status_stand_in import tcu_reporting

from can_io.codec import Codec
from tcu.cli import main as tcu_main
from tcu.commands.clear_faults import wait_for_clear
from tcu.types import FaultCode, ShiftPhase

CHANNEL = "clear_faults_command_test"


def _tcu_reporting(states: list[tuple[float, FaultCode]]) -> threading.Thread:
    """In gear 1, each fault code from its time."""
    return tcu_reporting(CHANNEL, [(t, 1, ShiftPhase.IN_GEAR, code) for t, code in states])


@pytest.fixture
def listener() -> Iterator[can.BusABC]:
    with can.Bus(interface="virtual", channel=CHANNEL) as bus:
        yield bus


def test_a_code_that_goes_is_a_done_clear(listener: can.BusABC) -> None:
    tcu = _tcu_reporting([(0.0, FaultCode.INVERTER_REPORTED_FAULT), (0.1, FaultCode.NONE)])
    tcu.start()
    cleared, message = wait_for_clear(listener, Codec(), wait_s=0.8)
    tcu.join()
    assert cleared, message


def test_a_code_that_stays_names_itself_and_the_preconditions(listener: can.BusABC) -> None:
    tcu = _tcu_reporting([(0.0, FaultCode.ENGAGE_TIMEOUT)])
    tcu.start()
    cleared, message = wait_for_clear(listener, Codec(), wait_s=0.3)
    tcu.join()
    assert not cleared
    assert "ENGAGE_TIMEOUT" in message and "no shift in progress" in message


def test_no_tcu_on_the_bus_is_said_so(listener: can.BusABC) -> None:
    cleared, message = wait_for_clear(listener, Codec(), wait_s=0.2)
    assert not cleared and "no TCU_Status" in message


def test_the_virtual_bus_is_refused_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert tcu_main(["clear-faults"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "virtual bus reaches only this process" in err
