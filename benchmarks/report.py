"""Figures, the machine description, the printed table and the JSON document of a bench run.

Every benchmark returns one :class:`BenchResult`: a list of :class:`Figure` rows (ours, the
baseline it is held against, references and context), the :class:`Ratio` rows that compare
them within the same run, and the settings that applied. Times are in the unit each figure
names (``us``, ``ms``, ``s``); rates in ``1/s`` or a named unit (``frames/s``).

The JSON document (:func:`document`) follows :data:`benchmarks.schema.SCHEMA`.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import math
import os
import platform
import statistics
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

ROLES = ("ours", "baseline", "reference", "info")
"""``ours``: this project's code; ``baseline``: what a user would otherwise pick; ``reference``:
an accuracy or physical reference; ``info``: context (counts, compile time, KPIs)."""

SCHEMA_VERSION = 1
LIBRARIES = ("numpy", "scipy", "numba", "python-can", "cantools", "llvmlite")


@dataclass(frozen=True)
class Figure:
    """One measured figure. ``value`` is the headline (the median of a distribution, or the
    median of repeated rate measurements); ``minimum``/``maximum`` give the spread."""

    label: str
    role: str
    unit: str
    value: float | None
    median: float | None = None
    p99: float | None = None
    maximum: float | None = None
    minimum: float | None = None
    n: int | None = None
    note: str = ""

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise ValueError(f"figure {self.label!r}: role {self.role!r} not in {ROLES}")


@dataclass(frozen=True)
class Ratio:
    """A same-run comparison, e.g. ``ours p99 / naive p99``; ``meaning`` says which way is good."""

    label: str
    value: float | None
    meaning: str


@dataclass
class BenchResult:
    """What one benchmark measured."""

    name: str
    title: str
    baseline: str
    method: str
    figures: list[Figure] = field(default_factory=list)
    ratios: list[Ratio] = field(default_factory=list)
    settings: dict[str, str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    wall_s: float = 0.0

    def figure(self, label: str) -> Figure:
        for figure in self.figures:
            if figure.label == label:
                return figure
        raise KeyError(f"{self.name}: no figure {label!r}")


# --------------------------------------------------------------------------- statistics
def percentile(ordered: Sequence[float], fraction: float) -> float:
    """Nearest-rank percentile of an already sorted sequence."""
    index = min(len(ordered) - 1, max(0, math.ceil(fraction * len(ordered)) - 1))
    return float(ordered[index])


def distribution(
    label: str, role: str, samples: Sequence[float], unit: str = "us", note: str = ""
) -> Figure:
    """A latency-like distribution: median, p99, max (and min) of ``samples``, in ``unit``."""
    if not samples:
        return Figure(label, role, unit, None, n=0, note=note or "no samples")
    ordered = sorted(samples)
    median = float(statistics.median(ordered))
    return Figure(
        label,
        role,
        unit,
        median,
        median=median,
        p99=percentile(ordered, 0.99),
        maximum=float(ordered[-1]),
        minimum=float(ordered[0]),
        n=len(ordered),
        note=note,
    )


def repeated(label: str, role: str, values: Sequence[float], unit: str, note: str = "") -> Figure:
    """A figure measured ``len(values)`` times: median as the value, min/max as the spread."""
    if not values:
        return Figure(label, role, unit, None, n=0, note=note or "not measured")
    median = float(statistics.median(values))
    return Figure(
        label,
        role,
        unit,
        median,
        median=median,
        maximum=float(max(values)),
        minimum=float(min(values)),
        n=len(values),
        note=note,
    )


def single(label: str, role: str, value: float | None, unit: str, note: str = "") -> Figure:
    """A single value (a count, a KPI, a one-off time)."""
    return Figure(label, role, unit, value, n=None if value is None else 1, note=note)


def ratio(label: str, numerator: float | None, denominator: float | None, meaning: str) -> Ratio:
    """``numerator / denominator``, None when either is missing or the denominator is 0."""
    if numerator is None or denominator is None or denominator == 0:
        return Ratio(label, None, meaning)
    return Ratio(label, numerator / denominator, meaning)


def paired_ratio(
    label: str, numerators: Sequence[float], denominators: Sequence[float], meaning: str
) -> Ratio:
    """Median of ``numerators[i] / denominators[i]``: each pair was measured back to back, so a
    burst of load on a shared machine hits both sides of a pair instead of one side only."""
    pairs = [n / d for n, d in zip(numerators, denominators, strict=True) if d]
    if not pairs:
        return Ratio(label, None, meaning)
    return Ratio(label, float(statistics.median(pairs)), meaning + "; median of paired repeats")


# --------------------------------------------------------------------------- machine
def machine() -> dict[str, Any]:
    """Cores, CPU model, Python and library versions of this run."""
    cpu_model = platform.processor() or ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    cpu_model = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    versions: dict[str, str] = {}
    for name in LIBRARIES:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count() or 1
    try:
        load_average = [round(v, 2) for v in os.getloadavg()]
    except OSError:
        load_average = []
    return {
        "cores": os.cpu_count() or 1,
        "load_average": load_average,
        "usable_cores": usable,
        "cpu_model": cpu_model,
        "python": platform.python_version(),
        "implementation": sys.implementation.name,
        "platform": platform.platform(),
        "versions": versions,
    }


# --------------------------------------------------------------------------- JSON
def _figure_json(figure: Figure) -> dict[str, Any]:
    data = dataclasses.asdict(figure)
    data["max"] = data.pop("maximum")
    data["min"] = data.pop("minimum")
    for key in ("value", "median", "p99", "max", "min"):
        value = data[key]
        if value is not None and not math.isfinite(value):
            data[key] = None
    return data


def result_json(result: BenchResult) -> dict[str, Any]:
    return {
        "name": result.name,
        "title": result.title,
        "baseline": result.baseline,
        "method": result.method,
        "settings": dict(result.settings),
        "figures": [_figure_json(f) for f in result.figures],
        "ratios": [
            {
                "label": r.label,
                "value": r.value if r.value is not None and math.isfinite(r.value) else None,
                "meaning": r.meaning,
            }
            for r in result.ratios
        ],
        "notes": list(result.notes),
        "wall_s": result.wall_s,
    }


def result_from_json(data: dict[str, Any]) -> BenchResult:
    """Inverse of :func:`result_json` (used to carry a result out of a subprocess)."""
    figures = []
    for item in data["figures"]:
        figures.append(
            Figure(
                item["label"],
                item["role"],
                item["unit"],
                item["value"],
                median=item["median"],
                p99=item["p99"],
                maximum=item["max"],
                minimum=item["min"],
                n=item["n"],
                note=item["note"],
            )
        )
    return BenchResult(
        name=data["name"],
        title=data["title"],
        baseline=data["baseline"],
        method=data["method"],
        figures=figures,
        ratios=[Ratio(r["label"], r["value"], r["meaning"]) for r in data["ratios"]],
        settings=dict(data["settings"]),
        notes=list(data["notes"]),
        wall_s=float(data["wall_s"]),
    )


def document(
    results: Sequence[BenchResult], *, quick: bool, command: str, started_utc: str, wall_s: float
) -> dict[str, Any]:
    """The whole run as one JSON-ready document (see :data:`benchmarks.schema.SCHEMA`)."""
    return {
        "schema_version": SCHEMA_VERSION,
        "generated_utc": started_utc,
        "command": command,
        "quick": quick,
        "wall_s": wall_s,
        "machine": machine(),
        "benchmarks": [result_json(r) for r in results],
    }


# --------------------------------------------------------------------------- table
def _number(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    magnitude = abs(value)
    if magnitude >= 1e4:
        return f"{value:,.0f}"
    if magnitude >= 100:
        return f"{value:.0f}"
    if magnitude >= 10:
        return f"{value:.1f}"
    if magnitude >= 0.1:
        return f"{value:.2f}"
    if magnitude == 0:
        return "0"
    return f"{value:.2e}"


def format_result(result: BenchResult) -> str:
    """One benchmark as a text table."""
    lines = [f"== {result.title}  [{result.name}, {result.wall_s:.1f} s]"]
    lines.append(f"   baseline: {result.baseline}")
    for key, value in result.settings.items():
        lines.append(f"   {key}: {value}")
    width = max([len(f.label) for f in result.figures] + [10])
    header = (
        f"   {'figure':<{width}} {'role':<9} {'median':>11} {'p99':>10} {'max':>10}"
        f" {'min':>10} {'n':>7}  unit"
    )
    lines.append(header)
    for f in result.figures:
        lines.append(
            f"   {f.label:<{width}} {f.role:<9} {_number(f.value):>11} {_number(f.p99):>10}"
            f" {_number(f.maximum):>10} {_number(f.minimum):>10}"
            f" {'-' if f.n is None else f.n:>7}  {f.unit}" + (f"  ({f.note})" if f.note else "")
        )
    for r in result.ratios:
        lines.append(f"   ratio {r.label} = {_number(r.value)}   ({r.meaning})")
    for note in result.notes:
        lines.append(f"   note: {note}")
    return "\n".join(lines)


def format_table(results: Sequence[BenchResult]) -> str:
    return "\n\n".join(format_result(r) for r in results)


def run_standalone(
    run: Callable[[bool], Sequence[BenchResult]], doc: str | None, argv: Sequence[str] | None = None
) -> int:
    """``python -m benchmarks.X [--quick]`` for a group module whose only option is --quick."""
    import argparse

    parser = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    for result in run(args.quick):
        print(format_result(result))
    return 0
