"""The Python API (``import bluerov_cli as br``): lazy names, results as frames and xarray
Datasets with the files' names and units, CSV and Parquet tables, and the examples."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

import bluerov_cli as br
from bluerov_cli import columns
from bluerov_cli.cli import app
from bluerov_cli.layout import TIMESERIES_UNITS
from bluerov_cli.shipped import CONFIGS, DEFAULT_CASE

EXAMPLES = sorted((Path(__file__).resolve().parent.parent / "examples").glob("*.py"))
SIGNALS = list(TIMESERIES_UNITS)


@pytest.fixture(scope="module")
def run_result():
    case = br.load_case(DEFAULT_CASE).with_overrides(samples=2, duration_s=20.0)
    return br.RunStudy(case).run()


def test_import_loads_no_numerics():
    code = ("import sys, bluerov_cli as br; br.__version__; "
            "print(sorted({'numpy', 'pandas', 'scipy', 'control'} & set(sys.modules)))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "[]"


def test_api_names_resolve_lazily():
    from bluerov_cli import config, simulate, studies

    assert br.load_case is config.load_case and br.load_sweep is config.load_sweep
    assert br.simulate_scenarios is simulate.simulate
    assert br.SweepStudy.__module__ == studies.sweep.__name__
    assert {"load_case", "RunStudy", "load_results"} <= set(dir(br))
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        br.nothing  # noqa: B018


def test_frame_has_the_csv_names_and_units(run_result):
    frame = run_result.to_frame()
    simulation = run_result.simulation
    assert list(frame.columns[:4]) == ["case", "sample", "scenario", "time_s"]
    assert set(frame.columns[4:]) == set(SIGNALS)
    psi_rad = simulation.signal("psi")[:, 1]
    np.testing.assert_array_equal(frame.loc[frame["scenario"] == 1, "psi_deg"],
                                  np.degrees(psi_rad))


def test_to_xarray_round_trips_to_the_csv_values(run_result, tmp_path):
    run_result.save(tmp_path)
    loaded = br.load_results(tmp_path)
    assert isinstance(loaded, br.RunResult)
    csv = pd.read_csv(tmp_path / "timeseries.csv")
    dataset = loaded.to_xarray()
    assert dataset["psi_deg"].attrs["units"] == "deg"
    assert dataset["tau_yaw_nm"].attrs["units"] == "N m"
    assert dataset.sizes == {"scenario": 2, "time_s": 201}
    for row in csv.sample(50, random_state=1).itertuples(index=False):
        point = dataset.sel(scenario=row.scenario, time_s=row.time_s)
        assert point["case"].item() == row.case and point["sample"].item() == row.sample
        for signal in SIGNALS:
            assert point[signal].item() == getattr(row, signal)
    back = dataset.to_dataframe().reset_index()[["scenario", "time_s", *SIGNALS]]
    pd.testing.assert_frame_equal(back, csv[["scenario", "time_s", *SIGNALS]])
    # In memory (before the CSV's ten digits), the same values to that precision.
    np.testing.assert_allclose(run_result.to_xarray()["x_m"], dataset["x_m"], rtol=1e-9,
                               atol=1e-12)


def test_a_thruster_vehicles_thrusts_are_data_variables_in_newtons():
    """The thrusters' columns of a vehicle with thrusters are signals along (scenario,
    time_s), in N, not per-scenario labels."""
    case = br.load_case(CONFIGS / "cases" / "transfer" / "heavy-0.5-30-0.1-tn-lv1.toml")
    result = br.RunStudy(case.with_overrides(samples=2, duration_s=5.0)).run()
    frame = result.to_frame()
    thrusts = [c for c in frame.columns if c.startswith("thrust_")]
    assert thrusts == ["thrust_1_n", "thrust_2_n", "thrust_3_n", "thrust_4_n"]
    dataset = result.to_xarray()
    for column in thrusts:
        assert dataset[column].dims == ("scenario", "time_s")
        assert dataset[column].attrs["units"] == "N"
        back = dataset[column].to_dataframe().reset_index()
        np.testing.assert_array_equal(back[column], frame[column])


def test_metrics_dataset_round_trips_to_the_csv_values(run_result, tmp_path):
    run_result.save(tmp_path)
    csv = pd.read_csv(tmp_path / "metrics.csv", keep_default_na=False, na_values=[""])
    dataset = br.load_results(tmp_path).to_xarray("metrics")
    assert list(dataset["unit"].values) == ["m", "m", "deg"]
    assert dataset["overshoot_pct"].attrs["units"] == "%"
    for row in csv.itertuples(index=False):
        point = dataset.sel(scenario=row.scenario, axis=row.axis)
        np.testing.assert_array_equal(point["iae"].item(), row.iae)
        np.testing.assert_array_equal(point["settling_time_s"].item(), row.settling_time_s)


def test_parquet_tables_read_back_exactly(run_result, tmp_path):
    run_result.save(tmp_path / "p", table_format="parquet")
    run_result.save(tmp_path / "c")
    names = {p.name for p in (tmp_path / "p").iterdir()}
    assert {"metrics.parquet", "timeseries.parquet", "gains.csv"} <= names
    assert "timeseries.csv" not in names
    parquet, csv = br.load_results(tmp_path / "p"), br.load_results(tmp_path / "c")
    pd.testing.assert_frame_equal(parquet.timeseries, run_result.timeseries)
    pd.testing.assert_frame_equal(parquet.metrics, run_result.metrics)
    pd.testing.assert_frame_equal(parquet.timeseries, csv.timeseries, rtol=1e-9)


def test_large_time_series_default_to_parquet(run_result, tmp_path, monkeypatch):
    rows = len(run_result.timeseries)
    assert columns.timeseries_format(rows) == "csv"
    monkeypatch.setattr(columns, "PARQUET_ROWS", rows - 1)
    run_result.save(tmp_path)
    assert (tmp_path / "timeseries.parquet").is_file()
    assert (tmp_path / "metrics.csv").is_file()  # metrics stay CSV unless chosen


def test_sweep_result_in_both_formats(tmp_path):
    sweep_file = tmp_path / "one.toml"
    sweep_file.write_text(
        f'name = "one"\nsamples = 1\nseed = 1\nduration_s = 10.0\ntimeseries = "first-sample"\n'
        f'cases = ["{DEFAULT_CASE.as_posix()}"]\n'
        f'[objectives.balanced]\ngains = "{(CONFIGS / "gains/paper-balanced.toml").as_posix()}"\n')
    study = br.SweepStudy(br.load_sweep(sweep_file), tmp_path / "work")
    result = study.run()
    study.discard_work()
    result.save(tmp_path / "c")
    result.save(tmp_path / "p", table_format="parquet")
    assert (tmp_path / "c" / "timeseries.csv").read_text() == result.timeseries_csv
    assert (tmp_path / "c" / "metrics.csv").read_text() == result.metrics_csv
    assert not (tmp_path / "p" / "timeseries.csv").exists()
    parquet = br.load_results(tmp_path / "p")
    assert parquet.metrics_csv == result.metrics_csv
    assert parquet.timeseries_csv == result.timeseries_csv
    series = parquet.to_xarray()
    assert series["objective"].values.tolist() == ["balanced"]


def test_run_format_option_writes_parquet(tmp_path):
    outcome = CliRunner().invoke(app, ["run", str(DEFAULT_CASE), "--duration", "5", "--format",
                                       "parquet", "--out", str(tmp_path / "r"), "--quiet"])
    assert outcome.exit_code == 0, outcome.output
    assert (tmp_path / "r" / "timeseries.parquet").is_file()
    assert (tmp_path / "r" / "metrics.parquet").is_file()
    assert len(br.load_results(tmp_path / "r").to_frame()) == 51


@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.name)
def test_example_runs(script, tmp_path):
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()
    if script.name == "run_case.py":
        assert (tmp_path / "x.png").stat().st_size > 0


def test_cli_choices_are_the_table_formats():
    from bluerov_cli.cli import TableFormat

    assert tuple(TableFormat) == columns.TABLE_FORMATS
