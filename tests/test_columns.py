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
    "mixed": st.one_of(st.integers(-10**6, 10**6), FLOATS),
    "maybe": st.one_of(st.none(), TEXTS)}), min_size=1, max_size=6))
def test_the_text_of_rows_is_that_of_pandas_frame_of_them(rows):
    """Rows as a frame of rows is made (pandas' inference: integers with a float among them
    are a float column, None an empty field)."""
    assert csv_text(rows_as_columns(rows).items()) == pandas_text(pd.DataFrame(rows))


def test_missing_values_of_other_dtypes_are_empty_fields():
    """pandas' text and nullable columns: missing values are empty, as pandas writes them."""
    frame = pd.DataFrame({"text": pd.array(["a", None, "c,d"], dtype="string"),
                          "whole": pd.array([1, None, 3], dtype="Int64"),
                          "number": [0.5, math.nan, 1e300]})
    assert tables.csv_text(frame) == pandas_text(frame) == (
        'text,whole,number\na,1,0.5\n,,\n"c,d",3,1e+300\n')


@pytest.mark.parametrize("vehicle", [None, "bluerov2-heavy.toml"])
def test_a_run_s_tables_as_columns_are_its_frames(base_case, vehicle):
    """The columns a run writes without pandas make the frames the API gives (two noisy
    samples; the paper's vehicle and one with thrusters, whose thrusts are columns too), and
    their text is pandas' text of those frames."""
    if vehicle is not None:
        base_case = base_case.with_overrides(
            vehicle=config.load_vehicle(CONFIGS / "vehicles" / vehicle))
    scenarios = [replace(sc, duration_s=20.0) for sc in base_case.scenarios()]
    run = simulate(scenarios + [replace(scenarios[0], index=1, sample=1)])
    for table, frame in ((columns.timeseries_columns(run), tables.timeseries_frame(run)),
                         (rows_as_columns(columns.metric_rows(run)), tables.metrics_frame(run))):
        pd.testing.assert_frame_equal(pd.DataFrame(table), frame, check_exact=True)
        assert csv_text(table.items()) == pandas_text(frame)


def test_a_batch_of_vehicles_with_and_without_thrusters_joins_as_pandas_does(base_case):
    """The paper's vehicle first, then one with thrusters: the thrusts are columns after the
    others, NaN on the paper vehicle's rows, as pandas joins the scenarios' own tables."""
    heavy = config.load_vehicle(CONFIGS / "vehicles" / "bluerov2-heavy.toml")
    base = replace(base_case.scenarios()[0], duration_s=10.0)
    run = simulate([base, replace(base, vehicle=heavy, index=1, sample=1)])
    joined = pd.concat([pd.DataFrame(columns.timeseries_columns(run, [k])) for k in (0, 1)],
                       ignore_index=True)
    pd.testing.assert_frame_equal(tables.timeseries_frame(run), joined, check_exact=True)
    assert joined.columns[-1] == "thrust_4_n" and joined["thrust_1_n"].isna().sum() == len(run.time_s)
