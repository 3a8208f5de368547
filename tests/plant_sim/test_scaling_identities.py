"""Two exact identities of any Newtonian model, pinned on the plant's isolated engagement.

With every parameter scaled by ``mass_factor ** M * time_factor ** T`` (M and T its unit's
exponents of mass and time; lengths and angles kept), the equations of motion map onto
themselves:

* force scaling (``mass_factor`` s, time kept): every mass, inertia, stiffness, damping and
  force times s, the shift force too; the trajectories do not change, so t_s and jerk do not.
* time scaling (``mass_factor`` λ², ``time_factor`` λ): inertias times λ², dampings and time
  constants times λ, speeds (the initial speed difference too) over λ, forces and stiffnesses
  kept; the trajectories run λ times slower, so t_s is λ times longer and jerk λ³ smaller.

Hence the log-sensitivities of t_s to all parameters sum to 0 (force scaling) and
2·S(inertias) + S(dampings, time constants) − S(speeds) = 1 (time scaling): a fitted trend that
breaks either is asking the model for something no model of this kind can do. A failure here
means a constant with a mass or time dimension hidden in the code, or a parameter whose unit
string is wrong.
"""

from __future__ import annotations

import dataclasses

import pytest

from plant_sim.driver import RPM, RunResult, metric_config, run_engagement
from plant_sim.metrics import DEFAULT_JERK, MetricConfig
from plant_sim.params import PlantParams, load_params, parameter_table, with_overrides

# (mass exponent, time exponent) of each unit string the parameter table uses; lengths and
# angles do not scale. A new unit must be added here: the test then says which.
UNIT_DIMENSIONS: dict[str, tuple[int, int]] = {
    "-": (0, 0),
    "rad": (0, 0),
    "m": (0, 0),
    "m^2": (0, 0),
    "s": (0, 1),
    "m/s": (0, -1),
    "rad/s": (0, -1),
    "m/s^2": (0, -2),
    "kg": (1, 0),
    "kg*m^2": (1, 0),
    "kg/m^3": (1, 0),
    "N": (1, -2),
    "N*m": (1, -2),
    "N*m/rad": (1, -2),
    "N/m^n": (1, -2),
    "N*s/m": (1, -1),
    "N*m*s/rad": (1, -1),
    "W": (1, -3),
}
DW_RAD_S = 30 * RPM
SHIFT_FORCE_N = 150.0
VEHICLE_SPEED_M_S = 10.0
TIMEOUT_S = 0.6
SETTLE_S = 0.1
RECORD_EVERY_S = 1.0e-4


def scaled(params: PlantParams, mass_factor: float, time_factor: float) -> PlantParams:
    """``params`` with each number times ``mass_factor**M * time_factor**T`` of its unit."""
    overrides: dict[str, float | str] = {}
    for name, _, unit, _ in parameter_table():
        value = params.get(name)
        if isinstance(value, str):
            continue
        assert unit in UNIT_DIMENSIONS, f"{name}: unit {unit!r} has no dimensions"
        mass_exp, time_exp = UNIT_DIMENSIONS[unit]
        if (mass_exp, time_exp) != (0, 0):
            overrides[name] = value * mass_factor**mass_exp * time_factor**time_exp
    return with_overrides(params, overrides)


def engagement(
    params: PlantParams, *, force_factor: float = 1.0, time_factor: float = 1.0
) -> RunResult:
    """The Section 4 engagement (30 rpm, 150 N), its inputs and clocks scaled alike."""
    nominal = metric_config(params)
    jerk = DEFAULT_JERK
    config = MetricConfig(
        neutral_band_m=nominal.neutral_band_m,
        contact_position_m=nominal.contact_position_m,
        engaged_position_m=nominal.engaged_position_m,
        jerk=dataclasses.replace(
            jerk,
            sample_rate_hz=jerk.sample_rate_hz / time_factor,
            cutoff_hz=jerk.cutoff_hz / time_factor,
        ),
        engagement_post_s=nominal.engagement_post_s * time_factor,
    )
    return run_engagement(
        params,
        "spring",
        DW_RAD_S / time_factor,
        SHIFT_FORCE_N * force_factor,
        vehicle_speed_m_s=VEHICLE_SPEED_M_S / time_factor,
        timeout_s=TIMEOUT_S * time_factor,
        settle_s=SETTLE_S * time_factor,
        record_every_s=RECORD_EVERY_S * time_factor,
        metric_config_override=config,
    )


@pytest.fixture(scope="module")
def reference() -> RunResult:
    result = engagement(load_params())
    assert result.metrics.engaged
    return result


def test_every_parameter_unit_has_its_mass_and_time_dimensions() -> None:
    units = {unit for _, _, unit, _ in parameter_table()}
    assert units <= set(UNIT_DIMENSIONS), units - set(UNIT_DIMENSIONS)


@pytest.mark.parametrize("factor", [0.7, 1.5])
def test_scaling_every_mass_stiffness_damping_and_force_leaves_the_engagement_unchanged(
    reference: RunResult, factor: float
) -> None:
    result = engagement(scaled(load_params(), factor, 1.0), force_factor=factor)
    before, after = reference.metrics, result.metrics
    assert after.engaged
    assert after.t_s_s == pytest.approx(before.t_s_s, rel=1e-6)
    assert after.jerk_engagement_max_m_s3 == pytest.approx(
        before.jerk_engagement_max_m_s3, rel=1e-6
    )
    assert after.impact_speed_m_s == pytest.approx(before.impact_speed_m_s, rel=1e-6)


@pytest.mark.parametrize("factor", [0.8, 2.0])
def test_scaling_time_stretches_the_engaging_time_by_the_same_factor(
    reference: RunResult, factor: float
) -> None:
    result = engagement(scaled(load_params(), factor**2, factor), time_factor=factor)
    before, after = reference.metrics, result.metrics
    assert after.engaged
    assert after.t_s_s / before.t_s_s == pytest.approx(factor, rel=5e-3)
    # the integrator's step scales with the rest, so the discrete map is the same: jerk (a
    # third time derivative of position) and the sleeve's impact speed scale too. Jerk to
    # within 2e-3: the driver advances in its own 1 ms ticks, which do not scale, so records
    # and the trace's end fall at other scaled instants (exact at factor 2)
    assert after.jerk_engagement_max_m_s3 * factor**3 == pytest.approx(
        before.jerk_engagement_max_m_s3, rel=2e-3
    )
    assert after.impact_speed_m_s * factor == pytest.approx(before.impact_speed_m_s, rel=1e-6)
