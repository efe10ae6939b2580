"""Random streams keyed by the environment: common random numbers across controllers."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT
from typer.testing import CliRunner

from bluerov_cli.cli import app
from bluerov_cli.config import load_sweep
from bluerov_cli.environment import (
    STREAM_VERSION,
    CurrentModel,
    environment_stream_key,
    scenario_stream_keys,
)
from bluerov_cli.normals import current_normals, noise_normals
from bluerov_cli.studies.sweep import SweepStudy

CONDITIONS = {"current": CurrentModel(1.0, 30.0, 0.1, 30.0), "noise_sigma": (0.001, 0.001, 1e-5),
              "setpoint": (1.0, 1.0, 0.17), "initial_state": (0.0,) * 6, "duration_s": 600.0,
              "dt_s": 0.01, "sample": 3}
# (speed, direction) and (x, y, yaw) of steps 0 and 1: an even and an odd step, so both halves
# of a current block and both yaws of a noise pair.
RECORDED_CURRENT_NORMALS = [[-0.024307558638247944, 1.7630681329543025],
                            [-1.5717413131960203, 2.1756237119649073]]
RECORDED_NOISE_NORMALS = [[0.41443914021883876, 0.2019588308103716, -0.9879105231473132],
                          [-0.047007365200660116, -0.938787033616299, -0.013415625612092141]]


def test_stream_keys_of_three_words_are_numpys_spawned_children():
    """A key (low, high, sample) seeds SeedSequence(seed, spawn_key=key) and its two children,
    whose Philox streams NumPy keys as computed here; keys of other lengths and words past
    2**32 in one call too."""
    keys = [(0, 0, 0), (2**32 - 1, 2**31 - 1, 7), environment_stream_key(**CONDITIONS), (5,),
            (4, 2**32 + 1, 0)]
    for seed in [0, 1, 2**32 + 3, 2**130 + 1]:
        philox_keys = scenario_stream_keys(seed, keys)
        for column, key in enumerate(keys):
            children = np.random.SeedSequence(seed, spawn_key=key).spawn(2)
            for child, sequence in enumerate(children):
                np.testing.assert_array_equal(
                    np.random.Philox(key=philox_keys[child, :, column]).random_raw(8),
                    np.random.Philox(sequence).random_raw(8))


def test_an_integer_key_is_the_one_word_key_of_bluerov_run():
    np.testing.assert_array_equal(scenario_stream_keys(3, [12]), scenario_stream_keys(3, [(12,)]))


def test_the_current_and_noise_streams_of_the_case_are_recorded():
    """The first two steps' normals of sample 0 of the base case's seed (42), recorded once with
    STREAM_VERSION 3: a change of the generator changes every draw and must come with a new
    STREAM_VERSION (and new results)."""
    assert STREAM_VERSION == 3
    current, noise = scenario_stream_keys(42, [0])
    steps = np.array([[0], [1]], dtype=np.uint64)
    np.testing.assert_array_equal(
        np.stack(current_normals(current[0], current[1], steps))[:, :, 0].T,
        RECORDED_CURRENT_NORMALS)
    np.testing.assert_array_equal(np.stack(noise_normals(noise[0], noise[1], steps))[:, :, 0].T,
                                  RECORDED_NOISE_NORMALS)


@pytest.mark.parametrize(("name", "value"), [
    ("current", CurrentModel(1.0, 30.0, 0.15, 30.0)), ("current", CurrentModel(1.0, 30.0, 0.1, 20)),
    ("current", CurrentModel(1.5, 30.0, 0.1, 30.0)), ("current", CurrentModel(1.0, 45.0, 0.1, 30)),
    ("noise_sigma", (0.002, 0.002, 2e-5)), ("setpoint", (1.0, 2.0, 0.17)),
    ("initial_state", (0.0, 0.0, 0.0, 0.1, 0.0, 0.0)), ("duration_s", 60.0), ("dt_s", 0.005),
    ("sample", 4)])
def test_each_condition_and_the_sample_change_the_key(name, value):
    key = environment_stream_key(**CONDITIONS)
    assert environment_stream_key(**{**CONDITIONS, name: value}) != key
    assert all(0 <= word < 2**32 for word in key) and key[1] < 2**31  # 63 bits and the sample


def test_the_key_is_a_fixed_digest_of_the_conditions():
    """Recorded once: a change of the recipe changes every sweep's draws (and must come with a
    new STREAM_KEY_VERSION)."""
    assert environment_stream_key(**CONDITIONS) == (1513129279, 372183439, 3)


PAIRS = """
name = "pairs"
cases = ["cases/1-30-0.1-fx-lv2.toml", "cases/1-30-0.1-tn-lv2.toml",
         "cases/1-30-0.15-fx-lv1.toml", "cases/1-30-0.15-tn-lv1.toml",
         "cases/1-45-0.1-fx-lv1.toml", "cases/1-45-0.1-tn-lv1.toml"]
