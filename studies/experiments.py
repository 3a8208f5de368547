"""Offline experiments reproducing the paper's Tables 2-6, run in parallel over the cores.

Each point is a picklable :class:`PointSpec` evaluated by the module-level :func:`run_point`, so
a local process pool (the default) or a Dask cluster (:mod:`studies.cluster`) can run a
sweep; with a :class:`~studies.sweep_store.ResultStore` finished points are kept and a rerun
resumes.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from plant_sim.driver import RPM, run_engagement, run_whole_shift
from plant_sim.metrics import DEFAULT_JERK, JerkEvaluation, MetricConfig, ShiftTrace
from plant_sim.params import PlantParams, params_from_dict, params_to_dict, with_overrides
from studies.runner import run_missing
from studies.sweep_store import FORMAT, ResultStore, code_fingerprint


@dataclass(frozen=True)
class PointSpec:
    """One simulation: a parameter set (as a nested dict), a run kind and its conditions."""

    params: dict[str, dict[str, Any]]
    synchronizer: str = "spring"
    run: str = "engagement"  # "engagement" (Section 4) or "whole_shift" (Table 2)
    speed_difference_rpm: float = 30.0
    shift_force_n: float = 150.0
    overrides: tuple[tuple[str, float], ...] = ()
    label: str = ""
    swept_value: float = float("nan")
    jerk: JerkEvaluation = DEFAULT_JERK
    keep_trace: bool = False

    def key(self) -> str:
        """Stable hash of what decides the point's result (hex, 24 characters): its store key.

        Labels and the swept value's display are not part of it."""
        physics = {
            "format": FORMAT,
            "code": code_fingerprint(),
            "params": self.params,
            "synchronizer": self.synchronizer,
            "run": self.run,
            "speed_difference_rpm": self.speed_difference_rpm,
            "shift_force_n": self.shift_force_n,
            "overrides": [list(o) for o in self.overrides],
            "jerk": dataclasses.asdict(self.jerk),
        }
        text = json.dumps(physics, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:24]


@dataclass
class PointResult:
    spec: PointSpec
    metrics: dict[str, float | bool]
    trace: ShiftTrace | None = None


def run_point(spec: PointSpec) -> PointResult:
    """Run one point (picklable, no shared state)."""
    params = with_overrides(params_from_dict(spec.params), dict(spec.overrides))
    cfg = MetricConfig(
        neutral_band_m=params.sleeve.neutral_band_m,
        engaged_position_m=params.sleeve.engaged_detect_m,
        jerk=spec.jerk,
    )
    if spec.run == "engagement":
        res = run_engagement(
            params,
            spec.synchronizer,
            spec.speed_difference_rpm * RPM,
            spec.shift_force_n,
            metric_config_override=cfg,
        )
    else:
        res = run_whole_shift(
            params,
            spec.synchronizer,
            shift_force_n=spec.shift_force_n,
            sync_threshold_rad_s=spec.speed_difference_rpm * RPM,
            metric_config_override=cfg,
        )
    return PointResult(spec, res.metrics.as_dict(), res.trace if spec.keep_trace else None)


def map_points(
    specs: Sequence[PointSpec],
    workers: int | None = None,
    progress: Callable[[int], None] | None = None,
    executor: Executor | None = None,
    *,
    store: ResultStore | None = None,
    scheduler: str | None = None,
) -> list[PointResult]:
    """Run points in parallel (``workers`` processes, default all cores), order preserved.

    ``store``: points already in it are taken from it (a point that needs its trace and has
    none stored runs again), every newly finished point is written to it at once, so an
    interrupted sweep resumes where it stopped. ``scheduler``: a Dask scheduler address (or
    ``"local"``) to run the points on a ``dask.distributed`` cluster instead of local processes.
    """
    keys = [s.key() for s in specs] if store is not None else []

    def reuse(i: int) -> PointResult | None:
        spec = specs[i]
        if store is None or keys[i] not in store:
            return None
        trace = store.trace(keys[i]) if spec.keep_trace else None
        if spec.keep_trace and trace is None:
            return None  # runs again for its trace
        if progress:
            progress(1)
        return PointResult(spec, dict(store.metrics[keys[i]]), trace)

    def on_new(i: int, result: PointResult) -> None:
        if store is not None:
            store.add(keys[i], specs[i].label, result.metrics, result.trace)
        if progress:
            progress(1)

    return run_missing(
        run_point,
        specs,
        reuse,
        on_new,
        workers=workers or os.cpu_count() or 1,
        scheduler=scheduler,
        executor=executor,
    )


