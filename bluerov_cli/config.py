"""TOML files to validated frozen dataclasses, and back.

Each kind of file (case, gains, vehicle, objective, sweep) has one schema: a pydantic model per
table, with typed ranges and no unknown keys. A file is parsed, checked against its schema, and
converted to the objects the rest of the package uses (:class:`Case`, :class:`GainSet`,
:class:`Vehicle`, :class:`Objective`, :class:`Sweep`). Every failure raises
:class:`~bluerov_cli.errors.ConfigError` naming the file and the dotted key. Paths inside a file
are relative to that file. :func:`json_schema` gives the same schemas as JSON Schema, for editors.
"""

from __future__ import annotations

import glob
import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)
from pydantic.json_schema import GenerateJsonSchema

from bluerov_cli import AXES
from bluerov_cli.allocation import Thruster, ThrusterLayout
from bluerov_cli.config_schema import MAX_CV as MAX_CV  # re-exported: the files' limits
from bluerov_cli.config_schema import MAX_SPEED_MPS as MAX_SPEED_MPS
from bluerov_cli.config_schema import (  # the schemas' value types
    Alphas,
    BodySpeed,
    CasePatterns,
    CoefficientOfVariation,
    CoefficientsOfVariation,
    Duration,
    FileTable,
    GridRange,
    Heading,
    Headings,
    KeyedValueError,
    Linearisation,
    NoiseLevel,
    NoiseLevels,
    NonNegative,
    NonNegativeTriple,
    PathText,
    PathTexts,
    PlainName,
    Position,
    Positive,
    PositiveValues,
    Real,
    Samples,
    Seed,
    SensitivityBound,
    SetpointWeight,
    Speed,
    Speeds,
    Text,
    TurnRate,
    plain_name,
    real_number,
    triple,
)
from bluerov_cli.config_schema import dump_toml as dump_toml  # re-exported: the TOML
from bluerov_cli.config_schema import read_toml as read_toml
from bluerov_cli.environment import NOISE_LEVELS, CurrentModel
from bluerov_cli.errors import ConfigError
from bluerov_cli.linearize import (  # LINEARISATIONS: the kinds, for the files' users
    LINEARISATIONS,  # noqa: F401
    snapshot_time_error,
)
from bluerov_cli.metric_registry import MetricSettings
from bluerov_cli.pid import ANTI_WINDUP, DEFAULT_BACK_CALCULATION_GAIN, GainSet, PIDGains
from bluerov_cli.selection import RefineCost, RefineSettings
from bluerov_cli.shipped import OBJECTIVES
from bluerov_cli.simulate import Scenario
from bluerov_cli.tuning import SELECT_RULES, Objective
from bluerov_cli.vehicle import WATER_DENSITY_KG_M3, Vehicle

CONTROL_MODES = ("fixed", "tuned")
TIMESERIES_CHOICES = ("none", "first-sample", "all")
# ----------------------------------------------------------------------------------------------
# Vehicle files


class AddedMassTable(FileTable):
    """The symmetric added mass M_A: its diagonal and optional off-diagonal entries."""

    surge_kg: NonNegative
    """Added mass in surge [kg]."""
    sway_kg: NonNegative
    """Added mass in sway [kg]."""
    yaw_kg_m2: NonNegative
    """Added yaw inertia [kg m^2]."""
    surge_sway_kg: Real = 0.0
    """-X_v' = -Y_u' [kg]."""
    surge_yaw_kg_m: Real = 0.0
    """-X_r' = -N_u' [kg m]."""
    sway_yaw_kg_m: Real = 0.0
    """-Y_r' = -N_v' [kg m]."""


CROSS_DAMPING = {"surge_sway": (0, 1), "surge_yaw": (0, 2), "sway_surge": (1, 0),
                 "sway_yaw": (1, 2), "yaw_surge": (2, 0), "yaw_sway": (2, 1)}
"""Keys of ``[damping.cross]``: their entry (force axis, velocity axis) of D_L; sway_yaw = -Y_r."""


DRAG_KEYS = ("drag_coefficient", "areas_m2", "water_density_kg_m3")


class DampingTable(FileTable):
    """D_i = -(linear_i + quadratic_i |nu_r_i|) nu_r_i; either quadratic or the drag parameters
    it follows from, quadratic_i = 1/2 rho C_D A_i."""

    model_config = ConfigDict(json_schema_extra={"oneOf": [{"required": ["quadratic"]},
                                                           {"required": ["drag_coefficient",
                                                                         "areas_m2"]}]})
    linear: NonNegativeTriple = [0.0, 0.0, 0.0]
    """Linear damping [N s/m, N s/m, N m s/rad]."""
    cross: dict[Literal[tuple(CROSS_DAMPING)], Real] = {}
    """Cross terms of the linear damping D_L [N s/m, N s/rad, N s] (see CROSS_DAMPING)."""
    quadratic: NonNegativeTriple | None = None
    """Quadratic damping [N s^2/m^2, N s^2/m^2, N m s^2/rad^2]."""
    drag_coefficient: NonNegative | None = None
    """Drag coefficient C_D [-], all axes."""
    areas_m2: NonNegativeTriple | None = None
    """Drag areas A_x, A_y and the yaw "area" [m^2]."""
    water_density_kg_m3: Positive = WATER_DENSITY_KG_M3
    """Water density rho [kg/m^3]."""

    @model_validator(mode="after")
    def _quadratic_or_drag(self):
        if self.quadratic is not None:
            for key in DRAG_KEYS:
                if key in self.model_fields_set:
                    raise KeyedValueError(key, "give either quadratic or the drag parameters")
        else:
            for key in ("drag_coefficient", "areas_m2"):
                if getattr(self, key) is None:
                    raise KeyedValueError(key, "missing value")
        return self

    @property
    def quadratic_damping(self) -> tuple:
        """``quadratic``, or ``1/2 rho C_D A_i`` per axis."""
        if self.quadratic is not None:
            return tuple(self.quadratic)
        return tuple(0.5 * self.water_density_kg_m3 * self.drag_coefficient * a
                     for a in self.areas_m2)


