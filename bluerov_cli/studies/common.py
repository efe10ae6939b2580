"""What the studies share: the gains a case runs with, option checks, default folder names and
the warning of a case whose mean current is beyond the static capability.

This layer reads and writes files (through :mod:`bluerov_cli.config`, :mod:`bluerov_cli.results`
and :mod:`bluerov_cli.tables`); the numerics it calls never do. Free of pandas, so that a run
loads it only for a frame or Parquet (:class:`bluerov_cli.studies.run.RunResult`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

from bluerov_cli import capability, config
from bluerov_cli.errors import ConfigError, StabilityError
from bluerov_cli.layout import RECORDED_SIGNALS
from bluerov_cli.linearize import parse_linearisation, snapshot_time_error
from bluerov_cli.pid import GainSet
from bluerov_cli.simulate import check_step_stability
from bluerov_cli.tuning import retune

Update = Callable[[int, int], None]
"""``update(done, total)`` of one stage of a study."""

Progress = Callable[..., AbstractContextManager[Update]] | None
"""``progress(description, unit=...)``: a context manager yielding the :data:`Update` of a
stage (e.g. a progress bar, :func:`bluerov_cli.console.progress_bar`), or None for no report."""


def _ignore(done: int, total: int) -> None:
    """An :data:`Update` that reports nothing."""


def stage(progress: Progress, description: str, unit: str = "steps"
          ) -> AbstractContextManager[Update]:
    """The stage ``description`` of ``progress``, counted in ``unit`` (nothing without it)."""
    return nullcontext(_ignore) if progress is None else progress(description, unit=unit)


RESULTS_ROOT = Path("results")
"""Where default results folders go, relative to the working directory."""


def run_gains(case: config.Case) -> GainSet:
    """The gains a case runs with: its gains file for ``fixed`` cases; ``tuned`` cases re-tune
    them to the bandwidth and phase margin of their base case (its file read here) on their own
    plant (paper Section 5)."""
    if case.control_mode == "fixed":
        return case.gains
    base = config.load_case(case.base_case_path) if case.base_case_path is not None else case
    return retune(case, case.gains, base)


def check_linearisation(value: str | None, duration_s: float | None = None,
                        dt_s: float | None = None) -> None:
    """Refuse a ``--linearisation`` that is not ``operating-point``, ``still-water`` or
    ``snapshot[:T]`` (:func:`~bluerov_cli.linearize.parse_linearisation`), or a snapshot after
    the end of a run of ``duration_s`` [s] or between its steps of ``dt_s`` [s]."""
    if value is None:
        return
    try:
        parse_linearisation(value)
    except ValueError as exc:
        raise ConfigError(None, "--linearisation", str(exc)) from None
    late = None if duration_s is None else snapshot_time_error(value, duration_s, dt_s)
    if late is not None:
        raise ConfigError(None, "--linearisation", late)


OVERRIDE_OPTIONS = {"simulation.duration_s": "--duration", "simulation.dt_s": "--dt",
                    "simulation.samples": "--samples", "simulation.seed": "--seed"}
"""The command-line option of each run setting."""
STEP_BOUND_KEY = "simulation.record_interval_s"
"""A run setting the options do not set, refused when ``--dt`` does not fit it."""


def with_options(case: config.Case, **overrides) -> config.Case:
    """``case.with_overrides(**overrides)``, a refusal reported against the command-line
    option at fault (:data:`OVERRIDE_OPTIONS`, ``--dt`` for :data:`STEP_BOUND_KEY`) rather
    than the case file's key: the file itself was valid."""
    try:
        return case.with_overrides(**overrides)
    except ConfigError as exc:
        if exc.key == STEP_BOUND_KEY:
            raise ConfigError(None, "--dt", f"the case's {exc.key.split('.')[-1]} "
                              f"{exc.message}") from None
        if exc.key not in OVERRIDE_OPTIONS:
            raise
        raise ConfigError(None, OVERRIDE_OPTIONS[exc.key], exc.message) from None


def default_folder(label: str, **options) -> Path:
    """``results/LABEL`` followed by ``-KEY-VALUE`` for each option given (not None or False).

    The options are those that change the results (README, "Results folders"), so that runs
    that differ in them do not meet in one folder. ``True`` adds ``-KEY`` alone; floats are
    written with ``%g``; ``:`` of a grid ``LO:HI:N`` becomes ``_``; ``_`` of a key becomes ``-``.
    """
    parts = [label]
    for key, value in options.items():
        if value is None or value is False:
            continue
        key = key.replace("_", "-")
        if value is True:
            parts.append(key)
            continue
        text = f"{value:g}" if isinstance(value, float) else str(value)
        parts.append(f"{key}-{text.replace(':', '_')}")
    return RESULTS_ROOT / "-".join(parts)


