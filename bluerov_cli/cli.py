"""The ``bluerov`` command line: thin shells over the studies (:mod:`bluerov_cli.studies`).

Each command parses its options, builds a study, runs it, saves its result into a staged results
folder and prints. The studies, and through them the numerics, are imported inside the commands,
so that ``bluerov --help`` starts without them (start-up time).

Exit codes: 0 success, 1 the run failed, 2 bad input (nothing written), 130 Ctrl-C, 143 SIGTERM.
"""

from __future__ import annotations

import gc
import json
import shlex
import signal
import sys
import time
from enum import Enum, StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape
from typer.core import TyperGroup

from bluerov_cli import AXES, __version__
from bluerov_cli.console import (
    Table,
    bars,
    bold,
    console,
    done_line,
    draw_in_halves,
    error_line,
    fail,
    fmt,
    handled_errors,
    note,
    out,
    plot_worker,
    print_metrics,
    print_table6,
    print_tuning,
    resumable,
    sweep_done_line,
)
from bluerov_cli.errors import BluerovError, Terminated, terminate
from bluerov_cli.studies import (
    SCHEDULER_TIMEOUT_S,
    SENSITIVITY_ALPHA,
    SENSITIVITY_BANDWIDTH,
    SENSITIVITY_PHASE_MARGIN,
)


def _untyped_flags(command, ctx) -> None:
    """Show the flags of ``command`` (its help option too) without a type in ``--help``: Typer
    writes ``<bool>`` for them, yet a flag takes no value."""
    for param in (*command.params, command.get_help_option(ctx)):
        if getattr(param, "is_flag", False) and param.metavar is None:
            param.metavar = ""


USAGE_ERROR = typer.BadParameter.__base__
"""Click's ``UsageError``, which Typer does not export (it may vendor click)."""


class CommandGroup(TyperGroup):
    """The ``bluerov`` group of commands, whose help shows flags as flags
    (:func:`_untyped_flags`), in every command, whoever declares it."""

    def get_command(self, ctx, cmd_name):
        command = super().get_command(ctx, cmd_name)
        if command is not None:
            _untyped_flags(command, ctx)
        return command

    def format_help(self, ctx, formatter):
        _untyped_flags(self, ctx)
        super().format_help(ctx, formatter)

    def invoke(self, ctx):
        """Run the command; a usage error (a bad value or an unknown option) as one line, as
        every bad input, exit 2; Ctrl-C as one line, exit 130 (a sweep says how to resume)."""
        try:
            return super().invoke(ctx)
        except USAGE_ERROR as exc:
            where = exc.ctx.command_path if exc.ctx is not None else "bluerov"
            raise fail(f"{exc.format_message()} (see {where} --help)", 2) from None
        except KeyboardInterrupt:
            note("interrupted")
            raise typer.Exit(130) from None


app = typer.Typer(
    cls=CommandGroup,
    name="bluerov",
    help="Dynamic-positioning case studies of a BlueROV2 in ocean currents.\n\n"
         "Example: **bluerov run configs/cases/1-30-0.1-fx-lv1.toml**",
    add_completion=True, no_args_is_help=True, rich_markup_mode="markdown",
    context_settings={"help_option_names": ["-h", "--help"]})

QUIET = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar, no tables.")]
FORCE = Annotated[bool, typer.Option("--force", help="Replace an existing results folder.")]
CASE = Annotated[Path | None, typer.Argument(
    help="Case file (TOML) [default: the paper's base case].", show_default=False)]
DURATION = Annotated[float | None, typer.Option(help="Simulated time [s] [default: the case's].")]
RUN_SAMPLES = Annotated[int | None, typer.Option(
    "--samples", help="Monte Carlo samples [default: the case's].", min=1)]
RUN_SEED = Annotated[int | None, typer.Option(
    "--seed", help="Seed of the random streams [default: the case's].", min=0)]
RUN_DT = Annotated[float | None, typer.Option("--dt", help="RK4 step [s] [default: the case's].")]


def _check_option(check, value, *args):
    """``value`` if ``check(value, *args)`` passes, else the option's error (exit 2)."""
    try:
        check(value, *args)
    except BluerovError as exc:
        raise typer.BadParameter(getattr(exc, "message", str(exc))) from None
    return value


