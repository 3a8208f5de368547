"""The TCU's own commands run where the simulator is not installed (``pip install .`` without
the ``sim`` extra): in the child process the simulator's packages cannot be imported."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

# what the sim extra adds (the project's own plant_sim, cosim and studies are installed, unusable)
SIMULATOR_ONLY = ("numpy", "scipy", "numba", "matplotlib", "tqdm", "distributed", "tomli_w")

WITHOUT_THE_SIMULATOR = f"""
import importlib.abc, sys
ABSENT = {set(SIMULATOR_ONLY)!r}
class Absent(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ABSENT:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, Absent())
from spring_amt_tcu.cli import {{entry}} as main
sys.exit(main(sys.argv[1:]))
"""
RUN_LIMIT_S = 120.0  # generous: a loaded machine; these take well under a second alone


def command_without_the_simulator(
    *args: str, entry: str = "tcu_main"
) -> subprocess.CompletedProcess[str]:
    """The installed command (``tcu_main``: ``tcu``, ``plant_sim_main``: ``plant-sim``)."""
    return subprocess.run(
        [sys.executable, "-c", WITHOUT_THE_SIMULATOR.replace("{entry}", entry), *args],
        capture_output=True,
        text=True,
        timeout=RUN_LIMIT_S,
    )


@pytest.mark.parametrize(
    "args",
    [
        ("--help",),
        ("run", "--help"),
        ("shift", "--help"),
        ("clear-faults", "--help"),
        ("busload",),
    ],
)
def test_the_tcu_commands_start_without_the_simulator(args: tuple[str, ...]) -> None:
    done = command_without_the_simulator(*args)
    assert done.returncode == 0, done.stderr
    assert done.stdout


def test_the_tcu_service_runs_without_the_simulator() -> None:
    done = command_without_the_simulator("run", "--interface", "virtual", "--duration", "0.3")
    assert "Traceback" not in done.stderr, done.stderr
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("command", ["demo", "soak", "shift-grid"])
def test_a_simulator_command_says_in_one_line_what_to_install(command: str) -> None:
    done = command_without_the_simulator(command, "--help")
    assert done.returncode == 2
    assert done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"tcu {command}: error: needs the simulator")
    assert "pip install 'spring-amt-tcu[sim]'" in done.stderr


@pytest.mark.parametrize(
    "args",
    [
        ("experiment", "force"),
        ("calibrate", "--report-only"),
        ("run", "--interface", "virtual", "--duration", "0.1"),
        ("tune", "dual-pi"),
    ],
)
def test_every_plant_sim_command_says_in_one_line_what_to_install(args: tuple[str, ...]) -> None:
    done = command_without_the_simulator(*args, entry="plant_sim_main")
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1, done.stderr
    assert done.stderr.startswith(f"plant-sim {args[0]}: error: needs the simulator")


def test_the_base_install_is_the_tcu_and_the_can_layer_and_the_sim_extra_the_rest() -> None:
    import re
    import tomllib
    from pathlib import Path

    project = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())[
        "project"
    ]

    def names(requirements: list[str]) -> set[str]:
        return {
            re.split(r"[<>=\[ ;]", item, maxsplit=1)[0].replace("-", "_") for item in requirements
        }

    assert names(project["dependencies"]) == {"python_can", "cantools"}
    assert names(project["optional-dependencies"]["sim"]) == set(SIMULATOR_ONLY)


def test_the_tcu_service_loads_nothing_of_the_plant_the_co_simulation_or_the_studies() -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            "import json, sys, tcu.service, tcu.cli; "
            "print(json.dumps(sorted({name.split('.')[0] for name in sys.modules})))",
        ],
        capture_output=True,
        text=True,
        timeout=RUN_LIMIT_S,
    )
    assert done.returncode == 0, done.stderr
    loaded = set(json.loads(done.stdout))
    assert "tcu" in loaded
    assert not loaded & {"plant_sim", "cosim", "studies", *SIMULATOR_ONLY}, loaded
