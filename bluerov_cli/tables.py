"""The tables of results: frames of a simulation, and their files (CSV, Parquet, xarray).

Written through :func:`bluerov_cli.results.atomic_write_text` (a temporary file and a rename),
CSV as :func:`bluerov_cli.columns.csv_text` writes it (a fixed float format), so that equal runs
give equal bytes.
"""

from __future__ import annotations

import os
import tempfile
from io import StringIO
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli import columns as table_columns
from bluerov_cli.columns import TABLE_FORMATS
from bluerov_cli.layout import THRUST_COLUMNS, TIMESERIES_UNITS
from bluerov_cli.metric_registry import AXIS_UNITS
from bluerov_cli.results import FILE_MODE, atomic_write_text


def csv_text(frame: pd.DataFrame) -> str:
    """A table as CSV text (:func:`bluerov_cli.columns.csv_text` of its columns: a fixed float
    format, so that equal runs give equal bytes)."""
    return table_columns.csv_text((name, _values(column)) for name, column in frame.items())


def _values(column: pd.Series) -> np.ndarray:
    # a NumPy column as it is; pandas' own floats (nullable, pyarrow) as float64, NaN missing;
    # any other (strings, nullable integers) as objects, None missing
    if isinstance(column.dtype, np.dtype):
        return column.to_numpy()
    if column.dtype.kind == "f":
        return column.to_numpy(dtype=np.float64, na_value=np.nan)
    return column.to_numpy(dtype=object, na_value=None)


def atomic_write_csv(path, frame: pd.DataFrame) -> None:
    """Write a table as CSV atomically (:func:`csv_text`)."""
    atomic_write_text(path, csv_text(frame))


def metrics_frame(result, *, labels=None, axis_labels=None) -> pd.DataFrame:
    """Time-domain metrics of a :class:`~bluerov_cli.simulate.SimulationResult`, one row per
    scenario and axis (:func:`bluerov_cli.columns.metric_rows`, whose arguments it takes)."""
    return pd.DataFrame(table_columns.metric_rows(result, labels=labels, axis_labels=axis_labels))


def gains_frame(gain_sets: dict) -> pd.DataFrame:
    """Every gain set used: one row per set and axis (:func:`bluerov_cli.columns.gain_rows`)."""
    return pd.DataFrame(table_columns.gain_rows(gain_sets))


def timeseries_frame(result, columns=None) -> pd.DataFrame:
    """Trajectories in long format, angles in degrees
    (:func:`bluerov_cli.columns.timeseries_columns`, of the scenarios ``columns`` of
    ``result``, by default all)."""
    return pd.DataFrame(table_columns.timeseries_columns(result, columns))


def atomic_write_parquet(path, frame: pd.DataFrame) -> None:
    """Write a table as Parquet (pyarrow) through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        frame.to_parquet(tmp, engine="pyarrow", index=False)
        os.chmod(tmp, FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_table(folder, name: str, frame: pd.DataFrame, table_format: str = "csv") -> Path:
    """Write ``frame`` as ``folder/NAME.csv`` or ``folder/NAME.parquet``; returns the path."""
    if table_format not in TABLE_FORMATS:
        raise ValueError(f"unknown table format {table_format!r}; expected csv or parquet")
    path = Path(folder) / f"{name}.{table_format}"
    (atomic_write_csv if table_format == "csv" else atomic_write_parquet)(path, frame)
    return path


def table_path(folder, name: str) -> Path | None:
    """``folder/NAME.parquet`` or ``folder/NAME.csv``, whichever a result wrote (None: neither)."""
    for table_format in TABLE_FORMATS:
        path = Path(folder) / f"{name}.{table_format}"
        if path.is_file():
            return path
    return None


def read_table(path) -> pd.DataFrame:
    """A table a result wrote, CSV or Parquet by its suffix (CSV as :func:`read_table_text`)."""
    path = Path(path)
    if path.suffix == ".parquet":
        return pd.read_parquet(path, engine="pyarrow")
    return read_table_text(path.read_text(encoding="utf-8"))


def read_table_text(text: str) -> pd.DataFrame:
    """A CSV table's text as a frame (:func:`read_csv`)."""
    return read_csv(StringIO(text))


