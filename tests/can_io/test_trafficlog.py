"""Logging: candump -L files the project writes decode with the real cantools CLI."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can
import pytest

from can_io import BusOpenError, Codec, CyclicTx, TrafficLog

VENV_BIN = Path(sys.executable).parent


def _write_log(codec: Codec, path: Path) -> int:
    tx = CyclicTx(codec, ["TCU_ShiftCmd", "TCU_Status"])
    written = 0
    with TrafficLog(path) as log:
        for tick in range(20):
            now_s = 1000.0 + tick * 0.001
            tx.set_values("TCU_ShiftCmd", {"ShiftForceRequest_N": 150.0, "ShiftActuatorEnable": 1})
            tx.set_values("TCU_Status", {"ShiftPhase": 4, "CurrentGear": 1, "TargetGear": 2})
            for frame in tx.due(now_s):
                log.write(frame)
                written += 1
        assert log.frames_written == written
    return written


def test_candump_log_decodes_with_the_cantools_cli(codec: Codec, tmp_path: Path) -> None:
    path = tmp_path / "traffic.log"
    written = _write_log(codec, path)
    lines = path.read_text().splitlines()
    assert len(lines) == written
    assert lines[0].startswith("(1000.000000) vcan0 0A0#")  # candump -L format
    result = subprocess.run(
        [str(VENV_BIN / "cantools"), "decode", "--single-line", str(codec.path)],
        input=path.read_text(),
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert out.count("TCU_ShiftCmd(") == 20
    assert "ShiftForceRequest_N: 150.0 N" in out
    assert "ShiftPhase: SPEED_SYNC" in out  # value tables show in the display decode
    assert "TargetGear: GEAR_2" in out


@pytest.mark.parametrize("suffix", [".asc", ".blf"])
def test_asc_and_blf_logs_read_back(codec: Codec, tmp_path: Path, suffix: str) -> None:
    path = tmp_path / f"traffic{suffix}"
    written = _write_log(codec, path)
    frames = list(can.LogReader(path))
    assert len(frames) == written
    decoded = codec.decode(frames[0])
    assert decoded is not None and decoded[0] == "TCU_ShiftCmd"


def test_unsupported_suffix_fails_at_open(tmp_path: Path) -> None:
    with pytest.raises(BusOpenError, match="unsupported suffix"):
        TrafficLog(tmp_path / "traffic.csv")
