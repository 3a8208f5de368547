"""Fit free plant parameters to a table of measured shift results (scipy.optimize).

The measured table is read by studies/measured.py (the paper's figures by default; a user's own
bench data in the same format works unchanged). Each row becomes one simulation point (rows with
equal conditions share one run); the residual of a row is the relative error
(model - measured) / measured. A run that fails to engage gives a residual of
``FAIL_RESIDUAL`` for its rows.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from plant_sim.metrics import DEFAULT_JERK, JerkEvaluation
from plant_sim.params import (
    ParameterError,
    PlantParams,
    check_value,
    params_to_dict,
    with_overrides,
)
from studies.experiments import at_phase, map_points
from studies.measured import DataError, MeasuredRow
from studies.phase_fit import ConditionKey, FittedPhase, condition_spec, fit_phases

FAIL_RESIDUAL = 2.0


@dataclass(frozen=True)
class FreeParameter:
    name: str  # section.field
    lower: float
    upper: float


DEFAULT_FREE: tuple[FreeParameter, ...] = (
    FreeParameter("sleeve.axial_damping_n_s_m", 20.0, 1500.0),
    FreeParameter("powertrain.tyre_damping_nm_s_rad", 20.0, 2000.0),
    FreeParameter("powertrain.half_shaft_stiffness_nm_rad", 3.0e3, 4.0e4),
    FreeParameter("sleeve.mass_kg", 0.3, 3.0),
)


def parse_free(spec: str) -> FreeParameter:
    """``section.field:lower:upper`` -> FreeParameter (bounds checked against the field rule)."""
    parts = spec.split(":")
    if len(parts) != 3:
        raise ParameterError(f"free parameter {spec!r} must be section.field:lower:upper")
    name = parts[0].strip()
    try:
        lo, hi = float(parts[1]), float(parts[2])
    except ValueError:
        raise ParameterError(
            f"{name}: bounds must be numbers, got {parts[1]!r}, {parts[2]!r}"
        ) from None
    check_value(name, lo)
    check_value(name, hi)
    if not lo < hi:
        raise ParameterError(f"{name}: lower bound must be < upper bound")
    return FreeParameter(name, lo, hi)


@dataclass
class CellReport:
    row: MeasuredRow
    model: float
    phase: FittedPhase | None = None
    """The initial tooth phase fitted for the row's condition (``--fit-phase``), if any."""

    @property
    def error(self) -> float:
        return (
            (self.model - self.row.value) / self.row.value
            if math.isfinite(self.model)
            else math.nan
        )


def evaluate(
    params: PlantParams,
    rows: Sequence[MeasuredRow],
    workers: int | None = None,
    jerk: JerkEvaluation = DEFAULT_JERK,
    scheduler: str | None = None,
    phases: Mapping[ConditionKey, FittedPhase] | None = None,
) -> list[CellReport]:
    """Simulate every distinct condition once and report each runnable row's model value
    (on a Dask cluster if ``scheduler`` is a scheduler address or "local"); a condition in
    ``phases`` runs at its fitted initial tooth phase."""
    phases = phases or {}
    runnable = [r for r in rows if r.runnable]
    keys: list[ConditionKey] = []
    for r in runnable:
        if r.condition_key() not in keys:
            keys.append(r.condition_key())
    base = params_to_dict(params)
    specs = []
    for k in keys:
        spec = condition_spec(base, k, jerk)
        specs.append(at_phase(spec, phases[k].fraction) if k in phases else spec)
    results = dict(zip(keys, map_points(specs, workers, scheduler=scheduler), strict=True))
    out = []
    for r in runnable:
        res = results[r.condition_key()]
        v = res.metrics[r.metric]
        out.append(
            CellReport(
                r,
                float(v) if isinstance(v, float | int) else math.nan,
                phases.get(r.condition_key()),
            )
        )
    return out


def residuals(cells: Sequence[CellReport], fit_only: bool = True) -> np.ndarray:
    return np.array(
        [
            c.error if math.isfinite(c.error) else FAIL_RESIDUAL
            for c in cells
            if c.row.fit or not fit_only
        ]
    )


@dataclass
class FitResult:
    params: PlantParams
    values: dict[str, float]
    cells: list[CellReport]
    cost_start: float
    cost_end: float
    evaluations: int


