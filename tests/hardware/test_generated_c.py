"""The actuator ECU's side of the contract, in C generated from the DBC, agrees with Python.

`cantools generate_c_source --node SAC --use-round` writes the pack/unpack code a real shift
actuator would use (docs/hardware.md). This test generates it from the project DBC, compiles it
with gcc (-Wall -Wextra -Werror) together with actuator_frame_driver.c (E2E profile 2 in C), and
round-trips frames against the project's Python codec (can_io.codec) both ways:

* SAC_Status packed in C (with its E2E CRC and counter) is byte-identical to the codec's frame
  and passes the codec's E2E check;
* TCU_ShiftCmd encoded by the codec unpacks in C to the same physical values, and the C E2E
  check accepts it and rejects a corrupted copy.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from can_io.codec import Codec

HERE = Path(__file__).resolve().parent
PROJECT_DIR = HERE.parents[1]
DBC_PATH = PROJECT_DIR / "dbc" / "spring_amt.dbc"
DRIVER_SOURCE = HERE / "actuator_frame_driver.c"
TOOL_TIMEOUT_S = 120.0

GCC = shutil.which("gcc")
pytestmark = pytest.mark.skipif(GCC is None, reason="gcc not found: cannot compile generated C")


@pytest.fixture(scope="module")
def codec() -> Codec:
    return Codec(DBC_PATH)


@pytest.fixture(scope="module")
def driver(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generate the SAC's C code from the DBC and build the driver; returns the executable."""
    build_dir = tmp_path_factory.mktemp("generated_c")
    cantools_cli = Path(sys.executable).with_name("cantools")
    subprocess.run(
        [
            str(cantools_cli),
            "generate_c_source",
            "--node",
            "SAC",
            "--use-round",
            "--output-directory",
            str(build_dir),
            str(DBC_PATH),
        ],
        check=True,
        capture_output=True,
        timeout=TOOL_TIMEOUT_S,
    )
    sources = sorted(build_dir.glob("*.c"))
    assert [p.name for p in sources] == ["spring_amt.c"]
    executable = build_dir / "actuator_frame_driver"
    compiled = subprocess.run(
        [
            str(GCC),
            "-std=c99",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-O2",
            "-I",
            str(build_dir),
            str(sources[0]),
            str(DRIVER_SOURCE),
            "-lm",
            "-o",
            str(executable),
        ],
        capture_output=True,
        text=True,
        timeout=TOOL_TIMEOUT_S,
    )
    assert compiled.returncode == 0, compiled.stderr
    return executable


def run_driver(driver: Path, *args: str) -> str:
    result = subprocess.run(
        [str(driver), *args], capture_output=True, text=True, timeout=TOOL_TIMEOUT_S
    )
    assert result.returncode == 0, f"driver {args[0]} failed: {result.stderr}"
    return result.stdout


def data_ids_arg(codec: Codec, message_name: str) -> str:
    protection = codec.message(message_name).e2e
    assert protection is not None, f"{message_name} has no E2E protection in the DBC"
    return ",".join(str(data_id) for data_id in protection.data_id_list)


def parse_key_values(text: str) -> dict[str, str]:
    return dict(line.split("=", 1) for line in text.splitlines())


# Values on quantisation steps, with both signs and at the range ends. -0.3 N / 0.1 N is
# -2.9999999999999996 in floating point: truncating C code (cantools without --use-round)
# packs -2 steps where Python rounds to -3, and this case fails.
SAC_STATUS_CASES = [
    (12, {"ActuatorState": 2, "SleevePosition_m": 0.008, "SleeveVelocity_m_s": -0.25,
          "ShiftForceActual_N": 149.5}),
    (0, {"ActuatorState": 3, "SleevePosition_m": -0.0093, "SleeveVelocity_m_s": 0.0,
         "ShiftForceActual_N": -0.3}),
    (15, {"ActuatorState": 4, "SleevePosition_m": 0.03, "SleeveVelocity_m_s": 3.0,
          "ShiftForceActual_N": -1000.0}),
]  # fmt: skip


@pytest.mark.parametrize(("counter", "values"), SAC_STATUS_CASES)
def test_sac_status_packed_in_c_matches_the_python_codec(
    driver: Path, codec: Codec, counter: int, values: dict[str, float]
) -> None:
    stdout = run_driver(
        driver,
        "pack-sac-status",
        str(counter),
        *(repr(values[name]) for name in (
            "ActuatorState", "SleevePosition_m", "SleeveVelocity_m_s", "ShiftForceActual_N"
        )),
        data_ids_arg(codec, "SAC_Status"),
    )  # fmt: skip
    c_payload = bytes.fromhex(stdout.strip())

    python_payload = bytes(codec.encode_payload("SAC_Status", values, counter=counter))
    assert c_payload == python_payload
    assert codec.check_e2e("SAC_Status", c_payload)
    decoded = codec.decode_payload("SAC_Status", c_payload)
    assert decoded["SAC_Status_Counter"] == counter
    for name, value in values.items():
        assert decoded[name] == pytest.approx(value, abs=1e-9)


SHIFT_CMD_CASES = [
    (7, {"ShiftActuatorEnable": 1, "ShiftForceRequest_N": -150.0}),
    (3, {"ShiftActuatorEnable": 1, "ShiftForceRequest_N": 249.9}),
    (15, {"ShiftActuatorEnable": 0, "ShiftForceRequest_N": 0.0}),
]


@pytest.mark.parametrize(("counter", "values"), SHIFT_CMD_CASES)
def test_shift_cmd_from_the_python_codec_unpacks_in_c(
    driver: Path, codec: Codec, counter: int, values: dict[str, float]
) -> None:
    payload = bytes(codec.encode_payload("TCU_ShiftCmd", values, counter=counter))
    data_ids = data_ids_arg(codec, "TCU_ShiftCmd")

    unpacked = parse_key_values(run_driver(driver, "unpack-shift-cmd", payload.hex(), data_ids))
    python_decoded = codec.decode_payload("TCU_ShiftCmd", payload)
    assert unpacked["e2e"] == "ok"
    assert int(unpacked["TCU_ShiftCmd_Counter"]) == counter
    assert int(unpacked["TCU_ShiftCmd_CRC"]) == payload[0]
    for name, value in values.items():
        # The same scale and offset on both sides: equal to the last bit, not approximately.
        assert float(unpacked[name]) == pytest.approx(python_decoded[name], rel=1e-12, abs=1e-12)
        assert float(unpacked[name]) == pytest.approx(value, abs=0.05)


def test_c_e2e_check_rejects_a_corrupted_shift_cmd(driver: Path, codec: Codec) -> None:
    payload = bytearray(
        codec.encode_payload(
            "TCU_ShiftCmd", {"ShiftActuatorEnable": 1, "ShiftForceRequest_N": 100.0}, counter=4
        )
    )
    payload[2] ^= 0x01  # one bit of the force request flipped on the wire
    unpacked = parse_key_values(
        run_driver(driver, "unpack-shift-cmd", payload.hex(), data_ids_arg(codec, "TCU_ShiftCmd"))
    )
    assert unpacked["e2e"] == "bad"
    assert not codec.check_e2e("TCU_ShiftCmd", bytes(payload))
