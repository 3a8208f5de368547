"""Typed, frozen plant parameters, loadable from a TOML file.

Every field carries its unit in the name and, in its metadata, the unit, the admissible range
and the source or reasoning behind the value (Table 1 of the paper is lost, so every value is a
documented choice). Unknown keys, wrong types, NaN/inf and out-of-range values are rejected at
load time with a one-line :class:`ParameterError` that names the field.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

DEFAULT_PARAMS_PATH = Path(__file__).parent / "data" / "default_params.toml"


class ParameterError(ValueError):
    """A parameter file or override is invalid; the message names the field."""


def _p(default: float, unit: str, rule: str, note: str) -> Any:
    """Field with metadata. rule: 'pos' (>0), 'nonneg' (>=0), 'finite', 'frac' ([0,1]), 'posint'."""
    return field(default=default, metadata={"unit": unit, "rule": rule, "note": note})


@dataclass(frozen=True)
class PowertrainParams:
    """Rotating driveline (paper eqs. 1-4, 25). Angles in rad, torques in N*m."""

    em_inertia_kg_m2: float = _p(
        0.15, "kg*m^2", "pos", "J_m; middle of the Table 5 sweep 0.13-0.17"
    )
    input_inertia_kg_m2: float = _p(
        0.012, "kg*m^2", "pos", "J'_g input shaft + both gear pairs reflected to the input shaft"
    )
    output_inertia_kg_m2: float = _p(
        0.02, "kg*m^2", "pos", "J_s sleeve + hub + output shaft + final-drive pinion"
    )
    final_drive_inertia_kg_m2: float = _p(
        0.08, "kg*m^2", "pos", "J_d differential and crown wheel, at half-shaft speed"
    )
    wheel_inertia_kg_m2: float = _p(
        1.2, "kg*m^2", "pos", "J_w two driven wheel hubs, rims and brake discs"
    )
    gear1_ratio: float = _p(2.4, "-", "pos", "i_g1, typical two-speed EV first gear")
    gear2_ratio: float = _p(1.2, "-", "pos", "i_g2, ratio step 2 (upshift target gear)")
    final_drive_ratio: float = _p(4.5, "-", "pos", "i_0, overall 10.8 / 5.4")
    input_shaft_stiffness_nm_rad: float = _p(
        2.0e4, "N*m/rad", "pos", "k_1 EM rotor to input shaft (short splined shaft)"
    )
    input_shaft_damping_nm_s_rad: float = _p(2.0, "N*m*s/rad", "nonneg", "c_1")
    output_shaft_stiffness_nm_rad: float = _p(
        3.0e4, "N*m/rad", "pos", "k_2 output shaft to final-drive pinion"
    )
    output_shaft_damping_nm_s_rad: float = _p(2.0, "N*m*s/rad", "nonneg", "c_2")
    half_shaft_stiffness_nm_rad: float = _p(
        1.2e4, "N*m/rad", "pos", "k_3 both half shafts in parallel (about 6000 each)"
    )
    half_shaft_damping_nm_s_rad: float = _p(20.0, "N*m*s/rad", "nonneg", "c_3")
    tyre_stiffness_nm_rad: float = _p(
        4.0e4, "N*m/rad", "pos", "k_4 tyre torsional/longitudinal compliance, two tyres"
    )
    tyre_damping_nm_s_rad: float = _p(
        200.0, "N*m*s/rad", "nonneg", "c_4 tyre damping incl. slip damping C_x*r^2/v"
    )
    em_drag_nm_s_rad: float = _p(0.005, "N*m*s/rad", "nonneg", "c_g EM and bearing drag")
    final_drive_drag_nm_s_rad: float = _p(0.05, "N*m*s/rad", "nonneg", "c_d churning")


@dataclass(frozen=True)
class VehicleParams:
    """Vehicle and driving resistance T_f = r*(m*g*(f*cos(a) + sin(a)) + 0.5*rho*Cd*A*v^2)."""

    mass_kg: float = _p(1500.0, "kg", "pos", "compact EV")
    wheel_radius_m: float = _p(0.30, "m", "pos", "dynamic rolling radius")
    tyre_inertia_kg_m2: float = _p(2.0, "kg*m^2", "nonneg", "four tyres, added to J_v")
    rolling_resistance_coeff: float = _p(0.012, "-", "nonneg", "f, asphalt")
    drag_coeff: float = _p(0.30, "-", "nonneg", "C_d")
    frontal_area_m2: float = _p(2.2, "m^2", "nonneg", "A")
    air_density_kg_m3: float = _p(1.2, "kg/m^3", "nonneg", "rho")
    grade_rad: float = _p(0.0, "rad", "finite", "road grade, + uphill")
    gravity_m_s2: float = _p(9.81, "m/s^2", "pos", "g")


@dataclass(frozen=True)
class SleeveParams:
    """Sleeve axial motion and the tooth geometry shared by both synchronizers.

    Axial positions are measured from neutral towards the target gear (u = |x|).
    """

    mass_kg: float = _p(1.0, "kg", "pos", "m_s sleeve + fork + rod + actuator reflected mass")
    axial_damping_n_s_m: float = _p(150.0, "N*s/m", "nonneg", "c_s oil film + actuator")
    detent_peak_force_n: float = _p(15.0, "N", "nonneg", "F_r1 neutral ball detent peak")
    detent_width_m: float = _p(1.5e-3, "m", "pos", "detent acts for |x| < width")
    ring_entry_m: float = _p(3.5e-3, "m", "pos", "u where the sleeve enters the ring gaps")
    dog_entry_m: float = _p(8.0e-3, "m", "pos", "u where the sleeve enters the dog slots")
    engaged_position_m: float = _p(10.0e-3, "m", "pos", "u of the end stop (engaged)")
    engaged_detect_m: float = _p(9.8e-3, "m", "pos", "u above which the gear counts engaged")
    neutral_band_m: float = _p(0.3e-3, "m", "pos", "|x| below which the sleeve is in neutral")
    end_stop_stiffness_n_m: float = _p(4.0e12, "N/m^n", "pos", "axial end stop, exponent n")
    end_stop_damping_n_s_m: float = _p(2000.0, "N*s/m", "nonneg", "axial end stop")
    teeth: float = _p(16, "-", "posint", "N = 16 (paper)")
    contact_exponent: float = _p(2.2, "-", "pos", "n = 2.2 (paper)")
    chamfer_half_angle_rad: float = _p(
        0.7854, "rad", "pos", "beta, 45 deg from the axis (90 deg included roof)"
    )
    chamfer_depth_m: float = _p(
        2.4e-3,
        "m",
        "pos",
        "combined roof-chamfer depth, sleeve on guide/blocking ring; flat tooth tops beyond "
        "an overlap of depth*tan(beta)",
    )
    dog_chamfer_half_angle_rad: float = _p(
        0.7854, "rad", "pos", "beta' of the dog-gear roofs, from the axis (default as the ring's)"
    )
    dog_chamfer_depth_m: float = _p(
        4.4e-3, "m", "pos", "combined roof-chamfer depth, sleeve on dog teeth"
    )
    ring_contact_radius_m: float = _p(0.045, "m", "pos", "R sleeve/guide-ring teeth")
    dog_contact_radius_m: float = _p(0.045, "m", "pos", "R' sleeve/dog teeth")
    ring_clearance_m: float = _p(0.35e-3, "m", "pos", "half circumferential play in a ring gap")
    dog_clearance_m: float = _p(0.35e-3, "m", "pos", "half circumferential play in a dog slot")
    ring_contact_stiffness_n_m: float = _p(
        4.0e12, "N/m^n", "pos", "k_sg, all N teeth, F = k*delta^n"
    )
    ring_contact_damping_n_s_m: float = _p(2000.0, "N*s/m", "nonneg", "c_sg")
    dog_contact_stiffness_n_m: float = _p(4.0e12, "N/m^n", "pos", "k_sd, all N teeth")
    dog_contact_damping_n_s_m: float = _p(2000.0, "N*s/m", "nonneg", "c_sd")
    damping_ramp_m: float = _p(1.0e-5, "m", "pos", "contact damping fades in over this depth")
    ring_chamfer_friction: float = _p(0.08, "-", "nonneg", "mu_s lubricated steel")
    dog_chamfer_friction: float = _p(0.08, "-", "nonneg", "mu'_s")
    flank_friction: float = _p(0.08, "-", "nonneg", "axial friction F_r3, F_r5 on flanks")
    friction_speed_m_s: float = _p(1.0e-3, "m/s", "pos", "tanh regularisation of Coulomb friction")
    initial_phase_fraction: float = _p(
        0.5,
        "-",
        "frac",
        "sleeve tooth offset from the gap centre at engagement start, fraction of a half pitch, "
        "placed upstream of the relative rotation",
    )


@dataclass(frozen=True)
class SpringSyncParams:
    """Spring-based synchronizer: guide ring tied to the dog gear by torque springs."""

    ring_inertia_kg_m2: float = _p(5.0e-4, "kg*m^2", "pos", "J_rn, 0.2 kg ring at 50 mm")
    spring_stiffness_nm_rad: float = _p(50.0, "N*m/rad", "pos", "k_sp (paper, Section 5)")
    spring_damping_nm_s_rad: float = _p(0.02, "N*m*s/rad", "nonneg", "c_sp")
    dog_offset_fraction: float = _p(
        1.0,
        "-",
        "frac",
        "rest offset of the dog slots behind the guide-ring gaps, fraction of a half pitch; "
        "1.0: ring teeth sit in front of the dog slots (the ring blocks until the spring is wound)",
    )
    preload_torque_nm: float = _p(
        0.0,
        "N*m",
        "nonneg",
        "installed preload of the spring sets: the ring stays on its rest stops until the "
        "torque exceeds it (0: no preload)",
    )
    limiter_angle_rad: float = _p(
        0.2163, "rad", "pos", "ring-to-dog rotation limit: half pitch (11.25 deg) + 1.15 deg"
    )
    limiter_stiffness_nm_rad: float = _p(3.0e4, "N*m/rad", "pos", "limiting mechanism stop")
    limiter_damping_nm_s_rad: float = _p(1.0, "N*m*s/rad", "nonneg", "limiting mechanism stop")


@dataclass(frozen=True)
class ConeSyncParams:
    """Traditional single-cone synchronizer with a blocking ring."""

    ring_inertia_kg_m2: float = _p(5.0e-4, "kg*m^2", "pos", "blocking ring")
    index_angle_rad: float = _p(
        0.02, "rad", "pos", "ring lug play: puts the ring chamfer 0.65 mm into the sleeve path"
    )
    lug_stiffness_nm_rad: float = _p(3.0e4, "N*m/rad", "pos", "ring lug against hub slot")
    lug_damping_nm_s_rad: float = _p(1.0, "N*m*s/rad", "nonneg", "ring lug against hub slot")
    cone_friction_coeff: float = _p(0.11, "-", "nonneg", "mu_c brass/steel in ATF")
    cone_radius_m: float = _p(0.040, "m", "pos", "R_c mean cone radius")
    cone_half_angle_rad: float = _p(
        0.096, "rad", "pos", "alpha 5.5 deg: cone torque > index torque at beta = 45 deg (blocks)"
    )
    presync_force_n: float = _p(40.0, "N", "nonneg", "strut force pressing the ring on the cone")
    presync_start_m: float = _p(1.0e-3, "m", "pos", "u where the struts reach the ring")
    friction_speed_rad_s: float = _p(0.3, "rad/s", "pos", "tanh regularisation of cone friction")


@dataclass(frozen=True)
class ActuatorParams:
    """Shift actuator: force request -> first-order lag -> axial force, with a force limit."""

    force_limit_n: float = _p(400.0, "N", "pos", "electromechanical actuator peak force")
    time_constant_s: float = _p(3.0e-3, "s", "pos", "current-loop + mechanical lag")


@dataclass(frozen=True)
class InverterParams:
    """EM inverter: torque mode (first-order lag) or speed mode (inverter speed PI)."""

    torque_limit_nm: float = _p(250.0, "N*m", "pos", "peak EM torque")
    power_limit_w: float = _p(90.0e3, "W", "pos", "peak EM power")
    time_constant_s: float = _p(2.0e-3, "s", "pos", "current loop")
    speed_kp_nm_s_rad: float = _p(
        10.0, "N*m*s/rad", "nonneg", "speed PI: critically damped at ~40 rad/s on J_m + J_g"
    )
    speed_ki_nm_rad: float = _p(200.0, "N*m/rad", "nonneg", "speed PI integral gain")


@dataclass(frozen=True)
class SimParams:
    """Numerical settings of the fixed-step integrator."""

    step_s: float = _p(1.0e-5, "s", "pos", "fixed step, from the convergence study")
    integrator: str = field(
        default="symplectic_euler",
        metadata={
            "unit": "-",
            "rule": "choice",
            "note": "symplectic_euler | rk4",
            "choices": ("symplectic_euler", "rk4"),
        },
    )


@dataclass(frozen=True)
class PlantParams:
    """All plant parameters. Build with :func:`load_params` or ``PlantParams()``."""

    powertrain: PowertrainParams = field(default_factory=PowertrainParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    sleeve: SleeveParams = field(default_factory=SleeveParams)
    spring: SpringSyncParams = field(default_factory=SpringSyncParams)
    cone: ConeSyncParams = field(default_factory=ConeSyncParams)
    actuator: ActuatorParams = field(default_factory=ActuatorParams)
    inverter: InverterParams = field(default_factory=InverterParams)
    sim: SimParams = field(default_factory=SimParams)

    def __post_init__(self) -> None:
        validate(self)

    def replace(self, **dotted: float | str) -> PlantParams:
        """Copy with overrides given as ``section__field=value`` or via :func:`with_overrides`."""
        return with_overrides(self, {k.replace("__", "."): v for k, v in dotted.items()})

    def get(self, dotted: str) -> Any:
        section, name = _split(dotted)
        return getattr(getattr(self, section), name)


_SECTION_TYPES: dict[str, type] = {
    "powertrain": PowertrainParams,
    "vehicle": VehicleParams,
    "sleeve": SleeveParams,
    "spring": SpringSyncParams,
    "cone": ConeSyncParams,
    "actuator": ActuatorParams,
    "inverter": InverterParams,
    "sim": SimParams,
}


def _split(dotted: str) -> tuple[str, str]:
    if "." not in dotted:
        raise ParameterError(f"parameter name {dotted!r} must be 'section.field'")
    section, name = dotted.split(".", 1)
    if section not in _SECTION_TYPES:
        raise ParameterError(f"unknown parameter section {section!r} (in {dotted!r})")
    names = {f.name for f in dataclasses.fields(_SECTION_TYPES[section])}
    if name not in names:
        raise ParameterError(f"unknown parameter {dotted!r}")
    return section, name


def check_value(dotted: str, value: Any) -> float | str:
    """Check one value against its field's rule; return it normalised, or raise ParameterError."""
    section, name = _split(dotted)
    meta = next(f for f in dataclasses.fields(_SECTION_TYPES[section]) if f.name == name).metadata
    rule = meta["rule"]
    if rule == "choice":
        if value not in meta["choices"]:
            raise ParameterError(
                f"{dotted} must be one of {', '.join(meta['choices'])}, got {value!r}"
            )
        return str(value)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ParameterError(f"{dotted} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{dotted} must be finite, got {value!r}")
    unit = meta["unit"]
    if rule == "pos" and v <= 0.0:
        raise ParameterError(f"{dotted} must be > 0 {unit}, got {value!r}")
    if rule == "nonneg" and v < 0.0:
        raise ParameterError(f"{dotted} must be >= 0 {unit}, got {value!r}")
    if rule == "frac" and not 0.0 <= v <= 1.0:
        raise ParameterError(f"{dotted} must be within [0, 1], got {value!r}")
    if rule == "posint" and (v < 1 or v != int(v)):
        raise ParameterError(f"{dotted} must be a positive integer, got {value!r}")
    return v