MAX_SCENARIO_STEPS = 1e10
"""Most scenarios × RK4 steps a command runs unless told ``--no-limits`` (hours of work)."""
MAX_MEMORY_BYTES = 4e9
"""Most memory a command's estimate may reach unless told ``--no-limits``."""
BYTES_PER_RECORDED_VALUE = 40
"""Estimate: a recorded value as float64 in the run and in its table, then as CSV text."""
BYTES_PER_SCENARIO = 2000
"""Estimate: one expanded scenario of a sweep (its Scenario, labels and tables' rows)."""


def _count(n: int) -> str:
    """A count in full up to a trillion (``1,000,000``), beyond in three digits (``1e+300``)."""
    return f"{n:,}" if n < 10**12 else f"{n:.3g}"


def check_size(path, *, scenarios: int, steps: int, recorded_values: float,
               limits: bool = True) -> None:
    """Refuse, before any work, a study whose size passes :data:`MAX_SCENARIO_STEPS` or whose
    memory estimate passes :data:`MAX_MEMORY_BYTES` (unless ``limits`` is False).

    Parameters
    ----------
    path : path
        The file that asks for it (named in the message).
    scenarios, steps : int
        Scenarios, and RK4 steps of the longest one.
    recorded_values : float
        Values held in memory at once (signals × record times × scenarios).
    """
    memory = recorded_values * BYTES_PER_RECORDED_VALUE + scenarios * BYTES_PER_SCENARIO
    over = []
    if scenarios * steps > MAX_SCENARIO_STEPS:
        over.append(f"{_count(scenarios)} scenarios × {_count(steps)} steps = "
                    f"{scenarios * steps:.3g} (limit {MAX_SCENARIO_STEPS:.3g})")
    if memory > MAX_MEMORY_BYTES:
        over.append(f"about {memory / 1e9:.3g} GB of memory (limit {MAX_MEMORY_BYTES / 1e9:g} GB)")
    if limits and over:
        raise ConfigError(path, None, f"needs {' and '.join(over)}; make it smaller, or give "
                          "--no-limits to run it anyway")


def check_step(scenarios, *, source: str) -> None:
    """:func:`~bluerov_cli.simulate.check_step_stability` of ``scenarios``, the refusal naming
    where the step was set: ``source`` is a file and key (``case.toml: simulation.dt_s``) or an
    option (``--dt``)."""
    try:
        check_step_stability(scenarios)
    except StabilityError as exc:
        raise StabilityError(f"{source}: {exc}") from None


def step_source(case: config.Case, dt_option=None) -> str:
    """Where a case's RK4 step comes from: the ``--dt`` option, or its file and key."""
    return "--dt" if dt_option is not None else f"{case.path}: simulation.dt_s"


def check_run_size(case: config.Case, *, limits: bool = True) -> None:
    """:func:`check_size` of a run of ``case``: every sample at once, every signal recorded."""
    records = case.duration_s / case.record_interval_s + 1
    check_size(case.path, scenarios=case.samples, steps=round(case.duration_s / case.dt_s),
               recorded_values=case.samples * records * len(RECORDED_SIGNALS), limits=limits)


def elapsed(started: float) -> float:
    """Wall time since ``started`` (a :func:`time.perf_counter` reading) [s]."""
    return time.perf_counter() - started


def current_warning(case: config.Case) -> str | None:
    """One line if the case's mean current is beyond the static capability (of what the
    simulation applies) in its direction relative to the set-point heading, else None."""
    direction = case.current.heading_deg - math.degrees(case.setpoint[2])
    limits = capability.force_limits(case.vehicle, "applied")
    force = capability.holding_force(case.vehicle, case.current.speed_mps, direction)
    if limits.attainable_scale(force) >= 1.0:  # held: no need to search for the limit speed
        return None
    held = capability.static_speed(case.vehicle, direction, limits)
    return (f"warning: {case.name}: the mean current, {case.current.speed_mps:g} m/s toward "
            f"{direction:g} deg off the heading, is beyond what {case.vehicle.name}'s thrust "
            f"holds there ({held:.3g} m/s): it will drift (bluerov capability)")


def warn_beyond_capability(cases, note=None) -> None:
    """``note(line)`` of :func:`current_warning` for each case that has one (nothing without
    ``note``)."""
    if note is None:
        return
    for case in cases:
        line = current_warning(case)
        if line is not None:
            note(line)
