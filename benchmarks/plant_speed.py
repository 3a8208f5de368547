"""Plant speed and convergence benchmark (reports figures, asserts nothing).

    .venv/bin/python benchmarks/plant_speed.py [--quick]

Reports: numba first-call time (compile, or load from the on-disk cache), real-time factor of
one engagement on one core (recording on, as offline; and the 1 ms Plant.step loop the CAN
nodes use), a 25-point sweep over all cores, the step/integrator convergence study behind the
default (symplectic Euler, 10 us), and the solve_ivp (LSODA/Radau) reference.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np


def first_call_seconds(fresh_cache: bool) -> float:
    """Time to import and run one 1 ms step in a new process (compile if the cache is empty)."""
    code = (
        "import time; t=time.perf_counter();"
        "from plant_sim.params import load_params; from plant_sim.plant import Plant, PlantInputs;"
        "Plant(load_params(), 'spring').step(PlantInputs(), 1e-3);"
        "print(time.perf_counter()-t)"
    )
    env = dict(os.environ)
    if fresh_cache:
        env["NUMBA_CACHE_DIR"] = tempfile.mkdtemp(prefix="numba-bench-")
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="skip the solve_ivp reference runs")
    args = ap.parse_args()

    from plant_sim.driver import RPM, run_engagement
    from plant_sim.experiments import run_sweep
    from plant_sim.params import load_params, with_overrides
    from plant_sim.plant import MotorMode, Plant, PlantInputs

    params = load_params()
    print(
        f"cores: {os.cpu_count()}  step: {params.sim.step_s:g} s  "
        f"integrator: {params.sim.integrator}"
    )
    print(f"first call, empty numba cache (compile): {first_call_seconds(True):.2f} s")
    print(f"first call, warm numba cache:            {first_call_seconds(False):.2f} s")

    run_engagement(params)  # warm up in this process
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        res = run_engagement(params)
        best = min(best, time.perf_counter() - t0)
    sim_s = res.trace.time_s[-1]
    print(
        f"engagement (recorded, offline path): {sim_s:.3f} s simulated in {best * 1e3:.1f} ms "
        f"-> real-time factor {sim_s / best:.0f}"
    )

    plant = Plant(params, "spring", initial_gear=0, speed_difference_rad_s=30 * RPM)
    inputs = PlantInputs(150.0, True, MotorMode.TORQUE, 0.0, 0.0)
    n = 1000
    t0 = time.perf_counter()
    for _ in range(n):
        plant.step(inputs, 1e-3)
    wall = time.perf_counter() - t0
    print(
        f"Plant.step(1 ms) loop: {wall / n * 1e6:.0f} us per call -> real-time factor "
        f"{n * 1e-3 / wall:.0f}"
    )

    t0 = time.perf_counter()
    out = run_sweep("force", params, values=np.linspace(100.0, 300.0, 25))
    wall = time.perf_counter() - t0
    engaged = sum(bool(r["engaged"]) for r in out.rows)
    print(f"25-point force sweep, {os.cpu_count()} processes: {wall:.2f} s ({engaged}/25 engaged)")

    print("\nconvergence (engagement, 30 rpm, 150 N): step, integrator -> t_s, max|jerk|, ms")
    for method in ("symplectic_euler", "rk4"):
        for step in (4e-5, 2e-5, 1e-5, 5e-6, 2.5e-6):
            p = with_overrides(params, {"sim.step_s": step, "sim.integrator": method})
            t0 = time.perf_counter()
            try:
                mt = run_engagement(p).metrics
                line = f"t_s {mt.t_s_s:.4f} s  jerk {mt.jerk_max_m_s3:.3f} m/s^3"
            except Exception as exc:  # a diverging step size is a result here, not a crash
                line = f"failed: {exc}"
            print(f"  {step:8.1e} {method:17s} {line}  ({(time.perf_counter() - t0) * 1e3:.0f} ms)")

    if not args.quick:
        from plant_sim.reference import reference_engagement

        dur = float(res.trace.time_s[-1])
        print(f"\nsolve_ivp reference over the same {dur:.3f} s (max_step 1e-5 s):")
        print(f"  fixed step: t_s {res.metrics.t_s_s:.4f} s, jerk {res.metrics.jerk_max_m_s3:.3f}")
        for method in ("LSODA", "Radau"):
            t0 = time.perf_counter()
            ref = reference_engagement(params, method=method, duration_s=dur)
            print(
                f"  {method:6s}: t_s {ref.metrics.t_s_s:.4f} s, jerk "
                f"{ref.metrics.jerk_max_m_s3:.3f}, {ref.n_rhs_evaluations} f-evals, "
                f"{time.perf_counter() - t0:.1f} s, {ref.message}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