class PropulsionTable(FileTable):
    """Thrust limits: force_limit_n for surge and sway, or surge_/sway_force_limit_n each."""

    lowpass_cutoff_hz: Positive
    """Cut-off of the first-order propulsion low-pass filter [Hz]."""
    force_limit_n: Positive | None = None
    """Symmetric limit of the surge and sway forces [N]."""
    surge_force_limit_n: Positive | None = None
    """Symmetric limit of the surge force [N] (default: force_limit_n)."""
    sway_force_limit_n: Positive | None = None
    """Symmetric limit of the sway force [N] (default: force_limit_n)."""
    moment_limit_nm: Positive
    """Symmetric limit of the yaw moment [N m]."""

    @model_validator(mode="after")
    def _both_forces(self):
        for key in ("surge_force_limit_n", "sway_force_limit_n"):
            if getattr(self, key) is None and self.force_limit_n is None:
                raise KeyedValueError(key, "missing value (or force_limit_n for both)")
        return self


class CoriolisTable(FileTable):
    """Coriolis terms that act (Fossen 2021, ch. 6); none without this table (the paper's)."""

    rigid_body: bool = True
    """C_RB(nu) nu, from the rigid-body mass matrix."""
    added_mass: bool = True
    """The added mass on the relative acceleration with C_A(nu_r) nu_r; false: on nu' only."""


class ThrusterTable(FileTable):
    """One horizontal thruster (allocation: bluerov_cli.allocation)."""

    name: Text
    x_m: Position
    """Position forward of the body origin [m]."""
    y_m: Position
    """Position to starboard of the body origin [m]."""
    angle_deg: Heading
    """Direction of its forward thrust on the vehicle, from +x toward +y (starboard) [deg]."""
    forward_limit_n: Positive
    """Largest forward thrust [N], at supply_voltage_v."""
    reverse_limit_n: Positive
    """Largest reverse thrust [N], at supply_voltage_v."""
    supply_voltage_v: Positive
    time_constant_s: Positive | None = None
    """First-order lag [s] (recorded; the simulation's lag is [propulsion]'s low-pass)."""
    factors: triple(Real) | None = None
    """ArduSub's (forward, lateral, yaw) mixing factors; every thruster or none."""


class ThrustersTable(FileTable):
    """The horizontal thrusters; the simulation applies their mixed force (ArduSub's mixing)."""

    layout: Text = ""
    thruster: Annotated[list[ThrusterTable], Field(min_length=3)]

    @model_validator(mode="after")
    def _factors_for_all(self):
        if len({unit.factors is None for unit in self.thruster}) > 1:
            raise KeyedValueError("thruster.factors", "give factors for every thruster or none")
        return self


class VehicleFile(FileTable):
    """A vehicle file: Fossen's planar model, the paper's (eq. 2) its diagonal special case."""

    name: Text | None = None
    """Default: the file name."""
    description: Text = ""
    mass_kg: Positive
    """Rigid-body mass m [kg]."""
    yaw_inertia_kg_m2: Positive
    """Rigid-body yaw moment of inertia I_z about the body origin's z axis [kg m^2]."""
    center_of_gravity_m: Annotated[list[Real], Field(min_length=2, max_length=2)] = [0.0, 0.0]
    """Centre of gravity (x_g, y_g) from the body origin [m]."""
    added_mass: AddedMassTable
    damping: DampingTable
    propulsion: PropulsionTable
    coriolis: CoriolisTable | None = None
    thrusters: ThrustersTable | None = None

    @model_validator(mode="after")
    def _physical(self):
        problem = _vehicle(self, "").unphysical()
        if problem is not None:
            raise KeyedValueError(*problem)
        return self


def _vehicle(doc: VehicleFile, name: str) -> Vehicle:
    """The :class:`Vehicle` of a validated vehicle file."""
    added, damping, propulsion = doc.added_mass, doc.damping, doc.propulsion
    coriolis = doc.coriolis or CoriolisTable(rigid_body=False, added_mass=False)
    cross = [[0.0] * 3 for _ in range(3)]
    for key, value in damping.cross.items():
        row, column = CROSS_DAMPING[key]
        cross[row][column] = value
    surge, sway = (propulsion.force_limit_n if limit is None else limit
                   for limit in (propulsion.surge_force_limit_n, propulsion.sway_force_limit_n))
    return Vehicle(name=name, mass_kg=doc.mass_kg, yaw_inertia_kg_m2=doc.yaw_inertia_kg_m2,
                   added_mass=(added.surge_kg, added.sway_kg, added.yaw_kg_m2),
                   linear_damping=tuple(damping.linear),
                   quadratic_damping=damping.quadratic_damping,
                   lowpass_cutoff_hz=propulsion.lowpass_cutoff_hz,
                   thrust_limits=(surge, sway, propulsion.moment_limit_nm),
                   center_of_gravity_m=tuple(doc.center_of_gravity_m),
                   added_mass_coupling=(added.surge_sway_kg, added.surge_yaw_kg_m,
                                        added.sway_yaw_kg_m),
                   cross_damping=tuple(map(tuple, cross)),
                   rigid_body_coriolis=coriolis.rigid_body,
                   added_mass_coriolis=coriolis.added_mass)


# ----------------------------------------------------------------------------------------------
# Gains files


class AxisGainsTable(FileTable):
    """One axis of u = Kp (b r - y) + Ki/s (r - y) + Kd N s/(s + N) (c r - y) (Simulink's 2-DOF
    parallel form; b = c = 1: C(s) = Kp + Ki/s + Kd N s/(s + N) on e = r - y)."""

    kp: Real
    ki: Real
    kd: Real
    n: Positive
    """Derivative filter coefficient N [rad/s]."""
    b: SetpointWeight = 1.0
    """Set-point weight of the proportional term [-]."""
    c: SetpointWeight = 1.0
    """Set-point weight of the derivative term [-] (0: no derivative kick at a set-point step)."""
    kb: NonNegative = DEFAULT_BACK_CALCULATION_GAIN
    """Back-calculation gain Kb [1/s], for cases with anti_windup = "back-calculation"."""
    bandwidth_rad_s: Positive | None = None
    """Gain crossover the gains were designed for [rad/s]."""
    phase_margin_deg: Positive | None = None
    """Phase margin the gains were designed for [deg]."""


