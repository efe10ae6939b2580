"""The metric registry: every consumer reads it, and its values keep their units."""

from dataclasses import replace

import numpy as np
import pytest
from conftest import ROOT

from bluerov_cli import AXES
from bluerov_cli.config import load_case
from bluerov_cli.errors import ConfigError
from bluerov_cli.metric_registry import (
    BY_COLUMN,
    METRICS,
    RUN_COLUMNS,
    SUMMARY_METRICS,
    AxisRecord,
    MetricSettings,
    axis_metrics,
)
from bluerov_cli.metrics import band_settling_time, final_window_s, mean_after, percentile_after
from bluerov_cli.simulate import simulate
from bluerov_cli.sweep import summary_frame
from bluerov_cli.tables import metrics_frame


@pytest.fixture(scope="module")
def short_run(base_case):
    """Two noisy samples of the base case, 30 s."""
    scenarios = [replace(sc, duration_s=30.0) for sc in base_case.scenarios()]
    scenarios += [replace(scenarios[0], index=1, sample=1)]
    return simulate(scenarios)


def test_axis_metrics_has_one_key_per_registered_metric(short_run):
    per_axis = short_run.axis_metrics()
    assert list(per_axis) == list(AXES)
    for values in per_axis.values():
        assert list(values) == [m.key for m in METRICS]
        assert all(v.shape == (2,) for v in values.values())


def test_metrics_frame_columns_and_units_come_from_the_registry(short_run):
    frame = metrics_frame(short_run)
    columns = list(frame.columns)
    start = columns.index("unit") + 1
    assert columns[start:start + len(METRICS)] == [m.column for m in METRICS]
    per_axis = short_run.axis_metrics()
    for axis in AXES:
        rows = frame[frame["axis"] == axis]
        for m in METRICS:
            raw = per_axis[axis][m.key]
            # Heading errors go to degrees, times and percentages stay as they are.
            factor = 180.0 / np.pi if axis == "yaw" and m.kind in ("error", "error_time") else 1.0
            np.testing.assert_allclose(rows[m.column].to_numpy(), raw * factor, rtol=1e-15)
    assert BY_COLUMN["iae"].unit("yaw") == "deg s"
    assert BY_COLUMN["rms_error_last_100s"].unit("sway") == "m"
    assert BY_COLUMN["overshoot_pct"].unit("yaw") == "%"


def test_summary_and_run_table_list_registered_columns(short_run):
    summary = summary_frame(metrics_frame(short_run))
    stats = [c for c in summary.columns if c.endswith(("_mean", "_std", "_p5", "_p95"))]
    assert stats == [f"{name}_{s}" for name in SUMMARY_METRICS
                     for s in ("mean", "std", "p5", "p95")]
    assert set(RUN_COLUMNS) <= set(BY_COLUMN)
    assert RUN_COLUMNS["rms_error_last_100s"] == "RMS final window"


# --- Closed forms -------------------------------------------------------------------------------