def validate(params: PlantParams) -> None:
    """Check every field and the geometric consistency; raise ParameterError naming the field."""
    for section in _SECTION_TYPES:
        obj = getattr(params, section)
        for f in dataclasses.fields(obj):
            check_value(f"{section}.{f.name}", getattr(obj, f.name))
    s = params.sleeve
    if not s.ring_entry_m < s.dog_entry_m < s.engaged_detect_m < s.engaged_position_m:
        raise ParameterError(
            "sleeve.ring_entry_m < sleeve.dog_entry_m < sleeve.engaged_detect_m < "
            "sleeve.engaged_position_m must hold"
        )
    pitch_m = 2.0 * math.pi / s.teeth * s.ring_contact_radius_m
    if s.ring_clearance_m >= pitch_m / 4 or s.dog_clearance_m >= pitch_m / 4:
        raise ParameterError("sleeve.ring_clearance_m / dog_clearance_m must be < a quarter pitch")
    half_pitch_rad = math.pi / s.teeth
    if params.spring.limiter_angle_rad < params.spring.dog_offset_fraction * half_pitch_rad:
        raise ParameterError(
            "spring.limiter_angle_rad must be >= the dog offset (dog_offset_fraction * pi/teeth), "
            "or the guide ring can never open the dog slots"
        )
    if params.sleeve.chamfer_half_angle_rad >= math.pi / 2:
        raise ParameterError("sleeve.chamfer_half_angle_rad must be < pi/2")
    if params.sleeve.dog_chamfer_half_angle_rad >= math.pi / 2:
        raise ParameterError("sleeve.dog_chamfer_half_angle_rad must be < pi/2")
    if params.cone.cone_half_angle_rad >= math.pi / 2:
        raise ParameterError("cone.cone_half_angle_rad must be < pi/2")
    if params.powertrain.gear1_ratio <= params.powertrain.gear2_ratio:
        raise ParameterError("powertrain.gear1_ratio must be larger than powertrain.gear2_ratio")