TARGET_KEYS = ("bandwidth_rad_s", "phase_margin_deg")


class GainsFile(FileTable):
    """A gains file: one PID per axis."""

    name: PlainName | None = None
    """Default: the file name."""
    description: Text = ""
    surge: AxisGainsTable
    sway: AxisGainsTable
    yaw: AxisGainsTable
    provenance: dict[str, Any] = {}
    """Free-form: where the gains came from."""


# ----------------------------------------------------------------------------------------------
# Case files


class CurrentTable(FileTable):
    speed_mps: Speed
    """Mean speed U_c [m/s]."""
    heading_deg: Heading
    """Direction the water flows toward, from +x [deg]."""
    cv: CoefficientOfVariation = 0.0
    """Coefficient of variation of speed and direction [-] (0: constant)."""
    correlation_time_s: Positive = 30.0
    """Gauss-Markov correlation time T_c [s]."""


class NoiseTable(FileTable):
    """Measurement noise: a level, or the standard deviations."""

    model_config = ConfigDict(json_schema_extra={"not": {"required": ["level", "sigma"]}})
    level: NoiseLevel = "off"
    sigma: NonNegativeTriple | None = None
    """Standard deviations [m, m, rad]."""

    @model_validator(mode="after")
    def _level_or_sigma(self):
        if self.sigma is not None and "level" in self.model_fields_set:
            raise KeyedValueError("sigma", "give either level or sigma, not both")
        return self


class ControlTable(FileTable):
    model_config = ConfigDict(json_schema_extra={
        "if": {"properties": {"mode": {"const": "tuned"}}, "required": ["mode"]},
        "then": {"required": ["base_case"]}, "else": {"not": {"required": ["base_case"]}}})
    mode: Literal[CONTROL_MODES] = "fixed"
    """"fixed": the gains file as is; "tuned": re-tuned to the base case's targets."""
    gains: PathText
    base_case: PathText | None = None
    """Tuned cases: the case whose bandwidth and phase margin the re-tuning restores."""
    linearisation: Linearisation = "operating-point"
    anti_windup: Literal[ANTI_WINDUP] = "none"
    """"none" (the paper), "clamp" (conditional integration) or "back-calculation" (with each
    axis's kb of the gains file)."""

    @model_validator(mode="after")
    def _base_case_for_tuned(self):
        if self.base_case is not None and self.mode != "tuned":
            raise KeyedValueError("base_case", "only tuned cases have a base case")
        if self.base_case is None and self.mode == "tuned":
            raise KeyedValueError("base_case", "a tuned case needs the base case whose bandwidth "
                                  "and phase margin it restores")
        return self


class SetpointTable(FileTable):
    x_m: Position = 1.0
    y_m: Position = 1.0
    heading_deg: Heading = 10.0


class InitialTable(FileTable):
    x_m: Position = 0.0
    y_m: Position = 0.0
    heading_deg: Heading = 0.0
    u_mps: BodySpeed = 0.0
    v_mps: BodySpeed = 0.0
    r_deg_s: TurnRate = 0.0


class SimulationTable(FileTable):
    """Run settings; also checked after command-line overrides."""

    duration_s: Duration = 600.0
    """Simulated time [s]."""
    dt_s: Positive = 0.01
    """RK4 step [s]."""
    record_interval_s: Positive = 0.1
    """Recording interval [s], a whole number of steps."""
    seed: Seed = 1
    samples: Samples = 1
    """Monte Carlo samples of the current and the noise."""

    @model_validator(mode="after")
    def _steps_fit(self):
        if self.record_interval_s < self.dt_s:
            raise KeyedValueError("record_interval_s", "must be at least dt_s")
        ratio = self.record_interval_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise KeyedValueError("record_interval_s",
                                  f"must be a whole number of steps of {self.dt_s:g} s, got "
                                  f"{self.record_interval_s:g} s")
        if self.duration_s < 2 * self.record_interval_s:
            raise KeyedValueError("duration_s", f"must cover at least two record intervals "
                                  f"({2 * self.record_interval_s:g} s), got "
                                  f"{self.duration_s:g} s")
        return self


class MetricsTable(FileTable):
    """How the run's metrics are measured (README "Metrics"); the paper's own metrics do not
    depend on it."""

    settling_band_fraction: real_number(gt=0, lt=1) = 0.02
    """Half-width of the band of ``settling_time_band_s`` as a fraction of the step [-], as
    MATLAB's ``stepinfo`` ``SettlingTimeThreshold``."""
    settling_band_m: Positive | None = None
    """Absolute half-width of the band in surge and sway [m], instead of the fraction."""
    settling_band_deg: Positive | None = None
    """Absolute half-width of the band in yaw [deg], instead of the fraction."""
    transient_s: NonNegative | None = None
    """Start of the station-keeping window [s]; default: the final window of the RMS error."""


class CaseFile(FileTable):
    """A case file: vehicle, current, noise, controller and run settings."""

    name: PlainName | None = None
    """Default: the file name."""
    description: Text = ""
    vehicle: PathText
    current: CurrentTable
    noise: NoiseTable = Field(default_factory=NoiseTable)
    control: ControlTable
    setpoint: SetpointTable = Field(default_factory=SetpointTable)
    initial: InitialTable = Field(default_factory=InitialTable)
    simulation: SimulationTable = Field(default_factory=SimulationTable)
    metrics: MetricsTable = Field(default_factory=MetricsTable)

    @model_validator(mode="after")
    def _snapshot_within_the_run(self):
        late = snapshot_time_error(self.control.linearisation, self.simulation.duration_s,
                                   self.simulation.dt_s)
        if late is not None:
            raise KeyedValueError("control.linearisation", late)
        return self