def _reading(value: str | None) -> str | None:
    """Callback of ``--linearisation``: one plant reading."""
    if value is None:
        return None
    from bluerov_cli.studies.common import check_linearisation  # lazy: the numerics

    return _check_option(check_linearisation, value)


def _readings(value: str | None) -> str | None:
    """Callback of ``sensitivity --linearisation``: readings, ``all`` or a list."""
    if value is None:
        return None
    from bluerov_cli.studies.sensitivity import parse_readings  # lazy: the numerics

    return _check_option(parse_readings, value, None, None)


LINEARISATION = Annotated[str | None, typer.Option(
    help="Plant reading: operating-point, still-water or snapshot[:T] (T [s], default 450) "
    "[default: the case's].", metavar="<READING>", callback=_reading)]
SENSITIVITY_LINEARISATION = Annotated[str | None, typer.Option(
    "--linearisation", help="Plant reading: operating-point, still-water, snapshot[:T] (T [s], "
    "default 450), all, or a comma-separated list [default: the case's].",
    metavar="<READING|all|LIST>", callback=_readings)]
BANDWIDTH = Annotated[str, typer.Option(help="Bandwidth grid LO:HI:N [rad/s], log-spaced.",
                                        metavar="<LO:HI:N>")]
PHASE_MARGIN = Annotated[str, typer.Option(
    help="Phase-margin grid LO:HI:N [deg], linearly spaced.", metavar="<LO:HI:N>")]
ALPHA = Annotated[str, typer.Option(help=f"Free parameter Td/Ti of every design: "
                                    f"{SENSITIVITY_ALPHA} (the largest Ki under the design's "
                                    "peak-sensitivity bound) or a number.",
                                    metavar=f"<{SENSITIVITY_ALPHA}|NUMBER>")]
Axis = Enum("Axis", {name: name for name in (*AXES, "all")}, type=str)
"""``--axis`` choices: each axis, or all."""
AXIS = Annotated[Axis, typer.Option(help="Axis to study, or all.")]
SHIPPED_OBJECTIVES = ("balanced", "rapid")
"""The objectives shipped in ``configs/objectives/`` (not read here, for start-up time; a test
keeps the two equal)."""
OBJECTIVE = Annotated[str | None, typer.Option(
    help=f"{', '.join(SHIPPED_OBJECTIVES)}, or an objective file [default: balanced; with "
    "--evaluate, the objective the gains file names].", show_default=False,
    metavar=f"<{'|'.join(SHIPPED_OBJECTIVES)}|FILE>",
    autocompletion=lambda incomplete: [name for name in SHIPPED_OBJECTIVES
                                       if name.startswith(incomplete)])]
EVALUATE = Annotated[Path | None, typer.Option(
    help="Evaluate this gains file instead of tuning (results/evaluate-GAINS-CASE) "
    "[default: tune].", show_default=False)]
GAINS_OUT = Annotated[Path | None, typer.Option(
    "--gains-out", help="Also write the gains file here (a file there is replaced only with "
    "--force) [default: not written].")]
NO_VERIFY = Annotated[bool, typer.Option(
    "--no-verify", help="Linear model only: no nonlinear selection or check.")]
Statistic = Enum("Statistic", {name: name for name in ("p95", "median", "mean", "max")},
                 type=str)
"""``--statistic`` choices: :data:`bluerov_cli.selection.STATISTICS` (not imported here, for
start-up time; a test keeps the two equal)."""
TUNE_SAMPLES = Annotated[int, typer.Option(
    help="Monte Carlo draws of current and noise per candidate (the same for all).", min=1)]
STATISTIC = Annotated[Statistic, typer.Option(
    help="Statistic over the samples on which the bounds are checked.")]
REFINE = Annotated[bool, typer.Option(
    "--refine", help="Refine each axis by differential evolution on the nonlinear model.")]
REFINE_SEED = Annotated[int, typer.Option(help="Seed of --refine's evolution.", min=0)]
ROBUST = Annotated[Path | None, typer.Option(
    help="Sweep file whose cases' conditions (current, noise) the samples cycle through: the "
    "statistic is then over that envelope, e.g. configs/sweeps/paper.toml [default: the "
    "case's conditions].")]
ALLOW_MISS = Annotated[bool, typer.Option(
    "--allow-miss", help="Write the gains (and exit 0) even when the nonlinear bounds are "
    "missed: per axis the nonlinear choice where there is one, else the linear choice.")]
