"""Two processes in real time, as a HIL rig runs them: the gaps between TCU_ShiftCmd frames.

``tcu run`` and ``plant-sim run`` as two processes at SCHED_FIFO priority (``chrt -f``) on a
cross-process bus, python-can's ``udp_multicast`` inside a private network namespace with only
loopback (``unshare -n``: nothing leaves the machine), the plant's driver asking for a shift
every ``--shift-every`` seconds. Both write their traffic logs (the TCU's can be left out);
afterwards the gaps between consecutive TCU_ShiftCmd frames are read from them: as the plant
received them (what an actuator on the bus sees; its command timeout is 10 ms) and as the TCU
sent them. For every gap above ``--stall-ms`` it says whether the plant's own SAC_Status sends
paused at the same time, a stall of the whole machine rather than of the TCU process, and the
TCU's and the plant's closing lines give their schedulers' overruns and lateness.

Needs root (network namespace, SCHED_FIFO) on Linux. Not part of ``make bench`` (it runs for
minutes): ``.venv/bin/python -m benchmarks.realtime_gaps --duration 600 --out hil-gaps``
"""

from __future__ import annotations

import argparse
import bisect
import itertools
import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from can_io import Codec

BINS_MS = (1.5, 2.0, 3.0, 5.0, 10.0)
GROUP = "239.74.163.9"


def read_log(path: Path) -> list[tuple[float, int, str]]:
    """(time, identifier, 'T' or 'R') of every frame of a ``candump -L`` log with direction."""
    frames = []
    with path.open() as log:
        for line in log:
            parts = line.split()
            if len(parts) < 3 or not parts[0].startswith("("):
                continue
            frame_id = int(parts[2].split("#", 1)[0], 16)
            frames.append((float(parts[0][1:-1]), frame_id, parts[3] if len(parts) > 3 else "R"))
    return frames


def gaps_of(times: list[float]) -> list[tuple[float, float]]:
    """(start time, gap in s) between consecutive times."""
    return [(a, b - a) for a, b in itertools.pairwise(times)]


def histogram(gaps: list[tuple[float, float]]) -> dict[str, int]:
    counts = {f"<= {edge:g} ms": 0 for edge in BINS_MS}
    counts[f"> {BINS_MS[-1]:g} ms"] = 0
    for _, gap in gaps:
        for edge in BINS_MS:
            if gap * 1e3 <= edge:
                counts[f"<= {edge:g} ms"] += 1
                break
        else:
            counts[f"> {BINS_MS[-1]:g} ms"] += 1
    return counts


def quantile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))] if ordered else float("nan")


def summary(gaps: list[tuple[float, float]], start_s: float) -> dict[str, Any]:
    values = [gap for _, gap in gaps]
    worst = sorted(gaps, key=lambda g: -g[1])[:5]
    return {
        "frames": len(gaps) + 1,
        "max_ms": round(max(values) * 1e3, 3) if values else None,
        "p99_ms": round(quantile(values, 0.99) * 1e3, 3),
        "p99.99_ms": round(quantile(values, 0.9999) * 1e3, 3),
        "histogram": histogram(gaps),
        "worst": [{"at_s": round(t - start_s, 3), "gap_ms": round(g * 1e3, 3)} for t, g in worst],
    }


def stalls(
    tcu_gaps: list[tuple[float, float]], sensor_times: list[float], stall_s: float
) -> list[dict[str, Any]]:
    """Each TCU_ShiftCmd gap above ``stall_s`` and the longest silence of the plant's
    SAC_Status within it: as long as the gap means the whole machine stood still."""
    found = []
    for start, gap in tcu_gaps:
        if gap <= stall_s:
            continue
        first = bisect.bisect_left(sensor_times, start)
        last = bisect.bisect_right(sensor_times, start + gap)
        inside = sensor_times[max(0, first - 1) : last + 1]
        silence = max((b - a for a, b in itertools.pairwise(inside)), default=gap)
        found.append(
            {
                "gap_ms": round(gap * 1e3, 3),
                "plant_silent_ms": round(silence * 1e3, 3),
                "where": "machine (the plant stalled too)"
                if silence >= 0.8 * gap
                else "TCU process (the plant's frames kept coming)",
            }
        )
    return found


def cpu_times_s() -> dict[str, float]:
    """The machine's CPU time so far by kind (s, all CPUs), from /proc/stat: ``steal`` is time
    the hypervisor gave this machine's virtual CPUs to others, during which nothing here ran."""
    fields = Path("/proc/stat").read_text().splitlines()[0].split()[1:]
    names = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
    ticks_s = os.sysconf("SC_CLK_TCK")
    return {name: int(value) / ticks_s for name, value in zip(names, fields, strict=False)}


