"""docs/model.md's parameter table says what the code and the shipped set hold."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from plant_sim.params import DEFAULT_PARAMS_PATH, load_params, parameter_table, params_to_dict

DOC = Path(__file__).resolve().parents[2] / "docs" / "model.md"
ROW = re.compile(
    r"^\| `(?P<name>[a-z_]+\.[a-z0-9_]+)` \| (?P<default>[^|]+) \| (?P<shipped>[^|]+) \|"
)


def _documented() -> dict[str, tuple[str, str]]:
    rows = {}
    for line in DOC.read_text(encoding="utf-8").splitlines():
        match = ROW.match(line)
        if match:
            rows[match["name"]] = (match["default"].strip(), match["shipped"].strip())
    return rows


def _number(cell: str) -> float | str:
    cell = cell.replace("**(fit)**", "").strip()
    try:
        return float(cell)
    except ValueError:
        return cell


def test_every_parameter_is_in_the_table_once() -> None:
    documented = _documented()
    assert sorted(documented) == sorted(name for name, *_ in parameter_table())


@pytest.mark.parametrize("column", ["default", "shipped"])
def test_the_tables_values_are_the_codes_and_the_shipped_sets(column: str) -> None:
    documented = _documented()
    shipped = params_to_dict(load_params())
    for name, default, _, _ in parameter_table():
        section, field = name.split(".")
        actual = default if column == "default" else shipped[section][field]
        cell = documented[name][0 if column == "default" else 1]
        value = _number(cell)
        if isinstance(actual, str):
            assert value == actual, (name, column)
        else:
            # the table rounds to 6 significant digits
            assert value == pytest.approx(float(actual), rel=1e-5), (name, column, cell)


def test_the_table_marks_exactly_the_fitted_values() -> None:
    with open(DEFAULT_PARAMS_PATH, "rb") as fh:
        free = set(tomllib.load(fh)["meta"]["free"])
    marked = {name for name, (_, shipped) in _documented().items() if "(fit)" in shipped}
    assert marked == free
