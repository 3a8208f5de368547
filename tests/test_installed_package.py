"""Installed as a user installs it (a wheel, not the editable checkout), run from another
directory: the commands find the contract, the shipped calibrations and the paper's tables
inside the installed packages."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# generous: building the wheel fetches the build backend from the package index
BUILD_LIMIT_S = 600.0
RUN_LIMIT_S = 300.0


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The project's wheel."""
    root = tmp_path_factory.mktemp("wheel")
    # built from a copy: the build writes build/ and *.egg-info beside the sources, and the
    # checkout may be read-only
    source = root / "source"
    shutil.copytree(
        REPO,
        source,
        symlinks=True,
        ignore=shutil.ignore_patterns(
            ".git", ".venv", "build", "*.egg-info", "__pycache__", ".*_cache", ".cache"
        ),
    )
    wheels = root / "wheels"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--quiet",
            "--no-deps",
            "--wheel-dir",
            wheels,
            source,
        ],
        check=True,
        timeout=BUILD_LIMIT_S,
        cwd=root,
    )
    (built,) = wheels.glob("*.whl")
    return built


def _environment(root: Path, wheel: Path, dependencies: Path) -> Path:
    """A fresh environment holding ``wheel``, whose dependencies are those in the directory
    ``dependencies``."""
    env = root / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", env], check=True)
    purelib = Path(
        subprocess.run(
            [
                env / "bin" / "python",
                "-c",
                "import sysconfig; print(sysconfig.get_paths()['purelib'])",
            ],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    )
    # the dependencies only: a .pth line adds a directory without running the .pth files in
    # it, so this environment does not see the editable checkout's import hook
    (purelib / "dependencies.pth").write_text(f"{dependencies}\n")
    quiet = ("--quiet", "--no-deps", "--no-index")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", env / "bin" / "python", "install", *quiet, wheel],
        check=True,
        timeout=BUILD_LIMIT_S,
    )
    return env


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel with all its extras' dependencies (those of this environment)."""
    root = tmp_path_factory.mktemp("installed")
    return _environment(root, wheel, Path(sysconfig.get_paths()["purelib"]))


def _required(name: str, seen: set[str]) -> None:
    """``name`` and every distribution it requires (markers and extras left out)."""
    key = name.lower().replace("_", "-")
    if key in seen:
        return
    seen.add(key)
    for requirement in metadata.requires(name) or ():
        if ";" in requirement:
            continue  # an extra's or another platform's
        _required(re.split(r"[<>=!~\[ (]", requirement, maxsplit=1)[0], seen)


@pytest.fixture(scope="module")
def installed_alone(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel as ``pip install .`` leaves it: its base dependencies only, nothing of the
    simulator (a directory of links to this environment's copies of those distributions)."""
    root = tmp_path_factory.mktemp("alone")
    base = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    needed: set[str] = set()
    for requirement in base:
        _required(re.split(r"[<>=!~\[ ]", requirement, maxsplit=1)[0], needed)
    dependencies = root / "dependencies"
    dependencies.mkdir()
    for name in needed:
        for file in metadata.distribution(name).files or ():
            top = Path(file).parts[0]
            source = Path(str(metadata.distribution(name).locate_file(top)))
            link = dependencies / top
            if source.exists() and not link.exists() and not top.endswith(".pth"):
                link.symlink_to(source)
    return _environment(root, wheel, dependencies)


def _run(env: Path, *command: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    clean = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [str(env / "bin" / command[0]), *command[1:]],
        capture_output=True,
        text=True,
        timeout=RUN_LIMIT_S,
        cwd=cwd,
        env=clean,
    )


def test_the_wheel_carries_the_contract_the_calibrations_and_the_paper_tables(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = [
        path.relative_to(REPO).as_posix()
        for package in ("can_io", "tcu", "plant_sim")
        for path in (REPO / package / "data").iterdir()
    ]
    assert shipped and not [name for name in shipped if name not in names]


def test_the_installed_commands_run_from_another_directory(installed: Path, tmp_path: Path) -> None:
    where = _run(installed, "python", "-c", "import tcu, can_io; print(tcu.__file__)", cwd=tmp_path)
    assert str(installed) in where.stdout, where.stderr  # the wheel's copy, not the checkout

    demo = _run(installed, "tcu", "demo", "--json", cwd=tmp_path)
    assert demo.returncode == 0, demo.stderr
    shifts = json.loads(demo.stdout)["shifts"]
    assert shifts and all(shift["engaged"] for shift in shifts)

    calibrate = _run(installed, "plant-sim", "calibrate", "--report-only", cwd=tmp_path)
    assert calibrate.returncode == 0, calibrate.stderr


def test_installed_alone_the_tcu_runs_and_the_simulator_commands_say_what_they_need(
    installed_alone: Path, tmp_path: Path
) -> None:
    absent = _run(installed_alone, "python", "-c", "import numpy", cwd=tmp_path)
    assert absent.returncode != 0  # the simulator's numerics really are not there

    for command in (("tcu", "--help"), ("tcu", "busload"), ("tcu", "shift", "--help")):
        done = _run(installed_alone, *command, cwd=tmp_path)
        assert done.returncode == 0, (command, done.stderr)
    service = _run(
        installed_alone, "tcu", "run", "--interface", "virtual", "--duration", "0.3", cwd=tmp_path
    )
    assert service.returncode == 0, service.stderr

    for command in (("tcu", "demo"), ("plant-sim", "calibrate", "--report-only")):
        done = _run(installed_alone, *command, cwd=tmp_path)
        assert done.returncode == 2, (command, done.stderr)
        assert done.stderr.count("\n") == 1, done.stderr
        assert "pip install 'spring-amt-tcu[sim]'" in done.stderr
