"""``RunStudy``: a case's Monte Carlo samples on the nonlinear model, one vectorised run."""

from __future__ import annotations

import time
from concurrent.futures import Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from bluerov_cli import columns as table_columns
from bluerov_cli import config, results
from bluerov_cli.drawing import call_now, draw_figures
from bluerov_cli.errors import SimulationError
from bluerov_cli.pid import GainSet
from bluerov_cli.simulate import SimulationResult, simulate
from bluerov_cli.studies.common import (
    Progress,
    check_step,
    default_folder,
    elapsed,
    run_gains,
    stage,
    step_source,
    warn_beyond_capability,
    with_options,
)

if TYPE_CHECKING:
    import pandas as pd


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
            manifest=results.manifest(command="run", config=case.to_dict(), seed=case.seed,
                                      wall_time_s=elapsed(started),
                                      inputs=results.case_files(case)),
            simulation=simulation, gain_set=gains)


@dataclass(frozen=True, eq=False)  # tables inside: equal results compare by their files
class RunResult:
    """The tables of a run, and the simulation behind them while it is in memory.

    A run just simulated makes each table from its simulation when it is first asked for, as
    columns (:meth:`columns`, without pandas: :meth:`save` writes CSV from them) and as a
    frame (importing pandas then); a loaded one reads them from its files.

    Attributes
    ----------
    manifest : dict
        ``manifest.toml``.
    simulation : SimulationResult or None
        The run's simulation; None for a loaded result.
    gain_set : GainSet or None
        The gains the run used; None for a loaded result.
    frames : dict
        The tables made or read so far as frames, by name (:attr:`metrics`,
        :attr:`timeseries`, :attr:`gains`).
    """

    manifest: dict
    simulation: SimulationResult | None = field(default=None, repr=False)
    gain_set: GainSet | None = field(default=None, repr=False)
    frames: dict = field(default_factory=dict, init=False, repr=False)
    _columns: dict = field(default_factory=dict, init=False, repr=False)

    @property
    def metrics(self) -> pd.DataFrame:
        """One row per sample and axis (``metrics.csv``)."""
        return self._frame("metrics")

    @property
    def timeseries(self) -> pd.DataFrame:
        """Long format, one row per sample and record time (``timeseries.csv``)."""
        return self._frame("timeseries")

    @property
    def gains(self) -> pd.DataFrame:
        """The gain set per axis (``gains.csv``)."""
        return self._frame("gains")

    def _frame(self, name: str) -> pd.DataFrame:
        if name not in self.frames:
            import pandas as pd  # lazy: for start-up time (save writes CSV without it)

            self.frames[name] = pd.DataFrame(self.columns(name))
        return self.frames[name]

    def columns(self, name: str) -> dict:
        """The table ``name`` (``metrics``, ``timeseries`` or ``gains``) as ``{column:
        values}`` (a new dict; the values are the result's own, not to be changed), the columns
        of its file; without pandas for a run just simulated (:mod:`bluerov_cli.columns`)."""
        if name in self.frames:
            return {column: values.to_numpy() for column, values in self.frames[name].items()}
        if name not in self._columns:
            if name == "metrics":
                table = table_columns.rows_as_columns(table_columns.metric_rows(self.simulation))
            elif name == "timeseries":
                table = table_columns.timeseries_columns(self.simulation)
            else:
                table = table_columns.rows_as_columns(
                    table_columns.gain_rows({self.gain_set.name: self.gain_set}))
            self._columns[name] = table
        return dict(self._columns[name])

    @property
    def case_name(self) -> str:
        return self.manifest["config"]["name"]

    @property
    def samples(self) -> int:
        return int(self.manifest["config"]["simulation"]["samples"])

    @property
    def diverged(self) -> bool:
        """Whether any scenario diverged."""
        return any(status != "ok" for status in self.columns("metrics")["status"])

    def save(self, folder, *, submit=None, table_format=None, figure_format="png") -> None:
        """Write metrics.csv, timeseries.csv, gains.csv, manifest.toml and (with the
        simulation) plots/ into ``folder``.

        ``table_format`` ``csv`` or ``parquet`` for metrics and time series; by default metrics
        are CSV and the time series CSV up to :data:`bluerov_cli.columns.PARQUET_ROWS` rows.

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
            rows = len(next(iter(self.columns("timeseries").values()), ()))
            self._write_table(folder, "metrics", table_format or "csv")
            self._write_table(folder, "timeseries",
                              table_columns.timeseries_format(rows, table_format))
            self._write_table(folder, "gains", "csv")
            results.write_manifest(folder, self.manifest)
        except BaseException:
            if figures is not None:
                wait([figures])  # done with the folder before it is removed; first error wins
            raise
        if figures is not None:
            _figures_done(figures)

    def _write_table(self, folder: Path, name: str, table_format: str) -> None:
        if table_format == "csv" and name not in self.frames:  # no pandas: from the columns
            results.atomic_write_text(folder / f"{name}.csv",
                                      table_columns.csv_text(self.columns(name).items()))
        else:
            from bluerov_cli import tables  # lazy: pandas, for Parquet (or frames read)

            tables.write_table(folder, name, self._frame(name), table_format)

    @classmethod
    def load(cls, folder) -> RunResult:
        """The result saved in ``folder`` (without the simulation)."""
        from bluerov_cli import tables  # lazy: pandas, for start-up time

        folder = Path(folder)
        frames = {name: tables.read_table(tables.table_path(folder, name))
                  for name in ("metrics", "timeseries")}
        frames["gains"] = tables.read_csv(folder / "gains.csv")
        result = cls(manifest=config.read_toml(folder / "manifest.toml"))
        result.frames.update(frames)
        return result

    def to_frame(self, table: str = "timeseries") -> pd.DataFrame:
        """The ``timeseries`` or ``metrics`` table, with the files' columns and units."""
        return {"timeseries": self.timeseries, "metrics": self.metrics}[table].copy()

    def to_xarray(self, table: str = "timeseries"):
        """:meth:`to_frame` as an ``xarray.Dataset`` (:func:`bluerov_cli.tables.dataset`;
        needs the ``xarray`` extra)."""
        from bluerov_cli import tables  # lazy: pandas (to_frame's already) and xarray

        return tables.dataset(self.to_frame(table), table)


def _figures_done(figures: Future):
    """Wait for the figures; a drawing process that died is one line, not a traceback."""
    try:
        return figures.result()
    except BrokenProcessPool as exc:
        raise SimulationError(f"the process drawing the figures stopped: {exc}") from None
