"""``plant-sim tune STRATEGY``: robust tuning of a shift-force strategy over a distribution of
conditions, not one nominal point.

The strategy's parameters are searched by :func:`scipy.optimize.differential_evolution` over
bounded, mostly log-scaled ranges. It needs no gradients, and the KPIs jump with the tooth phase
and stage transitions, so a local or gradient method would stall. It evaluates a whole
population per generation, which maps onto the parallel runner: local processes, or a Dask
cluster with ``--scheduler``. Every candidate runs on the same set of conditions, sampled once
by Latin hypercube from :data:`CONDITION_RANGES`. Each run is one Section 5 engagement,
:func:`cosim.controllers.run_controller_engagement`, with the TCU's own strategy code.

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
and condition (:mod:`plant_sim.sweep_store`). The search is seeded and deterministic, so
rerunning an interrupted tuning with the same file recomputes nothing it already ran.

The result is written as a complete TCU calibration TOML (``--write``), with
``strategy.engage`` set to the tuned strategy; ``tcu run`` / ``tcu demo --config`` load it
unchanged.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from can_io.codec import DEFAULT_DBC_PATH
from cosim.controllers import run_controller_engagement
from plant_sim.cluster import add_scheduler_argument, scheduler_of
from plant_sim.params import (
    ParameterError,
    PlantParams,
    load_params,
    params_from_dict,
    params_to_dict,
    with_overrides,
)
from plant_sim.runner import Range, run_missing
from plant_sim.sweep_store import ResultStore, StoreError, code_fingerprint
from tcu.config import STRATEGY_NAMES, TcuConfig, TcuConfigError, config_from_mapping, load_config


def _log_range(lo: float, hi: float, log: bool = True) -> Range:
    """A searched gain's range, log-scaled unless ``log=False``."""
    return Range(lo, hi, log)


# Searched parameters per strategy: the calibration section and field, with bounds inside the
# calibration's own ranges (tcu/config.py).
_DUAL = {
    "outer_kp_m_s_per_mm": _log_range(0.005, 2.0),
    "outer_ki_m_s_per_mm_s": _log_range(1e-4, 1.0),
    "inner_kp_n_per_m_s": _log_range(100.0, 20000.0),
    "inner_ki_n_per_m": _log_range(1e-3, 1000.0),
    "velocity_limit_m_s": _log_range(0.05, 1.5),
}
TUNABLE: dict[str, tuple[str, dict[str, Range]]] = {
    "constant": ("constant", {"force_n": Range(50.0, 300.0)}),
    "pi-position": (
        "pi_position",
        {"kp_n_per_mm": _log_range(5.0, 1000.0), "ki_n_per_mm_s": _log_range(1e-3, 100.0)},
    ),
    "dual-pi": ("dual_pi", dict(_DUAL)),
    # the forces at the calibration's breakpoints, each from 0 to the force limit (searched())
    "force-profile": ("force_profile", {}),
    "fuzzy-dual-pi": (
        "fuzzy_dual_pi",
        {
            "outer_kp0_m_s_per_mm": _log_range(0.005, 2.0),
            "outer_ki0_m_s_per_mm_s": _log_range(1e-4, 1.0),
            "inner_kp_n_per_m_s": _log_range(100.0, 20000.0),
            "inner_ki_n_per_m": _log_range(1e-3, 1000.0),
            "velocity_limit_m_s": _log_range(0.05, 1.5),
            "ke_per_mm": _log_range(0.05, 3.0),
            "kec_per_mm_s": _log_range(1e-3, 0.2),
            "kup_m_s_per_mm": _log_range(1e-3, 0.5),
            "kui_m_s_per_mm_s": _log_range(1e-5, 0.01),
        },
    ),
}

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


def searched(strategy: str, base: TcuConfig) -> tuple[str, dict[str, Range]]:
    """The calibration section and the searched parameters of ``strategy``: :data:`TUNABLE`'s
    gains, or for ``force-profile`` one force per breakpoint of ``base``'s profile, named
    ``force_n[i]``, linear over [0, limits.shift_force_max_n]; the breakpoints stay."""
    section, bounds = TUNABLE[strategy]
    if strategy == "force-profile":
        limit_n = base.limits.shift_force_max_n
        count = len(base.strategy.force_profile.travel_mm)
        bounds = {f"force_n[{i}]": Range(0.0, limit_n) for i in range(count)}
    return section, bounds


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


