"""Plant speed: real-time factor of one engagement at the default fidelity, against the
variable-step reference solve (scipy ``solve_ivp``, LSODA and Radau) of the same equations,
with the KPI difference between the two; the cost of one 1 ms ``Plant.step`` as the CAN nodes
call it; numba's first-call time (compile with an empty cache, or load from a warm one); and
the step-size / integrator convergence study behind the default.

Accuracy: the reference runs with rtol 1e-6, atol 1e-9 and max_step 1e-5 s (so it resolves
the tooth contacts), i.e. at least as accurate as the fixed step; the KPI differences below say
how close the fixed step is to it. The reference integrates the same compiled derivative
function (``plant_sim.model.derivs``), so the ratio measures the integrator, not Python.

Standalone: ``.venv/bin/python -m benchmarks.plant_speed [--quick]``
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Any

from benchmarks.report import (
    BenchResult,
    Figure,
    ratio,
    repeated,
    run_standalone,
    single,
)

KPI_FIELDS = (
    ("t_s_s", "engaging time t_s", "s"),
    ("jerk_max_m_s3", "max |jerk|", "m/s^3"),
    ("work_j", "shift-motor work W", "J"),
    ("impact_speed_m_s", "sleeve impact speed", "m/s"),
    ("friction_work_j", "friction work", "J"),
)


REFERENCE_RUNS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("LSODA tight", "LSODA", {"rtol": 1e-6, "atol": 1e-9, "max_step_s": 1e-5}),
    ("Radau tight", "Radau", {"rtol": 1e-6, "atol": 1e-9, "max_step_s": 1e-5}),
)
"""(label, method, tolerances) of the tight references; the first is the accuracy reference."""

LOOSE_LADDER: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("LSODA loose, max_step 2e-5", "LSODA", {"rtol": 1e-3, "atol": 1e-6, "max_step_s": 2e-5}),
    ("LSODA loose, max_step 5e-5", "LSODA", {"rtol": 1e-3, "atol": 1e-6, "max_step_s": 5e-5}),
    ("LSODA loose, max_step 1e-4", "LSODA", {"rtol": 1e-3, "atol": 1e-6, "max_step_s": 1e-4}),
)
"""Looser references, most accurate first: the fastest one at least as accurate as the fixed
step (worst KPI deviation from LSODA tight) gives the like-for-like speed ratio."""


def _worst_deviation(kpi: dict[str, float | bool], reference: dict[str, float | bool]) -> float:
    """Largest relative KPI difference over :data:`KPI_FIELDS` (0.01 = 1 %)."""
    worst = 0.0
    for key, _label, _unit in KPI_FIELDS:
        relative = _relative(float(kpi[key]), float(reference[key]))
        if relative is not None:
            worst = max(worst, abs(relative))
    return worst


def first_call_seconds(fresh_cache: bool) -> float:
    """Import + one 1 ms step in a new process (numba compiles if the cache is empty)."""
    code = (
        "import time; t=time.perf_counter();"
        "from plant_sim.params import load_params; from plant_sim.plant import Plant, PlantInputs;"
        "Plant(load_params(), 'spring').step(PlantInputs(), 1e-3);"
        "print(time.perf_counter()-t)"
    )
    env = dict(os.environ)
    with tempfile.TemporaryDirectory(prefix="numba-bench-") as cache_dir:
        if fresh_cache:
            env["NUMBA_CACHE_DIR"] = cache_dir
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=False
        )
    if out.returncode != 0:
        last = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"plant first call failed in a fresh process: {last}")
    return float(out.stdout.strip().splitlines()[-1])


def step_split_us(plant: Any, inputs: Any, steps: int) -> tuple[float, float, float, int]:
    """Mean µs of the three parts of ``Plant.step``: inputs, compiled kernel, outputs."""
    apply_ns = kernel_ns = outputs_ns = 0
    clock = time.perf_counter_ns
    for _ in range(steps):
        t0 = clock()
        plant.apply_inputs(inputs)
        t1 = clock()
        plant.advance(1e-3)
        t2 = clock()
        plant.outputs()
        t3 = clock()
        apply_ns += t1 - t0
        kernel_ns += t2 - t1
        outputs_ns += t3 - t2
    substeps = max(1, round(1e-3 / plant.params.sim.step_s))
    return apply_ns / steps / 1e3, kernel_ns / steps / 1e3, outputs_ns / steps / 1e3, substeps


def _relative(ours: float, reference: float) -> float | None:
    if not (math.isfinite(ours) and math.isfinite(reference)) or reference == 0:
        return None
    return (ours - reference) / abs(reference)


def run(quick: bool) -> list[BenchResult]:
    started = time.perf_counter()
    from plant_sim.driver import RPM, run_engagement
    from plant_sim.params import load_params
    from plant_sim.plant import MotorMode, Plant, PlantInputs
    from plant_sim.reference import reference_engagement

    params = load_params()
    figures: list[Figure] = []
    if not quick:
        figures.append(
            single("numba first call, empty cache (compile)", "info", first_call_seconds(True), "s")
        )
    figures.append(
        single(
            "numba first call, warm cache (import + load)", "info", first_call_seconds(False), "s"
        )
    )

    res = run_engagement(params)  # warm-up in this process
    sim_s = float(res.trace.time_s[-1])
    walls = []
    for _ in range(2 if quick else 7):
        t0 = time.perf_counter()
        res = run_engagement(params)
        walls.append(time.perf_counter() - t0)
    ours_wall = repeated(
        "engagement, fixed step (run_engagement)", "ours", [w * 1e3 for w in walls], "ms"
    )
    ours_rtf = repeated("  real-time factor", "ours", [sim_s / w for w in walls], "x")

    plant = Plant(params, "spring", initial_gear=0, speed_difference_rad_s=30 * RPM)
    inputs = PlantInputs(150.0, True, MotorMode.TORQUE, 0.0, 0.0)
    plant.step(inputs, 1e-3)
    steps = 200 if quick else 1000
    step_us = []
    for _ in range(1 if quick else 5):
        t0 = time.perf_counter()
        for _ in range(steps):
            plant.step(inputs, 1e-3)
        step_us.append((time.perf_counter() - t0) / steps * 1e6)
    step_fig = repeated("Plant.step(1 ms) as the CAN nodes call it", "ours", step_us, "us")
    split = step_split_us(plant, inputs, steps)
    figures += [
        single("simulated engagement", "info", sim_s * 1e3, "ms"),
        ours_wall,
        ours_rtf,
        step_fig,
        repeated("  real-time factor of Plant.step", "ours", [1e3 / u for u in step_us], "x"),
        single("  of which apply_inputs", "info", split[0], "us"),
        single(f"  of which the compiled kernel ({split[3]} sub-steps)", "info", split[1], "us"),
        single("  of which building PlantOutputs", "info", split[2], "us"),
    ]
    ratios = []
    notes = []
    ours_kpi = res.metrics.as_dict()

    def timed_reference(
        label: str, method: str, tolerances: dict[str, Any]
    ) -> tuple[float, float, dict[str, float | bool], Any]:
        """(reference ms, fixed-step ms timed just before it, reference KPIs, the run)."""
        adjacent_ms = []
        for _ in range(3):
            t0 = time.perf_counter()
            run_engagement(params)
            adjacent_ms.append((time.perf_counter() - t0) * 1e3)
        t0 = time.perf_counter()
        ref = reference_engagement(params, method=method, duration_s=sim_s, **tolerances)
        ref_ms = (time.perf_counter() - t0) * 1e3
        return ref_ms, statistics.median(adjacent_ms), ref.metrics.as_dict(), ref

    tight_label = REFERENCE_RUNS[0][0]
    tight_kpi: dict[str, float | bool] = {}
    for label, method, tolerances in REFERENCE_RUNS[:1] if quick else REFERENCE_RUNS:
        ref_ms, ours_ms, ref_kpi, ref = timed_reference(label, method, tolerances)
        if not tight_kpi:
            tight_kpi = ref_kpi
        figures.append(
            single(
                f"reference solve_ivp {label}",
                "reference",
                ref_ms,
                "ms",
                note=f"{ref.n_rhs_evaluations} f-evals, success={ref.success}, worst KPI "
                f"deviation from {tight_label} {_worst_deviation(ref_kpi, tight_kpi) * 100:.2f} %",
            )
        )
        ratios.append(
            ratio(
                f"speed: {label} wall / fixed-step wall",
                ref_ms,
                ours_ms,
                "> 1: the fixed step is faster by this factor (fixed step timed just before)",
            )
        )
    for key, kpi_label, unit in KPI_FIELDS:
        difference = float(ours_kpi[key]) - float(tight_kpi[key])
        relative = _relative(float(ours_kpi[key]), float(tight_kpi[key]))
        figures.append(
            single(
                f"  KPI {kpi_label}: fixed - {tight_label}",
                "reference",
                difference if math.isfinite(difference) else None,
                unit,
                note=f"ours {float(ours_kpi[key]):.6g}, ref {float(tight_kpi[key]):.6g}"
                + ("" if relative is None else f", {relative * 100:+.3f} %"),
            )
        )
    ours_deviation = _worst_deviation(ours_kpi, tight_kpi)
    notes.append(f"fixed step: worst KPI deviation from {tight_label} {ours_deviation * 100:.2f} %")
    if not quick:
        ladder = []
        for label, method, tolerances in LOOSE_LADDER:
            ref_ms, ours_ms, ref_kpi, ref = timed_reference(label, method, tolerances)
            deviation = _worst_deviation(ref_kpi, tight_kpi)
            ladder.append((label, ref_ms, ours_ms, deviation))
            figures.append(
                single(
                    f"reference solve_ivp {label}",
                    "reference",
                    ref_ms,
                    "ms",
                    note=f"{ref.n_rhs_evaluations} f-evals, success={ref.success}, worst KPI "
                    f"deviation from {tight_label} {deviation * 100:.2f} %",
                )
            )
        good_enough = [rung for rung in ladder if rung[3] <= ours_deviation]
        if good_enough:
            label, ref_ms, ours_ms, deviation = min(good_enough, key=lambda rung: rung[1])
            meaning = (
                f"> 1: fixed step faster; {label} is the fastest reference at least as accurate "
                f"({deviation * 100:.2f} % vs {ours_deviation * 100:.2f} %)"
            )
        else:
            label, ref_ms, ours_ms, deviation = ladder[0]
            meaning = (
                f"a lower bound: even {label} ({deviation * 100:.2f} %) is less accurate than "
                f"the fixed step ({ours_deviation * 100:.2f} %)"
            )
        ratios.append(
            ratio("speed at matched accuracy: reference / fixed step", ref_ms, ours_ms, meaning)
        )
    if quick:
        notes.append(
            "quick: the Radau and looser LSODA references and the empty-cache compile left out"
        )
    result = BenchResult(
        name="plant",
        title="plant: one engagement (spring synchronizer, 30 rpm, 150 N) at the default "
        f"fidelity ({params.sim.integrator}, {params.sim.step_s:g} s)",
        baseline="scipy solve_ivp of the same f(t, x, u, p): LSODA and Radau tight (rtol 1e-6, "
        "atol 1e-9, max_step 1e-5 s), and the fastest looser LSODA (rtol 1e-3, atol 1e-6, "
        "max_step 2e-5..1e-4 s) at least as accurate as the fixed step",
        method="wall time of run_engagement (recording on, as offline) repeated; "
        "the reference solved once over the same simulated time",
        figures=figures,
        ratios=ratios,
        notes=notes,
    )
    result.wall_s = time.perf_counter() - started
    results = [result]
    if not quick:
        results.append(convergence(params))
    return results


def convergence(params: object) -> BenchResult:
    """KPIs of the engagement against step size and integrator (accuracy, not timing)."""
    from plant_sim.driver import run_engagement
    from plant_sim.params import with_overrides

    started = time.perf_counter()
    figures: list[Figure] = []
    for method in ("symplectic_euler", "rk4"):
        for step in (4e-5, 2e-5, 1e-5, 5e-6, 2.5e-6):
            overridden = with_overrides(params, {"sim.step_s": step, "sim.integrator": method})  # type: ignore[arg-type]
            t0 = time.perf_counter()
            try:
                metrics = run_engagement(overridden).metrics
                wall_ms = (time.perf_counter() - t0) * 1e3
                figures.append(
                    single(
                        f"{method} {step:.1e} s: t_s",
                        "info",
                        metrics.t_s_s * 1e3,
                        "ms",
                        note=f"t_s {metrics.t_s_s * 1e3:.2f} ms, max|jerk| "
                        f"{metrics.jerk_max_m_s3:.4f} m/s^3, {wall_ms:.0f} ms wall",
                    )
                )
            except Exception as exc:  # a diverging step size is a result here, not a crash
                figures.append(
                    single(f"{method} {step:.1e} s: t_s", "info", None, "ms", note=f"failed: {exc}")
                )
    result = BenchResult(
        name="plant_convergence",
        title="plant: engagement KPIs against step size and integrator",
        baseline="the finest step (2.5e-6 s, rk4) as the converged answer",
        method="run_engagement at each (integrator, step); accuracy study, timings for context",
        figures=figures,
    )
    result.wall_s = time.perf_counter() - started
    return result


def main() -> int:
    return run_standalone(run, __doc__)


if __name__ == "__main__":
    raise SystemExit(main())
