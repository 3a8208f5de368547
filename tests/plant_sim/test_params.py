"""Parameter loading and validation: one-line errors naming the field."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from plant_sim.params import (
    DEFAULT_PARAMS_PATH,
    ParameterError,
    PlantParams,
    load_params,
    params_from_dict,
    with_overrides,
)
from spring_amt_tcu.cli import plant_sim_main as main


def test_shipped_parameters_load_and_are_frozen() -> None:
    params = load_params(DEFAULT_PARAMS_PATH)
    assert params.sleeve.teeth == 16
    assert params.sleeve.contact_exponent == pytest.approx(2.2)
    with pytest.raises(AttributeError):
        params.sleeve.mass_kg = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("data", "needle"),
    [
        ({"sleeve": {"mass_kgg": 1.0}}, "sleeve.mass_kgg"),
        ({"sleve": {"mass_kg": 1.0}}, "sleve"),
        ({"sleeve": {"mass_kg": -1.0}}, "sleeve.mass_kg"),
        ({"spring": {"spring_stiffness_nm_rad": -50.0}}, "spring.spring_stiffness_nm_rad"),
        ({"powertrain": {"tyre_stiffness_nm_rad": math.nan}}, "powertrain.tyre_stiffness_nm_rad"),
        ({"vehicle": {"mass_kg": "heavy"}}, "vehicle.mass_kg"),
        ({"sim": {"integrator": "euler"}}, "sim.integrator"),
    ],
)
def test_bad_values_name_the_field(data: dict, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle.replace(".", r"\.")):
        params_from_dict(data)


def test_override_is_validated() -> None:
    with pytest.raises(ParameterError, match=r"powertrain\.em_inertia_kg_m2"):
        with_overrides(PlantParams(), {"powertrain.em_inertia_kg_m2": 0.0})


def test_unknown_key_in_file_gives_one_line_cli_error(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[sleeve]\nmass_kg = 1.0\nfoo = 2\n")
    code = main(["experiment", "inertia", "--params", str(bad), "--values", "0.15"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert "\n" not in err and "sleeve.foo" in err


def test_negative_mass_in_file_gives_one_line_cli_error(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[vehicle]\nmass_kg = -1500.0\n")
    assert main(["calibrate", "--params", str(bad), "--report-only"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "vehicle.mass_kg" in err


def test_out_of_range_sweep_value_gives_one_line_error(capsys) -> None:
    assert main(["experiment", "force", "--values", "100,-5"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "shift_force_n" in err
    assert main(["experiment", "inertia", "--values", "nan"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "em_inertia_kg_m2" in err


def test_a_partial_file_keeps_the_shipped_values_of_every_key_it_leaves_out(
    tmp_path: Path,
) -> None:
    shipped = load_params()
    same = tmp_path / "same.toml"
    same.write_text(f"[vehicle]\nmass_kg = {shipped.vehicle.mass_kg}\n")
    assert load_params(same) == shipped
    heavier = tmp_path / "heavier.toml"
    heavier.write_text("[vehicle]\nmass_kg = 1800.0\n")
    loaded = load_params(heavier)
    assert loaded.vehicle.mass_kg == 1800.0
    assert loaded.powertrain == shipped.powertrain
    assert loaded.sleeve == shipped.sleeve


def test_base_none_starts_from_the_documented_defaults(tmp_path: Path) -> None:
    path = tmp_path / "from_defaults.toml"
    path.write_text('base = "none"\n[vehicle]\nmass_kg = 1800.0\n')
    loaded = load_params(path)
    assert loaded.vehicle.mass_kg == 1800.0
    assert loaded.powertrain == PlantParams().powertrain
    assert loaded.powertrain != load_params().powertrain  # the shipped set is calibrated


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (b'base = "calibrated"\n', 'base must be "shipped" or "none"'),
        (b"\xff\xfe\x00binary", "not a TOML file"),
    ],
)
def test_a_bad_base_or_a_binary_file_is_a_one_line_error(
    tmp_path: Path, content: bytes, needle: str
) -> None:
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    with pytest.raises(ParameterError, match=needle) as raised:
        load_params(path)
    assert "\n" not in str(raised.value)
    assert str(path) in str(raised.value)


def test_the_shipped_variant_is_a_complete_file_whatever_its_base(tmp_path: Path) -> None:
    variant = DEFAULT_PARAMS_PATH.with_name("variant_aligned_preloaded.toml")
    as_none = tmp_path / "variant_none.toml"
    as_none.write_text('base = "none"\n' + variant.read_text(encoding="utf-8"))
    assert load_params(variant) == load_params(as_none)
