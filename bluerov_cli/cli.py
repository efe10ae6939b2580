"""The ``bluerov`` command line: thin shells over the library.

Exit codes: 0 success, 1 the run failed, 2 bad input (nothing written).
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table as RichTable

from bluerov_cli import AXES, __version__
from bluerov_cli.errors import (
    BluerovError,
    ConfigError,
    InfeasibleDesign,
    SimulationError,
    StabilityError,
)

app = typer.Typer(
    name="bluerov",
    help="Dynamic-positioning case studies of a BlueROV2 in ocean currents.\n\n"
         "Example: [bold]bluerov run configs/cases/1-30-0.1-fx-lv1.toml[/bold]",
    add_completion=False, no_args_is_help=True, rich_markup_mode="rich",
    context_settings={"help_option_names": ["-h", "--help"]})

console = Console(stderr=True)
out = Console()

QUIET = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar, no tables.")]
FORCE = Annotated[bool, typer.Option("--force", help="Replace an existing results folder.")]


def fail(message: str, code: int) -> typer.Exit:
    console.print(f"[bold red]error:[/bold red] {message}", highlight=False, soft_wrap=True)
    return typer.Exit(code)


@contextmanager
def handled_errors():
    """Map bluerov's errors to one line on stderr and an exit code."""
    from bluerov_cli.results import ResultsExistError

    try:
        yield
    except (ConfigError, ResultsExistError, StabilityError) as exc:
        raise fail(str(exc), 2) from None
    except (InfeasibleDesign, SimulationError) as exc:
        raise fail(str(exc), 1) from None
    except BluerovError as exc:
        raise fail(str(exc), 1) from None
    except OSError as exc:
        raise fail(f"{exc.filename or ''}: {exc.strerror or exc}" if exc.filename else str(exc),
                   1) from None


@contextmanager
def progress_bar(description: str, *, quiet: bool, unit: str = "steps"):
    """A rich progress bar; yields ``update(done, total)``."""
    if quiet:
        yield lambda done, total: None
        return
    columns = (TextColumn("[bold]{task.description}"), BarColumn(),
               TextColumn("{task.percentage:>3.0f}%"), TextColumn("{task.fields[rate]}"),
               TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn())
    with Progress(*columns, console=console, transient=True) as progress:
        task = progress.add_task(description, total=None, rate="")
        start = time.perf_counter()

        def update(done, total):
            elapsed = max(time.perf_counter() - start, 1e-9)
            progress.update(task, completed=done, total=total,
                            rate=f"{done / elapsed:,.0f} {unit}/s")

        yield update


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
    gains: Annotated[Path | None, typer.Option(help="Gains file to use instead of the case's.")] = None,
    samples: Annotated[int | None, typer.Option(help="Monte Carlo samples.", min=1)] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the random streams.", min=0)] = None,
    out_dir: Annotated[Path | None, typer.Option("--out", help="Results folder "
                                                 "[default: results/<case>].")] = None,
    force: FORCE = False,
    duration: Annotated[float | None, typer.Option(help="Simulated time [s].")] = None,
    dt: Annotated[float | None, typer.Option(help="RK4 step [s].")] = None,
    quiet: QUIET = False,
):
    """Simulate a case and write metrics, time series and plots.

    Example: [bold]bluerov run configs/cases/1-30-0.1-fx-lv1.toml --samples 20 --seed 7[/bold]

    Writes results/<case>/ with manifest.toml, metrics.csv (one row per sample and axis),
    timeseries.csv, gains.csv and plots/*.png.
    """
    from bluerov_cli import config, plots, results
    from bluerov_cli.simulate import simulate

    start = time.perf_counter()
    with handled_errors():
        case = config.load_case(case_file)
        case = case.with_overrides(samples=samples, seed=seed, duration_s=duration, dt_s=dt)
        if gains is not None:
            case = case.with_overrides(gains=config.load_gains(gains), gains_path=gains.resolve())
        destination = results.check_destination(out_dir or Path("results") / case.name,
                                                 force=force)
        gain_set = case.run_gains()
        with progress_bar(f"{case.name} ({case.samples} sample{'s' * (case.samples > 1)})",
                          quiet=quiet) as update:
            result = simulate(case.scenarios(gain_set), progress=update)
        with results.staged_folder(destination) as staging:
            plots.write_run_plots(staging / "plots", result, title=case.name)
            metrics = results.write_run(staging, result=result, gain_sets={gain_set.name: gain_set},
                                        config=case.to_dict(), seed=case.seed, started=start)
    if not quiet:
        _print_metrics(metrics, title=f"{case.name}: median over {case.samples} sample(s)")
        out.print(f"results in [bold]{destination}[/bold] "
                  f"({time.perf_counter() - start:.1f} s)", highlight=False)
    if (metrics["status"] != "ok").any():
        raise fail("some scenarios diverged; see metrics.csv", 1)


def _print_metrics(frame, *, title):
    table = RichTable(title=title, title_justify="left")
    columns = {"rise_time_s": "rise [s]", "settling_time_s": "settling [s]",
               "overshoot_pct": "overshoot [%]", "iae": "IAE", "rms_error_last_100s":
               "RMS last 100 s", "saturation_time_s": "saturated [s]"}
    table.add_column("axis")
    for label in columns.values():
        table.add_column(label, justify="right")
    table.add_column("unit")
    grouped = frame.groupby("axis", sort=False)
    for axis in AXES:
        if axis not in grouped.groups:
            continue
        rows = grouped.get_group(axis)
        table.add_row(axis, *[f"{rows[c].median():.4g}" for c in columns], rows["unit"].iloc[0])
    out.print(table)


@app.command()
def validate(
    files: Annotated[list[Path], typer.Argument(help="Files to check.", show_default=False)],
    quiet: QUIET = False,
):
    """Check case, gains and vehicle files without running anything.

    Example: [bold]bluerov validate configs/cases/*.toml configs/gains/*.toml[/bold]
    """
    from bluerov_cli import config

    bad = 0
    for path in files:
        try:
            kind, _ = config.load_any(path)
        except ConfigError as exc:
            console.print(f"[bold red]error:[/bold red] {exc}", highlight=False, soft_wrap=True)
            bad += 1
            continue
        if not quiet:
            out.print(f"ok  {path} ({kind})", highlight=False)
    if bad:
        raise typer.Exit(2)


def main():
    """Entry point of the ``bluerov`` console script."""
    try:
        app()
    except KeyboardInterrupt:
        console.print("interrupted")
        sys.exit(130)
