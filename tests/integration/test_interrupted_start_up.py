"""Ctrl-C while a command's module is still loading ends it quietly with status 130."""

from __future__ import annotations

import importlib

import pytest

import spring_amt_tcu.cli


@pytest.mark.parametrize(
    ("main", "command"),
    [(spring_amt_tcu.cli.tcu_main, "demo"), (spring_amt_tcu.cli.plant_sim_main, "experiment")],
    ids=["tcu", "plant-sim"],
)
def test_ctrl_c_while_the_command_loads_ends_with_130_and_no_traceback(
    main, command: str, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    def interrupted(name: str) -> object:
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib, "import_module", interrupted)
    try:
        code = main([command, "--help"])
    except KeyboardInterrupt:
        pytest.fail("the Ctrl-C escaped main()")
    assert code == 130
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err + captured.out
