"""``plant-sim tune STRATEGY``: robust tuning of a shift-force strategy over a distribution of
conditions, not one nominal point.

The strategy's parameters are searched by :func:`scipy.optimize.differential_evolution` over
bounded, mostly log-scaled ranges. It needs no gradients, and the KPIs jump with the tooth phase
and stage transitions, so a local or gradient method would stall. It evaluates a whole
population per generation, which maps onto the parallel runner: local processes, or a Dask
cluster with ``--scheduler``. Every candidate runs on the same set of conditions, sampled once
by Latin hypercube from :data:`CONDITION_RANGES`. Each run is one Section 5 engagement,
:func:`studies.controllers.run_controller_engagement`, with the TCU's own strategy code.

Objective, to minimise (``objective_terms``), a weighted mean over the conditions:

    jerk(candidate) / jerk(fuzzy dual-loop PI, shipped gains)
    + 20 * max(0, t_e(candidate) / t_e(reference) - 1)
    + 10 * (1 if not engaged)

where t_e is the time from the first force command to the engaged position: t_s plus the time
spent leaving the neutral band, so a candidate cannot shorten its t_s with a slow start.

The conditions (``objective_points``) are the random ones, equally weighted, each timed against
the fuzzy controller (less jerk than the paper's best controller, and no slower than it), and
the nominal point (30 rpm, the shipped plant), carrying ``--nominal-share`` of the objective
(default 0.5) and timed against constant force (the issue's target there: no slower than
constant force). Below 1 means less jerk than the fuzzy controller on average at those
engaging times. The references run on the same conditions. A condition that does not engage
counts a jerk ratio of 3 and a lateness of 1 besides the penalty (33 in all).

With ``--results FILE`` every finished shift is stored as it arrives, keyed by its parameters
and condition (:mod:`studies.sweep_store`). The search is seeded and deterministic, so
rerunning an interrupted tuning with the same file recomputes nothing it already ran.

The result is written as a complete TCU calibration TOML (``--write``), with
``strategy.engage`` set to the tuned strategy; ``tcu run`` / ``tcu demo --config`` load it
unchanged.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can_io.codec
import cosim.offline
import tcu
import tcu.control
from can_io.codec import DEFAULT_DBC_PATH
from plant_sim.params import (
    PlantParams,
    params_from_dict,
    params_to_dict,
    with_overrides,
)
from studies.controllers import run_controller_engagement
from studies.runner import run_missing
from studies.sweep_store import ResultStore, code_fingerprint
from studies.tune_space import engaging_with, gains_of_calibration, searched, with_gains
from tcu.config import TcuConfig, config_from_mapping

# The distribution of conditions. Speed difference from 25 rpm (below it the shipped model's
# spring synchronizer butts, docs/model.md) to 60 rpm (the TCU's 45 rpm residual plus margin);
# EM inertia over Table 5; stiffness around Table 10's 50 N*m/rad; sleeve mass +-20 % of the
# shipped 1.4 kg; chamfer friction (ring and dog alike) over lubricated steel; the sleeve
# tooth's phase to the gaps when the stroke starts, which no TCU controls (a fraction of half a
# pitch from a gap centre; the ends, a tooth centred on a gap or midway between two, are the
# special cases left out).
CONDITION_RANGES: dict[str, tuple[float, float]] = {
    "speed_difference_rpm": (25.0, 60.0),
    "powertrain.em_inertia_kg_m2": (0.13, 0.17),
    "spring.spring_stiffness_nm_rad": (40.0, 60.0),
    "sleeve.mass_kg": (1.12, 1.68),
    "chamfer_friction": (0.05, 0.11),
    "sleeve.initial_phase_fraction": (0.1, 0.9),
}


NOMINAL_CONDITION: dict[str, float] = {"speed_difference_rpm": 30.0}
LATENESS_PENALTY = 20.0
# the nominal point's share of the objective: as much as all the random conditions together, so
# the tuning keeps to constant force's engaging time there and the distribution still decides
# how the force is shaped elsewhere
NOMINAL_SHARE = 0.5
NOT_ENGAGED_PENALTY = 10.0


def sample_conditions(count: int, seed: int) -> list[dict[str, float]]:
    """``count`` conditions by Latin hypercube over :data:`CONDITION_RANGES`."""
    from scipy.stats import qmc

    names = list(CONDITION_RANGES)
    unit = qmc.LatinHypercube(d=len(names), seed=seed).random(count)
    return [
        {
            n: float(CONDITION_RANGES[n][0] + u * (CONDITION_RANGES[n][1] - CONDITION_RANGES[n][0]))
            for n, u in zip(names, row, strict=True)
        }
        for row in unit
    ]


def condition_params(params: PlantParams, condition: dict[str, float]) -> PlantParams:
    overrides = {k: v for k, v in condition.items() if "." in k}
    if "chamfer_friction" in condition:
        mu = condition["chamfer_friction"]
        overrides["sleeve.ring_chamfer_friction"] = mu
        overrides["sleeve.dog_chamfer_friction"] = mu
    return with_overrides(params, overrides) if overrides else params


# besides the plant's sources, the code of the closed loop decides a shift's result
_CONTROL_SOURCES = tuple(
    str(path)
    for path in (
        Path(__file__).with_name("controllers.py"),
        Path(cosim.offline.__file__),  # on_the_bus: what the strategy sees
        Path(can_io.codec.__file__),
        DEFAULT_DBC_PATH,  # the signal resolutions
        *sorted(Path(tcu.__file__).parent.glob("config*.py")),  # the calibration, its sections
        *sorted(Path(tcu.control.__file__).parent.glob("*.py")),
    )
)


@dataclass(frozen=True)
class ShiftPoint:
    """One engagement: plant parameters and TCU calibration (as dicts, picklable), strategy,
    condition."""

    params: dict[str, Any]
    calibration: dict[str, Any]
    strategy: str
    condition: tuple[tuple[str, float], ...]

    def key(self) -> str:
        text = json.dumps(
            {
                "kind": "controller-engagement",
                "code": code_fingerprint(_CONTROL_SOURCES),
                "params": self.params,
                "calibration": self.calibration,
                "strategy": self.strategy,
                "condition": [list(c) for c in self.condition],
            },
            sort_keys=True,
            separators=(",", ":"),
        )
        return hashlib.sha256(text.encode()).hexdigest()[:24]


def run_shift_point(point: ShiftPoint) -> dict[str, Any]:
    condition = dict(point.condition)
    params = condition_params(params_from_dict(point.params), condition)
    calibration = config_from_mapping(point.calibration)
    run = run_controller_engagement(
        point.strategy,
        params,
        calibration,
        speed_difference_rpm=condition.get("speed_difference_rpm", 30.0),
    )
    return {**run.metrics.as_dict(), "command_to_engaged_s": run.command_to_engaged_s}


class Evaluator:
    """Runs shift points in parallel, through the results store when there is one."""

    def __init__(
        self,
        workers: int,
        scheduler: str | None = None,
        store: ResultStore | None = None,
        progress: Callable[[int], None] | None = None,
    ) -> None:
        self.workers = workers
        self.scheduler = scheduler
        self.store = store
        self.progress = progress
        self.ran = 0
        self._pool: Any = None

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)

    def run(self, points: Sequence[ShiftPoint]) -> list[dict[str, Any]]:
        store = self.store
        keys = [p.key() for p in points]

        def reuse(i: int) -> dict[str, Any] | None:
            if store is None or keys[i] not in store:
                return None
            return dict(store.metrics[keys[i]])

        def on_new(i: int, metrics: dict[str, Any]) -> None:
            self.ran += 1
            if store is not None:
                store.add(keys[i], points[i].strategy, metrics)
            if self.progress:
                self.progress(1)

        if self._pool is None and not self.scheduler and self.workers > 1 and len(points) > 1:
            from concurrent.futures import ProcessPoolExecutor

            self._pool = ProcessPoolExecutor(max_workers=self.workers)  # kept for all batches
        results: list[dict[str, Any]] = run_missing(
            run_shift_point,
            points,
            reuse,
            on_new,
            workers=self.workers,
            scheduler=self.scheduler,
            executor=self._pool,
        )
        return results


def _ratio_or(value: float, reference: float, fallback: float) -> float:
    if math.isfinite(value) and math.isfinite(reference) and reference > 0:
        return value / reference
    return fallback


def objective_terms(
    runs: Sequence[dict[str, Any]],
    fuzzy: Sequence[dict[str, Any]],
    time_reference: Sequence[dict[str, Any]],
    weights: Sequence[float] | None = None,
) -> dict[str, float]:
    """The objective (module docstring) and its parts: ``runs[i]``'s jerk against ``fuzzy[i]``'s,
    its t_e against ``time_reference[i]``'s, weighted by ``weights[i]`` (equal by default)."""
    jerk_terms, late_terms, missed = [], [], []
    for run, f, ref in zip(runs, fuzzy, time_reference, strict=True):
        if not run.get("engaged"):
            missed.append(1.0)
            jerk_terms.append(3.0)
            late_terms.append(1.0)
            continue
        missed.append(0.0)
        jerk_terms.append(_ratio_or(run["jerk_max_m_s3"], f["jerk_max_m_s3"], 3.0))
        late = _ratio_or(run["command_to_engaged_s"], ref["command_to_engaged_s"], 2.0)
        late_terms.append(max(0.0, late - 1.0))
    w = [1.0] * len(jerk_terms) if weights is None else [float(x) for x in weights]
    if len(w) != len(jerk_terms):
        raise ValueError(f"{len(w)} weights for {len(jerk_terms)} runs")
    total = sum(w) or 1.0

    def mean(terms: list[float]) -> float:
        return sum(x * y for x, y in zip(w, terms, strict=True)) / total

    jerk_ratio, lateness, not_engaged = mean(jerk_terms), mean(late_terms), mean(missed)
    return {
        "objective": jerk_ratio + LATENESS_PENALTY * lateness + NOT_ENGAGED_PENALTY * not_engaged,
        "jerk_ratio": jerk_ratio,
        "lateness": lateness,
        "not_engaged": not_engaged,
    }


