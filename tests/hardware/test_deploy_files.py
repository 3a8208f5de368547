"""The deployment files stay consistent with the code they configure.

* The example hardware configs load with the services' own config readers (unknown keys are
  errors there), with the actuator bus on can1 and the powertrain bus on can0.
* The systemd units start the commands the example configs are written for.
* deploy/vcan/setup-vcan.sh reports a kernel without vcan in one line with exit status 3.
"""

from __future__ import annotations

import configparser
import os
import shutil
import socket
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from plant_sim.service import plant_service_config_from_mapping
from tcu.service import service_config_from_mapping

PROJECT_DIR = Path(__file__).resolve().parents[2]
CONFIG_DIR = PROJECT_DIR / "deploy" / "config"
SYSTEMD_DIR = PROJECT_DIR / "deploy" / "systemd"
SETUP_VCAN = PROJECT_DIR / "deploy" / "vcan" / "setup-vcan.sh"
SCRIPT_TIMEOUT_S = 60.0


def load_toml(path: Path) -> dict[str, object]:
    with path.open("rb") as handle:
        return tomllib.load(handle)


def test_tcu_example_config_loads_as_a_tcu_service_config() -> None:
    config = service_config_from_mapping(load_toml(CONFIG_DIR / "hardware-socketcan.toml"))
    assert (config.buses.act.interface, config.buses.act.channel) == ("socketcan", "can1")
    assert (config.buses.pt.interface, config.buses.pt.channel) == ("socketcan", "can0")
    assert config.buses.act.bitrate == config.buses.pt.bitrate == 1_000_000
    assert config.time_mode == "realtime"
    assert config.calibration.scheduler.realtime_priority == 50


def test_plant_example_config_leaves_the_actuator_to_real_hardware() -> None:
    config = plant_service_config_from_mapping(load_toml(CONFIG_DIR / "hardware-plant-sim.toml"))
    assert "SAC" not in config.nodes
    assert set(config.nodes) == {"INV", "TSM", "VCU"}
    assert (config.buses.pt.interface, config.buses.pt.channel) == ("socketcan", "can0")
    assert (config.buses.act.interface, config.buses.act.channel) == ("socketcan", "can1")


def read_unit(name: str) -> configparser.ConfigParser:
    # systemd unit files repeat keys (After=, ExecStart=): keep the last, which is enough here.
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read(SYSTEMD_DIR / name)
    return parser


@pytest.mark.parametrize(
    ("unit", "command"),
    [("tcu.service", "tcu run --config /etc/tcu/tcu.toml"),
     ("plant-sim.service", "plant-sim run --config /etc/tcu/plant-sim.toml")],
)  # fmt: skip
def test_service_units_run_the_installed_command(unit: str, command: str) -> None:
    service = read_unit(unit)["Service"]
    assert service["ExecStart"].endswith("/" + command)
    assert service["Restart"] == "on-failure"
    assert int(service["LimitRTPRIO"]) >= 50  # room for the example's realtime_priority


@pytest.mark.parametrize(
    ("name", "iface"), [("80-can0.network", "can0"), ("80-can1.network", "can1")]
)
def test_network_files_set_bitrate_and_bus_off_restart(name: str, iface: str) -> None:
    network = read_unit(name)
    assert network["Match"]["Name"] == iface
    assert network["CAN"]["BitRate"] == "1M"
    assert network["CAN"]["RestartSec"] == "100ms"


def kernel_has_can() -> bool:
    try:
        socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
    except (OSError, AttributeError):
        return False
    return True


@pytest.mark.skipif(kernel_has_can(), reason="this kernel has CAN: the no-vcan path cannot occur")
@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to reach the kernel check")
def test_setup_vcan_names_the_vm_runner_when_the_kernel_has_no_vcan() -> None:
    result = subprocess.run(
        [str(SETUP_VCAN), "vcan0"], capture_output=True, text=True, timeout=SCRIPT_TIMEOUT_S
    )
    assert result.returncode == 3
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1
    assert "this kernel has no vcan support: use deploy/vm/run-in-vm" in lines[0]


def test_setup_vcan_rejects_a_bad_interface_name() -> None:
    result = subprocess.run(
        [str(SETUP_VCAN), "vcan0;reboot"], capture_output=True, text=True, timeout=SCRIPT_TIMEOUT_S
    )
    assert result.returncode == 1
    assert "bad interface name" in result.stderr


def _unit_environment(name: str) -> dict[str, str]:
    unit = read_unit(name)
    pairs = unit["Service"].get("Environment", "").split()
    return dict(pair.split("=", 1) for pair in pairs)


@pytest.mark.parametrize("unit", ["plant-sim.service", "tcu.service"])
def test_the_unit_gives_numba_a_cache_directory_the_service_may_write(unit: str) -> None:
    service = read_unit(unit)["Service"]
    cache_dir = _unit_environment(unit)["NUMBA_CACHE_DIR"]
    assert cache_dir == f"/var/cache/{service['CacheDirectory']}"


def _can_remount_read_only() -> bool:
    return os.geteuid() == 0 and shutil.which("unshare") is not None


@pytest.mark.skipif(not _can_remount_read_only(), reason="needs root and unshare")
@pytest.mark.parametrize(
    ("with_cache_dir", "imports"), [(True, True), (False, False)], ids=["unit", "no-cache-dir"]
)
def test_the_plant_imports_from_a_read_only_install_with_the_units_cache_dir(
    with_cache_dir: bool, imports: bool, tmp_path: Path
) -> None:
    """As under ProtectSystem=strict: the project and its environment read-only. With the
    unit's NUMBA_CACHE_DIR the plant's kernel compiles and caches; without it, it cannot."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "XDG_CACHE"))}
    env["HOME"] = str(PROJECT_DIR)  # ProtectHome: no writable home for numba's user cache
    if with_cache_dir:
        env["NUMBA_CACHE_DIR"] = str(tmp_path / "cache")
    one_step = (
        "from plant_sim.params import load_params; from plant_sim.plant import Plant; "
        "Plant(load_params(), 'spring', initial_gear=1).advance(0.001)"
    )
    script = (
        f"mount --bind {PROJECT_DIR} {PROJECT_DIR} && "
        f"mount -o remount,bind,ro {PROJECT_DIR} && "
        f'{sys.executable} -c "{one_step}"'
    )
    result = subprocess.run(
        ["unshare", "-m", "sh", "-c", script],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert (result.returncode == 0) is imports, result.stderr[-1500:]
    if not imports:
        assert "no locator available" in result.stderr
    else:
        assert any((tmp_path / "cache").rglob("*.nbi"))  # the index numba writes
