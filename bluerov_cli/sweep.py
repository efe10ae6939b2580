"""Sweeps: expand cases × objectives × grid × samples into scenarios, run them in chunks.

Each chunk of at most ``batch_size`` scenarios is one vectorised RK4 run; its metrics (and the
time series of the scenarios that keep them) are computed at once and written as a chunk file, so
memory does not grow with the number of scenarios and an interrupted sweep resumes from its
finished chunks. Chunks run in-process, on a local process pool or on a Dask cluster; a
scenario's numbers depend only on its own inputs and random stream, never on the executor, the
chunking or the order.

The files written here are the chunks' own; configuration files are read, and gains re-tuned, by
:mod:`bluerov_cli.studies.sweep`, which passes the gains in.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
import os
import queue
import re
import threading
import time
import tomllib
import uuid
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, wait
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import partial
from itertools import product
from pathlib import Path
from typing import NoReturn

import numpy as np
import pandas as pd

from bluerov_cli import AXES
from bluerov_cli.config import Case, Sweep, dump_toml
from bluerov_cli.environment import (
    NOISE_LEVELS,
    STREAM_VERSION,
    CurrentModel,
    environment_stream_key,
)
from bluerov_cli.errors import ConfigError, NotAnalysable, SimulationError
from bluerov_cli.linearize import (
    OperatingPoint,
    axis_plants,
    case_operating_point,
    operating_point,
    parse_linearisation,
)
from bluerov_cli.metric_registry import SUMMARY_METRICS
from bluerov_cli.processes import forked_pool, pool_context, stop_pool
from bluerov_cli.results import (
    ResultsExistError,
    atomic_write_text,
    file_operation,
    lock_folder,
    remove_empty_folders,
)
from bluerov_cli.simulate import METRIC_SIGNALS, Scenario, simulate
from bluerov_cli.tables import csv_text, metrics_frame, timeseries_frame
from bluerov_cli.tuning import evaluate_gains

CHUNK_DIGITS = 6
TIMESERIES_SIGNALS = METRIC_SIGNALS
"""A sweep keeps positions, heading and thrust commands (velocities only in ``bluerov run``)."""


@dataclass(frozen=True)
class SweepItem:
    """One scenario of a sweep with the labels that identify it in the tables.

    Attributes
    ----------
    scenario : Scenario
    labels : dict
        ``objective``, ``control``, the grid values and the case's parameters.
    keep_timeseries : bool
    linearisation : str
        Where the linear metrics of the scenario's gains are taken (its case's linearisation).
    operating_point : OperatingPoint, optional
        That point when it takes a simulation (a ``snapshot`` of the case); None when it is
        computed from the scenario.
    """

    scenario: Scenario
    labels: dict
    keep_timeseries: bool
    linearisation: str
    operating_point: OperatingPoint | None = None


def grid_points(grid: dict) -> list[dict]:
    """The cartesian product of a sweep grid, in a fixed order (the last key varies fastest)."""
    if not grid:
        return [{}]
    keys = list(grid)
    return [dict(zip(keys, values)) for values in product(*(grid[k] for k in keys))]


def apply_grid_point(case: Case, point: dict, grid_gains: dict | None = None) -> Case:
    """The case with the grid point's values in place of its own.

    ``grid_gains`` maps each gains file of the grid (its path) to its gain set.
    """
    current = case.current
    changes = {}
    if any(k in point for k in ("speed_mps", "heading_deg", "cv", "correlation_time_s")):
        current = CurrentModel(speed_mps=point.get("speed_mps", current.speed_mps),
                               heading_deg=point.get("heading_deg", current.heading_deg),
                               cv=point.get("cv", current.cv),
                               correlation_time_s=point.get("correlation_time_s",
                                                            current.correlation_time_s))
        changes["current"] = current
    if "noise" in point:
        changes["noise_level"] = point["noise"]
        changes["noise_sigma"] = NOISE_LEVELS[point["noise"]]
    if "gains" in point:
        changes["gains_path"] = Path(point["gains"])
        changes["gains"] = grid_gains[point["gains"]]
    return replace(case, **changes)


def expand(sweep: Sweep, gains_for: Callable, grid_gains: dict | None = None
           ) -> list[SweepItem]:
    """All scenarios of a sweep, with global indices 0, 1, ... in a fixed order.

    Order: case (as listed), objective, grid point, sample. Each scenario's random stream is
    keyed by its environment and sample (:func:`~bluerov_cli.environment.environment_stream_key`),
    not by its index: scenarios that differ only in their controller (gains, control mode,
    objective) share their current and noise draws. ``gains_for(case, objective)``
    gives the gain set a case runs with for an objective (re-tuned for ``tuned`` cases);
    ``grid_gains`` the gain set of each gains file a grid varies (:func:`apply_grid_point`).
    """
    objectives = sweep.objectives or (None,)
    items = []
    index = 0
    for case in sweep.cases:
        for objective in objectives:
            for point in grid_points(sweep.grid):
                variant = apply_grid_point(case, point, grid_gains)
                if sweep.duration_s is not None:
                    variant = replace(variant, duration_s=sweep.duration_s)
                variant = replace(variant, seed=sweep.seed, samples=sweep.samples)
                gains = gains_for(variant, objective)
                point = None
                if parse_linearisation(variant.linearisation)[0] == "snapshot":
                    try:
                        point = case_operating_point(variant)
                    except ValueError as exc:
                        raise ConfigError(sweep.path, "duration_s",
                                          f"{variant.name}: {exc}") from None
                labels = {
                    "objective": objective.name if objective is not None else "case",
                    "control": variant.control_mode,
                    "current_speed_mps": variant.current.speed_mps,
                    "current_heading_deg": variant.current.heading_deg,
                    "cv": variant.current.cv,
                    "current_correlation_time_s": variant.current.correlation_time_s,
                    "noise": variant.noise_level,
                    "gains": gains.name,
                }
                for scenario in variant.scenarios(gains, first_index=index):
                    scenario = replace(scenario, stream=environment_stream_key(
                        current=scenario.current, noise_sigma=scenario.noise_sigma,
                        setpoint=scenario.setpoint, initial_state=scenario.initial_state,
                        duration_s=scenario.duration_s, dt_s=scenario.dt_s,
                        sample=scenario.sample))
                    keep = (sweep.timeseries == "all"
                            or (sweep.timeseries == "first-sample" and scenario.sample == 0))
                    items.append(SweepItem(scenario, labels, keep, variant.linearisation, point))
                index += variant.samples
    return items


def fingerprint(items) -> str:
    """A digest of the expanded sweep: a resumed sweep must expand to the same scenarios.

    Each item contributes the text of one tuple of its fields; the fields that items share
    (vehicle, current, gains, labels: the same objects) are turned into text once.
    """
    digest = hashlib.sha256()
    texts: dict = {}  # (id, how) -> (the object, kept so that its id is not reused; its text)

    def once(obj, how=repr):
        key = (id(obj), how)
        if key not in texts:
            texts[key] = obj, how(obj)
        return texts[key][1]

    def gains_text(gains):
        return repr(gains.matrix().tobytes() + gains.weights().tobytes())

    def labels_text(labels):
        return repr(sorted(labels.items()))

    for item in items:
        sc = item.scenario
        fields = [repr(v) for v in (sc.index, sc.name, sc.sample, sc.seed)]
        fields.append(once(sc.current))
        fields += [repr(v) for v in (sc.noise_sigma, sc.setpoint, sc.initial_state, sc.duration_s,
                                     sc.dt_s, sc.record_interval_s, sc.anti_windup, sc.stream,
                                     sc.metrics)]
        fields += [once(sc.vehicle), once(sc.gains, gains_text), once(item.labels, labels_text),
                   repr(item.keep_timeseries), repr(item.linearisation)]
        digest.update(f"({', '.join(fields)})".encode())  # repr of the tuple of the fields
    return digest.hexdigest()


def chunk_ranges(n_items: int, batch_size: int) -> list[tuple[int, int]]:
    """``[start, stop)`` of each chunk: as few as chunks of at most ``batch_size`` allow, their
    sizes equal within one, so that no chunk is a small remainder that leaves a worker idle
    (10,000 scenarios at 1024: ten chunks of 1000, not nine of 1024 and one of 784)."""
    n_chunks = -(-n_items // batch_size)
    bounds = [n_items * i // n_chunks for i in range(n_chunks + 1)] if n_chunks else [0]
    return list(zip(bounds[:-1], bounds[1:]))


def run_chunk(items, progress: Callable[[float], None] | None = None
              ) -> tuple[str, str | None]:
    """Simulate one chunk; return its metrics CSV text and its time-series CSV text (or None).

    Chunks may mix durations or steps (different cases); they are run in groups that share them.
    ``progress(scenarios_done)`` is called as the runs go on, with the chunk's scenarios done so
    far, fractional (a run's share of its steps; the engine reports about every 1 % of them).
    """
    groups: dict = {}
    for position, item in enumerate(items):
        sc = item.scenario
        groups.setdefault((sc.duration_s, sc.dt_s, sc.record_interval_s), []).append(position)
    frames, series_parts = [], []
    keep_any = any(item.keep_timeseries for item in items)
    linear_cache: dict = {}
    ran = 0  # scenarios of the groups run before this one
    for positions in groups.values():
        group = [items[p] for p in positions]
        signals = TIMESERIES_SIGNALS if keep_any else METRIC_SIGNALS
        report = None if progress is None else partial(_group_progress, progress, ran, len(group))
        result = simulate([item.scenario for item in group], signals=signals, progress=report)
        ran += len(group)
        linear = [linear_columns(item, linear_cache) for item in group]
        frame = metrics_frame(result, labels=[item.labels for item in group],
                              axis_labels=[columns for columns, _ in linear])
        reasons = np.repeat([reason or "" for _, reason in linear], len(AXES))
        marked = (reasons != "") & (frame["status"] == "ok").to_numpy()
        if marked.any():  # ran, but its loops cannot be analysed: say why
            frame.loc[marked, "status"] = [f"not analysable: {r}" for r in reasons[marked]]
        frames.append(frame)
        for k, item in enumerate(group):
            if item.keep_timeseries:
                series = timeseries_frame(result, [k])
                series.insert(1, "objective", item.labels["objective"])
                series_parts.append((item.scenario.index, series))
    metrics = frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)
    # The frames hold the items group by group, one row per axis; put them in item order.
    grouped = np.argsort([p for positions in groups.values() for p in positions])
    rows = (len(AXES) * grouped[:, None] + np.arange(len(AXES))).ravel()
    metrics_text = csv_text(metrics.iloc[rows])
    series_parts.sort(key=lambda part: part[0])  # scenario order, whatever the grouping
    series_text = (csv_text(pd.concat([s for _, s in series_parts], ignore_index=True))
                   if series_parts else None)
    return metrics_text, series_text


def _group_progress(progress, before: int, size: int, steps: int, n_steps: int) -> None:
    """``progress(scenarios_done)`` of a chunk from the steps of the run of one of its groups
    (``size`` scenarios, after ``before`` of the chunk's)."""
    progress(before + size * steps / n_steps)


@dataclass(frozen=True)
class ChunkRun:
    """What running a sweep's chunks gave: the joined tables and how the run went.

    Attributes
    ----------
    metrics_csv : str
        ``metrics.csv``: the chunks' metrics files joined in scenario order.
    timeseries_csv : str or None
        ``timeseries.csv`` of the scenarios that keep it (None if none does).
    n_chunks, resumed_chunks : int
        Chunks of the sweep, and how many of them an interrupted run had finished.
    chunks_wall_time_s : float
        From the first chunk submitted to the last stored [s] (the part workers share).
    """

    metrics_csv: str
    timeseries_csv: str | None
    n_chunks: int
    resumed_chunks: int
    chunks_wall_time_s: float


def run_chunks(items, work, *, batch_size=1024, workers=1, client=None, resume=False,
               progress=None) -> ChunkRun:
    """Run expanded sweep items in chunks, each stored in the work folder ``work`` as it ends.

    Chunk files go to ``work/chunks/`` atomically, beside ``work/sweep-state.toml`` (the
    expansion's fingerprint and the chunk starts), so that a run interrupted at any moment can
    be resumed; :func:`remove_work` deletes the folder once the results are saved.

    Parameters
    ----------
    items : list of SweepItem
    work : Path
        Work folder (created; with ``resume``, the one an interrupted run left).
    batch_size : int
        Most scenarios per chunk (one vectorised run each; :func:`chunk_ranges`).
    workers : int
        Local worker processes (1: in this process).
    client : distributed.Client, optional
        A client connected to a Dask scheduler (:func:`dask_client`); overrides ``workers``.
    resume : bool
        Keep the finished chunks of an interrupted sweep with the same expansion.
    progress : callable, optional
        ``progress(scenarios_done, n_scenarios)``; within a chunk too (fractional), on every
        executor (Dask workers send it as worker events).

    Raises
    ------
    ChunksFailed
        A chunk failed after others had been stored: where they are, to resume from them.
    """
    if batch_size < 1:
        raise ConfigError(None, "--batch-size", f"must be at least 1, got {batch_size}")
    work = Path(work)
    chunks_dir = work / "chunks"
    state_path = work / STATE_FILE
    digest = fingerprint(items)
    ranges = chunk_ranges(len(items), batch_size)
    # The chunk starts too: chunk files are named by number, so a resume must cut the same way.
    state = {"fingerprint": digest, "batch_size": batch_size, "n_scenarios": len(items),
             "chunk_starts": [start for start, _ in ranges],
             "streams": STREAM_VERSION}  # chunks of other random streams are not resumed

    check_work(work, resume=resume, force=True)  # the study asked for resume or force
    work.mkdir(parents=True, exist_ok=True)
    lock = lock_folder(work, wait=False)
    if lock is None:
        raise ResultsExistError(f"{work}: another bluerov sweep is running there")
    try:
        if resume and state_path.is_file():
            try:
                previous = tomllib.loads(state_path.read_text(encoding="utf-8"))
            except (UnicodeDecodeError, tomllib.TOMLDecodeError):
                raise ConfigError(state_path, None, "not a sweep's state (unreadable); resume "
                                  "cannot continue from it: give --force to start again"
                                  ) from None
            if previous.get("fingerprint") == digest and \
                    previous.get("batch_size") != batch_size:
                raise ConfigError(None, "--batch-size", f"the interrupted sweep in {work} ran "
                                  f"chunks of {previous.get('batch_size')} scenarios; resume "
                                  f"with --batch-size {previous.get('batch_size')}, or --force")
            differ = [key for key, value in state.items() if previous.get(key) != value]
            if differ:
                what = ("other scenarios (other inputs, or another version of bluerov)"
                        if {"fingerprint", "n_scenarios"} & set(differ) else
                        "other random streams" if "streams" in differ else
                        "other chunks (cut another way)")
                raise ConfigError(None, "--resume", f"the interrupted sweep in {work} had "
                                  f"{what}; resume with the same inputs and --batch-size, or "
                                  "give --force to start again")
        else:
            _remove_work_files(work)
        chunks_dir.mkdir(exist_ok=True)
        try:
            return _run_locked(items, work, ranges, state, workers=workers, client=client,
                               progress=progress)
        except ConfigError:  # a stored chunk that is not the sweep's: named as it is
            raise
        except Exception as exc:
            finished = finished_chunks(work)
            if finished:
                raise ChunksFailed(exc, work, finished, len(ranges)) from exc
            raise
    finally:
        os.close(lock)


class ChunksFailed(SimulationError):
    """A sweep failed after some of its chunks were stored; ``--resume`` continues from them.

    Parameters
    ----------
    cause : Exception
        What failed.
    work : Path
        The work folder that keeps the finished chunks.
    finished, n_chunks : int
        Chunks stored, of the sweep's.
    """

    def __init__(self, cause, work, finished, n_chunks):
        self.cause, self.work, self.finished, self.n_chunks = cause, Path(work), finished, n_chunks
        super().__init__(f"{cause} ({finished} of {n_chunks} chunks are kept in "
                         f"{self.work / 'chunks'}; resume the sweep to continue from them)")


def finished_chunks(work) -> int:
    """Chunks stored in the work folder ``work``."""
    return len(list((Path(work) / "chunks").glob(f"metrics-{'[0-9]' * CHUNK_DIGITS}.csv")))


def _run_locked(items, work, ranges, state, *, workers, client, progress) -> ChunkRun:
    """:func:`run_chunks` once the work folder is checked and locked."""
    chunks_dir = work / "chunks"
    atomic_write_text(work / STATE_FILE, dump_toml(state))

    def chunk_name(i, kind):
        return chunks_dir / f"{kind}-{i:0{CHUNK_DIGITS}d}.csv"

    todo = [i for i in range(len(ranges)) if not chunk_name(i, "metrics").is_file()]
    metrics_rows = [(end - start) * len(AXES) for start, end in ranges]
    for i in set(range(len(ranges))) - set(todo):  # the stored chunks, before any work
        _chunk_text(chunk_name(i, "metrics"), metrics_rows[i])
    resumed = len(ranges) - len(todo)
    done_scenarios = sum(ranges[i][1] - ranges[i][0] for i in range(len(ranges)) if i not in todo)
    running: dict = {}  # chunk -> its scenarios done so far, while it runs

    def report(i=None, done=0.0):
        """Count ``done`` scenarios of the running chunk ``i``, and say how far the sweep is."""
        if i is not None:
            running[i] = done
        if progress is not None:
            progress(done_scenarios + sum(running.values()), len(items))

    def store(i, result):
        nonlocal done_scenarios
        metrics_text, series_text = result
        if series_text is not None:
            atomic_write_text(chunk_name(i, "timeseries"), series_text)
        atomic_write_text(chunk_name(i, "metrics"), metrics_text)  # last: marks the chunk done
        running.pop(i, None)
        done_scenarios += ranges[i][1] - ranges[i][0]
        report()

    report()
    payloads = {i: [items[k] for k in range(*ranges[i])] for i in todo}
    if todo and client is None:
        _warm_up(items[ranges[todo[0]][0]])
    chunks_start = time.perf_counter()
    if client is not None:
        _run_dask(client, payloads, store, report)
    elif workers > 1 and len(todo) > 1:
        _run_pool(workers, payloads, store, report)
    else:
        for i in todo:
            store(i, run_chunk(payloads[i], progress=lambda done, i=i: report(i, done)))
    chunks_wall_time_s = time.perf_counter() - chunks_start

    series_files = [chunk_name(i, "timeseries") for i in range(len(ranges))
                    if chunk_name(i, "timeseries").is_file()]
    return ChunkRun(metrics_csv=_join([chunk_name(i, "metrics") for i in range(len(ranges))],
                                      metrics_rows),
                    timeseries_csv=_join(series_files) if series_files else None,
                    n_chunks=len(ranges), resumed_chunks=resumed,
                    chunks_wall_time_s=chunks_wall_time_s)


STATE_FILE = "sweep-state.toml"
WORK_FILES = re.compile(rf"{re.escape(STATE_FILE)}|chunks/(metrics|timeseries)-\d{{{CHUNK_DIGITS}}}"
                        r"\.csv|(chunks/)?\.[^/]+\.tmp")
"""The files :func:`run_chunks` writes in a work folder (``.NAME.*.tmp``: a write cut short)."""


def foreign_work_entries(work) -> list[str]:
    """What in the work folder ``work`` a sweep did not write (relative paths); all of it
    when it has no :data:`STATE_FILE`."""
    work = Path(work)
    entries = sorted(work.rglob("*"))
    names = [p.relative_to(work).as_posix() + ("/" if p.is_dir() else "") for p in entries]
    if not (work / STATE_FILE).is_file():  # an empty chunks/: a removal cut short
        return [name for path, name in zip(entries, names)
                if not (name == "chunks/" and not any(path.iterdir()))]
    return [name for path, name in zip(entries, names)
            if path.is_symlink() or not (name == "chunks/" or (path.is_file()
                                                              and WORK_FILES.fullmatch(name)))]


def check_work(work, *, resume: bool, force: bool) -> None:
    """Refuse a work folder ``FOLDER.partial`` that is not an interrupted bluerov sweep's (so
    that nothing of it is ever deleted), and one that is, unless ``resume`` or ``force``."""
    work = Path(work)
    if work.is_symlink() or (work.exists() and not work.is_dir()):
        raise ResultsExistError(f"{work}: is in the way of the sweep's work folder and is not "
                                "one; move it away")
    if not work.exists():
        return
    foreign = foreign_work_entries(work)
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5
                                          else "")
        raise ResultsExistError(f"{work}: not the work folder of a bluerov sweep (it holds "
                                f"{shown}); move it away to run this sweep")
    if not (resume or force):
        raise ResultsExistError(f"{work}: an interrupted sweep is there; use --resume to "
                                "continue it or --force to start over")


def remove_work(work) -> None:
    """Delete the files :func:`run_chunks` wrote in ``work`` (:data:`WORK_FILES`), then the
    folder if that leaves it empty; anything else stays."""
    work = Path(work)
    if work.is_dir() and not work.is_symlink():
        _remove_work_files(work)
        remove_empty_folders(work)


def _remove_work_files(work: Path) -> None:
    for path in sorted(work.rglob("*")):
        name = path.relative_to(work).as_posix()
        if path.is_file() and not path.is_symlink() and WORK_FILES.fullmatch(name):
            path.unlink()
            file_operation()


def _warm_up(item: SweepItem) -> None:
    """Import and load, once in this process, what every chunk needs: the compiled kernels
    (a short run of one scenario through its saturated start) and python-control (the linear
    metrics). Local workers are forked from this process and start with them loaded."""
    short = replace(item.scenario, duration_s=min(item.scenario.duration_s, 2.0))
    simulate([short], signals=())
    linear_columns(item, {})


def _join(paths, rows=None) -> str:
    """Concatenate the CSV files of chunks (``rows``: how many lines each holds below its
    header), refusing one that is not whole (:func:`_chunk_text`). Chunks whose scenarios
    differ in their columns (the time series of vehicles with and without thrusters, each
    thruster's thrust) are joined on all the columns, in the order they first come, a column a
    chunk lacks left empty: as one chunk of all the scenarios has them."""
    texts = [_chunk_text(path, None if rows is None else rows[k]) for k, path in enumerate(paths)]
    headers = [text.partition("\n")[0] for text in texts]
    if len(set(headers)) <= 1:
        return "".join(text if k == 0 else text.partition("\n")[2]
                       for k, text in enumerate(texts))
    names = list(dict.fromkeys(name for header in headers for name in header.split(",")))
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(names)
    for text in texts:
        reader = csv.reader(io.StringIO(text))
        where = {name: k for k, name in enumerate(next(reader))}
        for row in reader:
            writer.writerow([row[where[name]] if name in where else "" for name in names])
    return out.getvalue()


def _chunk_text(path: Path, rows: int | None) -> str:
    """The text of a stored chunk, refused unless it is whole: UTF-8, every line ended, and
    ``rows`` lines below its header (when given)."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        _refuse_chunk(path)
    if not text.endswith("\n") or (rows is not None and text.count("\n") - 1 != rows):
        _refuse_chunk(path)
    return text


def _refuse_chunk(path: Path) -> NoReturn:
    """A stored chunk that is not what the sweep wrote: named, with what to delete so that a
    resume runs it again (a chunk is done when its metrics are stored)."""
    metrics = path.with_name(path.name.replace("timeseries-", "metrics-"))
    also = f" and {metrics.name}" if metrics != path else ""
    raise ConfigError(path, None, f"not the chunk this sweep stored (cut short or edited); "
                      f"delete it{also} and resume to run it again")


def available_cpus() -> int:
    """CPUs this process may run on (more workers than these only contend)."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


PROGRESS_INTERVAL_S = 0.5
"""How often the chunks running in worker processes are asked how far they are [s]."""

_chunk_progress = None
"""In a worker process of :func:`_run_pool`: a shared array of each chunk's scenarios done."""


def _share_chunk_progress(shared) -> None:
    global _chunk_progress
    _chunk_progress = shared


def _run_chunk_sharing_progress(slot: int, items):
    """:func:`run_chunk` in a worker process, its progress written to its ``slot`` of
    :data:`_chunk_progress` (one float: whole writes, no lock needed)."""
    def report(done):
        _chunk_progress[slot] = done

    return run_chunk(items, progress=report)


def _run_pool(workers, payloads, store, report=None):
    """Run the chunks ``payloads`` (``{chunk: items}``) on a pool of worker processes, calling
    ``store(chunk, result)`` as each ends and ``report(chunk, scenarios_done)`` of those still
    running every :data:`PROGRESS_INTERVAL_S`."""
    shared = pool_context().RawArray("d", len(payloads))
    pool = forked_pool(min(workers, len(payloads), available_cpus()),
                       initializer=partial(_share_chunk_progress, shared))
    try:
        pending = {pool.submit(_run_chunk_sharing_progress, slot, items): (i, slot)
                   for slot, (i, items) in enumerate(payloads.items())}
        while pending:
            finished, _ = wait(pending, timeout=PROGRESS_INTERVAL_S, return_when=FIRST_COMPLETED)
            for future in finished:
                store(pending.pop(future)[0], future.result())
            for i, slot in pending.values() if report is not None else ():
                report(i, shared[slot])
    except BaseException:
        stop_pool(pool)
        raise
    pool.shutdown(wait=True)


@contextmanager
def dask_client(address: str | None, timeout_s: float):
    """A ``distributed.Client`` of the Dask scheduler at ``address``, closed on the way out
    (None without an address).

    Connected before any work, so that a scheduler that cannot be reached is refused at once:
    a :class:`~bluerov_cli.errors.ConfigError` of ``--scheduler`` (exit 2, nothing written)
    after ``timeout_s`` [s] at most.
    """
    if address is None:
        yield None
        return
    try:
        from dask.distributed import Client  # lazy: an optional dependency, slow to import
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise SimulationError("--scheduler needs dask[distributed]: pip install "
                              "'bluerov-cli[dask]'") from exc
    connected = {}

    def connect():
        try:
            connected["client"] = Client(address, timeout=timeout_s)
        except Exception as exc:  # noqa: BLE001 - no answer, not an address, not Dask at all
            connected["error"] = exc

    # Client's own timeout covers the connection, not a listener that accepts and then says
    # nothing: wait for the whole handshake in a thread that cannot keep the process alive.
    attempt = threading.Thread(target=connect, daemon=True)
    attempt.start()
    attempt.join(timeout_s + 1.0)
    if "client" not in connected:
        reason = connected.get("error")
        detail = (f"{type(reason).__name__}: {reason}" if reason is not None
                  else f"no answer within {timeout_s:g} s")
        raise ConfigError(None, "--scheduler", f"no Dask scheduler at {address} "
                          f"({detail[:200]})")
    with connected["client"] as client:
        yield client


def _run_chunk_logging_progress(topic: str | None, chunk: int, items):
    """:func:`run_chunk` on a Dask worker, its progress sent as worker events ``[chunk,
    scenarios_done]`` of ``topic`` (at most one every :data:`PROGRESS_INTERVAL_S`; none
    without a topic)."""
    if topic is None:
        return run_chunk(items)
    from dask.distributed import get_worker  # lazy: only ever imported on a Dask worker

    worker = get_worker()
    last_sent = [-math.inf]

    def report(done):
        now = time.monotonic()
        if now - last_sent[0] >= PROGRESS_INTERVAL_S:
            last_sent[0] = now
            worker.log_event(topic, [chunk, done])

    return run_chunk(items, progress=report)


def _run_dask(client, payloads, store, report=None):
    """Run the chunks ``payloads`` (``{chunk: items}``) on the Dask cluster of ``client``,
    calling ``store(chunk, result)`` as each ends and ``report(chunk, scenarios_done)`` of
    those still running every :data:`PROGRESS_INTERVAL_S`, from the events their workers send
    (:func:`_run_chunk_logging_progress`)."""
    topic = None if report is None else f"bluerov-chunk-progress-{uuid.uuid4().hex}"
    latest: dict = {}  # chunk -> scenarios done, as its worker last said

    def note_event(event):  # called in the client's event loop: only record
        chunk, done = event[1]
        latest[chunk] = max(done, latest.get(chunk, 0.0))

    if topic is not None:
        client.subscribe_topic(topic, note_event)
    finished: queue.SimpleQueue = queue.SimpleQueue()
    pending = {}
    try:
        for i, items in payloads.items():
            future = client.submit(_run_chunk_logging_progress, topic, i, items, pure=False)
            future.add_done_callback(finished.put)
            pending[future] = i
        while pending:
            try:
                future = finished.get(timeout=PROGRESS_INTERVAL_S)
            except queue.Empty:
                future = None
            if future is not None:
                store(pending.pop(future), future.result())
            for i in pending.values() if report is not None else ():
                report(i, latest.get(i, 0.0))
    finally:
        if topic is not None:
            client.unsubscribe_topic(topic)


SUMMARY_KEYS = ("case", "objective", "control", "gains", "current_speed_mps",
                "current_heading_deg", "cv", "current_correlation_time_s", "noise", "axis")
"""The columns of ``metrics.csv`` that tell one condition of a sweep from another (every grid
key among them), the groups of ``summary.csv``."""


def summary_frame(metrics: pd.DataFrame) -> pd.DataFrame:
    """Per condition (case × objective × grid point) × axis: mean, std, p5 and p95 of each
    metric over the samples; a condition is every label of :func:`expand` but the sample.

    Infinite values (never settled) count as such in the percentiles and make the mean ``inf``.
    NaN values (not defined for the scenario) are left out.
    """
    keys = [k for k in SUMMARY_KEYS if k in metrics]
    codes = metrics.groupby(keys, sort=False).ngroup().to_numpy()  # first appearance order
    order = np.argsort(codes, kind="stable")  # each group's rows, in scenario order
    order = order[codes[order] >= 0]  # rows with a missing key belong to no group
    groups = np.split(order, np.flatnonzero(np.diff(codes[order])) + 1) if order.size else []
    values = metrics[list(SUMMARY_METRICS)].to_numpy(dtype=float).T  # (metric, row)
    failed = (metrics["status"] != "ok").to_numpy()
    key_values = {k: metrics[k].to_numpy() for k in keys}
    rows = []
    for positions in groups:
        row = {k: column[positions[0]] for k, column in key_values.items()}
        row["samples"] = len(positions)
        row["diverged"] = int(failed[positions].sum())
        group = np.ascontiguousarray(values[:, positions])  # a metric's samples contiguous
        for name, statistics in zip(SUMMARY_METRICS, _sample_statistics(group)):
            row.update({f"{name}_{s}": v for s, v in zip(("mean", "std", "p5", "p95"),
                                                         statistics)})
        rows.append(row)
    return pd.DataFrame(rows)


def _sample_statistics(samples: np.ndarray) -> list[tuple[float, float, float, float]]:
    """``(mean, std, p5, p95)`` of each row of ``samples`` (metric, sample), NaN left out.

    The rows without NaN together, the others one by one; the same NumPy reductions along each
    contiguous row either way. ``std`` is NaN when a value is infinite, every statistic when no
    value is left.
    """
    statistics = [(math.nan,) * 4] * len(samples)
    with np.errstate(invalid="ignore"):  # inf - inf inside std and percentile interpolation
        clean = ~np.isnan(samples).any(axis=1)
        for rows, block in [(np.flatnonzero(clean), samples[clean])] + [
                ([i], samples[i, ~np.isnan(samples[i])][None, :]) for i in np.flatnonzero(~clean)]:
            if block.size == 0:
                continue
            mean = np.mean(block, axis=1)
            std = np.where(np.isfinite(block).all(axis=1), np.std(block, axis=1), math.nan)
            p5, p95 = np.percentile(block, [5, 95], axis=1)
            for i, values in zip(rows, zip(mean, std, p5, p95)):
                statistics[i] = tuple(float(v) for v in values)
    return statistics


LINEAR_COLUMNS = {"linear_rise_time_s": "rise_time_s",
                  "linear_settling_time_s": "settling_time_s",
                  "linear_overshoot_pct": "overshoot_pct",
                  "linear_gain_margin_db": "gain_margin_db",
                  "linear_gain_increase_margin_db": "gain_increase_margin_db",
                  "linear_gain_reduction_margin_db": "gain_reduction_margin_db",
                  "linear_phase_margin_deg": "phase_margin_deg",
                  "linear_bandwidth_rad_s": "crossover_rad_s"}
"""The linear-metric columns of a sweep's ``metrics.csv`` and the metrics they hold."""


def linear_columns(item: SweepItem, cache: dict) -> tuple[dict, str | None]:
    """``{axis: {linear_...: value}}``: the item's gains on its case's linearised plant, and
    why they could not be computed (None if they could; the columns are then NaN).

    Absurd finite gains (``kd = 1e308``) give loops whose coefficients overflow: that scenario
    is marked, the rest of the sweep goes on. Computed once per operating point and gain set
    within a chunk (``cache``); the value is the same whichever chunk computes it.
    """
    sc = item.scenario
    key = (sc.gains.name, sc.gains.matrix().tobytes(), sc.gains.weights().tobytes(),
           sc.current.speed_mps,
           sc.current.heading_deg, sc.setpoint[2], item.linearisation, sc.vehicle,
           id(item.operating_point))
    if key not in cache:
        op = item.operating_point or operating_point(sc.vehicle, sc.current, sc.setpoint[2],
                                                     item.linearisation)
        try:
            metrics, reason = evaluate_gains(axis_plants(sc.vehicle, op), sc.gains), None
        except NotAnalysable as exc:
            metrics, reason = {axis: {} for axis in AXES}, str(exc)
        cache[key] = {axis: {column: m.get(name, math.nan)
                             for column, name in LINEAR_COLUMNS.items()}
                      for axis, m in metrics.items()}, reason
    return cache[key]
