"""``CapabilityStudy``: the DP capability polar of a vehicle or case (DNV-ST-0111 style).

The numerics are :mod:`bluerov_cli.capability`; this module reads the files, runs the static
curves and the one batch of the dynamic analysis, and owns the result's files. It also gives the
sweep's warnings of mean currents beyond the static capability
(:func:`warn_sweep_beyond_capability`, a case's line from
:func:`bluerov_cli.studies.common.current_warning`, which ``run`` and ``tune`` print).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli import capability, config, results, tables
from bluerov_cli import sweep as chunks
from bluerov_cli.drawing import draw_figures
from bluerov_cli.errors import ConfigError
from bluerov_cli.shipped import DEFAULT_CASE
from bluerov_cli.studies.common import (
    Progress,
    check_size,
    check_step,
    current_warning,
    default_folder,
    elapsed,
    run_gains,
    stage,
    step_source,
    with_options,
)
from bluerov_cli.tables import read_csv, read_optional_csv

DYNAMIC_SPEED_MARGIN = 1.2
"""The dynamic speeds reach this multiple of the largest static capability (clip) [-]."""

NO_ALLOCATION_NOTE = ("the simulated vehicle applies its thrusters' mixed force (ArduSub's "
                      "mixing) where the vehicle file has [thrusters], else the per-axis clip "
                      "of [propulsion]")
"""Said in the manifest and the command's output."""


CURRENT_GRID_KEYS = ("speed_mps", "heading_deg")
"""The keys of a sweep grid that move the mean current."""


def warn_sweep_beyond_capability(sweep: config.Sweep, note=None) -> None:
    """:func:`~bluerov_cli.studies.common.warn_beyond_capability` of a sweep: per case, the
    first of its grid's mean currents beyond the static capability and how many of them are."""
    if note is None:
        return
    grid = {key: values for key, values in sweep.grid.items() if key in CURRENT_GRID_KEYS}
    for case in sweep.cases:
        lines = [line for point in chunks.grid_points(grid)
                 if (line := current_warning(chunks.apply_grid_point(case, point)))]
        if len(lines) > 1:
            note(f"{lines[0]}; and {len(lines) - 1} more of the sweep's currents")
        elif lines:
            note(lines[0])


MAX_DIRECTIONS = 3600
"""Most directions of a polar (a step of 0.1 deg): the static curves alone take seconds there."""
RECORDED_PER_STEP = 6
"""Signals a dynamic capability run records of each scenario (for its memory estimate)."""


def _check_size(case, n_directions: int, *, dynamic: bool, n_speeds: int, batch_size: int,
                limits: bool) -> None:
    """:func:`~bluerov_cli.studies.common.check_size` of the dynamic stage: every direction ×
    speed × sample of ``case``, ``batch_size`` of them recorded at a time."""
    if n_directions > MAX_DIRECTIONS:
        raise ConfigError(None, "--direction-step", f"at most {MAX_DIRECTIONS} directions (a "
                          f"step of {360 / MAX_DIRECTIONS:g} deg or more), got {n_directions}")
    if dynamic:
        n_scenarios = n_directions * n_speeds * case.samples
        try:
            check_size(case.path, scenarios=n_scenarios, limits=limits,
                       steps=round(case.duration_s / case.dt_s),
                       recorded_values=min(n_scenarios, batch_size) * RECORDED_PER_STEP
                       * (case.duration_s / case.record_interval_s + 1))
        except ConfigError as exc:  # the options' doing, not the case file's
            raise ConfigError(None, "--direction-step, --samples, --duration", exc.message
                              ) from None


