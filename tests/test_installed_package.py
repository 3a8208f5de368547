"""Installed as a user installs it (a wheel, not the editable checkout), run from another
directory: the commands find the contract, the shipped calibrations and the paper's tables
inside the installed packages."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# generous: building the wheel fetches the build backend from the package index
BUILD_LIMIT_S = 600.0
RUN_LIMIT_S = 300.0


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh environment holding the project's wheel; its dependencies come from this one."""
    root = tmp_path_factory.mktemp("installed")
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
    (wheel,) = wheels.glob("*.whl")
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
    (purelib / "dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    quiet = ("--quiet", "--no-deps", "--no-index")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", env / "bin" / "python", "install", *quiet, wheel],
        check=True,
        timeout=BUILD_LIMIT_S,
    )
    return env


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


def test_the_wheel_carries_the_contract_the_calibrations_and_the_paper_tables(
    installed: Path,
) -> None:
    (wheel,) = (installed.parent / "wheels").glob("*.whl")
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
