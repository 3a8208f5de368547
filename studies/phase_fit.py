"""The initial tooth phase of each measured engagement, fitted as a declared condition.

Where the sleeve's teeth stand against the gaps when an engagement starts is not printed in
the paper; in its Section 4 runs (torque restoration abandoned, so whole shifts) it was what
the disengagement and speed control left, different in every row. So it is a *condition* of
a row, like its speed difference, not a parameter of the plant: fitted per row from the row's
measured t_s, reported per row and labelled as fitted, never written into a parameter set.
A row that declares the phase in its overrides keeps it.

The search: t_s at ``SAMPLES`` phases across a half pitch; of the phase intervals over which
the model's t_s crosses the measured one, the one nearest the parameter set's own phase;
then ``REFINEMENTS`` bisections of it. Every round runs all rows' points in one parallel
map; a run that never engages counts as longer than any t_s. Where no phase reaches the
measured t_s, the sampled phase nearest to it, marked not bracketed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from plant_sim.metrics import DEFAULT_JERK, JerkEvaluation
from plant_sim.params import PlantParams, params_to_dict
from studies.experiments import PHASE_PARAMETER, PointSpec, at_phase, map_points

if TYPE_CHECKING:
    from studies.measured import MeasuredRow

SAMPLES = 17
REFINEMENTS = 10

ConditionKey = tuple[Any, ...]
"""(synchronizer, run, speed_difference_rpm, shift_force_n, overrides): what a measured row's
figure was measured at (MeasuredRow.condition_key)."""


def condition_spec(
    params: dict[str, dict[str, Any]], key: ConditionKey, jerk: JerkEvaluation
) -> PointSpec:
    """The point that runs ``params`` at the condition ``key``."""
    synchronizer, run, speed_difference_rpm, shift_force_n, overrides = key
    return PointSpec(
        params, synchronizer, run, speed_difference_rpm, shift_force_n, overrides, jerk=jerk
    )


@dataclass(frozen=True)
class FittedPhase:
    fraction: float
    """``sleeve.initial_phase_fraction`` of the condition (0 gap centre, 1 tooth tip)."""
    bracketed: bool
    """True: the model's t_s crosses the measured one there; False: the nearest sample."""


def phase_rows(rows: Sequence[MeasuredRow]) -> dict[ConditionKey, float]:
    """The measured t_s of each engagement condition whose phase is to be fitted."""
    targets: dict[ConditionKey, float] = {}
    for row in rows:
        declared = any(name == PHASE_PARAMETER for name, _ in row.overrides)
        if row.runnable and row.run == "engagement" and row.metric == "t_s_s" and not declared:
            targets.setdefault(row.condition_key(), row.value)
    return targets


def fit_phases(
    params: PlantParams,
    rows: Sequence[MeasuredRow],
    workers: int | None = None,
    jerk: JerkEvaluation = DEFAULT_JERK,
    scheduler: str | None = None,
) -> dict[ConditionKey, FittedPhase]:
    """Per engagement condition with a measured t_s: the phase at which the model meets it."""
    targets = phase_rows(rows)
    if not targets:
        return {}
    base = params_to_dict(params)

    def errors(points: list[tuple[ConditionKey, float]]) -> list[float]:
        specs = [at_phase(condition_spec(base, key, jerk), fraction) for key, fraction in points]
        results = map_points(specs, workers, scheduler=scheduler)
        out = []
        for (key, _), result in zip(points, results, strict=True):
            t_s = float(result.metrics["t_s_s"])
            # a run that never engaged took longer than any measured t_s
            out.append(t_s - targets[key] if math.isfinite(t_s) else math.inf)
        return out

    keys = list(targets)
    grid = [k / (SAMPLES - 1) for k in range(SAMPLES)]
    sampled = errors([(key, f) for key in keys for f in grid])
    own = params.sleeve.initial_phase_fraction
    brackets: dict[ConditionKey, tuple[float, float, float]] = {}
    fitted: dict[ConditionKey, FittedPhase] = {}
    for i, key in enumerate(keys):
        err = sampled[i * SAMPLES : (i + 1) * SAMPLES]
        crossings = [k for k in range(SAMPLES - 1) if (err[k] <= 0) != (err[k + 1] <= 0)]
        if crossings:
            k = min(crossings, key=lambda k: abs((grid[k] + grid[k + 1]) / 2 - own))
            brackets[key] = (grid[k], grid[k + 1], err[k])
        else:
            nearest = min(range(SAMPLES), key=lambda k: abs(err[k]))
            fitted[key] = FittedPhase(grid[nearest], False)
    for _ in range(REFINEMENTS):
        if not brackets:
            break
        mids = [(key, (lo + hi) / 2) for key, (lo, hi, _) in brackets.items()]
        for (key, mid), err_mid in zip(mids, errors(mids), strict=True):
            lo, hi, err_lo = brackets[key]
            if (err_mid <= 0) == (err_lo <= 0):
                brackets[key] = (mid, hi, err_mid)
            else:
                brackets[key] = (lo, mid, err_lo)
    for key, (lo, hi, _) in brackets.items():
        fitted[key] = FittedPhase((lo + hi) / 2, True)
    return fitted
