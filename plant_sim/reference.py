"""Variable-step reference path: the same f(t, x, u, p) integrated by scipy ``solve_ivp``.

For offline comparison with the fixed-step real-time integrator (benchmarks, convergence
checks). Inputs are held constant over the run (the Section 4 engagement has constant inputs).
``max_step`` must resolve the tooth contacts (~1e-5 s), or the solver steps over them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from can_io.contract import MotorMode
from plant_sim import model as m
from plant_sim.driver import RPM, metric_config, trace_from_records
from plant_sim.metrics import ShiftMetrics, compute_metrics
from plant_sim.params import PlantParams
from plant_sim.plant import Plant, PlantInputs


@dataclass(frozen=True)
class ReferenceRun:
    metrics: ShiftMetrics
    n_rhs_evaluations: int
    success: bool
    message: str


def reference_engagement(
    params: PlantParams,
    synchronizer: str = "spring",
    speed_difference_rad_s: float = 30 * RPM,
    shift_force_n: float = 150.0,
    *,
    duration_s: float = 0.25,
    method: str = "LSODA",
    max_step_s: float = 1.0e-5,
    rtol: float = 1.0e-6,
    atol: float = 1.0e-9,
    sample_s: float = 1.0e-4,
) -> ReferenceRun:
    """The engagement of :func:`plant_sim.driver.run_engagement`, integrated by solve_ivp."""
    plant = Plant(
        params, synchronizer, initial_gear=0, speed_difference_rad_s=speed_difference_rad_s
    )
    plant.apply_inputs(PlantInputs(shift_force_n, True, MotorMode.TORQUE, 0.0, 0.0))
    u = plant._u.copy()
    p = m.pack_params(params)
    syn = m.SYNC_SPRING if synchronizer == "spring" else m.SYNC_CONE
    dx = np.zeros(m.NX)
    diag = np.zeros(m.ND)

    def rhs(_t: float, x: np.ndarray) -> np.ndarray:
        m.derivs(x, u, p, syn, dx, diag)
        return dx.copy()

    t_eval = np.arange(0.0, duration_s, sample_s)
    sol = solve_ivp(
        rhs,
        (0.0, duration_s),
        plant.x.copy(),
        method=method,
        t_eval=t_eval,
        max_step=max_step_s,
        rtol=rtol,
        atol=atol,
    )
    rec = np.zeros((sol.t.size, m.NREC))
    scratch = np.zeros((1, m.NREC))
    for i in range(sol.t.size):
        x = sol.y[:, i].copy()
        m.derivs(x, u, p, syn, dx, diag)
        m._record(scratch, 0, sol.t[i], x, diag)
        rec[i] = scratch[0]
    rec[:, m.R_VV] *= params.vehicle.wheel_radius_m
    trace = trace_from_records(rec)
    return ReferenceRun(
        compute_metrics(trace, 2, metric_config(params)),
        int(sol.nfev),
        bool(sol.success),
        str(sol.message),
    )