base_case = "cases/1-30-0.1-fx-lv1.toml"
samples = 3
seed = 5
timeseries = "none"
duration_s = 12.0

[objectives.balanced]
gains = "gains/balanced.toml"
"""


def test_fixed_and_retuned_scenarios_with_unchanged_gains_give_identical_metrics(tmp_path):
    """The lv2 and cv 0.15 cases have the base case's operating point, so re-tuning gives their
    gains back: their fixed and re-tuned scenarios, drawing the same current and noise, give
    the same metrics to the last bit; at 45 deg re-tuning changes the gains and the metrics."""
    import shutil

    configs = tmp_path / "configs"
    shutil.copytree(ROOT / "configs", configs)
    (configs / "pairs.toml").write_text(PAIRS)
    result = CliRunner().invoke(app, ["sweep", str(configs / "pairs.toml"), "--out",
                                      str(tmp_path / "out"), "--quiet"])
    assert result.exit_code == 0, result.output
    metrics = pd.read_csv(tmp_path / "out" / "metrics.csv")
    gains = pd.read_csv(tmp_path / "out" / "gains.csv").set_index(["gains", "axis"])
    numbers = ["rise_time_s", "settling_time_s", "overshoot_pct", "iae", "rms_error_last_100s",
               "max_error_after_settling", "saturation_time_s"]

    def case(name):
        return metrics[metrics["case"] == name].reset_index(drop=True)

    for stem in ("1-30-0.1-{}-lv2", "1-30-0.15-{}-lv1"):
        fixed, tuned = case(stem.format("fx")), case(stem.format("tn"))
        assert len(fixed) == 9 and fixed["gains"].iloc[0] != tuned["gains"].iloc[0]
        pd.testing.assert_frame_equal(gains.loc[fixed["gains"].iloc[0]],
                                      gains.loc[tuned["gains"].iloc[0]].assign(
                                          source=gains.loc[fixed["gains"].iloc[0], "source"]),
                                      check_exact=True)  # the same plant: the same bits
        np.testing.assert_array_equal(tuned[numbers].to_numpy(), fixed[numbers].to_numpy())
        finite = np.isfinite(fixed[numbers].to_numpy())  # not settled within 12 s: NaN both
        assert finite.sum() >= 5 * len(fixed)
        with np.errstate(invalid="ignore"):  # inf - inf where both are infinite
            difference = (tuned[numbers].to_numpy() - fixed[numbers].to_numpy())[finite]
        assert np.all(difference == 0.0)
        assert not fixed[numbers].iloc[0::3].duplicated().any()  # the samples do differ
    moved = (case("1-45-0.1-tn-lv1")[numbers].to_numpy()
             != case("1-45-0.1-fx-lv1")[numbers].to_numpy())
    assert moved.any()


def test_sweep_streams_depend_on_the_environment_not_on_the_position():
    spec = load_sweep(ROOT / "configs" / "sweeps" / "paper.toml")
    items = SweepStudy(spec, Path("unused")).items()
    by_case = {}
    for item in items:
        sc = item.scenario
        by_case.setdefault((sc.name, item.labels["objective"]), []).append(sc)
    balanced = by_case[("1-30-0.1-fx-lv2", "balanced")]
    assert [sc.stream for sc in balanced] == [sc.stream for sc in
                                              by_case[("1-30-0.1-tn-lv2", "balanced")]]
    assert [sc.stream for sc in balanced] == [sc.stream for sc in
                                              by_case[("1-30-0.1-fx-lv2", "rapid")]]
    assert balanced[0].stream != by_case[("1-30-0.1-fx-lv1", "balanced")][0].stream
    assert balanced[0].stream == environment_stream_key(
        current=balanced[0].current, noise_sigma=balanced[0].noise_sigma,
        setpoint=balanced[0].setpoint, initial_state=balanced[0].initial_state,
        duration_s=balanced[0].duration_s, dt_s=balanced[0].dt_s, sample=0)
    assert replace(balanced[0], stream=()).stream_key == (balanced[0].index,)