# ----------------------------------------------------------------------------------------------
# Objective files


class BoundsTable(FileTable):
    """Bounds on the linear closed loop of every axis; a bound left out is not checked."""

    rise_time_max_s: NonNegative | None = None
    settling_time_max_s: NonNegative | None = None
    overshoot_max_pct: NonNegative | None = None
    gain_margin_min_db: NonNegative | None = None
    """Bound on |GM| in both directions [dB]: increase margin >= it, reduction margin <= -it."""
    gain_reduction_margin_min_db: NonNegative | None = None
    """Bound on the gain-reduction margin alone [dB], in place of gain_margin_min_db there."""


class ObjectiveGridTable(FileTable):
    """The grid searched per axis, each as [low, high, points]."""

    bandwidth_rad_s: GridRange = [0.3, 3.0, 12]
    """Log-spaced crossover frequencies [rad/s]."""
    phase_margin_deg: GridRange = [40.0, 80.0, 9]
    """Linearly spaced phase margins [deg]."""


class DesignTable(FileTable):
    n_factor: Positive = 100.0
    """Derivative filter N = n_factor * bandwidth [-]."""
    ms_max: SensitivityBound = 2.0
    """Peak-sensitivity bound of every design [-]."""
    n_max_rad_s: Positive | None = None
    """Cap on the derivative filter, N = min(n_factor * bandwidth, n_max) [rad/s]; default:
    half RK4's real-axis stability limit at the case's step, 0.5 * 2.78 / dt."""
    alphas: Alphas = ["max-integral-gain"]
    """Free-parameter choices alpha = Td/Ti tried in turn: "max-integral-gain" or numbers."""
    setpoint_weight_b: SetpointWeight = 1.0
    """Set-point weight b of the proportional terms of the designs [-] (1: the paper's PID)."""
    setpoint_weight_c: SetpointWeight = 1.0
    """Set-point weight c of the derivative terms [-] (0: no derivative kick)."""


class RefineTable(FileTable):
    """How `bluerov tune --refine` searches on the nonlinear model: the cost's weights
    (cost = IAE / IAE of the start + bound_weight * relative excess over the bounds
    + saturation_weight * share of the run at the thrust limit) and the parameters searched."""

    bound_weight: NonNegative = 10.0
    """Weight of a bound missed by 100 % [-]."""
    saturation_weight: NonNegative = 1.0
    """Weight of saturating the whole experiment [-]."""
    setpoint_weights: Annotated[bool, Field(strict=True)] = True
    """Search the set-point weights b and c in [0, 1] besides Kp, Ki and Kd."""


class ObjectiveFile(FileTable):
    """A tuning objective: bounds, how to choose among the designs that meet them, the grid,
    the design options and the refinement."""

    name: PlainName | None = None
    """Default: the file name."""
    description: Text = ""
    select: Literal[SELECT_RULES] = "max-integral-gain"
    bounds: BoundsTable
    grid: ObjectiveGridTable = Field(default_factory=ObjectiveGridTable)
    design: DesignTable = Field(default_factory=DesignTable)
    refine: RefineTable = Field(default_factory=RefineTable)


# ----------------------------------------------------------------------------------------------
# Sweep files

GRID_KEYS = ("speed_mps", "heading_deg", "cv", "correlation_time_s", "noise", "gains")
"""Case keys a sweep grid may vary."""


class SweepObjectiveTable(FileTable):
    gains: PathText
    """Base-case gains of this objective; tuned on the base case when missing and objective
    is given."""
    objective: Text | None = None
    """An objective name (configs/objectives/) or file."""


class SweepGridTable(FileTable):
    """Case keys varied over their cartesian product, in the order given."""

    model_config = ConfigDict(json_schema_extra={"minProperties": 1})
    speed_mps: Speeds | None = None
    heading_deg: Headings | None = None
    cv: CoefficientsOfVariation | None = None
    correlation_time_s: PositiveValues | None = None
    noise: NoiseLevels | None = None
    gains: PathTexts | None = None

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data):
        if isinstance(data, dict):
            if not data:
                raise ValueError("empty grid: give at least one key, or leave [grid] out")
            for key in data:
                if key not in GRID_KEYS:
                    raise KeyedValueError(key, f"unknown case key; a grid varies "
                                          f"{', '.join(GRID_KEYS)}")
        return data


class SweepFile(FileTable):
    """A sweep: cases x objectives x grid points x Monte Carlo samples."""

    name: PlainName | None = None
    """Default: the file name."""
    description: Text = ""
    cases: CasePatterns
    """Case files or glob patterns."""
    base_case: PathText | None = None
    """Where missing objective gains are tuned."""
    samples: Samples = 1
    """Monte Carlo samples per case, objective and grid point."""
    seed: Seed = 1
    timeseries: Literal[TIMESERIES_CHOICES] = "first-sample"
    """Which scenarios keep their time series."""
    duration_s: Duration | None = None
    """Overrides the cases' duration [s]."""
    objectives: dict[str, SweepObjectiveTable] = {}
    """Empty: each case runs with its own gains."""
    grid: SweepGridTable | None = None

    @model_validator(mode="after")
    def _gains_one_way(self):
        if self.grid is not None and self.grid.gains is not None and self.objectives:
            raise KeyedValueError("grid.gains", "a sweep varies gains either by objectives or "
                                  "by grid")
        return self


SCHEMAS = {"case": CaseFile, "gains": GainsFile, "vehicle": VehicleFile,
           "objective": ObjectiveFile, "sweep": SweepFile}
"""The schema of each kind of file."""
SCHEMA_KINDS = tuple(SCHEMAS)
"""The kinds of file bluerov reads: case, gains, vehicle, objective, sweep."""


# ----------------------------------------------------------------------------------------------
# Schema errors to one line: the dotted key and a short message


