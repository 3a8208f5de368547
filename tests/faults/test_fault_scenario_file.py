"""Fault scenarios from TOML: every key checked, errors name the entry and key."""

from __future__ import annotations

from pathlib import Path

import pytest
from harness import P, at_phase, run_faults

from plant_sim.faults import PlantFaultError, load_fault_scenario
from tcu.types import FaultCode


def test_a_scenario_file_drives_a_fault_run(tmp_path: Path) -> None:
    start = at_phase(P.DISENGAGE)
    path = tmp_path / "faults.toml"
    path.write_text(
        f"""
seed = 3
[[frame]]
side = "plant"
kind = "drop"
start_s = {start}
messages = ["SAC_Status"]
max_frames = 30

[[frame]]
side = "tcu"
kind = "repeat"
start_s = 0.5
end_s = 0.6

[[plant]]
kind = "position_noise"
start_s = 0.9
value = 0.0001
"""
    )
    scenario = load_fault_scenario(path)
    assert len(scenario.plant_frame) == 1 and len(scenario.tcu_frame) == 1
    assert scenario.plant[0].level == 0.0001 and scenario.seed == 3
    run = run_faults(
        plant_frame=scenario.plant_frame, tcu_frame=scenario.tcu_frame, plant=scenario.plant
    )
    assert FaultCode.ACTUATOR_RX_INVALID in run.monitor.codes_seen()
    assert run.monitor.unsafe == []


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[frame]]\nkind = "drop"\nstart_s = 0.1\ncolour = 1\n', "frame[0].colour"),
        ('[[frame]]\nkind = "explode"\nstart_s = 0.1\n', "frame[0]: fault.kind"),
        ('[[frame]]\nside = "vcu"\nkind = "drop"\nstart_s = 0.1\n', "frame[0].side"),
        ('[[plant]]\nkind = "actuator_weak"\nstart_s = 0.1\nvalue = -1.0\n', "plant[0]"),
        ('[[plant]]\nkind = "position_stuck"\n', "plant[0]"),
        ("bogus = 1\n", "bogus: unknown key"),
        ("[[frame]\n", "not valid TOML"),
    ],
)
def test_bad_scenario_files_fail_in_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(PlantFaultError) as info:
        load_fault_scenario(path)
    assert message in str(info.value)
    assert "\n" not in str(info.value)