def _build(sections: dict[str, dict[str, Any]], base: PlantParams | None = None) -> PlantParams:
    base = base or PlantParams()
    kwargs: dict[str, Any] = {}
    for section, cls in _SECTION_TYPES.items():
        values = dict(dataclasses.asdict(getattr(base, section)))
        for name, value in sections.get(section, {}).items():
            values[name] = check_value(f"{section}.{name}", value)
        if section == "sleeve":
            values["teeth"] = int(values["teeth"])
        kwargs[section] = cls(**values)
    return PlantParams(**kwargs)


def params_from_dict(data: dict[str, Any], base: PlantParams | None = None) -> PlantParams:
    """Build parameters from nested ``{section: {field: value}}``; unknown keys are errors."""
    if not isinstance(data, dict):
        raise ParameterError("parameter data must be a table of sections")
    for section, table in data.items():
        if section not in _SECTION_TYPES:
            raise ParameterError(f"unknown parameter section {section!r}")
        if not isinstance(table, dict):
            raise ParameterError(f"parameter section {section!r} must be a table")
        for name in table:
            _split(f"{section}.{name}")
    return _build(data, base)


def with_overrides(params: PlantParams, overrides: dict[str, Any]) -> PlantParams:
    """Copy of ``params`` with ``{"section.field": value}`` overrides, all validated."""
    nested: dict[str, dict[str, Any]] = {}
    for dotted, value in overrides.items():
        section, name = _split(dotted)
        nested.setdefault(section, {})[name] = value
    return _build(nested, params)


