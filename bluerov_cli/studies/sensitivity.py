"""``SensitivityStudy``: the design over a bandwidth × phase-margin grid (paper Section 6)."""

from __future__ import annotations

import inspect
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from bluerov_cli import AXES, analysis, config, results, tables, tuning
from bluerov_cli.drawing import call_now, draw_figures
from bluerov_cli.errors import ConfigError, InfeasibleDesign
from bluerov_cli.linearize import LINEARISATIONS
from bluerov_cli.shipped import DEFAULT_CASE
from bluerov_cli.studies import SENSITIVITY_ALPHA, SENSITIVITY_BANDWIDTH, SENSITIVITY_PHASE_MARGIN
from bluerov_cli.studies.common import (
    Progress,
    check_linearisation,
    default_folder,
    elapsed,
    run_gains,
    stage,
    with_options,
)
from bluerov_cli.tables import read_csv

DESIGN = {name: parameter.default for name, parameter in
          inspect.signature(analysis.sensitivity_grid).parameters.items()
          if name in ("n_factor", "ms_max", "single_crossover")}
"""The design options every grid point uses: those of :func:`~bluerov_cli.analysis.
sensitivity_grid` (read from it, so the manifest states what was used)."""


def parse_alpha(value: str) -> float | None:
    """``--alpha``: None for the max-Ki choice (:data:`SENSITIVITY_ALPHA`), else a positive
    number."""
    if value == SENSITIVITY_ALPHA:
        return None
    try:
        number = float(value)
    except ValueError:
        number = math.nan
    if not (0 < number < math.inf):
        raise ConfigError(None, "--alpha",
                          f"must be {SENSITIVITY_ALPHA} or a positive number; got {value!r}")
    return number


def parse_grids(bandwidth: str, phase_margin: str) -> tuple[tuple, tuple]:
    """``(lo, hi, n)`` of the ``--bandwidth`` [rad/s] and ``--phase-margin`` [deg] grids."""
    grids = []
    for key, spec, upper in (("--bandwidth", bandwidth, math.inf),
                             ("--phase-margin", phase_margin, 180.0)):
        try:
            grids.append(analysis.parse_grid(spec, lower=0.0, upper=upper))
        except ValueError as exc:
            raise ConfigError(None, key, str(exc)) from None
    return grids[0], grids[1]


ALL_READINGS = "all"
"""``--linearisation all``: the study on each plant reading of :data:`~bluerov_cli.linearize.
LINEARISATIONS` (the snapshot at its default time)."""


def parse_readings(value: str | None, duration_s: float, dt_s: float
                   ) -> tuple[str, ...] | None:
    """The plant readings of ``--linearisation``: None (the case's), one, :data:`ALL_READINGS`
    or a comma-separated list, each checked against a run of ``duration_s`` [s] in steps of
    ``dt_s`` [s]."""
    if value is None:
        return None
    readings = LINEARISATIONS if value == ALL_READINGS else tuple(
        part.strip() for part in value.split(","))
    for reading in readings:
        check_linearisation(reading, duration_s, dt_s)
    if len(set(readings)) != len(readings):
        raise ConfigError(None, "--linearisation", f"names a reading twice: {value!r}")
    return readings


def reading_suffix(reading: str) -> str:
    """``-READING`` in the file names of one reading of several (``:`` becomes ``-``)."""
    return "-" + reading.replace(":", "-")


def _grid_text(grid: tuple) -> str:
    """``LO:HI:N`` of a parsed grid."""
    lo, hi, n = grid
    return f"{lo:g}:{hi:g}:{n}"