def test_band_settling_time_of_a_ramp_and_of_an_exponential():
    """A ramp to 1 over 10 s: |e| = 1 - t/10 leaves a band b at 10 (1 - b), exactly (linear
    interpolation is exact on a linear error). A first-order step 1 - exp(-t/tau): |e| =
    exp(-t/tau) stays below b from tau ln(1/b) on (MATLAB stepinfo: 3.912 tau for the 2 % band),
    within the interpolation error of a fine grid."""
    t = np.linspace(0.0, 20.0, 2001)
    ramp = np.minimum(t / 10.0, 1.0)
    tau = 2.0
    first_order = 1.0 - np.exp(-t / tau)
    y = np.column_stack([ramp, ramp, first_order])
    band = np.array([0.05, 0.2, 0.02])
    ts = band_settling_time(t, y, np.ones(3), band)
    np.testing.assert_allclose(ts[:2], [9.5, 8.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ts[2], tau * np.log(1 / 0.02), rtol=1e-4)
    # Never inside: inf; no band: NaN.
    assert band_settling_time(t, y[:, :1], np.array([2.0]), np.array([0.5]))[0] == np.inf
    assert np.isnan(band_settling_time(t, y[:, :1], np.ones(1), np.zeros(1))[0])


def test_percentile_and_mean_after_the_transient():
    """A radius that grows linearly from 0 to 1 over the window: its p95 is 0.95 exactly
    (NumPy's linear interpolation between order statistics of evenly spaced values); a circle of
    radius R: p95 R; the mean of |sin| over whole periods is 2/pi."""
    t = np.linspace(0.0, 200.0, 2001)  # 0.1 s
    start = 100.0
    after = t >= start
    ramp = np.where(after, (t - start) / 100.0, 5.0)  # large before the window: must not count
    radius = 0.3 * np.ones_like(t)
    values = np.column_stack([ramp, radius])
    np.testing.assert_allclose(percentile_after(t, values, np.full(2, start)), [0.95, 0.3],
                               atol=1e-12)
    sine = np.abs(np.sin(2 * np.pi * t / 10.0))
    np.testing.assert_allclose(mean_after(t, sine[:, None], np.array([start])), 2 / np.pi,
                               rtol=2e-3)
    # Each column its own window (from 150 s the ramp runs from 0.5 to 1: p95 0.975); a window
    # past the end is empty (NaN).
    starts = np.array([start, 150.0, 500.0])
    three = percentile_after(t, np.column_stack([ramp, ramp, ramp]), starts)
    np.testing.assert_allclose(three[:2], [0.95, 0.975], atol=1e-12)
    assert np.isnan(three[2])


def test_station_keeping_figures_do_not_depend_on_the_batch():
    """A column's value is the same, to the bit, alone or among others with other windows."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 60.0, 601)
    values = np.abs(rng.normal(size=(t.size, 7)))
    starts = np.array([0.0, 10.0, 10.0, 40.0, np.nan, 10.0, 0.0])
    for statistic in (percentile_after, mean_after):
        batch = statistic(t, values, starts)
        alone = [statistic(t, values[:, [c]], starts[[c]])[0] for c in range(7)]
        np.testing.assert_array_equal(batch, alone)
        assert np.isnan(batch[4])


def test_final_window_is_100_s_or_the_last_third():
    assert final_window_s(np.array([0.0, 600.0])) == 100.0
    assert final_window_s(np.array([0.0, 300.0])) == 100.0
    assert final_window_s(np.array([0.0, 120.0])) == pytest.approx(40.0)


def test_station_keeping_of_a_vehicle_on_a_circle(base_case):
    """Errors that trace a circle of radius R about the set-point after 50 s: p95 radius R on
    the surge row, NaN elsewhere; the heading's p95 equals NumPy's on the same samples; the mean
    |thrust| of a constant command is the command, of a command beyond the limit the limit."""
    sc = replace(base_case.scenarios()[0], metrics=MetricSettings(transient_s=50.0))
    t = np.linspace(0.0, 200.0, 2001)
    radius, period = 0.25, 20.0
    phase = 2 * np.pi * t / period
    ex, ey = radius * np.cos(phase), radius * np.sin(phase)
    ex[t < 50.0] = 3.0  # the transient: must not count
    target = np.array(sc.target)
    limits = np.array(sc.vehicle.thrust_limits)
    records = {}
    commands = (5.0, -2 * limits[1], 0.5)
    for i, (axis, error) in enumerate(zip(AXES, (ex, ey, 0.01 * ey))):
        records[axis] = AxisRecord(t=t, y=(target[i] + error)[:, None], target=target[i:i + 1],
                                   initial=np.zeros(1), command=np.full((t.size, 1), commands[i]),
                                   limit=limits[i:i + 1], band=np.array([0.1]),
                                   transient_s=np.array([50.0]))
    out = axis_metrics(records)
    np.testing.assert_allclose(out["surge"]["p95_radius_after_transient_m"], radius, rtol=1e-12)
    assert np.isnan(out["sway"]["p95_radius_after_transient_m"]).all()
    inside = t >= 50.0
    np.testing.assert_allclose(out["yaw"]["p95_error_after_transient"],
                               np.percentile(np.abs(0.01 * ey[inside]), 95), rtol=1e-12)
    np.testing.assert_allclose([out[a]["mean_abs_thrust_after_transient"][0] for a in AXES],
                               [5.0, limits[1], 0.5], rtol=1e-15)
    assert out["surge"]["station_keeping_from_s"][0] == 50.0


def test_a_heading_a_whole_turn_away_is_on_its_set_point():
    """A heading step of 0.2 rad that overshoots by a whole turn and settles 2 pi above the
    target, with a small wobble e(t): its holding errors are those of e alone (wrapped, as the
    controller's), and the step metrics see the turn (not settled, overshoot beyond 100 %); the
    same trajectory without the turn gives the same holding errors (to the rounding of adding
    and taking away 2 pi)."""
    t = np.linspace(0.0, 400.0, 4001)
    target = 0.2
    wobble = 0.003 * np.sin(2 * np.pi * t / 37.0)
    settled = np.where(t < 20.0, target * t / 20.0, target) + wobble
    turned = settled + np.where(t < 40.0, 2 * np.pi * np.clip((t - 20.0) / 20.0, 0.0, 1.0),
                                2 * np.pi)

    def metrics(y):
        record = AxisRecord(t=t, y=y[:, None], target=np.array([target]), initial=np.zeros(1),
                            command=np.zeros((t.size, 1)), limit=np.ones(1),
                            band=np.array([0.004]), transient_s=np.array([100.0]), angle=True)
        return axis_metrics({"yaw": record})["yaw"]

    plain, spun = metrics(settled), metrics(turned)
    tail = t >= 300.0
    np.testing.assert_allclose(spun["rms_error_tail"], np.sqrt(np.mean(wobble[tail] ** 2)),
                               rtol=1e-12)
    for key in ("rms_error_tail", "p95_error_after_transient"):
        assert spun[key][0] < 0.004
        np.testing.assert_allclose(spun[key], plain[key], rtol=1e-12)
    wrapped = np.abs(np.angle(np.exp(1j * (turned - target))))
    np.testing.assert_allclose(spun["iae"], np.trapezoid(wrapped, t), rtol=1e-12)
    assert spun["iae"][0] < 0.2 * np.trapezoid(np.abs(turned - target), t)
    assert np.isinf(spun["settling_time_s"][0]) and np.isinf(spun["settling_time_band_s"][0])
    assert spun["overshoot_pct"][0] > 100.0
    # the largest error after settling starts at the step's settling time: none for the turn
    assert np.isnan(spun["max_error_after_settling"][0])
    assert np.isfinite(plain["settling_time_s"][0]) and plain["max_error_after_settling"][0] < 0.004


def test_case_metrics_table_sets_the_band_and_reaches_the_csv(base_case, short_run):
    """An absolute band of 5 cm / 1 deg: the band settling time is the last exit from it,
    computed independently from the trajectory; the yaw band is taken in degrees."""
    metrics = MetricSettings(settling_band_m=0.05, settling_band_deg=1.0)
    scenarios = [replace(sc, metrics=metrics) for sc in short_run.scenarios]
    result = replace(short_run, scenarios=scenarios)
    frame = metrics_frame(result)
    for i, (axis, signal, band) in enumerate(zip(AXES, ("x", "y", "psi"),
                                                 (0.05, 0.05, np.radians(1.0)))):
        y = result.signal(signal)
        target = np.array([sc.target[i] for sc in scenarios])
        expected = band_settling_time(result.time_s, y, target, np.full(2, band))
        np.testing.assert_array_equal(frame.loc[frame["axis"] == axis,
                                                "settling_time_band_s"].to_numpy(), expected)
    assert (frame["rms_window_s"] == 10.0).all()  # a 30 s run: its last third
    assert (frame["station_keeping_from_s"] == 20.0).all()


def test_metrics_table_of_a_case_file(tmp_path):
    """``[metrics]`` reaches the scenarios and the manifest's copy of the case; a typo or a
    band fraction outside (0, 1) is refused with the file and key."""
    case_file = ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"
    text = case_file.read_text().replace('"../', f'"{case_file.parent.parent}/')
    path = tmp_path / "case.toml"
    path.write_text(text + "\n[metrics]\nsettling_band_m = 0.1\ntransient_s = 60.0\n")
    case = load_case(path)
    assert case.metrics == MetricSettings(settling_band_m=0.1, transient_s=60.0)
    assert case.scenarios()[0].metrics == case.metrics
    assert case.to_dict()["metrics"] == {"settling_band_fraction": 0.02,
                                         "settling_band_m": 0.1, "transient_s": 60.0}
    assert case.scenarios()[0].metrics.band("yaw", np.radians(10.0)) == \
        pytest.approx(0.02 * np.radians(10.0))
    for bad, key in (("settling_band = 0.1", "metrics.settling_band"),
                     ("settling_band_fraction = 1.5", "metrics.settling_band_fraction")):
        path.write_text(text + f"\n[metrics]\n{bad}\n")
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            load_case(path)
