"""TOML files to validated frozen dataclasses, and back.

Each kind of file (case, gains, vehicle, objective, sweep) has one schema: a pydantic model per
table, with typed ranges and no unknown keys (:mod:`bluerov_cli.config_files`, over the value
types of :mod:`bluerov_cli.config_schema`). A file is parsed, checked against its schema, and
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

from pydantic import (
    BaseModel,
    ValidationError,
)
from pydantic.json_schema import GenerateJsonSchema

from bluerov_cli import AXES
from bluerov_cli.allocation import Thruster, ThrusterLayout
from bluerov_cli.config_files import CONTROL_MODES as CONTROL_MODES  # re-exported
from bluerov_cli.config_files import (  # the files' schemas
    SCHEMA_KINDS,
    SCHEMAS,
    TARGET_KEYS,
    CaseFile,
    GainsFile,
    ObjectiveFile,
    SimulationTable,
    SweepFile,
    ThrustersTable,
    VehicleFile,
    vehicle_of_file,
)
from bluerov_cli.config_schema import MAX_CV as MAX_CV  # re-exported: the files' limits
from bluerov_cli.config_schema import MAX_SPEED_MPS as MAX_SPEED_MPS
from bluerov_cli.config_schema import (  # the schemas' value types
    KeyedValueError,
    plain_name,
)
from bluerov_cli.config_schema import dump_toml as dump_toml  # re-exported: the TOML
from bluerov_cli.config_schema import read_toml as read_toml
from bluerov_cli.environment import NOISE_LEVELS, CurrentModel
from bluerov_cli.errors import ConfigError
from bluerov_cli.linearize import (  # LINEARISATIONS: the kinds, for the files' users
    LINEARISATIONS,  # noqa: F401
    )
from bluerov_cli.metric_registry import MetricSettings
from bluerov_cli.pid import DEFAULT_BACK_CALCULATION_GAIN, GainSet, PIDGains
from bluerov_cli.selection import RefineCost, RefineSettings
from bluerov_cli.shipped import OBJECTIVES
from bluerov_cli.simulate import Scenario
from bluerov_cli.tuning import Objective
from bluerov_cli.vehicle import Vehicle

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
    return replace(vehicle_of_file(doc, _given_or_stem(path, doc.name)),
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
                   name=_name(path, doc.name),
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
    name = _name(path, doc.name)
    try:
        objective = Objective(name=name, select=doc.select,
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
        if key == "gains":
            values = [_file_path(path, "grid.gains", value) for value in values]
        _check_distinct(path, f"grid.{key}", values)
        if key == "gains":  # a gains set is known by its name in the tables
            _check_distinct(path, "grid.gains", [load_gains(p).name for p in values],
                            what="the names of its gains files")
        grid[key] = tuple(values)
    return Sweep(name=name, description=doc.description, path=path, cases=cases,
                 objectives=tuple(objectives), base_case=base_case, samples=doc.samples,
                 seed=doc.seed, grid=grid, timeseries=doc.timeseries, duration_s=doc.duration_s)


def _check_distinct(path, key: str, values, *, what: str = "values") -> None:
    """Refuse a value given twice in ``values`` (a grid's: a point twice would be its samples
    twice, counted as more samples of one condition; paths compare resolved)."""
    seen = set()
    for value in values:
        if value in seen:
            shown = repr(str(value) if isinstance(value, Path) else value)
            raise ConfigError(path, key, f"{what} must differ, got {shown} more than once")
        seen.add(value)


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