@dataclass(frozen=True)
class SensitivityStudy:
    """A PID designed exactly at every grid point of each axis, its linear (and optionally
    nonlinear) step metrics, the determination matrices and Table 6.

    Attributes
    ----------
    case : Case
    axes : tuple of str
    bandwidth : tuple
        ``(lo, hi, n)`` of the log-spaced bandwidth grid [rad/s].
    phase_margin : tuple
        ``(lo, hi, n)`` of the linearly spaced phase-margin grid [deg].
    alpha : float, optional
        Fixed ``Td/Ti`` of every design; None for the max-Ki choice under ``Ms <= ms_max``.
    time_domain : bool
        Also run every design on the nonlinear model, in one batch.
    linearisation : str, optional
        The case's by default; ``all`` or a comma-separated list for the study on each of
        several plant readings (:class:`SensitivityReadings`).
    """

    case: config.Case
    axes: tuple = ("surge",)
    bandwidth: tuple = analysis.parse_grid(SENSITIVITY_BANDWIDTH)
    phase_margin: tuple = analysis.parse_grid(SENSITIVITY_PHASE_MARGIN, upper=180.0)
    alpha: float | None = None
    time_domain: bool = False
    linearisation: str | None = None

    @classmethod
    def from_options(cls, case_file=None, *, axis="surge", bandwidth=SENSITIVITY_BANDWIDTH,
                     phase_margin=SENSITIVITY_PHASE_MARGIN, alpha=SENSITIVITY_ALPHA,
                     time_domain=False, duration=None, linearisation=None) -> SensitivityStudy:
        """The study of the command line's options (grids as ``LO:HI:N``, ``axis`` a name or
        ``all``); the case file defaults to the paper's base case."""
        if axis not in (*AXES, "all"):
            raise ConfigError(None, "--axis", f"must be surge, sway, yaw or all; got {axis!r}")
        alpha_value = parse_alpha(alpha)
        bandwidths, margins = parse_grids(bandwidth, phase_margin)
        case = with_options(config.load_case(case_file or DEFAULT_CASE), duration_s=duration)
        parse_readings(linearisation, case.duration_s, case.dt_s)
        return cls(case, AXES if axis == "all" else (axis,), bandwidths, margins, alpha_value,
                   time_domain, linearisation)

    def default_folder(self, *, duration=None) -> Path:
        """``results/sensitivity-CASE`` and each option that is not the default
        (:func:`~bluerov_cli.studies.common.default_folder`); ``duration`` [s] if it was
        given."""
        defaults = SensitivityStudy(self.case)
        changed = {name: getattr(self, name) != getattr(defaults, name)
                   for name in ("axes", "bandwidth", "phase_margin", "alpha")}
        return default_folder(
            f"sensitivity-{self.case.name}",
            axis=("all" if self.axes == AXES else "-".join(self.axes)) if changed["axes"] else None,
            bandwidth=_grid_text(self.bandwidth) if changed["bandwidth"] else None,
            phase_margin=_grid_text(self.phase_margin) if changed["phase_margin"] else None,
            alpha=self.alpha, time_domain=self.time_domain, duration=duration,
            linearisation=self.linearisation)

    @property
    def n_points(self) -> int:
        """Grid points per axis."""
        return int(self.bandwidth[2] * self.phase_margin[2])

    @property
    def readings(self) -> tuple[str, ...]:
        """The plant readings studied (the case's alone by default)."""
        return parse_readings(self.linearisation, self.case.duration_s, self.case.dt_s) or (
            self.case.linearisation,)

    def run(self, progress: Progress = None) -> SensitivityResult | SensitivityReadings:
        """Design every point (a stage counted in designs), then, with :attr:`time_domain`, run
        the nonlinear batch (a stage counted in steps): for each plant reading.

        Raises
        ------
        InfeasibleDesign
            When an axis has too few designed points for the fits.
        """
        readings = self.readings
        if len(readings) == 1:
            return self._run_reading(readings[0], progress)
        started = time.perf_counter()
        parts = {reading: self._run_reading(reading, progress) for reading in readings}
        manifest = dict(next(iter(parts.values())).manifest)
        manifest["config"] = {**{k: v for k, v in manifest["config"].items()
                                 if k != "linearisation"}, "linearisations": list(readings)}
        manifest["wall_time_s"] = elapsed(started)
        return SensitivityReadings(parts, manifest)

    def _run_reading(self, lin: str, progress: Progress) -> SensitivityResult:
        started = time.perf_counter()
        case, names, n_points = self.case, self.axes, self.n_points
        bandwidths = analysis.grid_values(*self.bandwidth, spacing="log")
        margins = analysis.grid_values(*self.phase_margin, spacing="linear")
        plants = tuning.case_plants(case, lin)
        parts = []
        with stage(progress, f"{lin}: designing {len(names)} × {n_points} points", "designs"
                   ) as update:
            for k, name in enumerate(names):
                part = analysis.sensitivity_grid(
                    plants[name], bandwidths, margins, alpha=self.alpha, **DESIGN,
                    progress=lambda done, _, k=k: update(k * n_points + done,
                                                         len(names) * n_points))
                part.insert(0, "axis", name)
                parts.append(part)
        for name, part in zip(names, parts):
            if part["designed"].sum() < analysis.MIN_SAMPLES:
                reasons = part.loc[~part["designed"], "reason"]
                raise InfeasibleDesign(
                    f"{name}: only {int(part['designed'].sum())} of {n_points} grid points have a "
                    f"PID, too few for the fits; e.g. {reasons.iloc[0]}")
        frame = pd.concat(parts, ignore_index=True)
        if self.time_domain:
            with stage(progress, f"nonlinear runs of {int(frame['designed'].sum())} designs"
                       ) as update:
                frame = frame.join(analysis.time_domain_metrics(case, frame, run_gains(case),
                                                                progress=update))
        designed = {name: frame[(frame["axis"] == name) & frame["designed"]] for name in names}
        matrices = {name: analysis.determination_matrix(rows) for name, rows in designed.items()}
        paper = analysis.paper_determination_matrix()
        return SensitivityResult(
            frame=frame, matrices=matrices,
            comparisons={name: analysis.compare_determination(matrix, paper)
                         for name, matrix in matrices.items()},
            tables={name: analysis.table6(rows) for name, rows in designed.items()}, paper=paper,
            manifest=results.manifest(
                command="sensitivity", seed=case.seed if self.time_domain else None,
                wall_time_s=elapsed(started), config=self._manifest_config(lin),
                inputs=results.case_files(case)),
            title=f"{case.name} ({lin})")

    def _manifest_config(self, lin: str) -> dict:
        return {"case": self.case.to_dict(), "axes": list(self.axes), "linearisation": lin,
                "bandwidth_rad_s": {"grid": list(self.bandwidth), "spacing": "log"},
                "phase_margin_deg": {"grid": list(self.phase_margin), "spacing": "linear"},
                "design": {"n_factor": DESIGN["n_factor"], "ms_max": DESIGN["ms_max"],
                           "alpha": SENSITIVITY_ALPHA if self.alpha is None else self.alpha,
                           "single_crossover": DESIGN["single_crossover"]},
                "time_domain": self.time_domain,
                "table6_rule": {"r2_min": analysis.R2_MIN, "r2_strong": analysis.R2_STRONG,
                                "turn_fraction": analysis.TURN_FRACTION}}