def objective_points(
    conditions: Sequence[dict[str, float]], nominal_share: float
) -> tuple[list[dict[str, float]], list[float], list[str]]:
    """The conditions the objective averages over, their weights, and each one's time
    reference ("constant" or "fuzzy"): the nominal point first, carrying ``nominal_share`` of
    the objective and timed against constant force, then the random ``conditions`` with equal
    weights, timed against the fuzzy controller. ``nominal_share`` 0 leaves the nominal point
    out."""
    if not 0.0 <= nominal_share < 1.0:
        raise ValueError(f"nominal share must be in [0, 1), got {nominal_share}")
    points = list(conditions)
    weights = [1.0] * len(points)
    references = ["fuzzy"] * len(points)
    if nominal_share > 0.0:
        points.insert(0, dict(NOMINAL_CONDITION))
        weights.insert(0, nominal_share * len(conditions) / (1.0 - nominal_share))
        references.insert(0, "constant")
    return points, weights, references


@dataclass
class TuningResult:
    strategy: str
    gains: dict[str, float]
    calibration: TcuConfig
    objective: dict[str, float]
    start_objective: dict[str, float]
    history: list[float]  # best objective after each generation
    evaluations: int
    shifts_run: int
    elapsed_s: float


def compare(
    candidates: dict[str, tuple[str, TcuConfig]],
    params: PlantParams,
    evaluator: Evaluator,
    conditions: Sequence[dict[str, float]],
) -> dict[str, list[dict[str, Any]]]:
    """Each named (strategy, calibration) on every condition."""
    params_dict = params_to_dict(params)
    conds = [tuple(sorted(c.items())) for c in conditions]
    points, names = [], []
    for label, (strategy, calibration) in candidates.items():
        cal = dataclasses.asdict(calibration)
        points += [ShiftPoint(params_dict, cal, strategy, c) for c in conds]
        names.append(label)
    runs = evaluator.run(points)
    return {label: runs[i * len(conds) : (i + 1) * len(conds)] for i, label in enumerate(names)}