def _validated(schema: type[BaseModel], data, path, *, prefix: tuple = ()):
    """``data`` checked against ``schema``, or the first error as a :class:`ConfigError`.

    ``prefix`` is where ``data`` sits in the file (e.g. ``("simulation",)``).
    """
    try:
        return schema.model_validate(data)
    except ValidationError as exc:
        raise _config_error(path, prefix, exc.errors()[0]) from None


def _config_error(path, prefix: tuple, error: dict) -> ConfigError:
    """One pydantic error as ``file: key: message``.

    List indices are left out of the key (``damping.linear``, not ``damping.linear.1``) and
    turn "must ..." into "values must ..."; in an array of tables the message says which table
    (``([[thrusters.thruster]] number 2)``); a :class:`KeyedValueError` adds its key.
    """
    loc = (*prefix, *error["loc"])
    cause = (error.get("ctx") or {}).get("error")
    keys = [str(part) for part in loc if not isinstance(part, int)]
    if isinstance(cause, KeyedValueError):
        keys.append(cause.key)
    message = _message(error)
    if isinstance(loc[-1] if loc else None, int) and message.startswith("must "):
        message = f"values {message}"
    tables = [k for k in range(len(loc) - 1) if isinstance(loc[k], int)
              and isinstance(loc[k + 1], str)]  # an array of tables: which one
    if tables:
        k = tables[-1]
        array = ".".join(str(part) for part in loc[:k] if not isinstance(part, int))
        message = f"{message} ([[{array}]] number {loc[k] + 1})"
    return ConfigError(path, ".".join(keys) or None, message)


def _message(error: dict) -> str:
    """The few words of a pydantic error, with the value at fault."""
    kind, value, ctx = error["type"], error.get("input"), error.get("ctx") or {}
    got = f"{type(value).__name__} {value!r}"
    if kind == "missing":
        return "missing value"
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "value_error":
        return str(ctx["error"])
    if kind == "float_type":
        if isinstance(value, int) and not isinstance(value, bool):
            return "is too large"  # an integer beyond the range of a float
        return f"must be a number, got {got}"
    if kind == "finite_number":
        return f"must be finite, got {value}"
    if kind == "int_type":
        return f"must be an integer, got {got}"
    if kind == "string_type":
        return f"must be a string, got {got}"
    if kind == "literal_error":
        return f"must be {ctx['expected']}, got {value!r}"
    if kind == "greater_than":
        what = "positive" if ctx["gt"] == 0 else f"greater than {_number(ctx['gt'])}"
        return f"must be {what}, got {_number(value)}"
    if kind in ("greater_than_equal", "less_than_equal"):
        bound = "at least" if kind == "greater_than_equal" else "at most"
        limit = ctx.get("ge", ctx.get("le"))
        return f"must be {bound} {_number(limit)}, got {_number(value)}"
    if kind in ("too_short", "too_long"):
        if ctx.get("min_length") == 1:
            return "must be a non-empty list"
        length = ctx.get("min_length", ctx.get("max_length"))
        if isinstance(value, list) and any(isinstance(item, dict) for item in value):
            bound = "at least" if kind == "too_short" else "at most"  # an array of tables
            return f"must have {bound} {length} tables, got {len(value)}"
        return f"must be a list of {length} values, got {value!r}"  # lists of a fixed length
    if kind == "list_type":
        return f"must be a list, got {got}"
    if kind in ("model_type", "dict_type"):
        return f"must be a table, got {type(value).__name__}"
    return error["msg"]


def _number(value) -> str:
    """Integers in full (counts, seeds), real numbers short."""
    return str(value) if isinstance(value, int) else f"{value:g}"


# ----------------------------------------------------------------------------------------------
# JSON Schema


class _TomlJsonSchema(GenerateJsonSchema):
    """JSON Schema of TOML documents: TOML has no null, so an optional key is one left out."""

    def nullable_schema(self, schema):
        return self.generate_inner(schema["schema"])

    def default_schema(self, schema):
        if schema.get("default", ...) is None:
            return self.generate_inner(schema["schema"])
        return super().default_schema(schema)


def json_schema(kind: str) -> dict:
    """The JSON Schema (draft 2020-12) of a kind of file, for editors that validate TOML.

    Parameters
    ----------
    kind : str
        One of :data:`SCHEMA_KINDS`.

    Returns
    -------
    dict
        The schema: types, ranges, choices, keys and the simpler rules across keys (level or
        sigma, quadratic or drag parameters, base_case for tuned cases); not whether the files
        it names exist, nor the arithmetic of the run settings.
    """
    if kind not in SCHEMAS:
        raise ConfigError(None, "kind", f"must be one of {', '.join(SCHEMA_KINDS)}, got {kind!r}")
    schema = SCHEMAS[kind].model_json_schema(schema_generator=_TomlJsonSchema)
    return {"$schema": _TomlJsonSchema.schema_dialect, **schema}


# ----------------------------------------------------------------------------------------------
# Vehicles and gains: files to the package's objects (paths resolved, files read)


def _file_path(path, key: str, value: str) -> Path:
    """``value``, a path relative to the file ``path``, resolved; the file must exist."""
    resolved = (Path(path).parent / value).resolve()
    if not resolved.is_file():
        raise ConfigError(path, key, f"file not found: {value}")
    return resolved


def _given_or_stem(path, name: str | None) -> str:
    """The name a file gives, or else the file's stem."""
    return Path(path).stem if name is None else name


def _name(path, value: str | None) -> str:
    """A run name: the one given or the file stem, checked as a folder name."""
    try:
        return plain_name(_given_or_stem(path, value))
    except ValueError as exc:
        raise ConfigError(path, "name", str(exc)) from None


def load_vehicle(path) -> Vehicle:
    """Read a vehicle file (see ``configs/vehicles/bluerov2-paper.toml``)."""
    doc = _validated(VehicleFile, read_toml(path), path)
    return replace(_vehicle(doc, _given_or_stem(path, doc.name)),
                   thrusters=_thruster_layout(path, doc.thrusters))


