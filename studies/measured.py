"""The table of measured shift results a calibration fits the plant to.

Format: :file:`studies/data/paper_tables.csv` (the paper's surviving figures; comment lines
start with ``#``; the header documents each column). A user's own bench data in the same format
works unchanged. Each row is one figure (a metric) measured at one condition.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from plant_sim.params import check_value

DEFAULT_DATA_PATH = Path(__file__).parent / "data" / "paper_tables.csv"
METRICS = ("t_s_s", "t_p_s", "jerk_max_m_s3", "jerk_engagement_max_m_s3", "work_j")
RUNS = ("engagement", "whole_shift")
COLUMNS = (
    "table",
    "synchronizer",
    "run",
    "speed_difference_rpm",
    "shift_force_n",
    "overrides",
    "metric",
    "value",
    "fit",
    "note",
)


class DataError(ValueError):
    """The measured-results file is malformed; the message names the line and column."""


@dataclass(frozen=True)
class MeasuredRow:
    table: str
    synchronizer: str
    run: str
    speed_difference_rpm: float
    shift_force_n: float
    overrides: tuple[tuple[str, float], ...]
    metric: str
    value: float
    fit: bool
    note: str

    @property
    def runnable(self) -> bool:
        return self.run in RUNS

    def condition_key(self) -> tuple[Any, ...]:
        return (
            self.synchronizer,
            self.run,
            self.speed_difference_rpm,
            self.shift_force_n,
            self.overrides,
        )


def load_measured(path: str | Path | None = None) -> list[MeasuredRow]:
    """Parse a measured-results CSV; raises DataError naming the line and column."""
    path = Path(path) if path is not None else DEFAULT_DATA_PATH
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        raise DataError(f"data file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DataError(f"cannot read data file {path}: {exc}") from None
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    reader = csv.DictReader(io.StringIO("\n".join(lines)))
    if reader.fieldnames is None or tuple(reader.fieldnames) != COLUMNS:
        raise DataError(f"{path}: header must be {','.join(COLUMNS)}")
    rows = []
    for n, rec in enumerate(reader, start=2):
        where = f"{path}: data line {n}"
        try:
            syn = rec["synchronizer"].strip()
            if syn not in ("spring", "cone"):
                raise DataError(f"{where}: synchronizer must be spring or cone, got {syn!r}")
            metric = rec["metric"].strip()
            if metric not in METRICS:
                raise DataError(f"{where}: metric must be one of {', '.join(METRICS)}")
            value = float(rec["value"])
            dw = float(rec["speed_difference_rpm"])
            force = float(rec["shift_force_n"])
            for name, v in (
                ("value", value),
                ("speed_difference_rpm", dw),
                ("shift_force_n", force),
            ):
                if not math.isfinite(v):
                    raise DataError(f"{where}: {name} must be finite")
            if value <= 0.0:
                raise DataError(f"{where}: value must be > 0 (relative errors)")
            if not 0.0 < force <= 2000.0:
                raise DataError(f"{where}: shift_force_n must be within (0, 2000] N")
            ov = []
            for item in filter(None, (s.strip() for s in (rec["overrides"] or "").split(";"))):
                if "=" not in item:
                    raise DataError(f"{where}: override {item!r} must be section.field=value")
                key, val = item.split("=", 1)
                try:
                    ov.append((key.strip(), float(check_value(key.strip(), float(val)))))
                except ValueError as exc:
                    raise DataError(f"{where}: {exc}") from None
            fit = rec["fit"].strip()
            if fit not in ("0", "1"):
                raise DataError(f"{where}: fit must be 0 or 1")
        except (TypeError, KeyError):
            raise DataError(f"{where}: missing column") from None
        except ValueError as exc:
            if isinstance(exc, DataError):
                raise
            raise DataError(f"{where}: {exc}") from None
        rows.append(
            MeasuredRow(
                rec["table"].strip(),
                syn,
                rec["run"].strip(),
                dw,
                force,
                tuple(ov),
                metric,
                value,
                fit == "1",
                rec["note"].strip(),
            )
        )
    return rows
