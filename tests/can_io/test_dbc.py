"""The DBC is the contract of the interface note: names, IDs, nodes, buses, cycles, enums."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import cantools
import numpy as np
import pytest

from can_io import DEFAULT_DBC_PATH, Codec, ContractError
from can_io.contract import BOOLEAN_SIGNALS, SIGNAL_ENUMS

VENV_BIN = Path(sys.executable).parent

# (id, name, senders, receivers, bus, cycle_ms or None, e2e, application signals)
EXPECTED_MESSAGES = [
    (0x0A0, "TCU_ShiftCmd", {"TCU"}, {"SAC"}, "act", 1, True,
     {"ShiftForceRequest_N", "ShiftActuatorEnable"}),
    (0x0B0, "SAC_Status", {"SAC"}, {"TCU"}, "act", 1, True,
     {"SleevePosition_m", "SleeveVelocity_m_s", "ShiftForceActual_N", "ActuatorState"}),
    (0x0C0, "TCU_MotorCmd", {"TCU"}, {"INV"}, "pt", 5, True,
     {"MotorModeRequest", "MotorTorqueRequest_Nm", "MotorSpeedRequest_rad_s"}),
    (0x0D0, "INV_Status", {"INV"}, {"TCU"}, "pt", 5, True,
     {"MotorSpeed_rad_s", "MotorTorque_Nm", "InverterState"}),
    (0x0E0, "TSM_Speeds", {"TSM"}, {"TCU"}, "pt", 1, True, {"OutputShaftSpeed_rad_s"}),
    (0x100, "VCU_Request", {"VCU"}, {"TCU"}, "pt", 10, True,
     {"DriverTorqueDemand_Nm", "ShiftRequest"}),
    (0x110, "VCU_Vehicle", {"VCU"}, {"TCU"}, "pt", 10, True,
     {"VehicleSpeed_m_s", "VehicleAccel_m_s2"}),
    (0x180, "TCU_Status", {"TCU"}, {"VCU", "TESTER"}, "pt", 10, True,
     {"ShiftPhase", "CurrentGear", "TargetGear", "FaultCode", "ShiftCount"}),
    (0x190, "TCU_Health", {"TCU"}, {"TESTER"}, "pt", 100, False,
     {"SchedOverruns", "SchedWorstLateness_s", "RxFaultCount", "TxCount"}),
    (0x300, "TESTER_ShiftRequest", {"TESTER"}, {"TCU"}, "pt", None, False, {"RequestedGear"}),
    (0x301, "TESTER_ClearFaults", {"TESTER"}, {"TCU"}, "pt", None, False,
     {"ClearLatchedFaults"}),
    (0x7E0, "SIM_Tick", {"SIM"}, {"TCU", "SAC", "INV", "TSM", "VCU"}, "all", None, False,
     {"TickIndex", "SimTime_s"}),
    (0x7E1, "SIM_TickDone", {"TCU", "SAC", "INV", "TSM", "VCU"}, {"SIM"}, "all", None, False,
     {"NodeId", "TickIndex"}),
]  # fmt: skip


def test_dbc_loads_in_cantools_strict_mode() -> None:
    db = cantools.database.load_file(str(DEFAULT_DBC_PATH), strict=True)
    assert len(db.messages) == len(EXPECTED_MESSAGES)


def test_cantools_dump_runs_without_warnings() -> None:
    result = subprocess.run(
        [str(VENV_BIN / "cantools"), "dump", str(DEFAULT_DBC_PATH)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stderr.strip() == ""
    assert "warning" not in result.stdout.lower()
    assert "TCU_ShiftCmd" in result.stdout


def test_nodes_are_the_contract_nodes(codec: Codec) -> None:
    assert set(codec.node_names) == {"TCU", "SAC", "INV", "TSM", "VCU", "TESTER", "SIM"}


@pytest.mark.parametrize("expected", EXPECTED_MESSAGES, ids=lambda e: str(e[1]))
def test_message_matches_interface_note(codec: Codec, expected: tuple[object, ...]) -> None:
    frame_id, name, senders, receivers, bus, cycle_ms, has_e2e, signals = expected
    spec = codec.message(str(name))
    assert spec.frame_id == frame_id
    assert set(spec.senders) == senders
    assert set(spec.receivers) == receivers
    assert spec.logical_bus == bus
    if cycle_ms is None:
        assert spec.cycle_time_s is None
    else:
        assert spec.cycle_time_s == pytest.approx(float(cycle_ms) / 1000.0)  # type: ignore[arg-type]
    assert (spec.e2e is not None) == has_e2e
    assert set(spec.application_signal_names) == signals
    if has_e2e:
        assert spec.e2e is not None
        assert spec.e2e.crc_signal == f"{name}_CRC"
        assert spec.e2e.counter_signal == f"{name}_Counter"


def test_sim_messages_sit_in_the_simulation_only_range(codec: Codec) -> None:
    sim = [s for s in codec.messages.values() if s.name.startswith("SIM_")]
    assert {s.name for s in sim} >= {"SIM_Tick", "SIM_TickDone"}
    assert all(0x7E0 <= s.frame_id <= 0x7EF for s in sim)
    assert all("SIMULATION ONLY" in s.comment for s in sim)
    others = [s for s in codec.messages.values() if not s.name.startswith("SIM_")]
    assert all(not 0x7E0 <= s.frame_id <= 0x7EF for s in others)


def test_every_value_table_is_the_enum_both_sides_use(codec: Codec) -> None:
    tables = {
        signal.name: {int(value): str(name) for value, name in signal.choices.items()}
        for spec in codec.messages.values()
        for signal in spec.signals
        if signal.choices
    }
    # the lockstep barrier reads NodeId's table from the DBC itself (can_io/lockstep.py)
    assert set(tables) == set(SIGNAL_ENUMS) | set(BOOLEAN_SIGNALS) | {"NodeId"}
    for name, enum in SIGNAL_ENUMS.items():
        assert tables[name] == {member.value: member.name for member in enum}, name
    for name in BOOLEAN_SIGNALS:
        assert tables[name] == {0: "FALSE", 1: "TRUE"}, name


def test_the_tcu_speaks_the_contract_enums() -> None:
    import tcu.types

    for enum in set(SIGNAL_ENUMS.values()):
        assert getattr(tcu.types, enum.__name__) is enum


SUFFIX_UNITS = {"_N": "N", "_m": "m", "_m_s": "m/s", "_Nm": "Nm", "_rad_s": "rad/s",
                "_m_s2": "m/s^2", "_s": "s"}  # fmt: skip


def test_every_signal_has_unit_range_and_comment(codec: Codec) -> None:
    for spec in codec.messages.values():
        assert spec.comment, spec.name
        for signal in spec.signals:
            assert signal.comment, f"{spec.name}.{signal.name}"
            assert math.isfinite(signal.minimum) and math.isfinite(signal.maximum)
            matched = [suffix for suffix in SUFFIX_UNITS if signal.name.endswith(suffix)]
            if matched:  # the longest matching suffix names the unit (_m_s2 before _s)
                assert signal.unit == SUFFIX_UNITS[max(matched, key=len)], signal.name
            else:
                assert signal.unit == "", signal.name


def test_e2e_data_ids_are_distinct_between_messages(codec: Codec) -> None:
    seen: dict[int, str] = {}
    for spec in codec.messages.values():
        if spec.e2e is None:
            continue
        assert len(spec.e2e.data_id_list) == 16
        for data_id in spec.e2e.data_id_list:
            assert data_id not in seen, f"{spec.name} reuses data ID {data_id} of {seen[data_id]}"
            seen[data_id] = spec.name


def _boundary_values(signal_minimum: float, signal_maximum: float) -> list[float]:
    values = [signal_minimum, signal_maximum, (signal_minimum + signal_maximum) / 2]
    if signal_minimum < 0 < signal_maximum:
        values.append(0.0)
    return values


def test_every_signal_round_trips_its_boundary_values(codec: Codec) -> None:
    db = cantools.database.load_file(str(DEFAULT_DBC_PATH), strict=True)
    checked = 0
    for spec in codec.messages.values():
        skip = {spec.e2e.crc_signal, spec.e2e.counter_signal} if spec.e2e else set()
        for signal in spec.signals:
            if signal.name in skip:
                continue
            resolution = float(
                db.get_message_by_name(spec.name).get_signal_by_name(signal.name).scale
            )
            for value in _boundary_values(signal.minimum, signal.maximum):
                if signal.is_integer:
                    value = float(round(value))
                frame = codec.encode(spec.name, {signal.name: value}, counter=7)
                decoded = codec.decode(frame)
                assert decoded is not None and decoded[0] == spec.name
                assert decoded[1][signal.name] == pytest.approx(value, abs=resolution / 2 + 1e-12)
                assert codec.check_e2e(spec.name, frame.data)
                # cantools itself decodes the frame the same way
                reference = db.decode_message(
                    spec.frame_id, bytes(frame.data), decode_choices=False
                )
                assert reference[signal.name] == pytest.approx(decoded[1][signal.name])
                checked += 1
    assert checked >= 100


def test_out_of_range_and_nan_values_are_clamped_not_raised() -> None:
    codec = Codec()
    before = codec.clamped_values
    frame = codec.encode("TCU_ShiftCmd", {"ShiftForceRequest_N": 1e9, "ShiftActuatorEnable": 1})
    decoded = codec.decode(frame)
    assert decoded is not None and decoded[1]["ShiftForceRequest_N"] == pytest.approx(1000.0)
    frame = codec.encode("TCU_ShiftCmd", {"ShiftForceRequest_N": float("nan")})
    decoded = codec.decode(frame)
    assert decoded is not None and decoded[1]["ShiftForceRequest_N"] == 0.0
    assert codec.clamped_values == before + 2


def test_codec_counter_advances_modulo_16() -> None:
    codec = Codec()
    counters = [codec.encode("INV_Status", {}).data[1] & 0x0F for _ in range(20)]
    assert counters == [i % 16 for i in range(20)]


def test_unknown_names_fail_with_the_name(codec: Codec) -> None:
    with pytest.raises(ContractError, match="NoSuchMessage"):
        codec.message("NoSuchMessage")
    with pytest.raises(ContractError, match="NoSuchMessage"):
        codec.encode("NoSuchMessage", {})
    with pytest.raises(ContractError, match="NoSuchSignal"):
        codec.encode("TCU_ShiftCmd", {"NoSuchSignal": 1.0})
    with pytest.raises(ContractError, match="NoSuchNode"):
        codec.messages_sent_by("NoSuchNode")


def test_sent_and_received_messages_come_from_the_dbc(codec: Codec) -> None:
    assert set(codec.messages_sent_by("TCU")) == {
        "TCU_ShiftCmd", "TCU_MotorCmd", "TCU_Status", "TCU_Health", "SIM_TickDone"}  # fmt: skip
    assert set(codec.messages_received_by("SAC")) == {"TCU_ShiftCmd", "SIM_Tick"}


def test_a_broken_dbc_fails_loudly(tmp_path: Path) -> None:
    text = DEFAULT_DBC_PATH.read_text()
    broken = tmp_path / "broken.dbc"
    broken.write_text(
        text.replace('BA_ "E2EDataIdList" BO_ 160 "16,17,', 'BA_ "E2EDataIdList" BO_ 160 "17,')
    )
    with pytest.raises(ContractError, match=r"TCU_ShiftCmd.*16 data IDs"):
        Codec(broken)
    with pytest.raises(ContractError, match="not found"):
        Codec(tmp_path / "missing.dbc")


def test_codec_is_the_only_package_module_importing_cantools() -> None:
    root = DEFAULT_DBC_PATH.parent.parent
    offenders = []
    for package in ("can_io", "tcu", "plant_sim"):
        for path in (root / package).rglob("*.py"):
            if path == root / "can_io" / "codec.py":
                continue
            text = path.read_text(encoding="utf-8")
            if "import cantools" in text or "from cantools" in text:
                offenders.append(str(path.relative_to(root)))
    assert offenders == []


def test_as_carried_equals_the_full_encode_decode_round_trip(codec: Codec) -> None:
    """The shortcut for directly coupled simulations gives exactly what a receiver decodes:
    every application signal of every message, at random, boundary, out-of-range and NaN
    values."""
    rng = np.random.default_rng(7)
    for name, spec in codec.messages.items():
        names = spec.application_signal_names
        for _ in range(40):
            values: dict[str, float] = {}
            for sig in spec.signals:
                if sig.name not in names:
                    continue
                lo = sig.minimum if math.isfinite(sig.minimum) else -1e6
                hi = sig.maximum if math.isfinite(sig.maximum) else 1e6
                span = hi - lo
                values[sig.name] = float(
                    rng.choice(
                        [
                            rng.uniform(lo, hi),
                            lo,
                            hi,
                            lo - 0.1 * span - 1.0,
                            hi + 0.1 * span + 1.0,
                            math.nan,
                            rng.uniform(lo, hi) + 1e-9,
                        ]
                    )
                )
            decoded = codec.decode_payload(name, codec.encode_payload(name, values, 0))
            carried = codec.as_carried(name, values)
            assert carried == {s: decoded[s] for s in values}, (name, values)