@dataclass(frozen=True, eq=False)  # tables inside: equal results compare by their files
class SensitivityResult:
    """The grid, its determination matrices and Table 6 per axis.

    Attributes
    ----------
    frame : pandas.DataFrame
        Every grid point of every axis (``sensitivity.csv``).
    matrices : dict
        ``{axis: determination matrix}`` (``determination-AXIS.csv``).
    comparisons : dict
        ``{axis: ours, the paper's and the difference}`` (``determination-comparison-AXIS.csv``).
    tables : dict
        ``{axis: Table 6}`` (``table6-AXIS.csv``).
    paper : pandas.DataFrame
        The paper's determination matrix (Figure 13).
    manifest : dict
    title : str
        ``CASE (LINEARISATION)``, the figures' title.
    """

    frame: pd.DataFrame
    matrices: dict
    comparisons: dict
    tables: dict
    paper: pd.DataFrame = field(repr=False)
    manifest: dict = field(repr=False)
    title: str = ""

    @property
    def axes(self) -> tuple:
        return tuple(self.matrices)

    def parts(self) -> list:
        """The results of each plant reading: this one alone."""
        return [self]

    def designed(self) -> dict:
        """``{axis: number of grid points with a PID}``."""
        return {name: int(self.frame.loc[self.frame["axis"] == name, "designed"].sum())
                for name in self.axes}

    def save(self, folder, *, submit=None, figure_format="png") -> None:
        """Write sensitivity.csv, determination-AXIS.csv, determination-comparison-AXIS.csv,
        table6-AXIS.csv, plots/ (``figure_format`` png, svg or pdf) and manifest.toml.

        ``submit(function, *args)`` returning a future draws the figures elsewhere (e.g. in
        two processes, :func:`bluerov_cli.console.draw_in_halves`); by default here.
        """
        self.save_tables(folder, submit=submit, figure_format=figure_format)
        results.write_manifest(Path(folder), self.manifest)

    def save_tables(self, folder, suffix: str = "", plots: str = "plots", *, submit=None,
                    figure_format="png") -> None:
        """The files of :meth:`save` but the manifest, their names ending in ``suffix``
        (``sensitivity-operating-point.csv`` ...), the figures in ``folder/plots``."""
        folder = Path(folder)
        tables.atomic_write_csv(folder / f"sensitivity{suffix}.csv", self.frame)
        for name in self.axes:
            tables.atomic_write_csv(folder / f"determination-{name}{suffix}.csv",
                                     self.matrices[name].reset_index())
            tables.atomic_write_csv(folder / f"determination-comparison-{name}{suffix}.csv",
                                     self.comparisons[name])
            tables.atomic_write_csv(folder / f"table6-{name}{suffix}.csv", self.tables[name])
        (submit or call_now)(draw_figures, folder / plots, "write_sensitivity_plots",
                             {"frame": self.frame, "matrices": self.matrices,
                              "paper": self.paper, "title": self.title,
                              "figure_format": figure_format}).result()

    @classmethod
    def load(cls, folder, reading: str | None = None) -> SensitivityResult:
        """The result saved in ``folder`` (of one ``reading`` of a :class:`SensitivityReadings`
        folder)."""
        folder = Path(folder)
        manifest = config.read_toml(folder / "manifest.toml")
        suffix = "" if reading is None else reading_suffix(reading)
        names = tuple(manifest["config"]["axes"])
        matrices = {}
        for name in names:
            matrix = read_csv(folder / f"determination-{name}{suffix}.csv")
            matrices[name] = matrix.set_index(matrix.columns[0])
        lin = manifest["config"]["linearisation"] if reading is None else reading
        title = f"{manifest['config']['case']['name']} ({lin})"
        return cls(frame=read_csv(folder / f"sensitivity{suffix}.csv"), matrices=matrices,
                   comparisons={name: read_csv(folder / f"determination-comparison-{name}"
                                                     f"{suffix}.csv") for name in names},
                   tables={name: read_csv(folder / f"table6-{name}{suffix}.csv")
                           for name in names},
                   paper=analysis.paper_determination_matrix(), manifest=manifest, title=title)