def plant_config(path: Path, duration_s: float, shift_every_s: float) -> None:
    shifts = []
    at_s, gear = 1.0, 2
    while at_s < duration_s - 1.0:
        shifts.append(f"{{ at_s = {at_s:.3f}, gear = {gear} }}")
        at_s += shift_every_s
        gear = 3 - gear
    path.write_text(
        "[scenario]\n"
        'synchronizer = "spring"\n'
        "initial_gear = 1\n"
        "vehicle_speed_m_s = 8.0\n"
        "driver_torque_nm = 40.0\n"
        f"shifts = [{', '.join(shifts)}]\n"
    )


def run(args: argparse.Namespace) -> dict[str, Any]:
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    bin_dir = Path(sys.executable).parent
    plant_toml = out / "plant.toml"
    plant_config(plant_toml, args.duration, args.shift_every)
    bus = f"--interface udp_multicast --channel {GROUP}"
    chrt = f"chrt -f {args.priority} " if args.priority > 0 else ""
    plant = (
        f"{chrt}{shlex.quote(str(bin_dir / 'plant-sim'))} run {bus} --config "
        f"{shlex.quote(str(plant_toml))} --duration {args.duration + 2:g} --log "
        f"{shlex.quote(str(out / 'plant.log'))} > {shlex.quote(str(out / 'plant.out'))} 2>&1"
    )
    tcu_log = f" --log {shlex.quote(str(out / 'tcu.log'))}" if args.tcu_log else ""
    tcu = (
        f"{chrt}{shlex.quote(str(bin_dir / 'tcu'))} run {bus} --quiet --duration "
        f"{args.duration:g}{tcu_log} > {shlex.quote(str(out / 'tcu.out'))} 2>&1"
    )
    script = (
        "ip link set lo up; ip link set lo multicast on; ip route replace 224.0.0.0/4 dev lo; "
        f"{plant} & sleep 0.5; {tcu}; wait"
    )
    before = cpu_times_s()
    subprocess.run(["unshare", "-n", "--", "sh", "-c", script], check=True)
    after = cpu_times_s()
    codec = Codec()
    command_id = codec.message("TCU_ShiftCmd").frame_id
    sensor_id = codec.message("SAC_Status").frame_id
    plant_frames = read_log(out / "plant.log")
    received = [t for t, i, d in plant_frames if i == command_id and d == "R"]
    # the plant's own SAC_Status sends: where they pause too, the plant stood still as well
    sensor = [t for t, i, d in plant_frames if i == sensor_id and d == "T"]
    if not received:
        raise SystemExit(f"realtime_gaps: no TCU_ShiftCmd in the plant's log (see {out})")
    start_s = received[0]
    received_gaps = gaps_of(received)
    result: dict[str, Any] = {
        "duration_s": args.duration,
        "priority": args.priority,
        "shift_every_s": args.shift_every,
        "tcu_log": args.tcu_log,
        # CPU time the host took from this machine's virtual CPUs during the run: ticks
        # late by that much are not this project's doing
        "cpu_stolen_s": round(after["steal"] - before["steal"], 1),
        "cpu_idle_s": round(after["idle"] - before["idle"], 1),
        "received_by_the_plant": summary(received_gaps, start_s),
        "stalls": stalls(received_gaps, sensor, args.stall_ms / 1e3),
        "tcu": (out / "tcu.out").read_text().strip().splitlines()[-2:],
        "plant": (out / "plant.out").read_text().strip().splitlines()[-2:],
    }
    if args.tcu_log:
        sent = [t for t, i, d in read_log(out / "tcu.log") if i == command_id and d == "T"]
        result["sent_by_the_tcu"] = summary(gaps_of(sent), start_s)
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=600.0, help="seconds (default 600)")
    parser.add_argument("--shift-every", type=float, default=2.0, help="seconds between shifts")
    parser.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority, 0: none")
    parser.add_argument("--stall-ms", type=float, default=3.0, help="gaps above this are stalls")
    parser.add_argument("--out", type=Path, default=Path("hil-gaps"), help="logs and result.json")
    parser.add_argument(
        "--no-tcu-log",
        dest="tcu_log",
        action="store_false",
        help="the TCU writes no log (the gaps are then those the plant received)",
    )
    args = parser.parse_args(argv)
    if not args.duration >= 5.0 or not args.shift_every > 0.5:
        parser.error("--duration must be >= 5 s and --shift-every > 0.5 s")
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("chrt") is None:
        parser.error("needs root and util-linux's unshare and chrt (network namespace, FIFO)")
    result = run(args)
    (args.out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