def fit(
    params: PlantParams,
    rows: Sequence[MeasuredRow],
    free: Sequence[FreeParameter] = DEFAULT_FREE,
    *,
    workers: int | None = None,
    max_evaluations: int = 60,
    jerk: JerkEvaluation = DEFAULT_JERK,
    log: Callable[[str], None] | None = None,
    method: str = "least_squares",
    scheduler: str | None = None,
    fit_phase: bool = False,
) -> FitResult:
    """Fit ``free`` parameters (log-scaled, bounded) to the fit rows, minimising the sum of
    squared relative errors: ``method`` "least_squares" (scipy trf, finite differences) or
    "nelder-mead" (derivative-free, more robust against contact-event discontinuities).
    ``fit_phase``: at every evaluation each engagement condition first gets the initial tooth
    phase that meets its measured t_s (:mod:`studies.phase_fit`), so the parameters are
    fitted to the other figures at those phases."""
    if method not in ("least_squares", "nelder-mead"):
        raise DataError(f"method must be least_squares or nelder-mead, got {method!r}")
    from scipy.optimize import least_squares

    fit_rows = [r for r in rows if r.fit and r.runnable]
    if not fit_rows:
        raise DataError("no runnable rows with fit=1 in the data")
    lo = np.log([f.lower for f in free])
    hi = np.log([f.upper for f in free])
    x0 = np.log([min(max(params.get(f.name), f.lower), f.upper) for f in free])
    n_eval = 0

    def with_x(x: np.ndarray) -> PlantParams:
        return with_overrides(
            params, {f.name: float(math.exp(v)) for f, v in zip(free, x, strict=True)}
        )

    def fun(x: np.ndarray) -> np.ndarray:
        nonlocal n_eval
        n_eval += 1
        candidate = with_x(x)
        phases = fit_phases(candidate, fit_rows, workers, jerk, scheduler) if fit_phase else None
        res = residuals(evaluate(candidate, fit_rows, workers, jerk, scheduler, phases))
        if log:
            vals = ", ".join(
                f"{f.name.split('.')[-1]}={math.exp(v):.4g}" for f, v in zip(free, x, strict=True)
            )
            log(f"  eval {n_eval:3d}: rms rel. error {np.sqrt(np.mean(res**2)):.4f}  [{vals}]")
        return res

    r0 = fun(x0)
    if method == "least_squares":
        sol = least_squares(
            fun,
            x0,
            bounds=(lo, hi),
            diff_step=0.05,
            max_nfev=max_evaluations,
            x_scale=1.0,
            method="trf",
        )
        x_try, cost_try = sol.x, float(np.sum(sol.fun**2))
    else:
        # derivative-free: the contact events make the cost piecewise smooth at best
        from scipy.optimize import minimize

        res = minimize(
            lambda x: float(np.sum(fun(x) ** 2)),
            x0,
            method="Nelder-Mead",
            bounds=list(zip(lo, hi, strict=True)),
            options={
                "maxfev": max_evaluations,
                "xatol": 1e-3,
                "fatol": 1e-5,
                "initial_simplex": _simplex(x0, lo, hi),
            },
        )
        x_try, cost_try = res.x, float(res.fun)
    x_best = x_try if cost_try <= float(np.sum(r0**2)) else x0
    best = with_x(x_best)
    phases = fit_phases(best, rows, workers, jerk, scheduler) if fit_phase else None
    cells = evaluate(best, rows, workers, jerk, scheduler, phases)
    return FitResult(
        best,
        {f.name: float(math.exp(v)) for f, v in zip(free, x_best, strict=True)},
        cells,
        float(np.sqrt(np.mean(r0**2))),
        float(np.sqrt(np.mean(residuals(cells) ** 2))),
        n_eval,
    )


def _simplex(x0: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Initial simplex: each vertex moves one log-parameter by 15 % of its bound range."""
    pts = [x0.copy()]
    for i in range(len(x0)):
        p = x0.copy()
        step = 0.15 * (hi[i] - lo[i])
        p[i] = p[i] + step if p[i] + step <= hi[i] else p[i] - step
        pts.append(p)
    return np.array(pts)


def format_report(cells: Sequence[CellReport], rows: Sequence[MeasuredRow]) -> str:
    lines = [
        f"  {'table':5} {'sync':6} {'run':11} {'dw rpm':>6} {'F N':>5} {'overrides':34} "
        f"{'metric':14} {'measured':>9} {'model':>9} {'error':>8} fit"
        + (f" {'phase':>7}" if any(c.phase for c in cells) else "")
    ]
    for c in cells:
        r = c.row
        ov = ";".join(f"{k.split('.')[-1]}={v:g}" for k, v in r.overrides)
        model = f"{c.model:9.4f}" if math.isfinite(c.model) else "   failed"
        err = f"{100 * c.error:+7.1f}%" if math.isfinite(c.error) else "     n/a"
        phase = ""
        if c.phase is not None:
            phase = f" {c.phase.fraction:7.3f} fitted" + ("" if c.phase.bracketed else ", nearest")
        lines.append(
            f"  {r.table:5} {r.synchronizer:6} {r.run:11} {r.speed_difference_rpm:6g} "
            f"{r.shift_force_n:5g} {ov:34} {r.metric:14} {r.value:9.4f} {model} {err} "
            f"{'yes' if r.fit else 'no'}{phase}"
        )
    if any(c.phase for c in cells):
        lines.append(
            "  phase: the initial tooth phase (sleeve.initial_phase_fraction, 0 gap centre, 1 "
            "tooth tip) fitted as a condition of the row from its t_s, not a parameter; "
            "'nearest': no phase reaches the measured t_s"
        )
    skipped = [r for r in rows if not r.runnable]
    if skipped:
        lines.append(
            f"  ({len(skipped)} rows not runnable here: "
            f"{', '.join(sorted({r.run for r in skipped}))})"
        )
    errs = [abs(c.error) for c in cells if c.row.fit and math.isfinite(c.error)]
    if errs:
        within = sum(e <= 0.2 for e in errs)
        lines.append(
            f"  fit rows: {within}/{len(errs)} within +-20 %, max |error| "
            f"{100 * max(errs):.1f} %, rms {100 * math.sqrt(np.mean(np.square(errs))):.1f} %"
        )
    return "\n".join(lines)