def engaging_with(calibration: TcuConfig, strategy: str) -> TcuConfig:
    """``calibration`` with ``strategy.engage = strategy``."""
    return dataclasses.replace(
        calibration, strategy=dataclasses.replace(calibration.strategy, engage=strategy)
    )


def with_gains(calibration: TcuConfig, strategy: str, gains: dict[str, float]) -> TcuConfig:
    """``calibration`` with ``gains`` in the strategy's section (validated: TcuConfigError).
    A name ``field[i]`` sets element i of a list field."""
    document = dataclasses.asdict(calibration)
    section, _ = TUNABLE[strategy]
    table = document["strategy"][section]
    for name, value in gains.items():
        field_name, index = _element(name)
        if index is None:
            table[field_name] = value
        else:
            table[field_name] = [*table[field_name]]
            table[field_name][index] = value
    return config_from_mapping(document)


def _element(name: str) -> tuple[str, int | None]:
    """``"force_n[3]"`` -> ``("force_n", 3)``; a plain field name -> ``(name, None)``."""
    if name.endswith("]"):
        field_name, index = name[:-1].split("[")
        return field_name, int(index)
    return name, None


_ROOT = Path(__file__).resolve().parent.parent
# besides the plant's sources, the code of the closed loop decides a shift's result
_CONTROL_SOURCES = tuple(
    str(path)
    for path in (
        Path(__file__).with_name("controllers.py"),
        Path(__file__).with_name("offline.py"),  # on_the_bus: what the strategy sees
        _ROOT / "can_io" / "codec.py",
        DEFAULT_DBC_PATH,  # the signal resolutions
        _ROOT / "tcu" / "config.py",
        *sorted((_ROOT / "tcu" / "control").glob("*.py")),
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


def gains_of_calibration(calibration: TcuConfig, strategy: str) -> dict[str, float]:
    """The searched parameters' values in ``calibration`` (names as :func:`searched`)."""
    section, bounds = searched(strategy, calibration)
    table = getattr(calibration.strategy, section)
    gains = {}
    for name in bounds:
        field_name, index = _element(name)
        value = getattr(table, field_name)
        gains[name] = float(value if index is None else value[index])
    return gains


def p95_jerk(runs: Sequence[dict[str, Any]]) -> float:
    """95th percentile of max |jerk| over ``runs``, a missed engagement counted as the worst
    (infinite) jerk: a controller cannot buy a low percentile by not engaging."""
    values = sorted(
        float(r["jerk_max_m_s3"])
        if r.get("engaged") and math.isfinite(r.get("jerk_max_m_s3", math.nan))
        else math.inf
        for r in runs
    )
    if not values:
        return math.nan
    # linear interpolation between order statistics (numpy's default), written out so an
    # infinite neighbour gives inf rather than inf - inf = nan
    position = 0.95 * (len(values) - 1)
    low, frac = int(position), position - int(position)
    if frac == 0.0 or values[low + 1] == values[low]:
        return values[low]
    return values[low] + frac * (values[low + 1] - values[low])


def acceptance_runs(
    strategy: str,
    tuned: TcuConfig,
    base: TcuConfig,
    params: PlantParams,
    evaluator: Evaluator,
    *,
    validate: int,
    seed: int,
) -> tuple[dict[str, list[dict[str, Any]]], dict[str, list[dict[str, Any]]]]:
    """The runs :func:`acceptance_report` reads: tuned, fuzzy and constant force (``base``'s
    gains) at the nominal point; tuned and fuzzy on ``validate`` random conditions drawn with
    seed ``seed + 1000`` (none and empty lists if ``validate`` is 0)."""
    nominal = compare(
        {
            "tuned": (strategy, tuned),
            "fuzzy": ("fuzzy-dual-pi", base),
            "constant": ("constant", base),
        },
        params,
        evaluator,
        [NOMINAL_CONDITION],
    )
    validation: dict[str, list[dict[str, Any]]] = {k: [] for k in nominal}
    if validate:
        validation = compare(
            {"tuned": (strategy, tuned), "fuzzy": ("fuzzy-dual-pi", base)},
            params,
            evaluator,
            sample_conditions(validate, seed + 1000),
        )
    return nominal, validation


def acceptance_report(
    nominal: dict[str, list[dict[str, Any]]], validation: dict[str, list[dict[str, Any]]]
) -> dict[str, Any]:
    """The issue's acceptance figures; the validation ones only if ``validation`` has runs."""
    tuned, fuzzy, constant = (nominal[k][0] for k in ("tuned", "fuzzy", "constant"))
    report: dict[str, Any] = {
        "nominal": {
            k: {
                m: nominal[k][0].get(m)
                for m in ("t_s_s", "command_to_engaged_s", "jerk_max_m_s3", "work_j", "engaged")
            }
            for k in nominal
        },
        "nominal_jerk_ratio_to_fuzzy": tuned["jerk_max_m_s3"] / fuzzy["jerk_max_m_s3"],
        "nominal_jerk_at_most_0.85_fuzzy": tuned["jerk_max_m_s3"] <= 0.85 * fuzzy["jerk_max_m_s3"],
        # t_s as the paper defines it, and the time from the command, which a slow start in
        # the neutral band cannot shorten
        "nominal_t_s_at_most_constant": tuned["t_s_s"] <= constant["t_s_s"]
        and tuned["command_to_engaged_s"] <= constant["command_to_engaged_s"],
        "validation_conditions": len(validation["tuned"]),
    }
    if validation["tuned"]:
        p95 = {k: p95_jerk(v) for k, v in validation.items()}
        report["validation_engaged"] = {
            k: sum(bool(r.get("engaged")) for r in v) for k, v in validation.items()
        }
        report["validation_p95_jerk"] = p95
        # the offline loop waits up to 0.6 s; the TCU's sequencer gives an engagement
        # sequencer.engage_budget_s (0.5 s by default), so a slow one matters beyond its jerk
        report["validation_slowest_engagement_s"] = {
            k: max(
                (
                    float(r["command_to_engaged_s"])
                    for r in v
                    if r.get("engaged") and math.isfinite(r.get("command_to_engaged_s", math.nan))
                ),
                default=math.nan,
            )
            for k, v in validation.items()
        }
        report["validation_p95_jerk_below_fuzzy"] = p95["tuned"] < p95["fuzzy"]
    return report


def _writable(path: Path) -> bool:
    if path.is_dir():
        return False
    if path.exists():
        return os.access(path, os.W_OK)
    parent = path.parent if str(path.parent) else Path(".")
    return parent.is_dir() and os.access(parent, os.W_OK)


def write_calibration(calibration: TcuConfig, path: Path, header: str) -> None:
    import tomli_w

    text = tomli_w.dumps(dataclasses.asdict(calibration))
    path.write_text("".join(f"# {line}\n" for line in header.splitlines()) + text)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("strategy", choices=STRATEGY_NAMES, help="the strategy to tune")
    parser.add_argument(
        "--params",
        type=Path,
        help="plant parameter TOML: the keys it sets, over the shipped set (default: the "
        "shipped set)",
    )
    parser.add_argument(
        "--tcu-config", type=Path, help="TCU calibration to start from (default: Table 9 gains)"
    )
    parser.add_argument(
        "--conditions",
        type=int,
        default=12,
        help="random conditions per candidate, besides the nominal point (default 12)",
    )
    parser.add_argument(
        "--generations", type=int, default=12, help="differential-evolution generations (12)"
    )
    parser.add_argument(
        "--population",
        type=int,
        default=6,
        help="population per searched parameter (scipy's popsize, default 6)",
    )
    parser.add_argument(
        "--nominal-share",
        type=float,
        default=NOMINAL_SHARE,
        help="the nominal point's share of the objective, in [0, 1) "
        f"(default {NOMINAL_SHARE}; 0: the random conditions alone)",
    )
    parser.add_argument("--seed", type=int, default=1, help="seed of search and conditions")
    parser.add_argument(
        "--validate",
        type=int,
        default=200,
        help="random conditions for the robustness check afterwards (default 200; 0: skip it, "
        "the nominal comparison is still reported)",
    )
    parser.add_argument("--write", type=Path, help="write the tuned TCU calibration TOML here")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    parser.add_argument(
        "--out",
        type=Path,
        metavar="DIR",
        help="write the report JSON, the validation runs as CSV and plots (convergence, "
        "jerk and t_s over the validation conditions)",
    )
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    parser.add_argument(
        "--results",
        type=Path,
        metavar="FILE",
        help="store every shift as it finishes; rerunning with the same file resumes",
    )
    add_scheduler_argument(parser, "the shifts")
    parser.add_argument("--no-progress", action="store_true")


def run(args: argparse.Namespace) -> int:
    from plant_sim.cli import UserError
    from plant_sim.cluster import ClusterError

    for flag in ("conditions", "generations", "population"):
        if getattr(args, flag) < 1:
            raise UserError(f"--{flag} must be >= 1")
    if args.validate < 0 or (args.workers is not None and args.workers < 1):
        raise UserError("--validate must be >= 0 and --workers >= 1")
    if args.seed < 0:
        raise UserError("--seed must be >= 0")
    if not 0.0 <= args.nominal_share < 1.0:  # also refuses nan
        raise UserError(f"--nominal-share must be in [0, 1), got {args.nominal_share}")
    # a long run must not end in an unwritable output: check both before it starts
    if args.write is not None and not _writable(args.write):
        raise UserError(f"cannot write {args.write} (missing directory or no permission)")
    if args.out is not None:
        try:
            args.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create --out {args.out}: {exc.strerror or exc}") from None
    try:
        params = load_params(args.params)
        base = load_config(args.tcu_config)
        store = ResultStore(args.results) if args.results is not None else None
    except (ParameterError, TcuConfigError, StoreError) as exc:
        raise UserError(str(exc)) from None

    def say(line: str) -> None:
        if not args.json:
            print(line, flush=True)

    conditions = sample_conditions(args.conditions, args.seed)
    workers = args.workers or os.cpu_count() or 1
    bar = None
    if not args.no_progress and not args.json and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(desc=f"tune {args.strategy}", unit="shift", file=sys.stderr)
    try:
        with Evaluator(
            workers, scheduler_of(args.scheduler), store, bar.update if bar is not None else None
        ) as ev:
            nominal_part = (
                f" and the nominal point ({args.nominal_share:.0%} of the objective)"
                if args.nominal_share > 0.0
                else ""
            )
            say(
                f"tuning {args.strategy}: {len(searched(args.strategy, base)[1])} parameters, "
                f"{len(conditions)} conditions{nominal_part}, {args.generations} generations"
            )
            result = tune(
                args.strategy,
                params,
                base,
                ev,
                conditions=conditions,
                nominal_share=args.nominal_share,
                generations=args.generations,
                population=args.population,
                seed=args.seed,
                log=say,
            )
            nominal, validation = acceptance_runs(
                args.strategy,
                result.calibration,
                base,
                params,
                ev,
                validate=args.validate,
                seed=args.seed,
            )
    except (ClusterError, OSError) as exc:
        raise UserError(str(exc)) from None
    finally:
        if bar is not None:
            bar.close()
    report: dict[str, Any] = {
        "strategy": args.strategy,
        "gains": result.gains,
        "objective": result.objective,
        "start_objective": result.start_objective,
        "generations": len(result.history),
        "history": result.history,
        "candidates_evaluated": result.evaluations,
        "shifts_run": result.shifts_run,
        "seconds": round(result.elapsed_s, 1),
        "conditions": conditions,
        "nominal_share": args.nominal_share,
        "condition_ranges": CONDITION_RANGES,
    }
    report["acceptance"] = acceptance_report(nominal, validation)
    if args.write is not None:
        header = (
            f"TCU calibration tuned by `plant-sim tune {args.strategy}` "
            f"(seed {args.seed}, {len(conditions)} conditions, nominal share "
            f"{args.nominal_share:g}, {len(result.history)} generations, "
            f"population {args.population})\n"
            f"objective {result.objective['objective']:.4f} "
            f"(start {result.start_objective['objective']:.4f}); see docs/model-results.md"
        )
        try:
            write_calibration(result.calibration, args.write, header)
        except OSError as exc:
            raise UserError(f"cannot write {args.write}: {exc}") from None
    try:
        written = write_outputs(report, validation, args.out) if args.out is not None else []
    except OSError as exc:
        raise UserError(f"cannot write to {args.out}: {exc.strerror or exc}") from None
    if args.json:
        print(json.dumps(report, indent=2, default=float))
        return 0
    print(format_report(report))
    for path in written:
        print(f"  wrote {path}")
    if args.write is not None:
        print(f"  wrote {args.write} (strategy.engage = {args.strategy!r})")
    return 0


def write_outputs(
    report: dict[str, Any], validation: dict[str, list[dict[str, Any]]], out_dir: Path
) -> list[Path]:
    import csv

    from plant_sim.figures import pyplot, save_figure

    plt = pyplot()

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    path = out_dir / "tune_report.json"
    path.write_text(json.dumps(report, indent=2, default=float))
    written.append(path)
    if validation.get("tuned"):
        path = out_dir / "tune_validation.csv"
        with open(path, "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(
                ("candidate", "condition", "t_s_s", "jerk_max_m_s3", "work_j", "engaged")
            )
            for name, runs in validation.items():
                for index, r in enumerate(runs):
                    writer.writerow(
                        (name, index, r["t_s_s"], r["jerk_max_m_s3"], r["work_j"], r["engaged"])
                    )
        written.append(path)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    axes[0].plot(range(1, len(report["history"]) + 1), report["history"], marker="o")
    axes[0].set_xlabel("generation")
    axes[0].set_ylabel("best objective")
    axes[0].set_title(f"tune {report['strategy']}", fontsize=9)
    for name, runs in validation.items():
        jerk = [r["jerk_max_m_s3"] for r in runs if r.get("engaged")]
        t_s = [r["t_s_s"] for r in runs if r.get("engaged")]
        if jerk:
            axes[1].hist(jerk, bins=30, alpha=0.5, label=name)
            axes[2].hist(t_s, bins=30, alpha=0.5, label=name)
    axes[1].set_xlabel("max |jerk| [m/s^3]")
    axes[2].set_xlabel("t_s [s]")
    for ax in axes[1:]:
        ax.set_ylabel("conditions")
        ax.legend(fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    written.append(save_figure(fig, out_dir / "tune.png"))
    return written


def format_report(report: dict[str, Any]) -> str:
    o, s = report["objective"], report["start_objective"]
    lines = [
        f"tuned {report['strategy']}: objective {o['objective']:.4f} (start {s['objective']:.4f})"
        f"; jerk / fuzzy {o['jerk_ratio']:.3f}, lateness {o['lateness']:.3f}, "
        f"not engaged {o['not_engaged']:.0%}",
        f"  {report['candidates_evaluated']} candidates, {report['shifts_run']} shifts run, "
        f"{report['seconds']} s",
        "  gains: " + ", ".join(f"{k} = {v:.6g}" for k, v in report["gains"].items()),
    ]
    acc = report.get("acceptance")
    if acc:
        lines.append("  nominal point (30 rpm, shipped plant):")
        for name, m in acc["nominal"].items():
            lines.append(
                f"    {name:>8}: t_s {m['t_s_s']:.4f} s (from the command "
                f"{m['command_to_engaged_s']:.4f} s), max|jerk| {m['jerk_max_m_s3']:.3f} "
                f"m/s^3, W {m['work_j']:.3f} J"
            )
        lines.append(
            f"  jerk tuned / fuzzy {acc['nominal_jerk_ratio_to_fuzzy']:.3f} (target <= 0.85: "
            f"{'met' if acc['nominal_jerk_at_most_0.85_fuzzy'] else 'not met'}); t_s and time "
            f"from the command <= constant's: "
            f"{'met' if acc['nominal_t_s_at_most_constant'] else 'not met'}"
        )
    if acc and "validation_p95_jerk" in acc:
        p95 = acc["validation_p95_jerk"]
        lines.append(
            f"  {acc['validation_conditions']} random conditions: p95 max|jerk| tuned "
            f"{p95['tuned']:.3f}, fuzzy {p95['fuzzy']:.3f} "
            f"({'below' if acc['validation_p95_jerk_below_fuzzy'] else 'not below'}; a missed "
            "engagement counts as the worst); engaged "
            + ", ".join(f"{k} {v}" for k, v in acc["validation_engaged"].items())
            + "; slowest engagement from the command "
            + ", ".join(f"{k} {v:.3f} s" for k, v in acc["validation_slowest_engagement_s"].items())
        )
    return "\n".join(lines)
