"""The schema of each kind of configuration file: a pydantic model per TOML table.

A case, gains, vehicle, objective and sweep file each have one model (:data:`SCHEMAS`), its
tables models of their own, with typed ranges (the value types of
:mod:`bluerov_cli.config_schema`) and no unknown keys. :mod:`bluerov_cli.config` checks files
against them and turns them into the package's objects; :func:`bluerov_cli.config.json_schema`
gives them as JSON Schema. The attributes' docstrings are the schemas' descriptions.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    ConfigDict,
    Field,
    model_validator,
)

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
    real_number,
    triple,
)
from bluerov_cli.config_schema import dump_toml as dump_toml  # re-exported: the TOML
from bluerov_cli.config_schema import read_toml as read_toml
from bluerov_cli.linearize import (  # LINEARISATIONS: the kinds, for the files' users
    LINEARISATIONS,  # noqa: F401
    snapshot_time_error,
)
from bluerov_cli.pid import ANTI_WINDUP, DEFAULT_BACK_CALCULATION_GAIN
from bluerov_cli.tuning import SELECT_RULES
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
        problem = vehicle_of_file(self, "").unphysical()
        if problem is not None:
            raise KeyedValueError(*problem)
        return self


def vehicle_of_file(doc: VehicleFile, name: str) -> Vehicle:
    """The :class:`~bluerov_cli.vehicle.Vehicle` of a validated vehicle file, named ``name``."""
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