def tune(
    strategy: str,
    params: PlantParams,
    base: TcuConfig,
    evaluator: Evaluator,
    *,
    conditions: Sequence[dict[str, float]],
    nominal_share: float = NOMINAL_SHARE,
    generations: int = 12,
    population: int = 6,
    seed: int = 1,
    log: Callable[[str], None] = lambda s: None,
) -> TuningResult:
    """Differential evolution of ``strategy``'s gains over ``conditions`` and the nominal point
    (:func:`objective_points`)."""
    from scipy.optimize import differential_evolution

    _, bounds = searched(strategy, base)
    names = list(bounds)
    points, weights, time_references = objective_points(conditions, nominal_share)

    def runs_of(candidates: dict[str, tuple[str, TcuConfig]]) -> dict[str, list[dict[str, Any]]]:
        return compare(candidates, params, evaluator, points)

    started = time.perf_counter()
    reference = runs_of({"fuzzy": ("fuzzy-dual-pi", base), "constant": ("constant", base)})
    fuzzy = reference["fuzzy"]
    timed = [reference[name][i] for i, name in enumerate(time_references)]

    def objective_of(runs: list[dict[str, Any]]) -> dict[str, float]:
        return objective_terms(runs, fuzzy, timed, weights)

    def gains_of(unit_vector: Sequence[float]) -> dict[str, float]:
        return {n: bounds[n].at(float(u)) for n, u in zip(names, unit_vector, strict=True)}

    def calibration_of(unit_vector: Sequence[float]) -> TcuConfig:
        return with_gains(base, strategy, gains_of(unit_vector))

    def batch(_: Any, population_units: Any) -> list[float]:
        # one parallel batch: every candidate of the generation on every condition
        candidates = {
            str(i): (strategy, calibration_of(list(v))) for i, v in enumerate(population_units)
        }
        runs = runs_of(candidates)
        return [objective_of(runs[label])["objective"] for label in candidates]

    start = objective_of(runs_of({"start": (strategy, base)})["start"])
    log(f"  start ({strategy}, calibration gains): objective {start['objective']:.4f}")
    history: list[float] = []

    def report(intermediate_result: Any) -> None:
        history.append(float(intermediate_result.fun))
        log(f"  generation {len(history)}: best objective {history[-1]:.4f}")

    found = differential_evolution(
        lambda v: batch(None, [v])[0],
        [(0.0, 1.0)] * len(names),
        maxiter=generations,
        popsize=population,
        seed=seed,
        polish=False,
        updating="deferred",
        workers=batch,
        callback=report,
        init="latinhypercube",
        tol=0.0,
    )
    gains = gains_of(found.x)
    tuned = engaging_with(with_gains(base, strategy, gains), strategy)
    best = objective_of(runs_of({"tuned": (strategy, tuned)})["tuned"])
    if best["objective"] > start["objective"]:  # never hand back worse than the start
        tuned = engaging_with(base, strategy)
        gains = gains_of_calibration(base, strategy)
        best = start
    return TuningResult(
        strategy,
        gains,
        tuned,
        best,
        start,
        history,
        int(found.nfev),
        evaluator.ran,
        time.perf_counter() - started,
    )