@dataclass(frozen=True)
class Sweep:
    """A paper table: which value is swept, over what, and the fixed conditions."""

    name: str
    title: str
    swept: str  # a parameter "section.field" or a condition "speed_difference_rpm"/"shift_force_n"
    unit: str
    values: tuple[float, ...]
    speed_difference_rpm: float = 30.0
    shift_force_n: float = 150.0
    overrides: tuple[tuple[str, float], ...] = ()
    paper_trend: str = ""
    note: str = ""
    synchronizers: tuple[str, ...] = ("spring",)
    run: str = "engagement"


# Conditions of the paper's tables. Table 5 does not print its force, Table 6 not its inertia:
# Table 5 is run at 150 N (Section 3.3), Table 6 at 0.12 kg*m^2 (its t_s sit below Table 5's
# 0.13 column). The same conditions are in studies/data/paper_tables.csv for calibration.
SWEEPS: dict[str, Sweep] = {
    "compare": Sweep(
        "compare",
        "Table 2: traditional vs spring-based (30 rpm, 150 N, whole shift)",
        "synchronizer",
        "-",
        (0.0, 1.0),
        overrides=(("powertrain.em_inertia_kg_m2", 0.12),),
        paper_trend="spring-based: shorter t_s and t_p, lower jerk (8.5561 -> 6.2900)",
        note="max|jerk| covers the whole shift, torque ramps and the spring release "
        "on disengagement included (the paper's figures, Fig. 11); engage jerk: from "
        "leaving neutral to engaged + 0.1 s (the synchronizer's own shock)",
        synchronizers=("cone", "spring"),
        run="whole_shift",
    ),
    "stiffness": Sweep(
        "stiffness",
        "Table 3: torque-spring stiffness",
        "spring.spring_stiffness_nm_rad",
        "N*m/rad",
        (30.0, 40.0, 50.0, 60.0, 70.0),
        paper_trend="stiffness up -> t_s up, jerk down",
    ),
    "speed-diff": Sweep(
        "speed-diff",
        "Table 4: speed difference",
        "speed_difference_rpm",
        "rpm",
        (30.0, 40.0, 60.0, 90.0, 150.0, 240.0),
        paper_trend="dw up -> t_s down, jerk up; too large -> t_s and jerk up",
    ),
    "inertia": Sweep(
        "inertia",
        "Table 5: EM rotary inertia",
        "powertrain.em_inertia_kg_m2",
        "kg*m^2",
        (0.13, 0.14, 0.15, 0.16, 0.17),
        paper_trend="inertia up -> t_s up, jerk up",
    ),
    "force": Sweep(
        "force",
        "Table 6: shift force",
        "shift_force_n",
        "N",
        (100.0, 150.0, 200.0, 250.0, 300.0),
        overrides=(("powertrain.em_inertia_kg_m2", 0.12),),
        paper_trend="force up -> t_s down, jerk up",
    ),
}

# physical range checks for swept values (user-supplied --values)
_RANGES: dict[str, tuple[float, float]] = {
    "speed_difference_rpm": (-1000.0, 1000.0),
    "shift_force_n": (1.0, 2000.0),
}


def check_sweep_value(swept: str, value: float) -> None:
    """Raise ValueError naming the swept quantity if ``value`` is outside its physical range."""
    if not math.isfinite(value):
        raise ValueError(f"{swept}: value must be finite, got {value}")
    lo, hi = _RANGES.get(swept, (0.0, math.inf))
    if swept in _RANGES:
        if not lo <= value <= hi:
            raise ValueError(f"{swept}: value {value} outside [{lo}, {hi}]")
    elif value <= 0.0:
        raise ValueError(f"{swept}: value must be > 0, got {value}")


def sweep_specs(
    sweep: Sweep,
    params: PlantParams,
    values: Iterable[float] | None = None,
    jerk: JerkEvaluation = DEFAULT_JERK,
    keep_trace: bool = False,
) -> list[PointSpec]:
    base = params_to_dict(params)
    specs = []
    if sweep.name == "compare":
        for syn in sweep.synchronizers:
            specs.append(
                PointSpec(
                    base,
                    syn,
                    sweep.run,
                    sweep.speed_difference_rpm,
                    sweep.shift_force_n,
                    sweep.overrides,
                    "traditional" if syn == "cone" else "spring-based",
                    0.0 if syn == "cone" else 1.0,
                    jerk,
                    keep_trace,
                )
            )
        return specs
    for v in tuple(values) if values is not None else sweep.values:
        check_sweep_value(sweep.swept, v)
        dw, force, ov = sweep.speed_difference_rpm, sweep.shift_force_n, list(sweep.overrides)
        if sweep.swept == "speed_difference_rpm":
            dw = v
        elif sweep.swept == "shift_force_n":
            force = v
        else:
            ov.append((sweep.swept, v))
        # validate the override now: a bad value is a one-line error, not a worker traceback
        with_overrides(params, dict(ov))
        specs.append(
            PointSpec(
                base,
                "spring",
                sweep.run,
                dw,
                force,
                tuple(ov),
                f"{v:g} {sweep.unit}",
                v,
                jerk,
                keep_trace,
            )
        )
    return specs


