"""A binary file given where a TOML file is expected is a one-line error from every command
that reads one, never a traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from spring_amt_tcu.cli import plant_sim_main, tcu_main

COMMANDS = [
    (tcu_main, ["demo", "--config", "{f}"]),
    (tcu_main, ["demo", "--plant-params", "{f}"]),
    (tcu_main, ["soak", "--shifts", "4", "--plant-params", "{f}"]),
    (tcu_main, ["shift-grid", "--plant-params", "{f}"]),
    (tcu_main, ["run", "--config", "{f}"]),
    (plant_sim_main, ["run", "--config", "{f}"]),
    (plant_sim_main, ["experiment", "force", "--params", "{f}"]),
    (plant_sim_main, ["experiment", "controllers", "--tcu-config", "{f}"]),
    (plant_sim_main, ["calibrate", "--report-only", "--params", "{f}"]),
    (plant_sim_main, ["tune", "constant", "--params", "{f}"]),
]


@pytest.mark.parametrize(("main", "argv"), COMMANDS, ids=[" ".join(a[:2]) for _, a in COMMANDS])
def test_a_binary_toml_is_refused_in_one_line(main, argv, tmp_path: Path, capsys) -> None:
    binary = tmp_path / "calibration.toml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe binary")
    code = main([part.format(f=binary) for part in argv])
    err = capsys.readouterr().err.strip()
    assert code != 0
    assert "not a TOML file" in err, err
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