WORKERS = Annotated[int, typer.Option(
    help="Local worker processes (the numbers do not depend on them).", min=1)]
SCHEDULER = Annotated[str | None, typer.Option(
    help="Dask scheduler address, e.g. tcp://host:8786 (the numbers do not depend on it) "
    "[default: none, local --workers].", metavar="<ADDRESS>")]
SCHEDULER_TIMEOUT = Annotated[float, typer.Option(
    help="How long to wait for --scheduler to answer before giving up [s].", min=0.0)]
RESUME = Annotated[bool, typer.Option("--resume", help="Continue an interrupted sweep from its "
                                      "finished chunks (the same sweep and --batch-size).")]
BATCH_SIZE = Annotated[int, typer.Option(
    help="Most scenarios per vectorised chunk (the chunks are made equal in size; the numbers "
         "do not depend on it).", min=1)]


class TableFormat(StrEnum):
    """``--format`` of the metrics and time-series tables."""

    CSV = "csv"
    PARQUET = "parquet"


TABLE_FORMAT = Annotated[TableFormat | None, typer.Option(
    "--format", help="Metrics and time series as csv or parquet [default: csv; time series of "
    "more than 1,000,000 rows as parquet].", show_default=False)]
NO_LIMITS = Annotated[bool, typer.Option(
    "--no-limits", help="Run past the size limits (scenarios × steps, memory estimate).")]
TIME_DOMAIN = Annotated[bool, typer.Option(
    "--time-domain", help="Also run every design on the nonlinear model, in one batch.")]


class FigureFormat(StrEnum):
    """``--figure-format``: :data:`bluerov_cli.plots.FIGURE_FORMATS` (not imported here, for
    start-up time; a test keeps the two equal)."""

    PNG = "png"
    SVG = "svg"
    PDF = "pdf"


FIGURE_FORMAT = Annotated[FigureFormat, typer.Option(
    "--figure-format", help="File format of the figures in plots/.")]


def out_option(default: str) -> typer.Option:
    """``--out``: the results folder, in every command."""
    return typer.Option("--out", help=f"Results folder [default: {default}].",
                        show_default=False)


def _destination(folder: Path, *, force: bool, also: Path | None = None) -> Path:
    """The results folder, refused if it exists unless ``--force`` (and so is ``also``, a file
    written beside it)."""
    from bluerov_cli import results  # lazy: NumPy, the configuration, for start-up time

    folder = results.check_destination(folder, force=force)
    if also is not None:
        results.check_file_destination(also, force=force)
    return folder


def _save(result, folder: Path, figure_format: FigureFormat = FigureFormat.PNG,
          **options) -> None:
    """``result.save`` into a staged folder that replaces ``folder`` whole when it is written,
    its figures as ``figure_format`` files."""
    from bluerov_cli import results  # lazy: NumPy, the configuration, for start-up time

    with results.staged_folder(folder) as staging:
        result.save(staging, figure_format=figure_format.value, **options)


def _command_line(ctx: typer.Context, **changes) -> str:
    """The command of ``ctx`` as typed again, for a message: its arguments, and its options
    that differ from their defaults, with ``changes`` (parameter name: value) applied."""
    values = {**ctx.params, **changes}
    words = ["bluerov", ctx.info_name]
    for param in ctx.command.params:
        value = values.get(param.name)
        shown = [str(v.value if isinstance(v, Enum) else v)
                 for v in (value if isinstance(value, list | tuple) else [value])]
        if param.param_type_name == "argument":
            words += shown
        elif value is not None and value is not False and value != param.default:
            words += [max(param.opts, key=len)] + ([] if value is True else shown)
    return shlex.join(words)


def _version(value: bool):
    if value:
        out.print(f"bluerov {__version__}")
        raise typer.Exit()


@app.callback()
def root(version: Annotated[bool | None, typer.Option(
        "--version", callback=_version, is_eager=True, help="Show the version.")] = None):
    """Dynamic-positioning case studies of a BlueROV2 in ocean currents."""


