"""The frozen-position check of :mod:`tcu.sequencer.actuator_checks` on hand-made SAC_Status
readings: which push counts against a reading that stopped moving, and when."""

from __future__ import annotations

import dataclasses

from tcu_toy_plant import ToyPlant

from tcu.config import TcuConfig
from tcu.sequencer.actuator_checks import ActuatorChecks
from tcu.sequencer.readings import Validity
from tcu.types import ShiftPhase, TcuInputs

DT_S = 0.001
VALID = Validity(actuator=True, inverter=True, speed=True, vehicle=True)
CONFIG = TcuConfig()


def _reading(position_m: float, velocity_m_s: float, force_n: float) -> TcuInputs:
    """A fresh SAC_Status reading (age 0)."""
    return dataclasses.replace(
        ToyPlant().inputs(),
        sleeve_position_m=position_m,
        sleeve_velocity_m_s=velocity_m_s,
        shift_force_actual_n=force_n,
        actuator_age_s=0.0,
    )


def _cycles_to_frozen(readings: list[TcuInputs], command_n: float) -> int | None:
    """The cycle (0-based) in which the check calls the reading frozen, or None."""
    checks = ActuatorChecks(CONFIG)
    for cycle, inputs in enumerate(readings):
        if checks.position_frozen_under_force(
            ShiftPhase.DISENGAGE, False, inputs, VALID, DT_S, command_n
        ):
            return cycle
    return None


def test_a_reading_stuck_after_the_sleeve_broke_away_is_frozen_under_a_light_push() -> None:
    # leaving gear 1 (x < 0) the sleeve is seen moving towards neutral, slows down smoothly
    # (no dead stop) and then reads the same position, 2.6 mm out, under a 20 N push towards
    # neutral: between the free sleeve's force threshold and the one among the teeth
    seq = CONFIG.sequencer
    push_n = 20.0
    assert seq.frozen_position_free_force_min_n < push_n < seq.frozen_position_force_min_n
    x_m, moving = -0.0040, []
    for velocity_m_s in (0.30, 0.30, 0.25, 0.20, 0.15, 0.10, 0.06, 0.03, 0.01):
        moving.append(_reading(x_m, velocity_m_s, push_n))
        x_m += velocity_m_s * DT_S
    still = [_reading(x_m, 0.0, push_n) for _ in range(20)]
    assert CONFIG.geometry.first_contact_m < abs(x_m) < seq.frozen_position_breakaway_free_m
    frozen_at = _cycles_to_frozen(moving + still, command_n=push_n)
    assert frozen_at is not None
    # the free impulse at 20 N: 2.5 ms, counted from the second still reading
    assert frozen_at - len(moving) <= 2 + seq.frozen_position_impulse_free_n_s / push_n / DT_S


def test_the_same_stuck_reading_without_the_breakaway_waits_for_a_firm_push() -> None:
    # never seen leaving: the teeth may hold it, and 20 N is below what counts there
    x_m = -0.0025
    still = [_reading(x_m, 0.0, 20.0) for _ in range(200)]
    assert _cycles_to_frozen(still, command_n=20.0) is None