@dataclass(frozen=True)
class CapabilityStudy:
    """Static and dynamic capability of a case's vehicle, per current direction.

    Attributes
    ----------
    case : Case
        Its controller (:func:`~bluerov_cli.studies.common.run_gains`), noise, current variation,
        set-point and run settings drive the dynamic analysis (``duration_s`` and ``samples``
        as overridden).
    directions_deg : tuple of float
        Directions the current flows toward, relative to the heading [deg].
    n_speeds : int
        Speeds of the dynamic grid, up to :data:`DYNAMIC_SPEED_MARGIN` times the largest static
        capability (clip).
    max_error_m : float
        Bound on the p95 horizontal error [m].
    dynamic : bool
        Run the dynamic analysis.
    batch_size : int
        Most scenarios per vectorised chunk (the numbers do not depend on it).
    limits : bool
        Refuse a dynamic analysis past the size limits.
    """

    case: config.Case
    directions_deg: tuple
    n_speeds: int = 20
    max_error_m: float = 1.0
    dynamic: bool = True
    batch_size: int = 1024
    limits: bool = True

    @classmethod
    def from_files(cls, path, *, direction_step_deg=10.0, samples=8, duration=120.0,
                   **options) -> CapabilityStudy:
        """The study of a vehicle file (on the paper's base case) or a case file."""
        path = Path(path)
        for option, value in (("--max-error", options.get("max_error_m", 1.0)),
                              ("--duration", duration)):
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(None, option, f"must be positive, got {value:g}")
        if config.detect_kind(path) == "vehicle":
            case = config.load_case(DEFAULT_CASE)
            case = case.with_overrides(vehicle=config.load_vehicle(path),
                                       vehicle_path=path.resolve(), name=path.stem)
        else:
            case = config.load_case(path)
        case = with_options(case, samples=samples, duration_s=duration)
        n = round(360.0 / direction_step_deg) if direction_step_deg > 0 else 0
        if n < 1 or abs(n * direction_step_deg - 360.0) > 1e-9:
            raise ConfigError(None, "--direction-step", f"must divide 360 deg, got "
                              f"{direction_step_deg:g}")
        settings = {name: options.get(name, getattr(cls, name))
                    for name in ("dynamic", "n_speeds", "batch_size", "limits")}
        _check_size(case, n, **settings)  # before any work, the list of directions too
        return cls(case, tuple(k * direction_step_deg for k in range(n)), **options)

    def default_folder(self) -> Path:
        """``results/capability-NAME``."""
        return default_folder(f"capability-{self.case.name}")

    def speeds(self, static_applied: np.ndarray) -> np.ndarray:
        """The dynamic speed grid [m/s], up to a margin above the largest static capability of
        what the simulation applies."""
        return capability.speed_grid(DYNAMIC_SPEED_MARGIN * float(np.max(static_applied)),
                                     self.n_speeds)

    def run(self, progress: Progress = None) -> CapabilityResult:
        """The static curves, then the dynamic batch (a stage counted in scenarios)."""
        started = time.perf_counter()
        case, directions = self.case, np.asarray(self.directions_deg)
        _check_size(case, len(directions), dynamic=self.dynamic, n_speeds=self.n_speeds,
                    batch_size=self.batch_size, limits=self.limits)
        polar = pd.DataFrame({"direction_deg": directions,
                              "static_applied_mps": capability.static_curve(
                                  case.vehicle, directions, "applied"),
                              "static_clip_mps": capability.static_curve(case.vehicle,
                                                                         directions, "clip")})
        polar["static_thrusters_mps"] = (np.nan if case.vehicle.thrusters is None else
                                         capability.static_curve(case.vehicle, directions,
                                                                 "thrusters"))
        grid = None
        if self.dynamic:
            speeds = self.speeds(polar["static_applied_mps"].to_numpy())
            scenarios = capability.dynamic_scenarios(case.scenarios(run_gains(case))[0],
                                                     directions, speeds, case.samples)
            check_step(scenarios[:1], source=step_source(case))
            with stage(progress, f"{case.name}: {len(scenarios)} scenarios", "scenarios"
                       ) as update:
                errors = capability.station_errors(scenarios, batch_size=self.batch_size,
                                                   progress=update)
            shape = (len(directions), len(speeds), case.samples)
            polar["dynamic_mps"] = capability.dynamic_curve(errors.reshape(shape), speeds,
                                                            self.max_error_m)
            index = pd.MultiIndex.from_product([directions, speeds, range(case.samples)],
                                               names=["direction_deg", "speed_mps", "sample"])
            grid = pd.DataFrame({"p95_radius_after_transient_m": errors},
                                index=index).reset_index()
        settings = {"max_error_m": self.max_error_m, "n_speeds": self.n_speeds,
                    "dynamic": self.dynamic, "note": NO_ALLOCATION_NOTE,
                    "sample_percentile": capability.SAMPLE_PERCENTILE}
        if case.vehicle.thrusters is not None:  # the allocation's effective per-axis limits
            settings["thruster_axis_limits"] = case.vehicle.thrusters.axis_limits()
        manifest = results.manifest(
            command="capability", config=case.to_dict(), seed=case.seed,
            wall_time_s=elapsed(started), inputs=results.case_files(case),
            extra={"capability": settings})
        return CapabilityResult(polar=polar, grid=grid, manifest=manifest)


@dataclass(frozen=True, eq=False)  # tables inside: equal results compare by their files
class CapabilityResult:
    """The capability polar and the dynamic grid behind it.

    Attributes
    ----------
    polar : pandas.DataFrame
        Per direction: ``static_applied_mps`` (what the simulation applies: the thrusters'
        mixing, else the per-axis clip), ``static_clip_mps``, ``static_thrusters_mps`` (optimal
        allocation; NaN without thrusters),
        ``dynamic_mps`` (without ``--no-dynamic``: absent) [m/s] (``capability.csv``).
    grid : pandas.DataFrame or None
        Per direction, speed and sample, the p95 horizontal error after the transient [m]
        (``dynamic.csv``).
    manifest : dict
    """

    polar: pd.DataFrame
    grid: pd.DataFrame | None
    manifest: dict

    @property
    def name(self) -> str:
        return self.manifest["config"]["name"]

    def summary(self) -> list[str]:
        """A line per curve (its range over the directions [m/s]), then the note on the
        simulated propulsion."""
        lines = [f"{column}: {values.min():.3g} to {values.max():.3g} m/s"
                 for column, values in self.polar.iloc[:, 1:].items() if values.notna().any()]
        return [*lines, f"note: {self.manifest['capability']['note']}"]

    def save(self, folder, *, figure_format="png") -> None:
        """Write capability.csv, dynamic.csv (with the dynamic analysis), plots/capability.png
        (or ``figure_format``) and manifest.toml."""
        folder = Path(folder)
        tables.atomic_write_csv(folder / "capability.csv", self.polar)
        if self.grid is not None:
            tables.atomic_write_csv(folder / "dynamic.csv", self.grid)
        max_error = self.manifest["capability"]["max_error_m"]
        draw_figures(folder / "plots", "write_capability_plot",
                     {"polar": self.polar, "title": f"{self.name}: DP capability (dynamic: "
                      f"p95 error <= {max_error:g} m)", "figure_format": figure_format})
        results.write_manifest(folder, self.manifest)

    @classmethod
    def load(cls, folder) -> CapabilityResult:
        """The result saved in ``folder``."""
        folder = Path(folder)
        return cls(polar=read_csv(folder / "capability.csv"),
                   grid=read_optional_csv(folder / "dynamic.csv"),
                   manifest=config.read_toml(folder / "manifest.toml"))