@app.command()
def run(
    case_file: Annotated[Path, typer.Argument(help="Case file (TOML).", show_default=False)],
    gains: Annotated[Path | None, typer.Option(
        help="Gains file to use instead of the case's [default: the case's].")] = None,
    samples: RUN_SAMPLES = None,
    seed: RUN_SEED = None,
    out_dir: Annotated[Path | None, out_option("results/CASE[-OPTION-VALUE...]")] = None,
    force: FORCE = False,
    duration: DURATION = None,
    dt: RUN_DT = None,
    table_format: TABLE_FORMAT = None,
    figure_format: FIGURE_FORMAT = FigureFormat.PNG,
    no_limits: NO_LIMITS = False,
    quiet: QUIET = False,
):
    """Simulate a case and write metrics, time series and plots.

    Example: **bluerov run configs/cases/1-30-0.1-fx-lv1.toml --samples 20 --seed 7**

    Writes results/CASE-samples-20-seed-7/ (the options given are in the name) with
    manifest.toml, metrics.csv (one row per sample and axis), timeseries.csv, gains.csv, plots/.
    """
    start = time.perf_counter()
    with handled_errors(), plot_worker() as draw:
        # lazy, once the figures' process is forked: its imports overlap these
        from bluerov_cli.studies.common import check_run_size
        from bluerov_cli.studies.run import RunStudy

        study = RunStudy.from_files(case_file, gains=gains, samples=samples, seed=seed,
                                    duration=duration, dt=dt)
        check_run_size(study.case, limits=not no_limits)
        folder = _destination(out_dir or study.default_folder(), force=force)
        result = study.run(bars(quiet), note=None if quiet else note)
        _save(result, folder, figure_format, submit=draw, table_format=table_format)
    if not quiet:
        print_metrics(result.columns("metrics"), title=f"{study.case.name}: median over "
                      f"{study.case.samples} sample(s)")
        done_line(f"results in {bold(folder)}", start)
    if result.diverged:
        raise fail("some scenarios diverged; see metrics.csv", 1)


@app.command()
def validate(
    files: Annotated[list[Path], typer.Argument(help="Files to check.", show_default=False)],
    quiet: QUIET = False,
):
    """Check case, gains, vehicle, objective and sweep files without running anything.

    Example: **bluerov validate configs/cases/1-30-0.1-fx-lv1.toml configs/gains/rapid.toml**

    A case is checked as a run checks it before any work: its files, and its step against
    the fastest filter of its gains and vehicle (a tuned case's, of the gains it starts from).
    """
    from bluerov_cli import config
    from bluerov_cli.studies.common import check_step, step_source

    bad = 0
    for path in files:
        try:
            kind, loaded = config.load_any(path)
            if kind == "case":
                check_step(loaded.with_overrides(samples=1).scenarios(),
                           source=step_source(loaded))
        except (BluerovError, OSError, ValueError) as exc:
            error_line(exc)
            bad += 1
            continue
        if not quiet:
            out.print(f"ok  {escape(str(path))} ({kind})", highlight=False)
    if bad:
        raise typer.Exit(2)


COLLECTOR_THRESHOLDS = (50_000, 20, 10)
"""The cyclic garbage collector's thresholds of the ``bluerov`` process (``gc.set_threshold``)."""


def _terminate(signum, frame):
    raise terminate(signum)


def main():
    """Entry point of the ``bluerov`` console script.

    SIGTERM becomes :class:`~bluerov_cli.errors.Terminated`, so that staging folders are
    removed on the way out as for Ctrl-C; exit codes 130 (SIGINT) and 143 (SIGTERM).
    """
    signal.signal(signal.SIGTERM, _terminate)
    # Start-up time: the imports make about a million objects that live as long as the
    # process, which the collector's default thresholds (700, 10, 10) scan again and again
    # (0.1-0.2 s of a `bluerov run`); cycles are still collected, in larger batches.
    gc.set_threshold(*COLLECTOR_THRESHOLDS)
    try:
        app()
    except KeyboardInterrupt:
        console.print("interrupted")
        sys.exit(130)
    except Terminated:
        console.print("terminated")
        sys.exit(128 + signal.SIGTERM)
    finally:
        # The process ends next: leave what it holds to the system rather than to the
        # interpreter's last collection, which walks numba's and pandas' objects (about 0.2 s
        # of the 2 s of a `bluerov run`).
        gc.freeze()