@dataclass(frozen=True, eq=False)
class SensitivityReadings:
    """The sensitivity study on each of several plant readings (``--linearisation all``).

    Attributes
    ----------
    results : dict
        ``{reading: SensitivityResult}``, in the order asked for.
    manifest : dict
        One for the folder; its ``config.linearisations`` lists the readings.
    """

    results: dict
    manifest: dict = field(repr=False)

    def parts(self) -> list:
        """The result of each reading."""
        return list(self.results.values())

    def save(self, folder, *, submit=None, figure_format="png") -> None:
        """Each reading's files named ``...-READING.csv`` (:func:`reading_suffix`), its figures
        in ``plots/READING/`` (``submit``: :meth:`SensitivityResult.save`), and one
        manifest.toml."""
        for reading, result in self.results.items():
            suffix = reading_suffix(reading)
            result.save_tables(folder, suffix, plots=f"plots/{suffix[1:]}", submit=submit,
                               figure_format=figure_format)
        results.write_manifest(Path(folder), self.manifest)

    @classmethod
    def load(cls, folder) -> SensitivityReadings:
        """The results saved in ``folder``."""
        manifest = config.read_toml(Path(folder) / "manifest.toml")
        return cls({reading: SensitivityResult.load(folder, reading)
                    for reading in manifest["config"]["linearisations"]}, manifest)
