"""The terminal side of the command line: error lines, progress bars, the figures' process and
the tables each command prints.

Imports only rich (and the standard library) at the top, so that ``bluerov --help`` starts fast.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import pickle
import signal
import time
from concurrent.futures import Future
from contextlib import contextmanager
from datetime import timedelta
from functools import partial
from pathlib import Path
from signal import SIGINT, SIGKILL, SIGTERM

import typer
from rich.console import Console
from rich.markup import escape
from rich.measure import Measurement
from rich.progress import BarColumn, Progress, ProgressColumn, TextColumn
from rich.table import Column
from rich.table import Table as RichTable
from rich.text import Text

from bluerov_cli import AXES
from bluerov_cli.drawing import call_now
from bluerov_cli.errors import (
    BluerovError,
    ConfigError,
    ResultsExistError,
    SimulationError,
    StabilityError,
    Terminated,
)

console = Console(stderr=True, emoji=False)
"""Messages, progress and errors (stderr); no emoji codes (``a:b:c/x.toml`` is a path)."""
out = Console(emoji=False)
"""Tables and the final line of each command (stdout)."""


class Table(RichTable):
    """rich's table with the title, column headers and cells taken as text, not markup (so
    that units in brackets, ``rise [s]``, are shown), and columns that wrap their text instead
    of cutting it at the terminal's width, between words where the words fit."""

    def __init__(self, *args, title=None, **kwargs):
        super().__init__(*args, title=None if title is None else escape(title), **kwargs)

    def add_column(self, header="", *args, **kwargs):
        kwargs.setdefault("overflow", "fold")
        super().add_column(escape(header), *args, **kwargs)

    def add_row(self, *cells, **kwargs):
        # Numbers (right-justified) keep their whole width; headers and text wrap instead.
        for column, cell in zip(self.columns, cells):
            if column.justify == "right" and isinstance(cell, str) and "\n" not in cell:
                column.min_width = max(column.min_width or 0, len(cell))
        super().add_row(*(escape(cell) if isinstance(cell, str) else cell for cell in cells),
                        **kwargs)

    def __rich_console__(self, console, options):
        # rich narrows the widest columns first when a table is too wide, cutting words that
        # would fit ("settli / ng"); give each column its longest word, then share the rest.
        widths = self._word_widths(console, options)
        saved = [column.width for column in self.columns]
        for column, width in zip(self.columns, widths or ()):
            column.width = width
        try:
            yield from super().__rich_console__(console, options)
        finally:
            for column, width in zip(self.columns, saved):
                column.width = width

    def _word_widths(self, console, options) -> list[int] | None:
        """Each column's text width when the table is too wide for ``options.max_width``: the
        longest word of its header and cells, or where those do not all fit, of its cells
        (the header then folds), and the rest of the width shared in proportion to what each
        column would take more. None where even the cells' words do not fit (rich's widths)."""
        columns = self.columns
        if not columns or any(column.width is not None for column in columns):
            return None
        headers, cells, highs = [], [], []
        for column in columns:
            header = Measurement.get(console, options, column.header)
            sizes = [Measurement.get(console, options, cell) for cell in column.cells]
            high = max([header.maximum] + [size.maximum for size in sizes])
            low = high if column.no_wrap else max([column.min_width or 0]
                                                  + [size.minimum for size in sizes])
            headers.append(min(high, max(low, header.minimum)))
            cells.append(min(high, max(low, 1)))
            highs.append(high)
        _, right, _, left = self.padding
        padding = (left + right) * len(columns) - (0 if self.pad_edge else left + right)
        borders = (len(columns) - 1 + 2 * self.show_edge) if self.box else 0
        room = options.max_width - padding - borders
        if sum(highs) <= room:
            return None
        lows = next((lows for lows in (headers, cells) if sum(lows) <= room), None)
        if lows is None:
            return None
        spare, wants = room - sum(lows), [high - low for high, low in zip(highs, lows)]
        return [low + spare * want // sum(wants) for low, want in zip(lows, wants)]


def fail(message: str, code: int) -> typer.Exit:
    """Print ``error: message`` on stderr; the exit to raise with ``code``."""
    error_line(message)
    return typer.Exit(code)


def error_line(message) -> None:
    """``error: message`` on stderr, the message as typed (brackets are not markup)."""
    console.print(f"[bold red]error:[/bold red] {escape(str(message))}", highlight=False,
                  soft_wrap=True)


def note(message: str) -> None:
    """A line of what a command is doing, on stderr, as typed."""
    console.print(escape(message), highlight=False, soft_wrap=True)


def bold(path) -> str:
    """A path (or any text) in bold for a line of rich markup, its brackets kept as typed."""
    return f"[bold]{escape(str(path))}[/bold]"


@contextmanager
def handled_errors():
    """Map bluerov's errors to one line on stderr and an exit code: 2 for bad input (nothing
    written), 1 for a run that failed."""
    try:
        yield
    except (ConfigError, ResultsExistError, StabilityError) as exc:
        raise fail(str(exc), 2) from None
    except BluerovError as exc:  # InfeasibleDesign, SimulationError, ...
        raise fail(str(exc), 1) from None
    except OSError as exc:
        raise fail(f"{exc.filename or ''}: {exc.strerror or exc}" if exc.filename else str(exc),
                   1) from None


class Pace:
    """How fast a stage goes, and how long it has left.

    The rate is measured from the stage's first report, not from zero, so that work done
    before it (the finished chunks of a resumed sweep) does not count as done at once; until a
    second report has moved on, there is no rate (None).
    """

    def __init__(self):
        self.first: tuple[float, float] | None = None  # (time [s], done) of the first report
        self.last: tuple[float, float] = (0.0, 0.0)
        self.total: float | None = None

    def report(self, done: float, total: float | None, now: float) -> None:
        """``done`` of ``total`` at the time ``now`` [s] (a :func:`time.perf_counter` reading)."""
        if self.first is None:
            self.first = (now, done)
        self.last, self.total = (now, done), total

    def rate(self) -> float | None:
        """Done per second since the first report [1/s], or None."""
        if self.first is None or self.last[1] <= self.first[1] or self.last[0] <= self.first[0]:
            return None
        return (self.last[1] - self.first[1]) / (self.last[0] - self.first[0])

    def remaining(self, now: float) -> float | None:
        """Time left at ``now`` [s], counting down from the last report at the rate, or None."""
        rate = self.rate()
        if rate is None or self.total is None:
            return None
        return max(0.0, (self.total - self.last[1]) / rate - (now - self.last[0]))


def _clock(seconds: float | None) -> str:
    """``H:MM:SS``, or ``–`` for None."""
    return "–" if seconds is None else str(timedelta(seconds=round(seconds)))


def _rate_text(rate: float | None, unit: str) -> str:
    """``1,234 UNIT/s`` (whole from 100 on, else three significant digits), or ``– UNIT/s``
    for None."""
    if rate is None:
        return f"– {unit}/s"
    return f"{rate:,.0f} {unit}/s" if rate >= 100 else f"{rate:.3g} {unit}/s"


class _PaceColumn(ProgressColumn):
    """``RATE · elapsed H:MM:SS · H:MM:SS left`` of a task whose ``pace`` field is a
    :class:`Pace` (rendered at every refresh: the clocks move between reports)."""

    def __init__(self, unit: str):
        super().__init__(table_column=Column(no_wrap=True))  # on one line: the bar narrows
        self.unit = unit

    def render(self, task) -> Text:
        pace = task.fields["pace"]
        left = pace.remaining(time.perf_counter())
        return Text(f"{_rate_text(pace.rate(), self.unit)} · elapsed {_clock(task.elapsed or 0.0)}"
                    f" · {_clock(left)} left")


@contextmanager
def resumable(work, command: str):
    """Say how to continue a sweep cut short, with ``command`` (its ``--resume`` command line):
    on Ctrl-C or SIGTERM one line and exit 130 or 143; on a failure after finished chunks
    (:class:`~bluerov_cli.sweep.ChunksFailed`) the error, where the chunks are, and exit 1."""
    from bluerov_cli.sweep import ChunksFailed, finished_chunks  # lazy: loaded by the sweep

    try:
        yield
    except (KeyboardInterrupt, Terminated) as exc:
        kept = finished_chunks(work)
        where = f"; {kept} finished chunks are kept in {Path(work) / 'chunks'}" if kept else ""
        note(f"{'interrupted' if isinstance(exc, KeyboardInterrupt) else 'terminated'}{where}; "
             f"continue with: {command}")
        raise typer.Exit(130 if isinstance(exc, KeyboardInterrupt) else 128 + SIGTERM) from None
    except ChunksFailed as failed:
        error_line(failed.cause)
        note(f"{failed.finished} of {failed.n_chunks} chunks are finished and kept in "
             f"{failed.work / 'chunks'}; continue with: {command}")
        raise typer.Exit(1) from None


PACE_WIDTH = 58
"""Columns the percentage and ``1,250 scenarios/s · elapsed 0:00:13 · 0:00:18 left`` take,
with the spaces between the bar's columns."""

BAR_WIDTHS = (10, 40)
"""Narrowest and widest bar [columns]."""


def progress_columns(description: str, unit: str, width: int) -> tuple:
    """The columns of :func:`progress_bar` on a terminal ``width`` wide, on one line: the bar
    narrows to make room, down to :data:`BAR_WIDTHS` [0], then the description is cut short
    (rich would otherwise take the whole bar away, or wrap the times onto a second line)."""
    room = width - PACE_WIDTH
    bar = max(BAR_WIDTHS[0], min(BAR_WIDTHS[1], room - len(description) - 1))
    name = Column(no_wrap=True, overflow="ellipsis", max_width=max(8, room - bar - 1))
    return (TextColumn("[bold]{task.description}", table_column=name), BarColumn(bar),
            TextColumn("{task.percentage:>3.0f}%"), _PaceColumn(unit))


@contextmanager
def progress_bar(description: str, *, unit: str = "steps"):
    """A rich progress bar with the rate, the time elapsed and the time left (:class:`Pace`);
    yields ``update(done, total)`` (``done`` may be fractional)."""
    pace = Pace()
    with Progress(*progress_columns(description, unit, console.width), console=console,
                  transient=True) as progress:
        task = progress.add_task(escape(description), total=None, pace=pace)

        def update(done, total):
            pace.report(done, total, time.perf_counter())
            progress.update(task, completed=done, total=total)

        yield update


def bars(quiet: bool):
    """The ``progress`` of a study: :func:`progress_bar`, or None with ``--quiet``."""
    return None if quiet else progress_bar


@contextmanager
def plot_worker():
    """A process that imports matplotlib while this one loads the case and simulates, then
    draws the figures, in two processes, while this one writes the tables.

    The figures of a run cost more than the simulation; drawing them in a second process
    uses the second core. It is forked first (a command enters this before it imports the
    studies, pandas and the numerics), so that its imports overlap this process's, and it
    shares the figures with a fork of itself (:func:`_draw_halves`). Without ``fork`` the
    figures are drawn in this process. Yields ``submit(draw_figures, folder, function,
    arguments)`` returning a future (:func:`bluerov_cli.drawing.draw_figures`; ``function``
    takes ``share``).
    """
    if "fork" not in multiprocessing.get_all_start_methods():
        yield call_now
        return
    from bluerov_cli.processes import forked_pool, stop_pool  # lazy: multiprocessing's pools

    try:
        pool = forked_pool(1, initializer=_import_plots)  # dies with this process, kill -9 too
        pool.submit(int)  # start the worker now, so that its imports overlap this process's
        try:
            yield partial(_submit_frozen, pool)
        except BaseException:
            stop_pool(pool)
            raise
        pool.shutdown(wait=True, cancel_futures=True)
    finally:
        gc.unfreeze()


def _submit_frozen(pool, *args):
    # What is loaded by now (the imports, the simulation) outlives the figures: the collector
    # leaves it out of its scans while they are drawn and the tables written.
    gc.freeze()
    return pool.submit(_draw_halves, *args)


def _import_plots():
    # In the worker only: matplotlib, and the simulation's result its tasks are given; frozen,
    # so that the collector skips them here and in the fork, whose memory pages stay shared.
    import bluerov_cli.plots  # noqa: F401
    import bluerov_cli.simulate  # noqa: F401

    gc.freeze()


def draw_in_halves(draw_figures, folder, function, arguments) -> Future:
    """A ``submit`` that draws the figures in this process and a fork of it, half each
    (:func:`_draw_halves`), for a command that has matplotlib loaded by the time it saves; in
    this process alone without ``fork``. Returns the finished future."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return call_now(draw_figures, folder, function, arguments)
    import bluerov_cli.plots  # noqa: F401  (matplotlib, once, before the fork)

    gc.freeze()  # what is loaded outlives the figures: both processes' collections skip it
    try:
        return call_now(_draw_halves, draw_figures, folder, function, arguments)
    finally:
        gc.unfreeze()


_INTERRUPTS = {SIGINT, SIGTERM}


def _draw_halves(draw_figures, folder, function, arguments) -> tuple:
    """``draw_figures(folder, function, arguments)`` with the figures shared between this
    process and a fork of it (``arguments["share"]`` ``(k, 2)``), both with matplotlib loaded
    (the figures' process of :func:`plot_worker`, or a command's own: :func:`draw_in_halves`);
    what each returned (this process's share first).

    The fork draws its share and ends, whatever happens (``os._exit``: it never returns into
    the command); its error, if any, is raised here once this process's share is drawn. If
    this process's share fails or is interrupted, the fork is killed.
    """
    from bluerov_cli.processes import die_with_parent  # lazy: multiprocessing's, for start-up

    parent = os.getpid()
    reader, writer = os.pipe()
    # Interrupts wait while the fork is made, so that none reaches the fork before it runs its
    # own branch (where the command's handlers would raise into the command's clean-up).
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, _INTERRUPTS)
    child = os.fork()
    if child == 0:  # the second share, then out without the parent's exit handlers
        status = 1
        try:
            for number in _INTERRUPTS:  # an interrupt ends the fork, whatever this one does
                signal.signal(number, signal.SIG_DFL)
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
            os.close(reader)
            die_with_parent(parent)
            outcome = _pickled_outcome(
                lambda: draw_figures(folder, function, {**arguments, "share": (1, 2)}))
            with os.fdopen(writer, "wb") as pipe:
                pipe.write(outcome)
            status = 0
        finally:
            os._exit(status)
    signal.pthread_sigmask(signal.SIG_SETMASK, mask)
    os.close(writer)
    with os.fdopen(reader, "rb") as pipe:
        try:
            paths = draw_figures(folder, function, {**arguments, "share": (0, 2)})
            outcome = pipe.read()
        except BaseException:
            os.kill(child, SIGKILL)
            raise
        finally:
            os.waitpid(child, 0)
    if not outcome:
        raise SimulationError("the process drawing half of the figures stopped")
    error, child_paths = pickle.loads(outcome)
    if error is not None:
        raise error
    return paths, child_paths


def _pickled_outcome(draw) -> bytes:
    """``(None, draw())``, or ``(error, None)`` of what it raised, pickled; an error that does
    not come back from its pickle as its text (a :class:`SimulationError`)."""
    try:
        return pickle.dumps((None, draw()))
    except BaseException as exc:  # noqa: BLE001 (any error is handed to the parent)
        try:
            data = pickle.dumps((exc, None))
            pickle.loads(data)
            return data
        except Exception:  # noqa: BLE001 (an error that does not pickle, or not back)
            return pickle.dumps((SimulationError(f"drawing the figures: {exc}"), None))


def done_line(what: str, started: float) -> None:
    """``WHAT (N.N s)``, the last line of a command."""
    out.print(f"{what} ({time.perf_counter() - started:.1f} s)", highlight=False)


def sweep_done_line(result, folder, started: float) -> None:
    """:func:`done_line` of a :class:`~bluerov_cli.studies.sweep.SweepResult` saved in
    ``folder``: its scenarios, chunks (and how many were resumed) and where it is."""
    resumed = f", {result.resumed_chunks} chunks resumed" if result.resumed_chunks else ""
    done_line(f"{result.n_scenarios} scenarios in {result.n_chunks} chunks{resumed}: "
              f"results in {bold(folder)}, figures in {bold(Path(folder) / 'plots')}", started)


def fmt(value, digits=4):
    """A number in ``digits`` significant digits; text as it is."""
    if isinstance(value, str):
        return value
    return f"{value:.{digits}g}"


def print_metrics(metrics, *, title):
    """Median over the samples of each metric of
    :data:`bluerov_cli.metric_registry.RUN_COLUMNS`, per axis, the axis's unit beside its name
    (a column of its own would leave too little of 80 columns for the headers' whole words).

    ``metrics`` is the metrics table, ``{column: values}`` or a frame; a median leaves out
    NaN (of the samples that have the metric), NaN if none has it.
    """
    import numpy as np  # lazy: for start-up time

    from bluerov_cli.metric_registry import RUN_COLUMNS

    table = Table(title=title, title_justify="left")
    table.add_column("axis [unit]")
    for label in RUN_COLUMNS.values():
        table.add_column(label, justify="right")
    axes = np.asarray(metrics["axis"], dtype=object)
    for axis in AXES:
        rows = axes == axis
        if not rows.any():
            continue
        unit = np.asarray(metrics["unit"], dtype=object)[rows][0]
        table.add_row(f"{axis} [{unit}]",
                      *[f"{_median(np.asarray(metrics[c], dtype=float)[rows]):.4g}"
                        for c in RUN_COLUMNS])
    out.print(table)


def _median(values):
    import numpy as np

    known = values[~np.isnan(values)]
    return float(np.median(known)) if known.size else float("nan")


def print_evaluation(result):
    """Two tables of a :class:`~bluerov_cli.studies.tune.TuneResult`: the design per axis,
    then linear against nonlinear step metrics; then the cross-axis terms left out."""
    frame, still = result.evaluation, result.evaluation_still_water
    controller = [("kp", "Kp"), ("ki", "Ki"), ("kd", "Kd"), ("n", "N [rad/s]"), ("b", "b"),
                  ("c", "c")]
    loop = [("bandwidth_rad_s", "bandwidth [rad/s]"), ("phase_margin_deg", "PM [°]"),
            ("gain_margin_db", "GM [dB]"), ("gain_increase_margin_db", "GM↑ [dB]"),
            ("gain_reduction_margin_db", "GM↓ [dB]"), ("ms", "Ms")]
    for title, columns in ((result.title, controller),
                           ("the loop of each axis (GM: MATLAB's, the margin closest to 0 dB; "
                            "GM↑ increase, GM↓ reduction margin)", loop)):
        design = Table(title=title, title_justify="left")
        design.add_column("axis", no_wrap=True)
        for key, label in columns:
            if key in frame:
                design.add_column(label, justify="right")
        for _, row in frame.iterrows():
            design.add_row(row["axis"], *(fmt(row[k]) for k, _ in columns if k in frame))
        out.print(design)

    steps = Table(title="step response: linear model vs "
                      + (result.nonlinear_label or "nonlinear run") + " under the current",
                      title_justify="left")
    for label in ("axis", "model", "rise [s]", "settling [s]", "overshoot [%]"):
        steps.add_column(label, justify="left" if label in ("axis", "model") else "right")
    steps.add_column("misses", style="red")
    step_keys = ("rise_time_s", "settling_time_s", "overshoot_pct")
    for _, row in frame.iterrows():
        for model in ("linear", "nonlinear"):
            if f"{model}_rise_time_s" not in row:
                continue
            steps.add_row(row["axis"] if model == "linear" else "", model,
                          *(fmt(row[f"{model}_{k}"]) for k in step_keys),
                          row.get(f"{model}_misses", "") or "-")
    for _, row in (still.iterrows() if still is not None else ()):  # shown, not checked
        steps.add_row(row["axis"], f"linear, still water (bandwidth "
                      f"{fmt(row['bandwidth_rad_s'])} rad/s, PM {fmt(row['phase_margin_deg'])}°)",
                      *(fmt(row[f"linear_{k}"]) for k in step_keys), "", style="dim")
    out.print(steps)
    if len(result.coupling):
        terms = ", ".join(f"d{r.state}/d{r['from']} = {r.value:.3g}"
                          for _, r in result.coupling.iterrows())
        out.print(f"cross-axis terms the per-axis plants leave out (coupling.csv): {terms}",
                  highlight=False)


def print_tuning(result, folder, gains_out, *, quiet: bool, started: float) -> None:
    """What ``bluerov tune`` prints after saving: the tables (:func:`print_evaluation`); when
    the gains were withheld, the misses (:func:`print_misses`) and an exit 1; else the last
    line. ``quiet``: no tables, the line of an exit 1 alone."""
    if not quiet:
        print_evaluation(result)
    if result.withheld:
        if not quiet:  # the last line names misses.csv
            print_misses(result)
        refined = result.manifest["config"]["nonlinear"]["refine"]
        raise fail(f"no design meets the bounds on the {result.nonlinear_label}; see "
                   f"{folder / 'misses.csv'} ("
                   + ("" if refined else "--refine searches further on the nonlinear model; ")
                   + "--allow-miss writes the gains anyway)", 1)
    if not quiet:
        if result.nonlinear_label:
            note(f"the gains {'meet every bound' if result.met else 'miss the bounds marked'} "
                 f"on the {result.nonlinear_label}")
        done_line(f"results in {bold(folder)}"
                  + (f", gains in {bold(gains_out)}" if gains_out else ""), started)


MISS_UNITS = {"rise_time_s": ("rise", "s"), "settling_time_s": ("settling", "s"),
              "overshoot_pct": ("overshoot", "%")}
"""Label and unit of each bounded nonlinear metric in the table of misses."""


def print_misses(result):
    """The bounds a :class:`~bluerov_cli.studies.tune.TuneResult`'s gains miss on the nonlinear
    model: per axis and bound, the best value any design tried reached and by how much."""
    table = Table(title=f"missed on the {result.nonlinear_label}", title_justify="left")
    for label in ("axis", "bound", "limit", "best reached", "by", "the gains", "designs meeting"):
        table.add_column(label, justify="left" if label in ("axis", "bound") else "right")
    for _, row in result.misses.iterrows():
        label, unit = MISS_UNITS[row["metric"]]
        table.add_row(row["axis"], label, f"{row['bound']:g} {unit}",
                      f"{fmt(row['best'])} {unit}", f"{fmt(row['excess'])} {unit}",
                      f"{fmt(row['gains_value'])} {unit}", str(row["designs_meeting"]))
    out.print(table)


def print_table6(result, n_points: int, *, title):
    """Table 6 per axis of a :class:`~bluerov_cli.studies.sensitivity.SensitivityResult`, ours
    beside the paper's, with the R² behind each symbol."""
    designed = result.designed()
    table = Table(title=title, title_justify="left")
    for label in ("axis", "designed", "performance", "bandwidth", "R²", "phase margin", "R²"):
        table.add_column(label, justify="left" if label in ("axis", "performance") else "right")
    for name, frame in result.tables.items():
        for k, row in frame.iterrows():
            table.add_row(name if k == 0 else "",
                          f"{designed[name]}/{n_points}" if k == 0 else "",
                          row["performance_variable"],
                          f"{row['bandwidth']} | {row['paper_bandwidth']}",
                          fmt(row["bandwidth_r2"], 2),
                          f"{row['phase_margin']} | {row['paper_phase_margin']}",
                          fmt(row["phase_margin_r2"], 2))
    out.print(table)