@app.command()
def tune(
    case_file: CASE = None,
    objective: OBJECTIVE = None,
    linearisation: LINEARISATION = None,
    out_dir: Annotated[Path | None, out_option("results/tune-CASE-OBJECTIVE[-OPTION...]")] = None,
    gains_out: GAINS_OUT = None,
    evaluate: EVALUATE = None,
    samples: TUNE_SAMPLES = 16,
    statistic: STATISTIC = Statistic.p95,
    refine: REFINE = False,
    seed: REFINE_SEED = 0,
    allow_miss: ALLOW_MISS = False,
    robust: ROBUST = None,
    no_verify: NO_VERIFY = False,
    figure_format: FIGURE_FORMAT = FigureFormat.PNG,
    force: FORCE = False,
    quiet: QUIET = False,
):
    """Tune one PID per axis for an objective, chosen by how it behaves on the nonlinear model.

    Example: **bluerov tune --objective balanced --refine --gains-out my.toml**

    Linear grid designs run on the nonlinear model (case's or --robust's current and noise, the
    same --samples draws for all), bounds on --statistic; --refine: differential evolution.
    Exit 1 with what was missed if nothing meets them (--gains-out only with --allow-miss).
    """
    from bluerov_cli.studies.tune import TuneStudy
    start = time.perf_counter()
    with handled_errors():
        study = TuneStudy.from_files(
            case_file, objective=objective, linearisation=linearisation, evaluate=evaluate,
            verify=not no_verify, samples=samples, statistic=statistic.value, refine=refine,
            seed=seed, allow_miss=allow_miss, robust=robust)
        folder = _destination(out_dir or study.default_folder(
            objective_given=objective is not None), force=force, also=gains_out)
        result = study.run(bars(quiet), note=None if quiet else note)
        _save(result, folder, figure_format, submit=draw_in_halves)
        if gains_out is not None and not result.withheld:
            result.write_gains(gains_out)
    print_tuning(result, folder, gains_out, quiet=quiet, started=start)


@app.command()
def sensitivity(
    case_file: CASE = None,
    axis: AXIS = Axis.surge,
    bandwidth: BANDWIDTH = SENSITIVITY_BANDWIDTH,
    phase_margin: PHASE_MARGIN = SENSITIVITY_PHASE_MARGIN,
    alpha: ALPHA = SENSITIVITY_ALPHA,
    time_domain: TIME_DOMAIN = False,
    duration: DURATION = None,
    linearisation: SENSITIVITY_LINEARISATION = None,
    out_dir: Annotated[Path | None, out_option("results/sensitivity-CASE[-OPTION-VALUE...]")
                       ] = None,
    figure_format: FIGURE_FORMAT = FigureFormat.PNG,
    force: FORCE = False,
    quiet: QUIET = False,
):
    """Sensitivity of the design to bandwidth and phase margin (paper Figures 9-13, Table 6).

    Example: **bluerov sensitivity --axis all --bandwidth 0.2:2:13 --phase-margin 30:70:9
    --time-domain**

    Designs a PID exactly at every grid point of each axis's linearised plant, measures the
    linear loop's step metrics and gain margin (with --time-domain, also a nonlinear run's,
    the other axes on the case's gains), fits quadratics between every pair of variables (the
    determination matrix of Figure 13) and derives the signs of Table 6. Writes
    sensitivity.csv, determination[-comparison]-AXIS.csv, table6-AXIS.csv, manifest.toml, plots/.
    """
    from bluerov_cli.studies.sensitivity import SensitivityStudy

    start = time.perf_counter()
    with handled_errors():
        study = SensitivityStudy.from_options(
            case_file, axis=axis.value, bandwidth=bandwidth, phase_margin=phase_margin, alpha=alpha,
            time_domain=time_domain, duration=duration, linearisation=linearisation)
        folder = _destination(out_dir or study.default_folder(duration=duration), force=force)
        result = study.run(bars(quiet))
        _save(result, folder, figure_format, submit=draw_in_halves)
    for part in [] if quiet else result.parts():
        print_table6(part, study.n_points, title=f"Table 6 on {part.title}: ours | paper (surge)")
    if not quiet:
        done_line(f"results in {bold(folder)}", start)