BASES = ("shipped", "none")


def load_params(path: str | Path | None = None) -> PlantParams:
    """Load a TOML parameter file (default: the shipped calibrated set).

    A file sets only the keys it names: the others keep the shipped set's values, unless the
    file says ``base = "none"`` at its top, when they keep the documented starting values
    (the dataclass defaults, which the shipped set itself is built on).
    """
    path = Path(path) if path is not None else DEFAULT_PARAMS_PATH
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"parameter file not found: {path}") from None
    except OSError as exc:
        raise ParameterError(f"cannot read parameter file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: invalid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise ParameterError(f"{path}: not a TOML file (not UTF-8 text)") from None
    data.pop("meta", None)  # free-form provenance notes written by the calibration
    base_name = data.pop("base", "shipped")
    if base_name not in BASES:
        raise ParameterError(f'{path}: base must be "shipped" or "none", not {base_name!r}')
    is_shipped_set = path.resolve() == DEFAULT_PARAMS_PATH.resolve()
    base = None if base_name == "none" or is_shipped_set else load_params()
    try:
        return params_from_dict(data, base)
    except ParameterError as exc:
        raise ParameterError(f"{path}: {exc}") from None


def params_to_dict(params: PlantParams) -> dict[str, dict[str, Any]]:
    return {section: dataclasses.asdict(getattr(params, section)) for section in _SECTION_TYPES}


def parameter_table() -> list[tuple[str, Any, str, str]]:
    """(dotted name, default, unit, note) for every field; used to document the parameters."""
    rows = []
    base = PlantParams()
    for section, cls in _SECTION_TYPES.items():
        for f in dataclasses.fields(cls):
            rows.append(
                (
                    f"{section}.{f.name}",
                    getattr(getattr(base, section), f.name),
                    f.metadata["unit"],
                    f.metadata["note"],
                )
            )
    return rows
