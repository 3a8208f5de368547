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
# bottom to top: can_io; tcu and plant_sim beside each other; cosim; studies; the entry
ENTRY = "spring_amt_tcu"
FORBIDDEN = {
    "can_io": ("tcu", "plant_sim", "cosim", "studies", ENTRY),
    "tcu": ("plant_sim", "cosim", "studies", ENTRY),
    "plant_sim": ("tcu", "cosim", "studies", ENTRY),
    "cosim": ("studies", ENTRY),
    "studies": (ENTRY,),
}


PACKAGES = ("can_io", "tcu", "plant_sim", "cosim", "studies", ENTRY)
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
    assert {target.split(".")[0] for target in scripts.values()} == {ENTRY}


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _project_import_graph() -> dict[str, set[str]]:
    """Module -> the project modules it imports (anywhere in it: a circle through a function's
    import is still two modules that cannot be understood one without the other)."""
    modules = {
        _module_name(path): path for package in PACKAGES for path in (ROOT / package).rglob("*.py")
    }
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        targets = set()
        for imported in _imports(path):
            # `from package import module` names the module; otherwise the module itself
            while imported and imported not in modules:
                imported = imported.rpartition(".")[0]
            if imported and imported != name:
                targets.add(imported)
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                for alias in node.names:
                    if f"{node.module}.{alias.name}" in modules:
                        targets.add(f"{node.module}.{alias.name}")
        # a package's __init__ is imported by each of its modules: not an edge back
        graph[name] = {t for t in targets if not name.startswith(t + ".")}
    return graph


def _circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    groups: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph.get(node, ())):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            group = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                group.append(member)
                if member == node:
                    break
            if len(group) > 1:
                groups.append(sorted(group))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return groups


def test_no_two_modules_import_each_other_even_through_others() -> None:
    assert _circles(_project_import_graph()) == []


def test_the_circle_finder_sees_a_circle() -> None:
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _circles(graph) == [["a", "b", "c"]]


# the plant's compiled kernel is one numba unit: its jitted functions call each other
LONG_FILES_ALLOWED = {"plant_sim/model.py"}


def test_no_source_file_is_over_500_lines() -> None:
    long = [
        f"{path.relative_to(ROOT)}: {n} lines"
        for folder in (*PACKAGES, "tests", "benchmarks")
        for path in sorted((ROOT / folder).rglob("*.py"))
        if (n := len(path.read_text().splitlines())) > 500
        and str(path.relative_to(ROOT)) not in LONG_FILES_ALLOWED
    ]
    assert long == []
