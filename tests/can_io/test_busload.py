"""Bus load from the DBC cycle times with worst-case bit stuffing."""

from __future__ import annotations

import pytest

from can_io import DEFAULT_BITRATE_BIT_S, Codec, compute_busload, worst_case_frame_bits
from can_io.busload import BUSLOAD_LIMIT_FRACTION
from tcu.cli import main


def test_worst_case_frame_lengths() -> None:
    # Davis et al. 2007: 8-byte standard frame 135 bits, 0 bytes 55 bits, extended 8 bytes 160
    assert worst_case_frame_bits(8) == 135
    assert worst_case_frame_bits(0) == 55
    assert worst_case_frame_bits(8, extended_id=True) == 160
    with pytest.raises(ValueError):
        worst_case_frame_bits(9)


def test_total_load_at_the_default_bitrate_is_within_the_design_limit(codec: Codec) -> None:
    assert DEFAULT_BITRATE_BIT_S == 1_000_000
    report = compute_busload(codec, DEFAULT_BITRATE_BIT_S)
    assert report.total_fraction <= BUSLOAD_LIMIT_FRACTION
    assert report.total_fraction == pytest.approx(0.40485, abs=1e-5)


def test_500_kbit_would_exceed_the_limit(codec: Codec) -> None:
    # the reason the default is 1 Mbit/s: the 1 ms actuator pair alone takes 46 %
    report = compute_busload(codec, 500_000)
    assert report.bus_fraction("act") == pytest.approx(0.46)
    assert report.total_fraction > BUSLOAD_LIMIT_FRACTION


def test_cli_prints_each_message_and_the_total(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["busload"]) == 0
    out = capsys.readouterr().out
    assert "SAC_Status" in out and "13.50%" in out
    assert "total (act and pt on one channel)" in out and "40.49%" in out
    assert main(["busload", "--bitrate", "500000"]) == 0
    assert "80.97%" in capsys.readouterr().out
    assert main(["busload", "--bitrate", "-1"]) == 2
    assert "--bitrate" in capsys.readouterr().err
