"""Shift records that survive a crash: one JSON line per shift, flushed and fsynced per shift.

:class:`ShiftRecorder` watches the TCU outputs every cycle. A shift starts when the sequencer
leaves IN_GEAR (TORQUE_REDUCTION) or a confirmed SAFE_NEUTRAL (SPEED_SYNC, a shift from
neutral); it ends when the sequencer is back in IN_GEAR, or in SAFE_NEUTRAL / FAULT_LATCHED
(the safe reactions). Each finished shift is appended to the record file and flushed to disk
(``os.fsync``) before the next cycle, so a crash or SIGKILL loses at most the shift in progress.

One record (all times in s, service time):

``{"shift": 3, "from_gear": 1, "target_gear": 2, "start_s": 0.1, "end_s": 0.43,
"outcome": "completed", "final_gear": 2, "phases": [["TORQUE_REDUCTION", 0.1], ...],
"phase_durations_s": {"TORQUE_REDUCTION": 0.05, ...}, "duration_s": 0.33,
"faults": ["ENGAGE_TIMEOUT"], "guard_limited_cycles": 0}``

``outcome``: ``completed`` (in the requested gear), ``old_gear`` (aborted back to the gear it
started from), ``other_gear``, ``safe_neutral`` or ``fault_latched``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from tcu.types import FaultCode, Gear, ShiftPhase, TcuOutputs

P = ShiftPhase
_SHIFT_PHASES = frozenset(
    {P.TORQUE_REDUCTION, P.DISENGAGE, P.SPEED_SYNC, P.ENGAGE, P.TORQUE_RESTORE}
)
_SHIFT_PHASE_NAMES = frozenset(phase.name for phase in _SHIFT_PHASES)
_END_PHASES = frozenset({P.IN_GEAR, P.SAFE_NEUTRAL, P.FAULT_LATCHED})


@dataclass
class _OpenShift:
    start_s: float
    from_gear: Gear
    target_gear: Gear
    phases: list[tuple[str, float]] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)
    guard_limited_cycles: int = 0


def read_records(path: str | Path) -> list[dict[str, Any]]:
    """Every complete record of a record file; a torn last line (crash mid-write) is skipped."""
    records: list[dict[str, Any]] = []
    for line in Path(path).read_text().splitlines():
        try:
            item = json.loads(line)
        except json.JSONDecodeError:
            continue
        if isinstance(item, dict):
            records.append(item)
    return records


class ShiftRecorder:
    """Appends one JSON line per finished shift to ``path`` (opened for append at construction,
    so a restarted TCU adds to the same file). ``observe`` never raises."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: IO[str] | None = self.path.open("a", encoding="utf-8")
        self._phase: ShiftPhase | None = None
        self._gear = Gear.UNKNOWN
        self._open: _OpenShift | None = None
        self.shifts_written = 0
        self.write_errors = 0

    def observe(self, now_s: float, outputs: TcuOutputs) -> None:
        """Feed one cycle's outputs (called every control cycle)."""
        phase = outputs.phase
        if self._open is None:
            if phase in _SHIFT_PHASES and self._phase in (P.IN_GEAR, P.SAFE_NEUTRAL):
                self._open = _OpenShift(now_s, self._gear, outputs.target_gear)
            else:
                if phase is P.IN_GEAR:
                    self._gear = outputs.current_gear
                elif phase is P.SAFE_NEUTRAL:
                    self._gear = Gear.NEUTRAL
                self._phase = phase
                return
        shift = self._open
        if phase is not self._phase:
            shift.phases.append((phase.name, round(now_s, 6)))
        code = outputs.fault_code
        if code is not FaultCode.NONE and (not shift.faults or shift.faults[-1] != code.name):
            shift.faults.append(code.name)
        if code is FaultCode.GUARD_LIMITED:
            shift.guard_limited_cycles += 1
        self._phase = phase
        if phase in _END_PHASES:
            self._finish(now_s, outputs)

    def _finish(self, now_s: float, outputs: TcuOutputs) -> None:
        shift = self._open
        assert shift is not None
        self._open = None
        phase = outputs.phase
        if phase is P.IN_GEAR:
            final = outputs.current_gear
            if final is shift.target_gear:
                outcome = "completed"
            elif final is shift.from_gear:
                outcome = "old_gear"
            else:
                outcome = "other_gear"
            self._gear = final
        else:
            final = Gear.NEUTRAL if phase is P.SAFE_NEUTRAL else outputs.current_gear
            outcome = "safe_neutral" if phase is P.SAFE_NEUTRAL else "fault_latched"
            self._gear = Gear.NEUTRAL
        durations: dict[str, float] = {}
        timeline = shift.phases
        for index, (name, at_s) in enumerate(timeline):
            until = timeline[index + 1][1] if index + 1 < len(timeline) else now_s
            if name in _SHIFT_PHASE_NAMES:
                durations[name] = round(durations.get(name, 0.0) + until - at_s, 6)
        record = {
            "shift": self.shifts_written + 1,
            "from_gear": int(shift.from_gear),
            "target_gear": int(shift.target_gear),
            "start_s": round(shift.start_s, 6),
            "end_s": round(now_s, 6),
            "outcome": outcome,
            "final_gear": int(final),
            "phases": [[name, at_s] for name, at_s in timeline],
            "phase_durations_s": durations,
            "duration_s": round(now_s - shift.start_s, 6),
            "faults": shift.faults,
            "guard_limited_cycles": shift.guard_limited_cycles,
        }
        self._write(record)

    def _write(self, record: dict[str, Any]) -> None:
        if self._file is None:
            return
        try:
            self._file.write(json.dumps(record, separators=(",", ":")) + "\n")
            self._file.flush()
            os.fsync(self._file.fileno())
            self.shifts_written += 1
        except (OSError, ValueError):  # a full disk must not stop the control loop
            self.write_errors += 1

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
