"""Calibration: defaults, the shipped TOML, and one-line errors naming the key and range."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import pytest

from tcu.config import (
    DEFAULT_CONFIG_PATH,
    TcuConfig,
    TcuConfigError,
    config_from_mapping,
    load_config,
)


def _numeric_keys() -> list[tuple[tuple[str, ...], float, float]]:
    """(path, low, high) for every ranged field of the configuration."""
    found = []

    def walk(obj: object, path: tuple[str, ...]) -> None:
        for f in dataclasses.fields(obj):  # type: ignore[arg-type]
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                walk(value, (*path, f.name))
            elif "range" in f.metadata:
                found.append(((*path, f.name), *f.metadata["range"]))

    walk(TcuConfig(), ())
    return found


def _nest(path: tuple[str, ...], value: object) -> dict:
    table: dict = {path[-1]: value}
    for key in reversed(path[:-1]):
        table = {key: table}
    return table


def test_defaults_without_a_file() -> None:
    config = load_config(None)
    assert config == TcuConfig()
    assert config.speed_sync.residual_rad_s == pytest.approx(4.71239, rel=1e-4)  # 45 rpm
    assert config.strategy.constant.force_n == 250.0
    assert config.strategy.pi_position.kp_n_per_mm == 120.0
    assert config.strategy.dual_pi.inner_kp_n_per_m_s == 2000.0


def test_shipped_default_toml_equals_the_defaults() -> None:
    assert load_config(DEFAULT_CONFIG_PATH) == TcuConfig()


def test_shipped_default_toml_lists_every_key() -> None:
    with DEFAULT_CONFIG_PATH.open("rb") as handle:
        document = tomllib.load(handle)

    def keys(obj: object, path: tuple[str, ...]) -> set[tuple[str, ...]]:
        found: set[tuple[str, ...]] = set()
        for f in dataclasses.fields(obj):  # type: ignore[arg-type]
            value = getattr(obj, f.name)
            if dataclasses.is_dataclass(value):
                found |= keys(value, (*path, f.name))
            else:
                found.add((*path, f.name))
        return found

    def listed(table: dict, path: tuple[str, ...]) -> set[tuple[str, ...]]:
        found: set[tuple[str, ...]] = set()
        for key, value in table.items():
            found |= listed(value, (*path, key)) if isinstance(value, dict) else {(*path, key)}
        return found

    assert keys(TcuConfig(), ()) - listed(document, ()) == set()


def test_config_is_frozen() -> None:
    config = TcuConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.geometry.gear1_ratio = 3.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("path", "low", "high"),
    _numeric_keys(),
    ids=lambda v: ".".join(v) if isinstance(v, tuple) else "",
)
def test_every_out_of_range_value_names_key_and_range(path, low, high) -> None:
    dotted = ".".join(path)
    too_big = high * 10 + 1
    with pytest.raises(TcuConfigError) as error:
        config_from_mapping(_nest(path, too_big))
    message = str(error.value)
    assert "\n" not in message
    assert message.startswith(dotted)
    assert "allowed [" in message


def test_below_range_and_wrong_type() -> None:
    with pytest.raises(TcuConfigError, match=r"^sequencer.engage_budget_s = -1 is out of range"):
        config_from_mapping({"sequencer": {"engage_budget_s": -1}})
    with pytest.raises(TcuConfigError, match=r"^geometry.gear1_ratio: expected a number"):
        config_from_mapping({"geometry": {"gear1_ratio": "fast"}})
    with pytest.raises(TcuConfigError, match=r"^sequencer.engage_retries: expected an integer"):
        config_from_mapping({"sequencer": {"engage_retries": 1.5}})
    with pytest.raises(TcuConfigError, match=r"^scheduler.gc_freeze: expected true or false"):
        config_from_mapping({"scheduler": {"gc_freeze": 1}})
    with pytest.raises(TcuConfigError, match=r"out of range"):
        config_from_mapping({"limits": {"shift_force_max_n": float("nan")}})


def test_unknown_keys_name_the_dotted_key() -> None:
    with pytest.raises(TcuConfigError, match=r"^unknown key 'strategy.dual_pi.kd'"):
        config_from_mapping({"strategy": {"dual_pi": {"kd": 1.0}}})
    with pytest.raises(TcuConfigError, match=r"^unknown key 'plant'"):
        config_from_mapping({"plant": {}})
    with pytest.raises(TcuConfigError, match=r"'geometry' must be a table"):
        config_from_mapping({"geometry": 3})


def test_choices() -> None:
    with pytest.raises(TcuConfigError, match=r"^strategy.engage = 'pid' is not allowed; allowed"):
        config_from_mapping({"strategy": {"engage": "pid"}})
    config = config_from_mapping(
        {"strategy": {"engage": "constant"}, "speed_sync": {"mode": "speed"}}
    )
    assert config.strategy.engage == "constant"
    assert config.speed_sync.mode == "speed"


def test_cross_field_checks() -> None:
    with pytest.raises(TcuConfigError, match=r"^geometry.gear1_ratio = 1.2 must be larger"):
        config_from_mapping({"geometry": {"gear1_ratio": 1.2}})
    with pytest.raises(TcuConfigError, match=r"^guard.engage_speed_difference_max_rad_s"):
        config_from_mapping({"guard": {"engage_speed_difference_max_rad_s": 1.0}})
    with pytest.raises(TcuConfigError, match=r"^torque_shaping.damping_filter_s must be below"):
        config_from_mapping(
            {"torque_shaping": {"damping_filter_s": 0.1, "damping_washout_s": 0.05}}
        )
    with pytest.raises(TcuConfigError, match=r"^speed_sync.engage_torque_max_nm must be at most"):
        config_from_mapping({"speed_sync": {"torque_limit_nm": 60.0, "engage_torque_max_nm": 80.0}})


def test_file_errors_are_one_line(tmp_path: Path) -> None:
    with pytest.raises(TcuConfigError, match="cannot read config file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry\n")
    with pytest.raises(TcuConfigError, match="invalid TOML") as error:
        load_config(bad)
    assert "\n" not in str(error.value)
    good = tmp_path / "good.toml"
    good.write_text(
        '[strategy]\nengage = "dual-pi"\n[strategy.dual_pi]\ninner_kp_n_per_m_s = 1500\n'
    )
    config = load_config(good)
    assert config.strategy.dual_pi.inner_kp_n_per_m_s == 1500


def test_force_profile_lists_are_checked_and_named() -> None:
    def profile(**values: object) -> dict:
        return {"strategy": {"force_profile": values}}

    config = config_from_mapping(profile(travel_mm=[0, 5, 10], force_n=[300, 100, 200]))
    assert config.strategy.force_profile.travel_mm == (0.0, 5.0, 10.0)
    assert config.strategy.force_profile.force_n == (300.0, 100.0, 200.0)
    cases = {
        r"^strategy.force_profile.force_n\[1\] = -5 is out of range; allowed \[0, 2000\] N": (
            profile(travel_mm=[0, 10], force_n=[100, -5])
        ),
        r"^strategy.force_profile.travel_mm: expected a list of numbers": profile(travel_mm=3.0),
        r"^strategy.force_profile.force_n: expected a list of numbers": profile(
            travel_mm=[0, 10], force_n=[1, "x"]
        ),
        r"^strategy.force_profile.force_n has 3 values; travel_mm has 2": profile(
            travel_mm=[0, 10], force_n=[1, 2, 3]
        ),
        r"^strategy.force_profile.travel_mm must increase strictly; travel_mm\[2\] = 4": profile(
            travel_mm=[0, 5, 4], force_n=[1, 2, 3]
        ),
        r"^strategy.force_profile.travel_mm needs at least 2": profile(travel_mm=[0], force_n=[1]),
        r"^strategy.force_profile.travel_mm\[0\] = nan is out of range": profile(
            travel_mm=[float("nan"), 1], force_n=[1, 2]
        ),
    }
    for pattern, document in cases.items():
        with pytest.raises(TcuConfigError, match=pattern) as error:
            config_from_mapping(document)
        assert "\n" not in str(error.value)


def test_the_force_profile_cannot_disengage() -> None:
    with pytest.raises(TcuConfigError, match=r"^strategy.disengage = 'force-profile' is not allow"):
        config_from_mapping({"strategy": {"disengage": "force-profile"}})
    assert config_from_mapping({"strategy": {"engage": "force-profile"}}).strategy.engage == (
        "force-profile"
    )
