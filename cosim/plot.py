"""A PNG of a co-simulated shift in the manner of the paper's Fig. 12: sleeve displacement,
motor and output speeds, motor torque and vehicle acceleration, with the TCU phases shaded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.patches import Rectangle

from cosim.figures import pyplot, save_figure
from cosim.run import CosimResult

_PHASE_COLOURS = {
    "TORQUE_REDUCTION": "#fde0c5",
    "DISENGAGE": "#facba6",
    "SPEED_SYNC": "#c8e6c9",
    "ENGAGE": "#bbdefb",
    "TORQUE_RESTORE": "#e1bee7",
    "SAFE_NEUTRAL": "#ffcdd2",
    "FAULT_LATCHED": "#ef9a9a",
}


def plot_shift(result: CosimResult, path: Path) -> None:
    """Write the figure to ``path`` (PNG)."""
    recorder = result.plant.nodes.recorder
    if recorder is None or not len(recorder):
        raise ValueError("nothing was recorded to plot")
    trace = recorder.trace()
    t_ms = np.asarray(trace.time_s) * 1e3
    plt = pyplot()
    fig, axes = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    panels = [
        (axes[0], [(np.asarray(trace.sleeve_position_m) * 1e3, "sleeve position")], "mm"),
        (
            axes[1],
            [
                (np.asarray(trace.motor_speed_rad_s) * 30 / np.pi, "EM speed"),
                (np.asarray(trace.output_shaft_speed_rad_s) * 30 / np.pi, "output shaft"),
            ],
            "rpm",
        ),
        (
            axes[2],
            [
                (np.asarray(trace.motor_torque_nm), "EM torque"),
                (np.asarray(trace.shift_force_n) / 10.0, "shift force / 10 (N)"),
            ],
            "N·m",
        ),
        (axes[3], [(np.asarray(trace.vehicle_accel_m_s2), "vehicle acceleration")], "m/s²"),
    ]
    end_ms = result.scenario.duration_s * 1e3
    for axis, series, unit in panels:
        for index, change in enumerate(result.phases):
            colour = _PHASE_COLOURS.get(change.phase.name)
            if colour is None:
                continue
            until = (
                result.phases[index + 1].time_s * 1e3 if index + 1 < len(result.phases) else end_ms
            )
            axis.axvspan(change.time_s * 1e3, until, color=colour, alpha=0.6, lw=0)
        for values, label in series:
            axis.plot(t_ms, values, label=label, lw=1.2)
        axis.set_ylabel(unit)
        axis.grid(True, alpha=0.3)
        axis.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (ms)")
    handles = [
        Rectangle((0, 0), 1, 1, color=c, alpha=0.6)
        for n, c in _PHASE_COLOURS.items()
        if any(p.phase.name == n for p in result.phases)
    ]
    names = [n for n in _PHASE_COLOURS if any(p.phase.name == n for p in result.phases)]
    fig.legend(handles, names, loc="lower center", ncol=len(names) or 1, fontsize=8)
    scenario = result.scenario
    strategy = result.tcu.config.calibration.strategy.engage
    fig.suptitle(
        f"Shift over CAN: {scenario.synchronizer} synchronizer, {strategy} ({scenario.time_mode})"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, path, rect=(0, 0.04, 1, 0.97))
