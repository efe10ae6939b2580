"""The CSV text of columns (``bluerov_cli.columns``) is the text pandas writes, byte for byte.

Every CSV file of the project is written by :func:`bluerov_cli.columns.csv_text`; the reference
is pandas' own writer, ``DataFrame.to_csv(index=False, float_format=CSV_FLOAT_FORMAT,
lineterminator="\\n")``, which the project used before, on the same columns.
"""

import math
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from bluerov_cli import columns, config, tables
from bluerov_cli.columns import CSV_FLOAT_FORMAT, csv_text, rows_as_columns
from bluerov_cli.shipped import CONFIGS
from bluerov_cli.simulate import simulate


def pandas_text(frame: pd.DataFrame) -> str:
    return frame.to_csv(index=False, float_format=CSV_FLOAT_FORMAT, lineterminator="\n")


FLOATS = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64)
TEXTS = st.text(alphabet=st.sampled_from(list('ab ,"\n\r\t;\'é°x')), max_size=6)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_the_text_of_columns_is_pandas_text(data):
    """Float columns (NaN, infinities, -0, subnormal and huge numbers), integer, boolean and
    text columns (commas, quotes, line breaks, empty strings), as arrays: the same bytes."""
    n = data.draw(st.integers(1, 6))
    table = {
        "x": np.array(data.draw(st.lists(FLOATS, min_size=n, max_size=n)), dtype=np.float64),
        "count": np.array(data.draw(st.lists(st.integers(-2**62, 2**62), min_size=n,
                                             max_size=n)), dtype=np.int64),
        "flag": np.array(data.draw(st.lists(st.booleans(), min_size=n, max_size=n))),
        "name": np.array(data.draw(st.lists(TEXTS, min_size=n, max_size=n)), dtype=object),
    }
    frame = pd.DataFrame(table)
    assert csv_text(table.items()) == pandas_text(frame)
    assert tables.csv_text(frame) == pandas_text(frame)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.fixed_dictionaries({
    "case": TEXTS, "index": st.integers(0, 10**6), "value": FLOATS,
    "mixed": st.one_of(st.integers(-10**12, 10**12), FLOATS),
    "whole": st.one_of(st.none(), st.integers(-10**12, 10**12)),
    "maybe": st.one_of(st.none(), TEXTS)}), min_size=1, max_size=6))
def test_the_text_of_rows_is_that_of_pandas_frame_of_them(rows):
    """Rows as a frame of rows is made (pandas' inference: integers with a float or a None
    among them are a float column, None an empty field)."""
    assert csv_text(rows_as_columns(rows).items()) == pandas_text(pd.DataFrame(rows))


def test_missing_values_of_other_dtypes_are_empty_fields():
    """pandas' text and nullable columns: missing values are empty, as pandas writes them."""
    frame = pd.DataFrame({"text": pd.array(["a", None, "c,d"], dtype="string"),
                          "whole": pd.array([1, None, 3], dtype="Int64"),
                          "nullable": pd.array([0.1 + 0.2, None, 2.0], dtype="Float64"),
                          "number": [0.5, math.nan, 1e300]})
    assert tables.csv_text(frame) == pandas_text(frame) == (
        'text,whole,nullable,number\na,1,0.3,0.5\n,,,\n"c,d",3,2,1e+300\n')


def test_a_large_table_is_the_same_text_whatever_the_rows_at_a_time(monkeypatch):
    """Formatted a few rows at a time, a column's kind is still that of the whole column (a
    list whose only float is in its last rows is a float column in every row)."""
    rows = [{"n": 12345678901 + k, "name": f"r{k}"} for k in range(25)] + [{"n": 0.5, "name": ""}]
    table = rows_as_columns(rows)
    whole = csv_text(table.items())
    monkeypatch.setattr(columns, "CSV_ROWS_AT_A_TIME", 4)
    assert csv_text(table.items()) == whole == pandas_text(pd.DataFrame(rows))
    assert "1.23456789e+10" in whole


@pytest.mark.parametrize("vehicle", [None, "bluerov2-heavy.toml"])
def test_a_run_s_tables_as_columns(base_case, vehicle):
    """Two noisy samples, the paper's vehicle and one with thrusters: the metrics' columns are
    the frame pandas makes of their rows; the time series holds each scenario's recorded
    signals (angles in degrees) and each thruster's thrust, in the files' dtypes; the text of
    both is pandas' text of their frames."""
    if vehicle is not None:
        base_case = base_case.with_overrides(
            vehicle=config.load_vehicle(CONFIGS / "vehicles" / vehicle))
    scenarios = [replace(sc, duration_s=20.0) for sc in base_case.scenarios()]
    run = simulate(scenarios + [replace(scenarios[0], index=1, sample=1)])
    rows = columns.metric_rows(run)
    metrics = pd.DataFrame(rows_as_columns(rows))
    pd.testing.assert_frame_equal(metrics, pd.DataFrame(rows), check_exact=True)
    series = columns.timeseries_columns(run)
    frame = pd.DataFrame(series)
    n = len(run.time_s)
    assert len(frame) == 2 * n and frame["sample"].dtype == np.int64
    assert (frame["case"] == base_case.name).all()
    for c, scenario in enumerate(run.scenarios):
        rows_of = slice(c * n, (c + 1) * n)
        assert (series["scenario"][rows_of] == scenario.index).all()
        np.testing.assert_array_equal(series["time_s"][rows_of], run.time_s)
        np.testing.assert_array_equal(series["x_m"][rows_of], run.signal("x")[:, c])
        np.testing.assert_array_equal(series["psi_deg"][rows_of],
                                      np.degrees(run.signal("psi")[:, c]))
    thrust_columns = [name for name in series if name.startswith("thrust_")]
    assert len(thrust_columns) == (0 if vehicle is None else 4)
    for table, reference in ((rows_as_columns(rows), metrics), (series, frame)):
        assert csv_text(table.items()) == pandas_text(reference)


def test_a_batch_of_vehicles_with_and_without_thrusters_joins_as_pandas_does(base_case):
    """The paper's vehicle first, then one with thrusters: the thrusts are columns after the
    others, NaN on the paper vehicle's rows, as pandas joins the scenarios' own tables."""
    heavy = config.load_vehicle(CONFIGS / "vehicles" / "bluerov2-heavy.toml")
    base = replace(base_case.scenarios()[0], duration_s=10.0)
    run = simulate([base, replace(base, vehicle=heavy, index=1, sample=1)])
    joined = pd.concat([pd.DataFrame(columns.timeseries_columns(run, [k])) for k in (0, 1)],
                       ignore_index=True)
    pd.testing.assert_frame_equal(tables.timeseries_frame(run), joined, check_exact=True)
    assert joined.columns[-1] == "thrust_4_n"
    assert joined["thrust_1_n"].isna().sum() == len(run.time_s)  # the paper vehicle's rows
