"""``bluerov compare``: gain sets on one case and the same random draws, paired differences."""

import warnings

import numpy as np
import pytest
from conftest import BASE_CASE, ROOT
from scipy import stats
from typer.testing import CliRunner

from bluerov_cli import config
from bluerov_cli.cli import app
from bluerov_cli.metric_registry import SUMMARY_METRICS
from bluerov_cli.studies.compare import CompareResult, CompareStudy, read_gains, unique_labels
from bluerov_cli.studies.run import RunStudy

runner = CliRunner()
GAINS = ROOT / "configs" / "gains"
BALANCED, RAPID = GAINS / "paper-balanced.toml", GAINS / "paper-rapid.toml"
SHORT = {"samples": 4, "seed": 3, "duration": 30.0}


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def test_identical_inputs_differ_by_zero_with_zero_width_intervals(tmp_path):
    out = tmp_path / "same"
    result = invoke("compare", BALANCED, BALANCED, "--samples", 3, "--duration", 20, "--out",
                    out)
    assert result.exit_code == 0, result.output
    saved = CompareResult.load(out)
    assert saved.labels == ["paper-balanced", "paper-balanced (2)"]
    frame = saved.differences
    assert len(frame) > 0 and set(frame["verdict"]) == {"same"}
    assert (frame["mean_difference"] == 0).all()
    assert (frame["low"] == 0).all() and (frame["high"] == 0).all()
    for name in ("metrics.csv", "timeseries.csv", "gains.csv", "manifest.toml",
                 "plots/transients.png"):
        assert (out / name).is_file(), name
    assert "same" in result.output and "[s]" in result.output


def test_differences_are_those_of_two_separate_runs_with_the_same_seed():
    compared = CompareStudy.from_inputs([BALANCED, RAPID], case_file=BASE_CASE, **SHORT).run()
    # Independently: two `bluerov run`s of the case, each gain set on its own, the same seed.
    separate = {path: RunStudy.from_files(BASE_CASE, gains=path, **SHORT).run().metrics
                for path in (BALANCED, RAPID)}
    checked = 0
    for row in compared.differences.itertuples(index=False):
        a, b = (separate[path].query("axis == @row.axis").sort_values("sample")[row.metric]
                .to_numpy(dtype=float) for path in (BALANCED, RAPID))
        if not (np.isfinite(a).all() and np.isfinite(b).all()) or np.array_equal(a, b):
            continue
        assert row.mean_difference == pytest.approx(np.mean(b - a), rel=1e-12, abs=1e-12)
        # The paired t interval from scipy (ttest_rel: the one-sample test of b - a).
        with warnings.catch_warnings():  # yaw's differences are nearly equal in every sample
            warnings.simplefilter("ignore", RuntimeWarning)
            low, high = stats.ttest_rel(b, a).confidence_interval(0.95)
        assert (row.low, row.high) == pytest.approx((low, high), rel=1e-9, abs=1e-12)
        assert row.n_pairs == SHORT["samples"]
        checked += 1
    assert checked >= 10  # most metrics of the three axes are finite and differ


def test_every_summarised_metric_with_a_value_is_compared():
    compared = CompareStudy.from_inputs([BALANCED, RAPID], **SHORT).run()
    for axis in ("surge", "sway", "yaw"):
        rows = compared.metrics.query("axis == @axis")
        present = {m for m in SUMMARY_METRICS if rows[m].notna().any()}
        assert set(compared.differences.query("axis == @axis")["metric"]) == present, axis
    assert "p95_radius_after_transient_m" not in set(
        compared.differences.query("axis == 'sway'")["metric"])  # on the surge row only


def test_a_run_folder_gives_the_gains_it_ran(tmp_path):
    out = tmp_path / "run"
    result = invoke("run", BASE_CASE, "--gains", RAPID, "--duration", 5, "--out", out, "-q")
    assert result.exit_code == 0, result.output
    gains, source = read_gains(out)
    rapid = config.load_gains(RAPID)
    assert source == out / "manifest.toml" and gains.name == "run"
    assert [g.as_tuple() for g in gains.axes] == [g.as_tuple() for g in rapid.axes]
    compared = invoke("compare", out, RAPID, "--samples", 2, "--duration", 5, "--out",
                      tmp_path / "c", "-q")
    assert compared.exit_code == 0, compared.output
    assert set(CompareResult.load(tmp_path / "c").differences["verdict"]) == {"same"}


def test_fewer_than_two_inputs_or_a_folder_without_gains_is_bad_input(tmp_path):
    assert invoke("compare", BALANCED, "--out", tmp_path / "one").exit_code == 2
    assert invoke("compare", BALANCED, tmp_path, "--out", tmp_path / "x").exit_code == 2
    assert not (tmp_path / "one").exists() and not (tmp_path / "x").exists()


def test_equal_names_are_numbered():
    assert unique_labels(["a", "b", "a", "a"]) == ("a", "b", "a (2)", "a (3)")


def test_the_mean_of_runs_that_never_settle_is_infinite():
    from bluerov_cli.studies.compare import _finite_mean

    assert _finite_mean(np.array([np.inf, np.inf])) == np.inf
    assert _finite_mean(np.array([np.inf, 2.0, 4.0])) == 3.0
    assert np.isnan(_finite_mean(np.array([np.nan, np.nan])))
    assert np.isnan(_finite_mean(np.array([np.inf, -np.inf])))


@pytest.mark.parametrize("duration, message", [(-5, "must be positive, got -5"),
                                               (0.155, "must cover at least two record")])
def test_a_bad_duration_is_the_option_s_fault_not_the_case_file_s(tmp_path, duration, message):
    result = invoke("compare", BALANCED, RAPID, "--duration", duration, "--out", tmp_path / "c")
    assert result.exit_code == 2, result.output
    assert f"error: --duration: {message}" in result.output
    assert not (tmp_path / "c").exists()
