"""`make` sets up .venv only with a Python the project supports, and rebuilds one made with
an older Python (fake interpreters stand in, so nothing is installed)."""

from __future__ import annotations

import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

PROJECT_DIR = Path(__file__).resolve().parents[1]

FAKE_PYTHON = """#!/bin/sh
# a stand-in interpreter: version checks, venv creation and pip, nothing else
case "$1" in
  -c) exit {check_status};;
  -V) echo "Python {version}";;
  -m) if [ "$2" = venv ]; then mkdir -p "$3/bin"; cp "$0" "$3/bin/python"; fi;;
esac
exit 0
"""

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs make")


def _fake(path: Path, version: str) -> Path:
    supported = tuple(int(part) for part in version.split(".")[:2]) >= (3, 11)
    path.write_text(FAKE_PYTHON.format(version=version, check_status=0 if supported else 1))
    path.chmod(0o755)
    return path


def _project_copy(tmp_path: Path) -> Path:
    project = tmp_path / "project"
    project.mkdir()
    for name in ("Makefile", "pyproject.toml"):
        shutil.copy(PROJECT_DIR / name, project / name)
    return project


def _make(project: Path, python: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["make", "-C", str(project), f"PYTHON={python}", ".venv/.installed"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_an_old_python_is_refused_with_the_version_it_needs(tmp_path: Path) -> None:
    project = _project_copy(tmp_path)
    result = _make(project, _fake(tmp_path / "python3.10", "3.10.12"))
    assert result.returncode != 0
    assert "needs Python >= 3.11" in result.stderr
    assert "Python 3.10.12" in result.stderr
    assert not (project / ".venv").exists()


def test_a_venv_made_with_an_old_python_is_rebuilt(tmp_path: Path) -> None:
    project = _project_copy(tmp_path)
    stale = project / ".venv" / "bin"
    stale.mkdir(parents=True)
    _fake(stale / "python", "3.10.12")
    result = _make(project, _fake(tmp_path / "python3.11", "3.11.9"))
    assert result.returncode == 0, result.stderr
    assert "was made with Python 3.10.12: rebuilding it" in result.stderr
    rebuilt = subprocess.run(
        [str(stale / "python"), "-V"], capture_output=True, text=True, check=True
    )
    assert rebuilt.stdout.strip() == "Python 3.11.9"


def test_the_license_is_an_spdx_expression_for_the_build_backend() -> None:
    # a TOML table there is deprecated by setuptools and warns on every install
    with open(PROJECT_DIR / "pyproject.toml", "rb") as handle:
        pyproject = tomllib.load(handle)
    assert pyproject["project"]["license"] == "MIT"
    assert "setuptools>=77" in pyproject["build-system"]["requires"]
