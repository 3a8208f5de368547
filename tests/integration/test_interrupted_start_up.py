"""Ctrl-C while a command is still loading ends it quietly with status 130."""

from __future__ import annotations

import importlib

import pytest

import plant_sim.cli
import tcu.cli


@pytest.mark.parametrize("cli", [tcu.cli, plant_sim.cli], ids=["tcu", "plant-sim"])
def test_ctrl_c_while_the_commands_load_ends_with_130_and_no_traceback(
    cli, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    def interrupted(name: str) -> object:
        raise KeyboardInterrupt

    monkeypatch.setattr(importlib, "import_module", interrupted)
    try:
        code = cli.main(["--help"])
    except KeyboardInterrupt:
        pytest.fail("the Ctrl-C escaped main()")
    assert code == 130
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err + captured.out