ROW_KEYS = (
    "t_s_s",
    "t_p_s",
    "jerk_max_m_s3",
    "jerk_engagement_max_m_s3",
    "work_j",
    "impact_speed_m_s",
    "friction_work_j",
)


# The tooth phase at engagement start is a condition the paper does not print; in a vehicle it
# is random. ``--phase-band N`` runs every point at N phases as well and reports each figure's
# [min, median, max] over them: the median is what a user should expect.
PHASE_PARAMETER = "sleeve.initial_phase_fraction"
PHASE_BAND_MAX = 64
BAND_KEYS = {"t_s_band_s": "t_s_s", "jerk_band_m_s3": "jerk_max_m_s3"}


def phase_fractions(n: int) -> tuple[float, ...]:
    """``n`` >= 2 initial tooth phases evenly over a half pitch: from the gap centre (0) to
    the tooth tip (1), fractions of ``sleeve.initial_phase_fraction``."""
    if not 2 <= n <= PHASE_BAND_MAX:
        raise ValueError(f"--phase-band must be within [2, {PHASE_BAND_MAX}], got {n}")
    return tuple(k / (n - 1) for k in range(n))


def at_phase(spec: PointSpec, fraction: float) -> PointSpec:
    """``spec`` at another initial tooth phase (no trace kept: the band needs figures)."""
    return dataclasses.replace(
        spec,
        overrides=(*spec.overrides, (PHASE_PARAMETER, fraction)),
        label=f"{spec.label} @ phase {fraction:.3g}",
        keep_trace=False,
    )


def band(values: Iterable[float]) -> list[float]:
    """[min, median, max] of the finite values (a run that never engaged: NaN); all NaN when
    none is finite."""
    finite = sorted(v for v in values if math.isfinite(v))
    if not finite:
        return [math.nan, math.nan, math.nan]
    return [finite[0], float(np.median(finite)), finite[-1]]


def result_rows(
    sweep: Sweep,
    results: Sequence[PointResult],
    phase_results: Sequence[Sequence[PointResult]] = (),
) -> list[dict[str, Any]]:
    """One row per point; with ``phase_results`` (each point's runs over the phase band) also
    ``phase_band_engaged`` (how many of them engaged) and the bands of :data:`BAND_KEYS`."""
    rows = []
    for i, r in enumerate(results):
        row: dict[str, Any] = {
            "experiment": sweep.name,
            "label": r.spec.label,
            "swept": sweep.swept,
            "value": r.spec.swept_value,
            "synchronizer": r.spec.synchronizer,
        }
        for k in ROW_KEYS:
            row[k] = r.metrics[k]
        row["engaged"] = r.metrics["engaged"]
        if phase_results:
            runs = phase_results[i]
            row["phase_band_phases"] = len(runs)
            row["phase_band_engaged"] = sum(bool(run.metrics["engaged"]) for run in runs)
            for key, metric in BAND_KEYS.items():
                row[key] = band(float(run.metrics[metric]) for run in runs)
        rows.append(row)
    return rows


@dataclass
class SweepOutcome:
    sweep: Sweep
    rows: list[dict[str, Any]] = field(default_factory=list)
    results: list[PointResult] = field(default_factory=list)


def run_sweep(
    name: str,
    params: PlantParams,
    values: Iterable[float] | None = None,
    workers: int | None = None,
    jerk: JerkEvaluation = DEFAULT_JERK,
    keep_traces: bool = False,
    progress: Callable[[int], None] | None = None,
    store: ResultStore | None = None,
    scheduler: str | None = None,
    phase_band: int | None = None,
) -> SweepOutcome:
    """The sweep's points (with ``phase_band`` N: each also at N initial tooth phases, all in
    one parallel run), their rows and results."""
    sweep = SWEEPS[name]
    specs = sweep_specs(sweep, params, values, jerk, keep_traces)
    fractions = phase_fractions(phase_band) if phase_band is not None else ()
    variants = [at_phase(spec, f) for spec in specs for f in fractions]
    every = map_points([*specs, *variants], workers, progress, store=store, scheduler=scheduler)
    results, rest = every[: len(specs)], every[len(specs) :]
    n = len(fractions)
    phase_results = [rest[i * n : (i + 1) * n] for i in range(len(specs))] if n else []
    return SweepOutcome(sweep, result_rows(sweep, results, phase_results), results)


def point_count(name: str, values: Sequence[float] | None, phase_band: int | None) -> int:
    """How many simulations ``run_sweep`` runs (for a progress bar)."""
    points = 2 if name == "compare" else len(values if values is not None else SWEEPS[name].values)
    return points * (1 + (phase_band or 0))
