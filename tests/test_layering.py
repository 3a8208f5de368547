"""The layout's rules: only CAN crosses between TCU and plant, and neither imports the layer
above them (docs/architecture.md): not by an import statement, not by name (a dotted module
path handed to ``importlib``), not through an installed command."""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FORBIDDEN = {
    "tcu": ("plant_sim", "cosim"),
    "plant_sim": ("tcu", "cosim"),
    "can_io": ("tcu", "plant_sim", "cosim"),
}


PACKAGES = ("can_io", "tcu", "plant_sim", "cosim")
# a string that is nothing but a dotted path into one of the project's packages
MODULE_PATH = re.compile(rf"^(?:{'|'.join(PACKAGES)})(?:\.\w+)+(?::\w+)?$")


def _imports(path: Path) -> set[str]:
    """What ``path`` imports, by statement or by name."""
    tree = ast.parse(path.read_text(), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
        elif (
            isinstance(node, ast.Constant)
            and isinstance(node.value, str)
            and MODULE_PATH.match(node.value)
        ):
            names.add(node.value.split(":")[0])
    return names


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_package_does_not_import_the_other_side(package: str) -> None:
    offending = []
    for path in sorted((ROOT / package).rglob("*.py")):
        for name in _imports(path):
            if name.split(".")[0] in FORBIDDEN[package]:
                offending.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not offending, offending


def test_the_rule_checker_sees_a_violation(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text(
        "import importlib\nfrom plant_sim.plant import Plant\nimport tcu.core\n"
        "demo = importlib.import_module('cosim.demo')\nNOTE = 'see cosim.demo for the demo'\n"
    )
    assert _imports(bad) == {"importlib", "plant_sim.plant", "tcu.core", "cosim.demo"}


def test_the_installed_commands_enter_where_every_command_may_be_named() -> None:
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    # each command module the entry names is checked above; the entry itself may name both
    # sides only from the layer above them
    assert {target.split(".")[0] for target in scripts.values()} == {"cosim"}