def _thruster_layout(path, table: ThrustersTable | None) -> ThrusterLayout | None:
    """The layout of a vehicle file's [thrusters] table (None without one)."""
    if table is None:
        return None
    units = tuple(Thruster(**u.model_dump(exclude={"angle_deg", "factors"}),
                           angle_rad=math.radians(u.angle_deg)) for u in table.thruster)
    factors = table.thruster[0].factors and tuple(tuple(u.factors) for u in table.thruster)
    try:
        return ThrusterLayout(units, factors=factors, name=table.layout)
    except ValueError as exc:  # a geometry that cannot mix every demand
        raise ConfigError(path, "thrusters", str(exc)) from None


def load_gains(path) -> GainSet:
    """Read a gains file: tables ``[surge]``, ``[sway]``, ``[yaw]`` with kp, ki, kd, n and,
    optionally, the set-point weights b, c and the back-calculation gain kb."""
    doc = _validated(GainsFile, read_toml(path), path)
    tables = [getattr(doc, axis) for axis in AXES]
    provenance = dict(doc.provenance)
    targets = {axis: t.model_dump(include=set(TARGET_KEYS), exclude_none=True)
               for axis, t in zip(AXES, tables)}
    if any(targets.values()):
        provenance = {**provenance, "targets": targets}
    return GainSet(*(PIDGains(kp=t.kp, ki=t.ki, kd=t.kd, n=t.n, b=t.b, c=t.c, kb=t.kb)
                     for t in tables),
                   name=_given_or_stem(path, doc.name),
                   provenance=provenance)


def gains_to_dict(gains: GainSet, *, targets=None, description=None) -> dict:
    """The TOML document of a gain set (inverse of :func:`load_gains`)."""
    doc = {"name": gains.name}
    if description:
        doc["description"] = description
    for axis, g in zip(AXES, gains.axes):
        doc[axis] = {"kp": g.kp, "ki": g.ki, "kd": g.kd, "n": g.n}
        # The 2-DOF keys only where they differ from the paper's controller and Simulink's Kb.
        doc[axis].update({key: value for key, value, default in
                          (("b", g.b, 1.0), ("c", g.c, 1.0),
                           ("kb", g.kb, DEFAULT_BACK_CALCULATION_GAIN)) if value != default})
        if targets and axis in targets:
            doc[axis].update(targets[axis])
    provenance = {k: v for k, v in gains.provenance.items() if k != "targets"}
    if provenance:
        doc["provenance"] = provenance
    return doc


# ----------------------------------------------------------------------------------------------
# Cases


@dataclass(frozen=True)
class Case:
    """A case file, resolved: everything needed to build its scenarios.

    Attributes
    ----------
    name : str
        Case name (the file stem unless given).
    path : Path
        Where it was read from.
    vehicle : Vehicle
    vehicle_path : Path
    current : CurrentModel
    noise_level : str
        ``off``, ``lv1``, ``lv2`` or ``custom``.
    noise_sigma : tuple of float
        [m, m, rad].
    control_mode : str
        ``fixed`` or ``tuned``.
    gains : GainSet
        The gains file's gains (for ``tuned`` cases, the base gains to re-tune from).
    gains_path : Path
    base_case_path : Path or None
        ``tuned``: the case whose bandwidth and phase margin the re-tuning restores.
    linearisation : str
        ``operating-point``, ``still-water`` or ``snapshot[:T]``.
    anti_windup : str
        ``none``, ``clamp`` or ``back-calculation``.
    setpoint : tuple of float
        [m, m, rad].
    initial_state : tuple of float
        [m, m, rad, m/s, m/s, rad/s].
    duration_s, dt_s, record_interval_s : float
        [s].
    seed : int
    samples : int
        Monte Carlo samples.
    description : str
    angles_deg : tuple of float, optional
        The set-point heading, initial heading [deg] and initial yaw rate [deg/s] as the file
        gives them, so that :meth:`to_dict` writes the file's numbers back (``degrees(radians(a))``
        is not always ``a``); None for a case built in code.
    metrics : MetricSettings
        The ``[metrics]`` table.
    """

    name: str
    path: Path
    vehicle: Vehicle
    vehicle_path: Path
    current: CurrentModel
    noise_level: str
    noise_sigma: tuple
    control_mode: str
    gains: GainSet
    gains_path: Path
    base_case_path: Path | None
    linearisation: str
    anti_windup: str
    setpoint: tuple
    initial_state: tuple
    duration_s: float
    dt_s: float
    record_interval_s: float
    seed: int
    samples: int
    description: str = ""
    metrics: MetricSettings = MetricSettings()
    angles_deg: tuple | None = field(default=None, compare=False)

    def with_overrides(self, **changes) -> Case:
        """A copy with some fields replaced (command-line overrides), re-validated."""
        case = replace(self, **{k: v for k, v in changes.items() if v is not None})
        _check_run_settings(case)
        return case

    def scenarios(self, gains: GainSet | None = None, *, first_index: int = 0) -> list[Scenario]:
        """One scenario per Monte Carlo sample, with stream indices from ``first_index``."""
        gains = self.gains if gains is None else gains
        return [Scenario(name=self.name, vehicle=self.vehicle, gains=gains, current=self.current,
                         noise_sigma=self.noise_sigma, setpoint=self.setpoint,
                         initial_state=self.initial_state, duration_s=self.duration_s,
                         dt_s=self.dt_s, record_interval_s=self.record_interval_s,
                         seed=self.seed, index=first_index + k, sample=k,
                         anti_windup=self.anti_windup, metrics=self.metrics)
                for k in range(self.samples)]

    def to_dict(self) -> dict:
        """The case as a TOML document with every default filled in (for manifests)."""
        sp, x0 = self.setpoint, self.initial_state
        heading_deg, initial_heading_deg, r_deg_s = self.angles_deg or (
            math.degrees(sp[2]), math.degrees(x0[2]), math.degrees(x0[5]))
        control = {"mode": self.control_mode, "gains": str(self.gains_path),
                   "anti_windup": self.anti_windup, "linearisation": self.linearisation}
        if self.base_case_path is not None:
            control["base_case"] = str(self.base_case_path)
        noise = ({"sigma": list(self.noise_sigma)} if self.noise_level == "custom"
                 else {"level": self.noise_level})
        return {
            "name": self.name, "description": self.description,
            "vehicle": str(self.vehicle_path),
            "current": {"speed_mps": self.current.speed_mps,
                        "heading_deg": self.current.heading_deg, "cv": self.current.cv,
                        "correlation_time_s": self.current.correlation_time_s},
            "noise": noise,
            "control": control,
            "setpoint": {"x_m": sp[0], "y_m": sp[1], "heading_deg": heading_deg},
            "initial": {"x_m": x0[0], "y_m": x0[1], "heading_deg": initial_heading_deg,
                        "u_mps": x0[3], "v_mps": x0[4], "r_deg_s": r_deg_s},
            "simulation": {"duration_s": self.duration_s, "dt_s": self.dt_s,
                           "record_interval_s": self.record_interval_s, "seed": self.seed,
                           "samples": self.samples},
            "metrics": {k: v for k, v in asdict(self.metrics).items() if v is not None},
        }


