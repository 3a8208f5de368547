"""`plant-sim run --json` prints strict JSON on stdout and nothing else."""

from __future__ import annotations

import json

from plant_sim.cli import main as plant_sim_main


def _strict(token: str) -> None:
    raise ValueError(f"not strict JSON: {token}")


def test_run_json_is_one_strict_document_with_null_for_figures_that_do_not_exist(
    capsys,
) -> None:
    # no TCU on the bus: the driver's shift at 0.1 s is requested and never engages, so
    # t_s and the engagement's figures do not exist
    assert plant_sim_main(["run", "--duration", "0.3", "--json"]) == 0
    captured = capsys.readouterr()
    document = json.loads(captured.out, parse_constant=_strict)
    (shift,) = document["shifts"]
    assert shift["engaged"] is False
    assert shift["t_s_s"] is None
    assert shift["jerk_engagement_max_m_s3"] is None
    assert "plant (" in captured.err  # the status line goes to stderr
