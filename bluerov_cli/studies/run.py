"""``RunStudy``: a case's Monte Carlo samples on the nonlinear model, one vectorised run."""

from __future__ import annotations

import time
from concurrent.futures import Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from bluerov_cli import config, results, tables
from bluerov_cli.drawing import call_now, draw_figures
from bluerov_cli.errors import SimulationError
from bluerov_cli.pid import GainSet
from bluerov_cli.simulate import SimulationResult, simulate
from bluerov_cli.studies.capability import warn_beyond_capability
from bluerov_cli.studies.common import (
    Progress,
    check_step,
    default_folder,
    elapsed,
    run_gains,
    stage,
    step_source,
    with_options,
)
from bluerov_cli.tables import read_csv


@dataclass(frozen=True)
class RunStudy:
    """Simulate every Monte Carlo sample of a case.

    Attributes
    ----------
    case : Case
        With any command-line overrides applied (samples, seed, duration, step).
    gains : GainSet, optional
        The gains to run; by default those the case runs with (:func:`run_gains`).
    options : dict
        The overrides given, ``{name: value}`` (for :meth:`default_folder`).
    """

    case: config.Case
    gains: GainSet | None = None
    options: dict = field(default_factory=dict, compare=False)

    @classmethod
    def from_files(cls, case_file, *, gains=None, samples=None, seed=None, duration=None,
                   dt=None) -> RunStudy:
        """The study of a case file with the command line's overrides (None: the case's);
        ``gains`` a gains file to run instead of the case's."""
        case = with_options(config.load_case(case_file), samples=samples, seed=seed,
                            duration_s=duration, dt_s=dt)
        if gains is not None:  # a tuned case re-tunes these instead of its own
            case = case.with_overrides(gains=config.load_gains(gains),
                                       gains_path=Path(gains).resolve())
        options = {"gains": Path(gains).stem if gains is not None else None,
                   "samples": samples, "seed": seed, "duration": duration, "dt": dt}
        return cls(case, options=options)

    def default_folder(self) -> Path:
        """``results/CASE`` and each override given (:func:`default_folder`)."""
        return default_folder(self.case.name, **self.options)

    def run(self, progress: Progress = None, *, note=None) -> RunResult:
        """Run the samples (one stage of integration steps); ``note(line)`` of a current beyond
        the static capability."""
        started = time.perf_counter()
        case = self.case
        warn_beyond_capability([case], note)
        gains = run_gains(case) if self.gains is None else self.gains
        with stage(progress, f"{case.name} ({case.samples} sample{'s' * (case.samples > 1)})"
                   ) as update:
            scenarios = case.scenarios(gains)
            check_step(scenarios[:1], source=step_source(case, self.options.get("dt")))
            simulation = simulate(scenarios, progress=update)
        return RunResult(
            metrics=tables.metrics_frame(simulation),
            timeseries=tables.timeseries_frame(simulation),
            gains=tables.gains_frame({gains.name: gains}),
            manifest=results.manifest(command="run", config=case.to_dict(), seed=case.seed,
                                      wall_time_s=elapsed(started),
                                      inputs=results.case_files(case)),
            simulation=simulation)


@dataclass(frozen=True, eq=False)  # tables inside: equal results compare by their files
class RunResult:
    """The tables of a run, and the simulation behind them while it is in memory.

    Attributes
    ----------
    metrics : pandas.DataFrame
        One row per sample and axis (``metrics.csv``).
    timeseries : pandas.DataFrame
        Long format, one row per sample and record time (``timeseries.csv``).
    gains : pandas.DataFrame
        The gain set per axis (``gains.csv``).
    manifest : dict
        ``manifest.toml``.
    simulation : SimulationResult or None
        Needed only for the figures; None for a loaded result.
    """

    metrics: pd.DataFrame
    timeseries: pd.DataFrame
    gains: pd.DataFrame
    manifest: dict
    simulation: SimulationResult | None = field(default=None, repr=False)

    @property
    def case_name(self) -> str:
        return self.manifest["config"]["name"]

    @property
    def samples(self) -> int:
        return int(self.manifest["config"]["simulation"]["samples"])

    @property
    def diverged(self) -> bool:
        """Whether any scenario diverged."""
        return bool((self.metrics["status"] != "ok").any())

    def save(self, folder, *, submit=None, table_format=None, figure_format="png") -> None:
        """Write metrics.csv, timeseries.csv, gains.csv, manifest.toml and (with the
        simulation) plots/ into ``folder``.

        ``table_format`` ``csv`` or ``parquet`` for metrics and time series; by default metrics
        are CSV and the time series CSV up to :data:`bluerov_cli.tables.PARQUET_ROWS` rows.

        ``submit(function, *args)`` returning a future draws the figures elsewhere while the
        tables are written (:func:`bluerov_cli.console.plot_worker`); by default they are drawn
        here. Either way they are in ``folder`` when this returns, as ``figure_format`` files
        (png, svg or pdf).
        """
        folder = Path(folder)
        figures = None
        if self.simulation is not None:
            arguments = {"result": self.simulation, "title": self.case_name,
                         "figure_format": figure_format}
            figures = (submit or call_now)(draw_figures, folder / "plots", "write_run_plots",
                                       arguments)
        try:
            tables.write_table(folder, "metrics", self.metrics, table_format or "csv")
            tables.write_table(folder, "timeseries", self.timeseries,
                                tables.timeseries_format(len(self.timeseries), table_format))
            tables.atomic_write_csv(folder / "gains.csv", self.gains)
            results.write_manifest(folder, self.manifest)
        except BaseException:
            if figures is not None:
                wait([figures])  # done with the folder before it is removed; first error wins
            raise
        if figures is not None:
            _figures_done(figures)

    @classmethod
    def load(cls, folder) -> RunResult:
        """The result saved in ``folder`` (without the simulation)."""
        folder = Path(folder)
        return cls(metrics=tables.read_table(tables.table_path(folder, "metrics")),
                   timeseries=tables.read_table(tables.table_path(folder, "timeseries")),
                   gains=read_csv(folder / "gains.csv"),
                   manifest=config.read_toml(folder / "manifest.toml"))

    def to_frame(self, table: str = "timeseries") -> pd.DataFrame:
        """The ``timeseries`` or ``metrics`` table, with the files' columns and units."""
        return {"timeseries": self.timeseries, "metrics": self.metrics}[table].copy()

    def to_xarray(self, table: str = "timeseries"):
        """:meth:`to_frame` as an ``xarray.Dataset`` (:func:`bluerov_cli.tables.dataset`;
        needs the ``xarray`` extra)."""
        return tables.dataset(self.to_frame(table), table)


def _figures_done(figures: Future):
    """Wait for the figures; a drawing process that died is one line, not a traceback."""
    try:
        return figures.result()
    except BrokenProcessPool as exc:
        raise SimulationError(f"the process drawing the figures stopped: {exc}") from None
