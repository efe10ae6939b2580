"""A simulation's tables as columns, and the CSV text of columns: without pandas.

``bluerov run`` writes its tables from these, so that a run imports pandas (0.2-0.3 s of a
one-second command) only when asked for Parquet or a frame. :mod:`bluerov_cli.tables` makes
its frames of the same rows and columns and writes every frame's CSV with :func:`csv_text`:
every CSV file of the project is written by this one function.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from io import StringIO
from numbers import Integral

import numpy as np

from bluerov_cli.dynamics import thruster_thrusts
from bluerov_cli.layout import (
    CSV_DEGREES,
    STATES,
    TAU_F_SIGNALS,
    THRUST_COLUMNS,
    TIMESERIES_COLUMNS,
)
from bluerov_cli.metric_registry import AXIS_UNITS, METRICS

CSV_FLOAT_FORMAT = "%.10g"
"""Ten significant digits: stable text, far below any physical tolerance."""


TABLE_FORMATS = ("csv", "parquet")
"""The formats of ``metrics`` and ``timeseries`` tables (``--format``)."""

PARQUET_ROWS = 1_000_000
"""Time series of more rows than this are written as Parquet when no format is chosen (a CSV of
that size is some 110 MB); metrics, gains and summaries stay CSV unless Parquet is chosen."""


def timeseries_format(rows: int, chosen: str | None = None) -> str:
    """The format of a time series of ``rows`` rows: ``chosen``, else CSV up to
    :data:`PARQUET_ROWS` rows and Parquet beyond."""
    return chosen or ("parquet" if rows > PARQUET_ROWS else "csv")


CSV_ROWS_AT_A_TIME = 10_000
"""Rows :func:`csv_text` formats at a time, so that a large table's fields are never all held
as strings at once (its text is)."""


def csv_text(columns: Iterable[tuple[str, Sequence]]) -> str:
    r"""CSV text of ``columns``, ``(name, values)`` pairs of equal length: a header line, then
    one line per row, ``\n`` after each.

    The text pandas writes for a frame of these columns with ``to_csv(index=False,
    float_format=CSV_FLOAT_FORMAT, lineterminator="\n")`` (tested against it): the values of a
    float array in :data:`CSV_FLOAT_FORMAT` and NaN as an empty field; integers and booleans
    as Python prints them; any other value as ``str``, None and NaN empty. A list is a column
    of Python values, as pandas makes a frame of rows: numbers with a float or a None among
    them are a float column (None is NaN). Fields are quoted as Python's :mod:`csv` quotes
    them (those holding a comma, a quote or a line break), as pandas does.
    """
    columns = [(name, _column(values)) for name, values in columns]
    text = StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow([name for name, _ in columns])
    rows = len(columns[0][1][0]) if columns else 0
    for first in range(0, rows, CSV_ROWS_AT_A_TIME):
        part = slice(first, first + CSV_ROWS_AT_A_TIME)
        writer.writerows(zip(*(fields(values[part]) for _, (values, fields) in columns)))
    return text.getvalue()


def _column(values):
    """``(values, fields)``: the column as a list or an array, and the function that gives the
    text of a slice of it (its kind decided on the whole column)."""
    if isinstance(values, list | tuple):
        values = list(values)
        if _numbers_with_a_float(values):
            return values, lambda part: _float_fields([math.nan if v is None else float(v)
                                                       for v in part])
        return values, _text_fields
    values = np.asarray(values)
    if values.dtype.kind == "f":
        return values, lambda part: _float_fields(part.tolist())
    if values.dtype.kind in "iu":
        return values, lambda part: [str(v) for v in part.tolist()]
    if values.dtype.kind in "Mmc":
        raise TypeError(f"no CSV text for values of dtype {values.dtype}")
    return values, lambda part: _text_fields(part.tolist())


def _numbers_with_a_float(values: list) -> bool:
    # what pandas makes a float64 column of, from rows: numbers, and a float or a None among them
    numbers = [v for v in values if v is not None]
    return (bool(numbers) and (len(numbers) < len(values)
                               or any(isinstance(v, float) for v in numbers))
            and all(isinstance(v, Integral | float) and not isinstance(v, bool | np.bool_)
                    for v in numbers))


def _float_fields(values: list[float]) -> list[str]:
    return ["" if v != v else CSV_FLOAT_FORMAT % v for v in values]


def _text_fields(values: list) -> list[str]:
    return ["" if v is None or (isinstance(v, float) and v != v) else str(v) for v in values]


def rows_as_columns(rows: list[dict]) -> dict[str, list]:
    """``{name: [value of each row]}`` of rows that all have the same keys."""
    return {name: [row[name] for row in rows] for name in rows[0]} if rows else {}


def metric_rows(result, *, labels=None, axis_labels=None) -> list[dict]:
    """Time-domain metrics of a :class:`~bluerov_cli.simulate.SimulationResult`.

    One row per scenario and axis: identifiers, the axis's ``unit``, one column per entry of
    :data:`bluerov_cli.metric_registry.METRICS` in its unit on the axis (heading errors in
    degrees), status and divergence time [s].

    Parameters
    ----------
    result : SimulationResult
    labels : sequence of dict, optional
        Extra identifying columns per scenario (e.g. objective, sweep parameters), put first.
    axis_labels : sequence of dict, optional
        Extra columns per scenario and axis, ``{axis: {column: value}}``, put last (e.g. the
        linear metrics of the scenario's gains).
    """
    per_axis = result.axis_metrics()
    status = result.status
    rows = []
    for c, sc in enumerate(result.scenarios):
        for axis in per_axis:
            row = dict(labels[c]) if labels is not None else {}
            row.update({"case": sc.name, "scenario": sc.index, "sample": sc.sample,
                        "seed": sc.seed, "axis": axis, "unit": AXIS_UNITS[axis]})
            row.update({m.column: m.to_csv(axis, float(per_axis[axis][m.key][c]))
                        for m in METRICS})
            row.update({"status": status[c], "diverged_at_s": float(result.diverged_at_s[c])})
            if axis_labels is not None:
                row.update(axis_labels[c].get(axis, {}))
            rows.append(row)
    return rows


def gain_rows(gain_sets: dict) -> list[dict]:
    """Every gain set used: one row per set and axis (kp, ki, kd, n and provenance)."""
    rows = []
    for label, gains in gain_sets.items():
        for axis in ("surge", "sway", "yaw"):
            g = gains[axis]
            rows.append({"gains": label, "axis": axis, "kp": g.kp, "ki": g.ki, "kd": g.kd,
                         "n": g.n, "source": str(gains.provenance.get("source", ""))})
    return rows


def timeseries_columns(result, columns=None) -> dict[str, np.ndarray]:
    """Trajectories in long format (one row per scenario and record time), angles in degrees:
    the columns and units of :data:`bluerov_cli.layout.TIMESERIES_COLUMNS`, and for a vehicle
    with thrusters each thruster's thrust [N] (:data:`bluerov_cli.layout.THRUST_COLUMNS`).

    Parameters
    ----------
    result : bluerov_cli.simulate.SimulationResult
    columns : sequence of int, optional
        Scenarios to include (all by default).
    """
    columns = range(len(result.scenarios)) if columns is None else list(columns)
    blocks = []
    for c in columns:
        scenario = result.scenarios[c]
        block = {"case": scenario.name, "sample": scenario.sample, "scenario": scenario.index,
                 "time_s": result.time_s}
        for name in result.signals:
            block[name] = result.signal(name)[:, c]
        if scenario.vehicle.thrusters is not None and set(TAU_F_SIGNALS) <= set(result.signals):
            # Each thruster's thrust, a function of the recorded tau_f (no state of its own).
            thrusts = thruster_thrusts(scenario.vehicle, [block[name] for name in TAU_F_SIGNALS])
            block.update(zip(THRUST_COLUMNS, thrusts))
        blocks.append(block)
    if not blocks:
        return {}
    rows = len(result.time_s)
    table = {}
    # every block's columns, in the order they come (a scenario of a vehicle without thrusters
    # has no thrusts: NaN there, as pandas joins such frames)
    for name in dict.fromkeys(name for block in blocks for name in block):
        if name == "case":
            values = np.repeat(np.array([b[name] for b in blocks], dtype=object), rows)
        elif name in ("sample", "scenario"):
            values = np.repeat(np.array([b[name] for b in blocks], dtype=np.int64), rows)
        else:
            values = np.concatenate([np.asarray(b.get(name, np.full(rows, np.nan)),
                                                dtype=np.float64) for b in blocks])
        if name in result.signals and STATES.rows[STATES.index(name)].unit in CSV_DEGREES:
            values = np.degrees(values)
        table[TIMESERIES_COLUMNS.get(name, name)] = values
    return table
