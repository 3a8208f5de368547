"""A traffic log written on python-can's udp_multicast interface (across processes without
kernel CAN, README "Two processes"): each frame once, one time base, the channel the bus is
on, sent frames marked as sent. The interface hands a node its own frames back; they are not
the node's input and not its log."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from can_io.codec import Codec

BIN = Path(sys.executable).parent
GROUP = "239.74.163.2"
RUN_S = 1.0  # the TCU's run
PLANT_RUN_S = 10.0  # the plant's, around it
LIMIT_S = 120.0  # generous: start-up on a loaded machine
PROTECTED_IDS = {spec.frame_id for spec in Codec().messages.values() if spec.e2e is not None}

pytestmark = pytest.mark.skipif(
    os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None,
    reason="needs root, unshare and ip for a private network namespace",
)


def _logs(tmp_path: Path) -> dict[str, list[list[str]]]:
    """Both services on udp_multicast in a private network namespace, each with --log. The
    TCU starts once the plant is up (its start-up line printed) and runs inside the plant's
    run, so each hears the other whatever their start-up times on a loaded machine."""
    bus = f"--interface udp_multicast --channel {GROUP}"
    plant_out = tmp_path / "plant.out"
    script = (
        "ip link set lo up && ip link set lo multicast on && "
        "ip route replace 224.0.0.0/4 dev lo && "
        f"{{ {BIN / 'plant-sim'} run {bus} --duration {PLANT_RUN_S} "
        f"--log {tmp_path / 'plant.log'} > {plant_out} 2>&1 & }} && "
        f"i=0; until grep -q '^plant (' {plant_out}; do sleep 0.1; i=$((i+1)); "
        f"[ $i -lt {int(LIMIT_S * 10)} ] || exit 3; done; "
        f"{BIN / 'tcu'} run {bus} --duration {RUN_S} --log {tmp_path / 'tcu.log'} "
        f"|| exit 4; wait"
    )
    done = subprocess.run(
        ["unshare", "-n", "--", "sh", "-c", script],
        capture_output=True,
        text=True,
        timeout=2 * LIMIT_S,
    )
    assert done.returncode == 0, (done.stdout, done.stderr, plant_out.read_text())
    return {
        name: [line.split() for line in (tmp_path / f"{name}.log").read_text().splitlines()]
        for name in ("plant", "tcu")
    }


def test_a_udp_multicast_log_holds_each_frame_once_on_one_time_base(tmp_path: Path) -> None:
    for name, rows in _logs(tmp_path).items():
        assert rows, name
        times = [float(row[0].strip("()")) for row in rows]
        # one base (the wall clock the bus stamps received frames with), no second one from 0
        assert max(times) - min(times) < PLANT_RUN_S + 5.0, name
        assert {row[1] for row in rows} == {GROUP}, name
        # an echo is the same frame again: the E2E counter makes consecutive frames differ
        last: dict[str, str] = {}
        for row in rows:
            frame_id, data = row[2].split("#")
            if int(frame_id, 16) in PROTECTED_IDS:
                assert last.get(frame_id) != data, (name, row)
                last[frame_id] = data
        sent = {row[2].split("#")[0] for row in rows if row[-1] == "T"}
        received = {row[2].split("#")[0] for row in rows if row[-1] == "R"}
        assert sent and received and not sent & received, name