@app.command()
def sweep(
    ctx: typer.Context,
    sweep_file: Annotated[Path, typer.Argument(help="Sweep file (TOML).", show_default=False)],
    out_dir: Annotated[Path | None, out_option("results/SWEEP-NAME")] = None,
    workers: WORKERS = 1,
    scheduler: SCHEDULER = None,
    scheduler_timeout: SCHEDULER_TIMEOUT = SCHEDULER_TIMEOUT_S,
    batch_size: BATCH_SIZE = 1024,
    resume: RESUME = False,
    force: FORCE = False,
    table_format: TABLE_FORMAT = None,
    figure_format: FIGURE_FORMAT = FigureFormat.PNG,
    no_limits: NO_LIMITS = False,
    quiet: QUIET = False,
):
    """Run every case × objective × grid point × sample of a sweep, in vectorised chunks.

    Example: **bluerov sweep configs/sweeps/paper.toml --workers 2**

    Writes metrics.csv (a row per scenario × axis), summary.csv (mean, std, p5, p95 over the
    samples), gains.csv, timeseries.csv (or .parquet), manifest.toml, plots/."""
    from bluerov_cli import config
    from bluerov_cli.studies.common import default_folder
    from bluerov_cli.studies.sweep import SweepStudy

    start = time.perf_counter()
    with handled_errors():
        spec = config.load_sweep(sweep_file)
        folder = _destination(out_dir or default_folder(spec.name), force=force)
        study = SweepStudy(spec, folder, batch_size=batch_size, workers=workers, force=force,
                           scheduler=scheduler, scheduler_timeout_s=scheduler_timeout,
                           resume=resume, limits=not no_limits)
        with resumable(study.work, _command_line(ctx, out_dir=folder, resume=True)):
            result = study.run(bars(quiet), note=None if quiet else note)
            _save(result, folder, figure_format, submit=draw_in_halves, table_format=table_format)
        study.discard_work()
    if not quiet:
        sweep_done_line(result, folder, start)
    if result.diverged:
        raise fail("some scenarios diverged; see metrics.csv", 1)


@app.command()
def report(
    results_dirs: Annotated[list[Path], typer.Argument(
        help="Results folders: a sweep, a sensitivity study, tune, run or capability folders.",
        show_default=False)],
    out_dir: Annotated[Path, typer.Option("--out", help="Report folder.")] = Path("results/paper"),
    configs: Annotated[Path | None, typer.Option(
        help="Configuration folder [default: the shipped configs/].",
        show_default=False)] = None,
    reference: Annotated[Path | None, typer.Option(
        help="Folder with the paper's values, paper_values.toml [default: the shipped "
             "configs/reference/].", show_default=False)] = None,
    force: FORCE = False,
    quiet: QUIET = False,
):
    """Write the paper-reproduction report: REPORT.md and its figures.

    Example: **bluerov report results/paper-study results/paper-sensitivity --out
    results/paper**

    Follows the paper in order (Tables 2-6, Figures 8-21), each statement of the paper beside
    what our numbers show, and ends with findings computed from them. Each folder is
    recognised by the command in its manifest.toml; a section whose input is missing says
    which command makes it. The same inputs give byte-identical files.
    """
    from bluerov_cli import report as reports

    start = time.perf_counter()
    with handled_errors():
        built = reports.write_report(results_dirs, out_dir, force=force, configs=configs,
                                     reference=reference, submit=draw_in_halves)
    if not quiet:
        counts = built.manifest["findings"]
        done_line(f"report in {bold(out_dir / 'REPORT.md')}: {len(built.sections)} "
                  f"sections, {len(built.figures)} figures; {counts['agrees']} agree, "
                  f"{counts['partly agrees']} partly, {counts['disagrees']} disagree with the "
                  "paper", start)


class SchemaKind(StrEnum):
    """The kinds of file of :data:`bluerov_cli.config.SCHEMA_KINDS`, and ``all``."""

    case = "case"
    gains = "gains"
    vehicle = "vehicle"
    objective = "objective"
    sweep = "sweep"
    all = "all"