def _check_run_settings(case: Case) -> None:
    """The run settings of ``case`` against the schema of ``[simulation]`` (after overrides)."""
    _validated(SimulationTable, {"duration_s": case.duration_s, "dt_s": case.dt_s,
                                 "record_interval_s": case.record_interval_s, "seed": case.seed,
                                 "samples": case.samples},
               case.path, prefix=("simulation",))


def load_case(path) -> Case:
    """Read and validate a case file (format: README, "Case files")."""
    path = Path(path).resolve() if Path(path).exists() else Path(path)
    doc = _validated(CaseFile, read_toml(path), path)
    vehicle_path = _file_path(path, "vehicle", doc.vehicle)
    vehicle = load_vehicle(vehicle_path)
    cur, noise, control = doc.current, doc.noise, doc.control
    current = CurrentModel(speed_mps=cur.speed_mps, heading_deg=cur.heading_deg, cv=cur.cv,
                           correlation_time_s=cur.correlation_time_s)
    if noise.sigma is not None:
        level, sigma = "custom", tuple(noise.sigma)
    else:
        level, sigma = noise.level, tuple(NOISE_LEVELS[noise.level])
    gains_path = _file_path(path, "control.gains", control.gains)
    base_case_path = (None if control.base_case is None
                      else _file_path(path, "control.base_case", control.base_case))
    gains = load_gains(gains_path)
    sp, ini, sim = doc.setpoint, doc.initial, doc.simulation
    return Case(name=_name(path, doc.name), path=path, vehicle=vehicle, vehicle_path=vehicle_path,
                current=current, noise_level=level, noise_sigma=sigma, control_mode=control.mode,
                gains=gains, gains_path=gains_path, base_case_path=base_case_path,
                linearisation=control.linearisation, anti_windup=control.anti_windup,
                setpoint=(sp.x_m, sp.y_m, math.radians(sp.heading_deg)),
                initial_state=(ini.x_m, ini.y_m, math.radians(ini.heading_deg), ini.u_mps,
                               ini.v_mps, math.radians(ini.r_deg_s)),
                duration_s=sim.duration_s, dt_s=sim.dt_s,
                record_interval_s=sim.record_interval_s, seed=sim.seed, samples=sim.samples,
                description=doc.description,
                angles_deg=(sp.heading_deg, ini.heading_deg, ini.r_deg_s),
                metrics=MetricSettings(**doc.metrics.model_dump()))


# ----------------------------------------------------------------------------------------------
# Objectives


def load_objective(path):
    """Read an objective file (``configs/objectives/balanced.toml``) into a tuning Objective.

    Returns ``(objective, design)`` where ``design`` holds ``n_factor``, ``ms_max``,
    ``n_max_rad_s``, ``alphas`` and ``setpoint_weights`` ``(b, c)``.
    """
    doc = _validated(ObjectiveFile, read_toml(path), path)
    grid, design = doc.grid, doc.design
    bandwidth, phase = grid.bandwidth_rad_s, grid.phase_margin_deg
    try:
        objective = Objective(name=_given_or_stem(path, doc.name), select=doc.select,
                              bandwidth_grid=(bandwidth[0], bandwidth[1], int(bandwidth[2])),
                              phase_margin_grid=(phase[0], phase[1], int(phase[2])),
                              **doc.bounds.model_dump())
    except ValueError as exc:
        message = str(exc)
        for attribute, key in (("bandwidth_grid", "grid.bandwidth_rad_s"),
                               ("phase_margin_grid", "grid.phase_margin_deg")):
            if message.startswith(attribute):  # the file's key, not the Objective's
                raise ConfigError(path, key, message.removeprefix(attribute).lstrip(": ")
                                  ) from None
        raise ConfigError(path, "grid", message) from None
    return objective, {"n_factor": design.n_factor, "ms_max": design.ms_max,
                       "n_max_rad_s": design.n_max_rad_s, "alphas": tuple(design.alphas),
                       "setpoint_weights": (design.setpoint_weight_b, design.setpoint_weight_c)}


def load_refinement(path) -> RefineSettings:
    """The ``[refine]`` table of an objective file: how ``bluerov tune --refine`` searches."""
    table = _validated(ObjectiveFile, read_toml(path), path).refine
    return RefineSettings(RefineCost(table.bound_weight, table.saturation_weight),
                          setpoint_weights=table.setpoint_weights)


def resolve_objective(value, *, base=None, key=None):
    """An objective given as a name of ``configs/objectives/`` or a file path.

    ``base`` and ``key`` name the file and key that asked for it, for the error message.
    """
    candidate = Path(value)
    if candidate.suffix != ".toml":
        candidate = OBJECTIVES / f"{value}.toml"
    elif base is not None and not candidate.is_absolute():
        candidate = Path(base).parent / candidate
    if not candidate.is_file():
        raise ConfigError(base, key or "--objective", f"objective not found: {value}")
    return candidate.resolve()


