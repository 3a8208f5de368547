"""The VCU's driver torque demand: constant, or stepped at given times (a tip-in, a tip-out)."""

from __future__ import annotations

import pytest

from plant_sim.nodes import DriveScenario, TorqueStep
from plant_sim.service import PlantServiceConfigError, scenario_from_mapping


def test_the_demand_is_the_initial_one_until_the_first_step_then_the_last_steps() -> None:
    drive = DriveScenario(
        driver_torque_nm=10.0, torque_steps=(TorqueStep(0.5, 60.0), TorqueStep(1.0, 0.0))
    )
    assert [drive.driver_torque_at(t) for t in (0.0, 0.49, 0.5, 0.99, 1.0, 9.0)] == [
        10.0,
        10.0,
        60.0,
        60.0,
        0.0,
        0.0,
    ]


def test_steps_in_a_scenario_table_are_read_in_time_order() -> None:
    scenario = scenario_from_mapping(
        {
            "torque_steps": [
                {"at_s": 1.0, "torque_nm": 0.0},
                {"at_s": 0.5, "torque_nm": 60.0},
            ]
        }
    )
    assert scenario.drive().torque_steps == (TorqueStep(0.5, 60.0), TorqueStep(1.0, 0.0))


@pytest.mark.parametrize(
    ("steps", "message"),
    [
        (
            [{"at_s": 0.5}],
            r"scenario\.torque_steps\[0\]: needs exactly the keys at_s and torque_nm",
        ),
        ([{"at_s": -1.0, "torque_nm": 5.0}], r"scenario\.torque_steps: each needs at_s >= 0"),
        ([{"at_s": 0.5, "torque_nm": 400.0}], r"torque_nm in \[-300, 300\] N·m"),
    ],
)
def test_a_bad_step_is_refused_in_one_line(steps: list[dict[str, float]], message: str) -> None:
    with pytest.raises(PlantServiceConfigError, match=message):
        scenario_from_mapping({"torque_steps": steps})