@app.command()
def schema(
    kind: Annotated[SchemaKind, typer.Argument(help="Kind of file.", show_default=False)],
    out_dir: Annotated[Path | None, typer.Option(
        "--out", help="Folder to write KIND.schema.json into [default: print the schema].",
        show_default=False)] = None,
    force: Annotated[bool, typer.Option("--force", help="Replace existing schema files.")] = False,
):
    """Write the JSON Schema of a kind of file, so that editors check TOML files as typed.

    Example: **bluerov schema all --out schemas** (then, in a case file, a first line
    **#:schema ../schemas/case.schema.json** for editors that read it, e.g. Taplo)
    """
    from bluerov_cli import config

    kinds = config.SCHEMA_KINDS if kind is SchemaKind.all else (kind.value,)
    texts = {k: json.dumps(config.json_schema(k), indent=2) + "\n" for k in kinds}
    if out_dir is None:
        if len(kinds) > 1:
            raise fail("--out: needed for all kinds (one file each)", 2)
        out.print(texts[kind.value], end="", highlight=False, markup=False, soft_wrap=True)
        return
    if out_dir.exists() and not out_dir.is_dir():
        raise fail(f"{out_dir}: exists and is not a folder (--out)", 2)
    targets = {k: out_dir / f"{k}.schema.json" for k in kinds}
    from bluerov_cli import results  # lazy: NumPy, the configuration, for start-up time

    with handled_errors():
        for path in targets.values():
            results.check_file_destination(path, force=force)
        out_dir.mkdir(parents=True, exist_ok=True)
        for k, path in targets.items():
            results.atomic_write_text(path, texts[k])
    out.print(f"wrote {', '.join(str(p) for p in targets.values())}", highlight=False)


@app.command()
def init(
    folder: Annotated[Path, typer.Argument(help="Folder to copy the shipped configs into.",
                                           show_default=False)],
    quiet: QUIET = False,
):
    """Copy the shipped configuration files (cases, gains, objectives, sweeps, vehicles, the
    paper's reference values) into a folder, to edit them.

    Example: **bluerov init my-study && bluerov run my-study/cases/1-30-0.1-fx-lv1.toml**

    Nothing is replaced: if any of the files is already there, nothing is copied (exit 2).
    """
    from bluerov_cli import shipped

    try:
        written = shipped.copy_configs(folder)
    except (shipped.DestinationExistsError, OSError) as exc:
        raise fail(str(exc), 2) from None
    if not quiet:
        out.print(f"copied {len(written)} files into {folder}", highlight=False)


class ExportFormat(StrEnum):
    """``bluerov export --to`` (the names of :data:`bluerov_cli.export.FORMATS`)."""

    PYTHON_CONTROL = "python-control"
    MATLAB = "matlab"
    JSON = "json"


@app.command()
def export(
    gains_file: Annotated[Path, typer.Argument(help="Gains file (TOML).", show_default=False)],
    to: Annotated[ExportFormat, typer.Option("--to", help="What to write.",
                                             show_default=False)],
    case_file: Annotated[Path | None, typer.Option(
        "--case", help="Case of the plants [default: the paper's base case].",
        show_default=False)] = None,
    out_dir: Annotated[Path, typer.Option("--out", help="Folder to write into.")] = Path("."),
    force: Annotated[bool, typer.Option("--force", help="Replace an existing file.")] = False,
    quiet: QUIET = False,
):
    """Write a gains file's PIDs and a case's per-axis plants for python-control, MATLAB or
    JSON.

    Example: **bluerov export configs/gains/paper-balanced.toml --to matlab --out export**

    Writes OUT/GAINS-CASE.py (control.tf objects C_surge, G_surge, ...), .m (pid(Kp, Ki, Kd,
    Tf) with Tf = 1/N and tf(num, den)) or .json (the numbers).
    """
    from bluerov_cli import config, export, results, shipped

    with handled_errors():
        gains = config.load_gains(gains_file)
        case = config.load_case(case_file or shipped.DEFAULT_CASE)
        path = results.check_file_destination(
            out_dir / f"{gains_file.stem}-{case.name}{export.SUFFIXES[to.value]}", force=force)
        results.atomic_write_text(path, export.export_text(export.export_data(gains, case),
                                                           to.value))
    if not quiet:
        out.print(f"wrote {path}", highlight=False)


@app.command()
def compare(
    inputs: Annotated[list[Path], typer.Argument(
        help="Gains files, or results folders of run or tune; the first is the reference.",
        show_default=False)],
    case_file: Annotated[Path | None, typer.Option(
        "--case", help="Case to compare on [default: the paper's base case].",
        show_default=False)] = None,
    samples: TUNE_SAMPLES = 16,
    seed: RUN_SEED = None,
    duration: DURATION = None,
    out_dir: Annotated[Path | None, out_option("results/compare-A-B[-...]-CASE")] = None,
    figure_format: FIGURE_FORMAT = FigureFormat.PNG,
    force: FORCE = False,
    quiet: QUIET = False,
):
    """Compare gain sets on one case and the same random draws, with paired 95 % intervals.

    Example: **bluerov compare configs/gains/paper-balanced.toml configs/gains/paper-rapid.toml**

    Every input runs the case's --samples with the same current and noise (common random
    numbers). Writes differences.csv (each input minus the first per axis and metric: mean,
    paired Student t interval, verdict), metrics.csv, timeseries.csv (sample 0), gains.csv,
    manifest.toml and plots/transients.
    """
    from bluerov_cli.studies.compare import CompareStudy

    start = time.perf_counter()
    with handled_errors():
        study = CompareStudy.from_inputs(inputs, case_file=case_file, samples=samples,
                                         seed=seed, duration=duration)
        folder = _destination(out_dir or study.default_folder(), force=force)
        result = study.run(bars(quiet))
        _save(result, folder, figure_format)
    if not quiet:
        _print_differences(result, samples)
        done_line(f"results in {bold(folder)}", start)
    if result.diverged:
        raise fail("some scenarios diverged; see metrics.csv", 1)