def read_csv(path: Path) -> pd.DataFrame:
    """A CSV file a result saved, read back so that saving it again gives the same bytes.

    Empty fields stay empty strings in text columns and NaN in number columns, as written.
    """
    return pd.read_csv(path, keep_default_na=False, na_values=[""])  # a path or a text buffer


def read_optional_csv(path: Path) -> pd.DataFrame | None:
    """:func:`read_csv` of a file a result writes only in some cases (None if absent)."""
    return read_csv(path) if path.is_file() else None


def current_grid(metrics: pd.DataFrame) -> bool:
    """Whether a sweep's ``metrics`` span more than four mean currents (speed and heading): a
    grid whose figures are envelopes, not each case's time series."""
    return metrics.groupby(["current_speed_mps", "current_heading_deg"]).ngroups > 4


def timeseries_dataset(frame: pd.DataFrame):
    """A time-series table as an ``xarray.Dataset`` on dimensions ``(scenario, time_s)``.

    The data variables are the signal columns of :data:`bluerov_cli.layout.TIMESERIES_UNITS`
    (same names, same units: angles in degrees) and the thrusters' columns
    (:data:`bluerov_cli.layout.THRUST_COLUMNS`, N), each with its ``units`` attribute; every
    other column (case, sample, objective, ...) is a coordinate along ``scenario``.
    """
    import xarray  # lazy: an optional dependency (the ``xarray`` extra)

    units = {**TIMESERIES_UNITS, **dict.fromkeys(THRUST_COLUMNS, "N")}
    signals = [column for column in frame.columns if column in units]
    labels = [column for column in frame.columns
              if column not in signals and column not in ("scenario", "time_s")]
    dataset = xarray.Dataset.from_dataframe(frame.set_index(["scenario", "time_s"])[signals])
    per_scenario = frame.drop_duplicates("scenario").set_index("scenario")
    dataset = dataset.assign_coords({label: ("scenario", per_scenario.loc[
        dataset["scenario"].to_numpy(), label].to_numpy()) for label in labels})
    for signal in signals:
        dataset[signal].attrs["units"] = units[signal]
    dataset["time_s"].attrs["units"] = "s"
    return dataset


METRIC_UNITS = {"rise_time_s": "s", "settling_time_s": "s", "overshoot_pct": "%",
                "saturation_time_s": "s", "diverged_at_s": "s"}
"""Units of the metrics columns that have one unit on every axis (the error metrics are in
the ``unit`` of their row, :data:`AXIS_UNITS`)."""


def metrics_dataset(frame: pd.DataFrame):
    """A metrics table as an ``xarray.Dataset`` on dimensions ``(scenario, axis)``, with the
    columns' names and units (``units`` attributes; ``unit`` is a coordinate along ``axis``)."""
    import xarray  # lazy: an optional dependency (the ``xarray`` extra)

    table = frame.drop(columns="unit").set_index(["scenario", "axis"])
    dataset = xarray.Dataset.from_dataframe(table)
    dataset = dataset.assign_coords(unit=("axis", [AXIS_UNITS[a] for a in
                                                   dataset["axis"].to_numpy()]))
    for column, unit in METRIC_UNITS.items():
        if column in dataset:
            dataset[column].attrs["units"] = unit
    return dataset


def dataset(frame: pd.DataFrame, table: str):
    """A ``timeseries`` or ``metrics`` table as an ``xarray.Dataset``
    (:func:`timeseries_dataset`, :func:`metrics_dataset`)."""
    return {"timeseries": timeseries_dataset, "metrics": metrics_dataset}[table](frame)
