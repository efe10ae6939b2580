"""``SweepStudy``: every case × objective × grid point × sample of a sweep file, in chunks."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from dataclasses import replace as with_name
from functools import cached_property
from pathlib import Path

import pandas as pd

from bluerov_cli import columns, config, results, tables, tuning
from bluerov_cli import sweep as chunks
from bluerov_cli.drawing import call_now, draw_figures
from bluerov_cli.environment import STREAM_KEY_VERSION
from bluerov_cli.errors import ConfigError, InfeasibleDesign
from bluerov_cli.studies import SCHEDULER_TIMEOUT_S
from bluerov_cli.studies.capability import warn_sweep_beyond_capability
from bluerov_cli.studies.common import (
    Progress,
    check_size,
    check_step,
    elapsed,
    stage,
    step_source,
)
from bluerov_cli.tables import read_csv


def ensure_objective_gains(sweep: config.Sweep, *, note=None) -> list[Path]:
    """Tune, on the sweep's base case, every objective whose gains file is missing, and write
    the file; ``note(message)`` before each. Returns the gains files written."""
    written = []
    for objective in sweep.objectives:
        if objective.gains_path.is_file():
            continue
        goal, design = config.load_objective(objective.objective_path)
        if note is not None:
            note(f"tuning {objective.name} gains on {sweep.base_case.name}")
        outcome = tuning.tune_case(sweep.base_case, goal, **design)
        targets = tuning.achieved_targets(tuning.case_plants(sweep.base_case), outcome.gains)
        results.atomic_write_text(objective.gains_path, config.dump_toml(config.gains_to_dict(
            outcome.gains, targets=targets,
            description=f"bluerov tune --objective {goal.name} on {sweep.base_case.name}")))
        written.append(objective.gains_path)
    return written


class GainsResolver:
    """Gains of each (case, objective), re-tuned once per operating point for ``tuned`` cases.

    Reads the objectives' gains files and the ``tuned`` cases' base cases.

    Parameters
    ----------
    sweep : Sweep
    """

    def __init__(self, sweep: config.Sweep):
        self.sweep = sweep
        self.base_gains = {o.name: config.load_gains(o.gains_path) for o in sweep.objectives}
        self.used: dict = {}
        self._retuned: dict = {}

    def _base_case(self, case):
        if case.base_case_path is not None:
            return config.load_case(case.base_case_path)
        return self.sweep.base_case or case

    def gains_for(self, case, objective):
        """The gain set ``case`` runs with for ``objective`` (None: the case's own gains)."""
        base = self.base_gains[objective.name] if objective is not None else case.gains
        if objective is not None:
            base = with_name(base, name=objective.name) if base.name != objective.name else base
        if case.control_mode == "fixed":
            gains = base
        else:
            base_case = self._base_case(case)
            key = (base.name, base.matrix().tobytes(), base.weights().tobytes(), base_case.name,
                   case.current.speed_mps, case.current.heading_deg, case.setpoint[2],
                   case.linearisation, case.vehicle)
            if key not in self._retuned:
                try:
                    gains = tuning.retune(case, base, base_case)
                except InfeasibleDesign as exc:  # say at which of the grid's currents
                    raise InfeasibleDesign(
                        f"{exc} (at a current of {case.current.speed_mps:g} m/s toward "
                        f"{case.current.heading_deg:g} deg, set-point heading "
                        f"{math.degrees(case.setpoint[2]):g} deg)") from None
                self._retuned[key] = with_name(
                    gains, name=f"{base.name}-retuned-{case.current.speed_mps:g}-"
                    f"{case.current.heading_deg:g}")
            gains = self._retuned[key]
        self.used[gains.name] = gains
        return gains


@dataclass(frozen=True)
class SweepStudy:
    """Run a sweep in equal chunks of at most ``batch_size`` scenarios.

    Attributes
    ----------
    sweep : Sweep
    folder : Path
        The results folder; the chunks of the run wait in ``FOLDER.partial`` until the results
        are saved (:meth:`discard_work`), so that an interrupted run can be resumed.
    batch_size : int
    workers : int
        Local worker processes.
    scheduler : str, optional
        Dask scheduler address.
    scheduler_timeout_s : float
        How long to wait for the scheduler to answer [s]; it is asked before any work.
    resume : bool
        Continue from the finished chunks of an interrupted run.
    force : bool
        Discard the chunks of an interrupted run.
    limits : bool
        Refuse a sweep past the size limits (:func:`~bluerov_cli.studies.common.check_size`).

    The numbers do not depend on ``batch_size``, ``workers`` or ``scheduler``.
    """

    sweep: config.Sweep
    folder: Path
    batch_size: int = 1024
    workers: int = 1
    scheduler: str | None = None
    scheduler_timeout_s: float = SCHEDULER_TIMEOUT_S
    resume: bool = False
    force: bool = False
    limits: bool = True

    @property
    def work(self) -> Path:
        """The folder of the chunks, ``FOLDER.partial``."""
        return self.folder.with_name(self.folder.name + ".partial")

    def n_scenarios(self) -> int:
        """Scenarios the sweep expands to, counted without expanding it."""
        return (len(self.sweep.cases) * max(1, len(self.sweep.objectives))
                * math.prod(len(values) for values in self.sweep.grid.values())
                * self.sweep.samples)

    def check_names(self) -> None:
        """Refuse two cases of one name: their rows would be merged in ``summary.csv``."""
        seen: dict = {}
        for case in self.sweep.cases:
            if case.name in seen:
                raise ConfigError(self.sweep.path, "cases", f"two cases are named "
                                  f"{case.name!r}: {seen[case.name]} and {case.path}; each "
                                  "case of a sweep needs a name of its own")
            seen[case.name] = case.path

    def check_size(self) -> None:
        """:func:`~bluerov_cli.studies.common.check_size` of the sweep before it is expanded:
        its longest case, a chunk at once and the time series it keeps."""
        n = self.n_scenarios()
        durations = [self.sweep.duration_s or case.duration_s for case in self.sweep.cases]
        steps = max(round(d / case.dt_s) for d, case in zip(durations, self.sweep.cases))
        records = max(d / case.record_interval_s + 1
                      for d, case in zip(durations, self.sweep.cases))
        kept = {"all": n, "first-sample": n // self.sweep.samples}.get(self.sweep.timeseries, 0)
        check_size(self.sweep.path, scenarios=n, steps=steps, limits=self.limits,
                   recorded_values=(min(n, self.batch_size) + kept) * records
                   * len(chunks.TIMESERIES_SIGNALS))

    def check_steps(self, items) -> None:
        """Refuse a case whose step some scenario's filters cannot integrate stably, naming
        the case file and key; each case and gain set is checked once."""
        files = {case.name: case for case in self.sweep.cases}
        seen = set()
        for item in items:
            sc = item.scenario
            key = (sc.name, sc.dt_s, sc.gains.matrix().tobytes(), sc.vehicle.lowpass_rad_s)
            if key not in seen:
                seen.add(key)
                check_step([sc], source=step_source(files[sc.name]))

    def items(self, resolver: GainsResolver | None = None) -> list[chunks.SweepItem]:
        """The sweep's scenarios, expanded (:func:`bluerov_cli.sweep.expand`)."""
        resolver = resolver or GainsResolver(self.sweep)
        grid_gains = {path: config.load_gains(path) for path in self.sweep.grid.get("gains", ())}
        return chunks.expand(self.sweep, resolver.gains_for, grid_gains)

    def run(self, progress: Progress = None, *, note=None) -> SweepResult:
        """Tune missing objective gains (``note(message)`` of each, and of each file written),
        then run the chunks (a stage counted in scenarios); with a scheduler, connected to it
        first (:func:`~bluerov_cli.sweep.dask_client`)."""
        started = time.perf_counter()
        chunks.check_work(self.work, resume=self.resume, force=self.force)
        self.check_names()
        self.check_size()
        warn_sweep_beyond_capability(self.sweep, note)
        with chunks.dask_client(self.scheduler, self.scheduler_timeout_s) as client:
            for path in ensure_objective_gains(self.sweep, note=note):
                if note is not None:
                    note(f"wrote {path}")
            resolver = GainsResolver(self.sweep)
            items = self.items(resolver)
            self.check_steps(items)
            with stage(progress, f"{self.sweep.name}: {len(items)} scenarios", "scenarios"
                       ) as update:
                ran = chunks.run_chunks(items, self.work, batch_size=self.batch_size,
                                        workers=self.workers, client=client,
                                        resume=self.resume, progress=update)
        metrics = tables.read_table_text(ran.metrics_csv)  # a gains set named NA stays NA
        return SweepResult(
            metrics_csv=ran.metrics_csv, timeseries_csv=ran.timeseries_csv,
            summary=chunks.summary_frame(metrics), gains=tables.gains_frame(resolver.used),
            manifest=results.manifest(
                command="sweep", config=config.read_toml(self.sweep.path), seed=self.sweep.seed,
                wall_time_s=elapsed(started), inputs=results.sweep_files(self.sweep),
                extra={"scenarios": len(items), "cases": [c.name for c in self.sweep.cases],
                       "chunks_wall_time_s": round(ran.chunks_wall_time_s, 3),
                       "stream_key": STREAM_KEY_VERSION}),
            n_chunks=ran.n_chunks, resumed_chunks=ran.resumed_chunks)

    def discard_work(self) -> None:
        """Delete the chunks of the run, once its results are saved."""
        chunks.remove_work(self.work)


@dataclass(frozen=True, eq=False)  # tables inside: equal results compare by their files
class SweepResult:
    """The tables of a sweep.

    Attributes
    ----------
    metrics_csv : str
        ``metrics.csv`` as the chunks wrote it (one row per scenario × axis).
    timeseries_csv : str or None
        ``timeseries.csv`` of the scenarios that keep it.
    summary : pandas.DataFrame
        Mean, std, p5, p95 over the samples (``summary.csv``).
    gains : pandas.DataFrame
        Every gain set used (``gains.csv``).
    manifest : dict
    n_chunks, resumed_chunks : int
        Of the run that made the result (0 for a loaded one).
    """

    metrics_csv: str = field(repr=False)
    timeseries_csv: str | None = field(repr=False)
    summary: pd.DataFrame
    gains: pd.DataFrame
    manifest: dict = field(repr=False)
    n_chunks: int = 0
    resumed_chunks: int = 0

    @cached_property
    def metrics(self) -> pd.DataFrame:
        """``metrics.csv`` as a table."""
        return tables.read_table_text(self.metrics_csv)

    @property
    def n_scenarios(self) -> int:
        return int(self.manifest["scenarios"])

    @property
    def diverged(self) -> bool:
        """Whether any scenario diverged."""
        return bool((self.metrics["status"] != "ok").any())

    def save(self, folder, *, submit=None, table_format=None, figure_format="png") -> None:
        """Write metrics.csv, timeseries.csv (when kept), summary.csv, gains.csv, plots/ and
        manifest.toml.

        ``table_format`` ``csv`` or ``parquet`` for metrics and time series; by default metrics
        are CSV and the time series CSV up to :data:`bluerov_cli.columns.PARQUET_ROWS` rows. The
        CSV files are the chunks' text as written; the figures ``figure_format`` files (png, svg
        or pdf), drawn by ``submit(function, *args)`` returning a future (e.g. in two processes,
        :func:`bluerov_cli.console.draw_in_halves`), by default here.
        """
        folder = Path(folder)
        if (table_format or "csv") == "csv":
            results.atomic_write_text(folder / "metrics.csv", self.metrics_csv)
        else:
            tables.write_table(folder, "metrics", self.metrics, table_format)
        if self.timeseries_csv is not None:
            rows = self.timeseries_csv.count("\n") - 1  # the header line
            if columns.timeseries_format(rows, table_format) == "csv":
                results.atomic_write_text(folder / "timeseries.csv", self.timeseries_csv)
            else:
                tables.write_table(folder, "timeseries", self.to_frame(), "parquet")
        tables.atomic_write_csv(folder / "summary.csv", self.summary)
        tables.atomic_write_csv(folder / "gains.csv", self.gains)
        # The series parsed once, here: the processes drawing the figures share it.
        series = None if tables.current_grid(self.metrics) else self.to_frame()
        (submit or call_now)(draw_figures, folder / "plots", "write_sweep_plots",
                             {"metrics": self.metrics, "series": series,
                              "figure_format": figure_format}).result()
        results.write_manifest(folder, self.manifest)

    def to_frame(self, table: str = "timeseries") -> pd.DataFrame | None:
        """The ``timeseries`` (None when not kept) or ``metrics`` table, with the files'
        columns and units."""
        if table == "metrics":
            return self.metrics.copy()
        if self.timeseries_csv is None:
            return None
        return tables.read_table_text(self.timeseries_csv)

    def to_xarray(self, table: str = "timeseries"):
        """:meth:`to_frame` as an ``xarray.Dataset`` (:func:`bluerov_cli.tables.dataset`;
        needs the ``xarray`` extra)."""
        frame = self.to_frame(table)
        return None if frame is None else tables.dataset(frame, table)

    @classmethod
    def load(cls, folder) -> SweepResult:
        """The result saved in ``folder``."""
        folder = Path(folder)
        metrics, series = (tables.table_path(folder, name) for name in ("metrics", "timeseries"))
        return cls(metrics_csv=_csv_text(metrics), timeseries_csv=_csv_text(series),
                   summary=read_csv(folder / "summary.csv"), gains=read_csv(folder / "gains.csv"),
                   manifest=config.read_toml(folder / "manifest.toml"))


def _csv_text(path: Path | None) -> str | None:
    """A table's file as the chunks' CSV text (a Parquet file written as CSV; None: no file)."""
    if path is None:
        return None
    if path.suffix == ".csv":
        return path.read_text()
    return tables.csv_text(tables.read_table(path))
