"""The time-domain metrics of a run, declared once (DESIGN §5).

Each :class:`Metric` names its CSV column, the key of
:meth:`bluerov_cli.simulate.SimulationResult.axis_metrics` it comes from, the computation that
produces it, its unit on each axis, a human label, a table heading and whether sweeps summarise
it. ``axis_metrics``, ``metrics.csv``, ``summary.csv``, the table of ``bluerov run`` and the
report read this list; a new metric is one entry here plus its function in
:mod:`bluerov_cli.metrics`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bluerov_cli import AXES
from bluerov_cli.dynamics import wrap_angle
from bluerov_cli.metrics import (
    band_settling_time,
    final_window_s,
    mean_after,
    percentile_after,
    saturation_time,
    step_metrics,
    tracking_metrics,
)

AXIS_UNITS = {"surge": "m", "sway": "m", "yaw": "deg"}
"""Units of the position and heading errors per axis in the CSV files (heading in degrees)."""

THRUST_UNITS = {"surge": "N", "sway": "N", "yaw": "N m"}
"""Units of the thrust per axis."""

STATION_KEEPING_PERCENTILE = 95.0
"""The station-keeping error figures are 95th percentiles over the window [%]."""


@dataclass(frozen=True)
class MetricSettings:
    """How a run's metrics are measured (a case file's ``[metrics]`` table).

    Attributes
    ----------
    settling_band_fraction : float
        Half-width of the settling band of ``settling_time_band_s`` as a fraction of the step
        ``|y_final - y_init|`` [-], as ``SettlingTimeThreshold`` of MATLAB's ``stepinfo``
        (whose default is 0.02). The paper's ``settling_time_s`` (2 % of the peak error) does
        not depend on it.
    settling_band_m : float or None
        Absolute half-width of the band in surge and sway [m]; replaces the fraction there.
    settling_band_deg : float or None
        Absolute half-width of the band in yaw [deg]; replaces the fraction there.
    transient_s : float or None
        Start of the station-keeping window after the start of the run [s]; by default the
        window is the final window of the RMS error (:func:`bluerov_cli.metrics.final_window_s`).
    """

    settling_band_fraction: float = 0.02
    settling_band_m: float | None = None
    settling_band_deg: float | None = None
    transient_s: float | None = None

    def band(self, axis: str, step: float) -> float:
        """Half-width of the settling band on ``axis`` for a step ``step`` [m or rad]."""
        absolute = self.settling_band_deg if axis == "yaw" else self.settling_band_m
        if absolute is None:
            return self.settling_band_fraction * abs(step)
        return float(np.radians(absolute)) if axis == "yaw" else float(absolute)


@dataclass(frozen=True)
class AxisRecord:
    """What a run recorded of one axis, for every scenario of a batch.

    Attributes
    ----------
    t : numpy.ndarray, shape (n_t,)
        Record times [s].
    y : numpy.ndarray, shape (n_t, n)
        Position [m] or heading [rad].
    target : numpy.ndarray, shape (n,)
        Final value of the step, the set-point (heading taken the short way) [m or rad].
    initial : numpy.ndarray, shape (n,)
        Value at ``t[0]`` before the step [m or rad].
    command : numpy.ndarray, shape (n_t, n)
        Filtered thrust command before saturation [N or N m].
    limit : numpy.ndarray, shape (n,)
        Symmetric thrust limit [N or N m].
    band : numpy.ndarray, shape (n,)
        Half-width of the settling band (:meth:`MetricSettings.band`) [m or rad].
    transient_s : numpy.ndarray, shape (n,)
        :attr:`MetricSettings.transient_s` [s], NaN where not given.
    angle : bool
        Whether ``y`` is a heading, whose error from the target is taken the short way
        (:meth:`error`).
    """

    t: np.ndarray
    y: np.ndarray
    target: np.ndarray
    initial: np.ndarray
    command: np.ndarray
    limit: np.ndarray
    band: np.ndarray
    transient_s: np.ndarray
    angle: bool = False

    def error(self, rows=slice(None)) -> np.ndarray:
        """``y - target`` of the samples ``rows`` [m or rad]; a heading's wrapped to
        (-pi, pi], so that a heading a whole number of turns from its target is on it, as the
        controller, which wraps its own heading error, holds it."""
        error = self.y[rows] - self.target
        return wrap_angle(error) if self.angle else error


def _step(records: dict, axis: str, done: dict) -> dict:
    r = records[axis]
    return step_metrics(r.t, r.y, r.target, initial=r.initial)


def _tracking(records: dict, axis: str, done: dict) -> dict:
    r = records[axis]
    return tracking_metrics(r.t, r.error(), settling_time=done["settling_time_s"],
                            tail_s=final_window_s(r.t))


def _saturation(records: dict, axis: str, done: dict) -> dict:
    r = records[axis]
    return {"saturation_time_s": saturation_time(r.t, r.command, r.limit)}


def _band_settling(records: dict, axis: str, done: dict) -> dict:
    r = records[axis]
    return {"settling_time_band_s": band_settling_time(r.t, r.y, r.target, r.band)}


def _windows(records: dict, axis: str, done: dict) -> dict:
    r = records[axis]
    window = final_window_s(r.t)
    default_start = float(r.t[-1] - r.t[0]) - window
    return {"rms_window_s": np.full(r.target.shape, window),
            "station_keeping_from_s": np.where(np.isnan(r.transient_s), default_start,
                                               r.transient_s)}


def _window_rows(t, start_s):
    """``(rows, t_rows, start)``: the samples from the earliest of the windows starting at
    ``start_s`` (n,) [s after ``t[0]``], their times, and the starts after ``t_rows[0]``; the
    figures are then computed on these rows only."""
    given = start_s[~np.isnan(start_s)]
    earliest = float(np.min(given)) if given.size else np.inf
    # Wider than the test of metrics._statistic_after (1e-9 t[-1]), which then decides.
    rows = (t - t[0]) >= earliest - 2e-9 * max(1.0, abs(float(t[-1])))
    if not rows.any():
        return rows, t, np.full(start_s.shape, np.nan)
    return rows, t[rows], start_s - (t[rows][0] - t[0])


def _station_keeping(records: dict, axis: str, done: dict) -> dict:
    r = records[axis]
    rows, t, start = _window_rows(r.t, done["station_keeping_from_s"])
    applied = np.clip(r.command[rows], -r.limit, r.limit)
    return {"p95_error_after_transient": percentile_after(t, np.abs(r.error(rows)), start,
                                                          STATION_KEEPING_PERCENTILE),
            "mean_abs_thrust_after_transient": mean_after(t, np.abs(applied), start)}


def _horizontal_radius(records: dict, axis: str, done: dict) -> dict:
    """The horizontal error radius ``sqrt(e_x^2 + e_y^2)``: a figure of the scenario, given on
    the surge row (NaN on the others)."""
    r = records[axis]
    if axis != "surge" or "sway" not in records:
        return {"p95_radius_after_transient_m": np.full(r.target.shape, np.nan)}
    s = records["sway"]
    rows, t, start = _window_rows(r.t, done["station_keeping_from_s"])
    radius = np.hypot(r.y[rows] - r.target, s.y[rows] - s.target)
    return {"p95_radius_after_transient_m": percentile_after(t, radius, start,
                                                             STATION_KEEPING_PERCENTILE)}


Computation = Callable[[dict, str, dict], dict]
"""``(records, axis, done) -> {key: array}`` for ``axis`` of ``records`` (``{axis:
AxisRecord}``): ``done`` holds the keys the computations listed before it in :data:`METRICS`
produced for the same axis."""


@dataclass(frozen=True)
class Metric:
    """One time-domain metric.

    Attributes
    ----------
    column : str
        Its column in ``metrics.csv`` (and the stem of its ``summary.csv`` columns).
    key : str
        Its key in ``axis_metrics`` (values in SI units: m, rad, s).
    computation : Computation
        The function that produces ``key`` (it may produce other metrics' keys too).
    kind : str
        ``time`` [s], ``percent`` [%], ``error`` [m or deg], ``error_time`` [m s or deg s],
        ``thrust`` [N or N m] or ``radius`` [m on every axis]; decides the unit per axis and the
        conversion of heading values to degrees.
    label : str
        In prose: "settling time".
    heading : str
        In a table of ``bluerov run``: "settling [s]"; empty to leave it out of that table.
    summarised : bool
        Whether ``summary.csv`` gives its mean, std, p5 and p95.
    """

    column: str
    key: str
    computation: Computation
    kind: str
    label: str
    heading: str = ""
    summarised: bool = True

    def unit(self, axis: str) -> str:
        """Unit of the metric on ``axis`` in the CSV files."""
        return {"time": "s", "percent": "%", "error": AXIS_UNITS[axis],
                "error_time": f"{AXIS_UNITS[axis]} s", "thrust": THRUST_UNITS[axis],
                "radius": "m"}[self.kind]

    def to_csv(self, axis: str, value: float) -> float:
        """``value`` (SI) in the unit of :meth:`unit`: heading errors from rad to degrees."""
        if self.kind in ("error", "error_time") and AXIS_UNITS[axis] == "deg":
            return float(np.degrees(value))
        return value


METRICS = (
    Metric("rise_time_s", "rise_time_s", _step, "time", "rise time", "rise [s]"),
    Metric("settling_time_s", "settling_time_s", _step, "time", "settling time", "settling [s]"),
    Metric("overshoot_pct", "overshoot_pct", _step, "percent", "overshoot", "overshoot [%]"),
    Metric("iae", "iae", _tracking, "error_time", "IAE", "IAE"),
    # The column keeps its name whatever the window (rms_window_s gives it): 100 s in runs of
    # 300 s or more, the last third of a shorter run.
    Metric("rms_error_last_100s", "rms_error_tail", _tracking, "error", "RMS error, last 100 s",
           "RMS final window"),
    Metric("max_error_after_settling", "max_error_after_settling", _tracking, "error",
           "largest error after settling"),
    Metric("saturation_time_s", "saturation_time_s", _saturation, "time",
           "time in thrust saturation", "saturated [s]"),
    Metric("settling_time_band_s", "settling_time_band_s", _band_settling, "time",
           "settling time into the band"),
    Metric("rms_window_s", "rms_window_s", _windows, "time", "window of the RMS error",
           summarised=False),
    Metric("station_keeping_from_s", "station_keeping_from_s", _windows, "time",
           "start of the station-keeping window", summarised=False),
    Metric("p95_error_after_transient", "p95_error_after_transient", _station_keeping, "error",
           "p95 error after the transient", "p95 error"),
    Metric("p95_radius_after_transient_m", "p95_radius_after_transient_m", _horizontal_radius,
           "radius", "p95 horizontal error radius after the transient"),
    Metric("mean_abs_thrust_after_transient", "mean_abs_thrust_after_transient",
           _station_keeping, "thrust", "mean |thrust| after the transient"),
)
"""Every time-domain metric, in the order of the CSV columns."""

BY_COLUMN = {m.column: m for m in METRICS}
""":data:`METRICS` by CSV column."""

SUMMARY_METRICS = tuple(m.column for m in METRICS if m.summarised)
"""The columns ``summary.csv`` summarises, in order."""

RUN_COLUMNS = {m.column: m.heading for m in METRICS if m.heading}
"""Columns of ``metrics.csv`` in the table of ``bluerov run``, with their headings."""


def axis_metrics(records: dict[str, AxisRecord]) -> dict[str, dict[str, np.ndarray]]:
    """Every metric's key per axis, each computation run once per axis, in :data:`METRICS`
    order.

    Parameters
    ----------
    records : dict
        ``{axis: AxisRecord}`` for the axes of :data:`bluerov_cli.AXES` present.

    Returns
    -------
    dict
        ``{axis: {key: numpy.ndarray of shape (n,)}}``, keys in :data:`METRICS` order.
    """
    out = {}
    for axis in (a for a in AXES if a in records):
        done: dict = {}
        ran = []
        for metric in METRICS:
            if metric.computation not in ran:
                done.update(metric.computation(records, axis, done))
                ran.append(metric.computation)
        out[axis] = {m.key: done[m.key] for m in METRICS}
    return out