# ----------------------------------------------------------------------------------------------
# Sweeps


@dataclass(frozen=True)
class SweepObjective:
    """One tuning objective of a sweep: the base gains it uses and how to make them.

    Attributes
    ----------
    name : str
    gains_path : Path
        Base-case gains for this objective (may not exist yet when ``objective_path`` is given).
    objective_path : Path or None
        Objective file used to tune the gains on the base case when the gains file is missing.
    """

    name: str
    gains_path: Path
    objective_path: Path | None


@dataclass(frozen=True)
class Sweep:
    """A sweep file, resolved.

    Attributes
    ----------
    name, description : str
    path : Path
    cases : tuple of Case
    objectives : tuple of SweepObjective
        Empty: each case runs with its own gains file (objective ``case``).
    base_case : Case or None
        Where missing objective gains are tuned.
    samples : int
        Monte Carlo samples per case, objective and grid point.
    seed : int
    grid : dict
        Case key -> tuple of values (cartesian product); empty for no grid.
    timeseries : str
        Which scenarios keep their time series: ``none``, ``first-sample`` or ``all``.
    duration_s : float or None
        Overrides the cases' duration.
    """

    name: str
    description: str
    path: Path
    cases: tuple
    objectives: tuple
    base_case: Case | None
    samples: int
    seed: int
    grid: dict
    timeseries: str
    duration_s: float | None


def _expand_case_patterns(path: Path, patterns: list[str]) -> list[Path]:
    found = []
    for pattern in patterns:
        full = str(path.parent / pattern)  # an absolute pattern stays absolute
        matches = sorted(Path(m) for m in glob.glob(full)) if any(ch in pattern for ch in "*?[") \
            else [Path(full)]
        matches = [m.resolve() for m in matches if m.is_file()]
        if not matches:
            raise ConfigError(path, "cases", f"{pattern!r} matches no file")
        found.extend(m for m in matches if m not in found)
    return found


def load_sweep(path) -> Sweep:
    """Read and validate a sweep file (format: README, "Sweeps")."""
    path = Path(path).resolve() if Path(path).exists() else Path(path)
    data = read_toml(path)
    doc = _validated(SweepFile, data, path)
    name = _name(path, doc.name)
    cases = tuple(load_case(p) for p in _expand_case_patterns(path, doc.cases))
    for case in cases:
        try:
            case.with_overrides(duration_s=doc.duration_s, samples=doc.samples, seed=doc.seed)
        except ConfigError as exc:
            raise ConfigError(path, "duration_s" if doc.duration_s is not None else "samples",
                              f"{Path(case.path).name}: {exc.message}") from None
    base_case = (None if doc.base_case is None
                 else load_case(_file_path(path, "base_case", doc.base_case)))

    objectives = []
    for objective_name, entry in doc.objectives.items():
        key = f"objectives.{objective_name}"
        try:  # it names figures and the rows of the tables
            plain_name(objective_name)
        except ValueError as exc:
            raise ConfigError(path, "objectives", f"{objective_name!r}: {exc}") from None
        objective_path = (None if entry.objective is None
                          else resolve_objective(entry.objective, base=path,
                                                 key=f"{key}.objective"))
        gains_path = (path.parent / entry.gains).resolve()
        if gains_path.is_file():
            load_gains(gains_path)
        elif objective_path is None:
            raise ConfigError(path, f"{key}.gains", f"file not found: {entry.gains}")
        elif base_case is None:
            raise ConfigError(path, f"{key}.gains",
                              f"{entry.gains} is missing; tuning it needs base_case")
        objectives.append(SweepObjective(objective_name, gains_path, objective_path))

    grid = {}
    for key in data.get("grid", {}):  # in the file's order: it orders the cartesian product
        values = getattr(doc.grid, key)
        repeated = [value for k, value in enumerate(values) if value in values[:k]]
        if repeated:  # a point twice would be its samples twice, as if more were drawn
            raise ConfigError(path, f"grid.{key}", f"values must differ, got {repeated[0]!r} "
                              "more than once")
        if key == "gains":
            values = [_file_path(path, "grid.gains", value) for value in values]
            named: dict[str, Path] = {}
            for gains_path in values:  # a gains set is known by its name in the tables
                other = named.setdefault(load_gains(gains_path).name, gains_path)
                if other != gains_path:
                    raise ConfigError(path, "grid.gains", f"{other} and {gains_path} have one "
                                      f"name, {load_gains(gains_path).name!r}: name them apart")
        grid[key] = tuple(values)
    return Sweep(name=name, description=doc.description, path=path, cases=cases,
                 objectives=tuple(objectives), base_case=base_case, samples=doc.samples,
                 seed=doc.seed, grid=grid, timeseries=doc.timeseries, duration_s=doc.duration_s)


# ----------------------------------------------------------------------------------------------
# Any file


def detect_kind(path) -> str:
    """Guess what a TOML file is from its top-level keys: vehicle, gains, case, ..."""
    data = read_toml(path)
    if "cases" in data:
        return "sweep"
    if "select" in data or "bounds" in data:
        return "objective"
    if any(key.lower() in AXES for key in data):  # the loader names an axis missing or misspelt
        return "gains"
    if "mass_kg" in data:
        return "vehicle"
    if "current" in data or "control" in data:
        return "case"
    raise ConfigError(path, None, "cannot tell what kind of file this is: it has none of the "
                      "keys of a case (current, control), gains (surge, sway, yaw), a vehicle "
                      "(mass_kg), an objective (select, bounds) or a sweep (cases)")


LOADERS = {"vehicle": load_vehicle, "gains": load_gains, "case": load_case,
           "objective": load_objective, "sweep": load_sweep}
"""Loader of each kind of file."""


def load_any(path):
    """Load a file of any known kind, for ``bluerov validate``; returns ``(kind, object)``."""
    kind = detect_kind(path)
    return kind, LOADERS[kind](path)