def _print_differences(result, samples: int) -> None:
    """The differences of ``bluerov compare`` in the metrics of ``bluerov run``'s table, one
    table per input against the first."""
    from bluerov_cli.metric_registry import RUN_COLUMNS  # lazy: NumPy, for start-up time

    frame = result.differences[result.differences["metric"].isin(list(RUN_COLUMNS))]
    for candidate, rows in frame.groupby("candidate", sort=False):
        table = Table(title=f"{candidate} − {result.labels[0]}: mean of {samples} paired "
                      "samples ± 95 % interval", title_justify="left")
        for header in ("axis", "metric", result.labels[0], candidate, "difference", "verdict"):
            table.add_column(header, justify="left" if header in ("axis", "metric") else "right")
        for row in rows.itertuples(index=False):
            heading = RUN_COLUMNS[row.metric]
            half = row.high - row.mean_difference  # the t interval is symmetric
            table.add_row(row.axis,
                          heading if "[" in heading else f"{heading} [{row.unit}]",
                          fmt(row.reference_mean, 3), fmt(row.candidate_mean, 3),
                          f"{fmt(row.mean_difference, 3)} ± {fmt(half, 2)}", row.verdict)
        out.print(table)


@app.command()
def capability(
    target: Annotated[Path, typer.Argument(help="Vehicle file (on the paper's base case) or "
                                           "case file.", show_default=False)],
    direction_step: Annotated[float, typer.Option(help="Current directions every [deg].")] = 10.0,
    speeds: Annotated[int, typer.Option(help="Speeds of the dynamic grid.", min=1)] = 20,
    samples: Annotated[int, typer.Option(help="Monte Carlo samples per point.", min=1)] = 8,
    duration: Annotated[float, typer.Option(help="Simulated time per run [s].")] = 120.0,
    max_error: Annotated[float, typer.Option(help="Bound on the p95 horizontal error [m].")] = 1.0,
    no_dynamic: Annotated[bool, typer.Option("--no-dynamic", help="Static curves only.")] = False,
    batch_size: BATCH_SIZE = 1024,
    out_dir: Annotated[Path | None, out_option("results/capability-NAME")] = None,
    figure_format: FIGURE_FORMAT = FigureFormat.PNG,
    force: FORCE = False,
    no_limits: NO_LIMITS = False,
    quiet: QUIET = False,
):
    """The DP capability polar (DNV-ST-0111): per current direction, the largest speed held.

    Example: **bluerov capability configs/vehicles/bluerov2-vectored.toml --max-error 1**

    Static: the thrust that holds against the steady drag (as simulated: the thrusters' mixing,
    else the per-axis clip; also the clip and the thrusters' optimal allocation). Dynamic: every
    direction × speed × sample in one batch with the case's controller, noise and current
    variation, as simulated. Writes capability.csv, dynamic.csv, plots/, manifest.toml.
    """
    from bluerov_cli.studies.capability import CapabilityStudy

    start = time.perf_counter()
    with handled_errors():
        study = CapabilityStudy.from_files(
            target, direction_step_deg=direction_step, samples=samples, duration=duration,
            n_speeds=speeds, max_error_m=max_error, dynamic=not no_dynamic,
            batch_size=batch_size, limits=not no_limits)
        folder = _destination(out_dir or study.default_folder(), force=force)
        result = study.run(bars(quiet))
        _save(result, folder, figure_format)
    for line in [] if quiet else result.summary():
        note(line)
    if not quiet:
        done_line(f"results in {bold(folder)}", start)
