"""Incremental, resumable storage of sweep results.

A sweep writes one JSON line per finished point to a results file as soon as the point is back
(flushed and fsynced), keyed by a hash of everything that decides the point's physics: the
parameter set, synchronizer, run kind, speed difference, force, overrides, the jerk
evaluation, and a fingerprint of the model's source files (a file written by another version
of the model is not reused). Labels and the swept value's display are not part of the key.
Re-running the same sweep with the same file takes the stored points and simulates only the
missing ones, so a crashed or interrupted sweep resumes and nothing is recomputed.

Traces (the time series behind ``--out`` plots) are kept beside the file, one compressed
``.npz`` per point in ``<results>.traces/``, only when a sweep asks for them; a stored point
without its trace is simulated again when a trace is needed.

A crash can leave the last line half-written: that line is ignored (the point runs again). A
damaged line anywhere else is an error naming the line, because results after it would be
silently lost otherwise.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

import plant_sim
from plant_sim.metrics import ShiftTrace

FORMAT = 1
# the source files whose code decides a point's result: a results file written by another
# version of them is not reused (its points run again)
_PHYSICS_SOURCES = (
    *(
        Path(plant_sim.__file__).parent / name
        for name in ("model.py", "plant.py", "driver.py", "metrics.py", "params.py")
    ),
    Path(__file__).with_name("experiments.py"),
)
_FINGERPRINTS: dict[tuple[str, ...], str] = {}


def code_fingerprint(paths: tuple[str, ...] = ()) -> str:
    """Hash of the plant's physics sources (and of ``paths``, e.g. controller code)."""
    key = paths
    if key not in _FINGERPRINTS:
        digest = hashlib.sha256()
        for path in (*_PHYSICS_SOURCES, *map(Path, paths)):
            digest.update(path.read_bytes())
        _FINGERPRINTS[key] = digest.hexdigest()[:16]
    return _FINGERPRINTS[key]


class StoreError(ValueError):
    """A results file that cannot be used (damaged, or another format)."""


class ResultStore:
    """Results of finished points, read from and appended to one JSON-lines file."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self.trace_dir = self.path.with_name(self.path.name + ".traces")
        self.metrics: dict[str, dict[str, Any]] = {}
        # byte length of the complete lines when the last line was half-written by a crash;
        # the partial line is cut off before the next record is appended
        self.partial_line_at: int | None = None
        # the file's last record is complete but lacks its "\n" (edited by hand, or a crash
        # just before it): the next record must start on a new line
        self.needs_newline = False
        self.added = 0  # records appended by this object
        if self.path.exists():
            self._load()

    def _load(self) -> None:
        try:
            raw = self.path.read_bytes()
        except OSError as exc:
            raise StoreError(f"cannot read results file {self.path}: {exc}") from None
        # a file written by this class ends with "\n": the last element is empty unless the
        # writer died mid-line
        lines = raw.split(b"\n")
        for number, line in enumerate(lines, start=1):
            if not line.strip():
                continue
            try:
                record = json.loads(line)
                key, metrics = record["key"], record["metrics"]
                if record.get("format") != FORMAT:
                    raise StoreError(
                        f"{self.path}:{number}: results format {record.get('format')!r}, "
                        f"this version writes {FORMAT}; use a new results file"
                    )
            except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
                if number == len(lines):
                    # half-written by a crash: the point runs again
                    self.partial_line_at = len(raw) - len(line)
                    continue
                raise StoreError(
                    f"{self.path}:{number}: damaged results line; remove it or use a new file"
                ) from None
            self.metrics[key] = metrics
        self.needs_newline = self.partial_line_at is None and bool(raw) and not raw.endswith(b"\n")

    def __contains__(self, key: str) -> bool:
        return key in self.metrics

    def __len__(self) -> int:
        return len(self.metrics)

    def count_on_disk(self) -> int:
        """Complete records in the file now: what an interrupted run has kept.

        Read back rather than counted here, because a signal can end the run after a
        record reached the disk and before this object counted it.
        """
        try:
            return len(ResultStore(self.path))
        except StoreError:
            return len(self)

    def trace(self, key: str) -> ShiftTrace | None:
        path = self.trace_dir / f"{key}.npz"
        if not path.exists():
            return None
        try:
            with np.load(path) as data:
                return ShiftTrace(**{name: data[name] for name in data.files})
        except (OSError, ValueError, TypeError):
            return None  # unreadable: the point runs again for its trace

    def add(
        self,
        key: str,
        label: str,
        metrics: dict[str, Any],
        trace: ShiftTrace | None = None,
    ) -> None:
        """Store one finished point now (the trace first, so a stored line has its trace)."""
        if trace is not None:
            self.trace_dir.mkdir(parents=True, exist_ok=True)
            arrays: dict[str, Any] = {
                f.name: np.asarray(getattr(trace, f.name))
                for f in dataclasses.fields(trace)
                if getattr(trace, f.name) is not None
            }
            tmp = self.trace_dir / f"{key}.tmp.npz"
            np.savez_compressed(tmp, **arrays)
            os.replace(tmp, self.trace_dir / f"{key}.npz")
        record = {"format": FORMAT, "key": key, "label": label, "metrics": metrics}
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if self.partial_line_at is not None:
            os.truncate(self.path, self.partial_line_at)
            self.partial_line_at = None
        with open(self.path, "a") as fh:
            if self.needs_newline:
                fh.write("\n")
                self.needs_newline = False
            fh.write(json.dumps(record) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        self.metrics[key] = metrics
        self.added += 1
