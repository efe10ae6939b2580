"""The figures read at a glance: transient panels, thrust against its limits, step marks,
maps that say when they are constant, and the file formats."""

import math
import os
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from conftest import ROOT

from bluerov_cli import cli, plots
from bluerov_cli.plots import parts
from bluerov_cli.simulate import SimulationResult


def first_order(tau, t):
    return 1.0 - np.exp(-t / tau)


def test_step_marks_of_a_first_order_lag_are_its_closed_forms():
    # y = 1 - exp(-t/tau): y reaches a fraction f at -tau ln(1 - f): 10 % at tau ln(10/9),
    # 90 % at tau ln 10, so the 10-90 % rise time is tau ln 9 = 2.197 tau (Ogata, Modern Control
    # Engineering, 5th ed., Section 5-3); the error exp(-t/tau) falls to 2 % of its peak (1, at
    # t = 0) at tau ln 50 = 3.912 tau.
    tau = 2.0
    t = np.linspace(0.0, 40.0, 400001)
    marks = parts.step_marks(t, first_order(tau, t), 1.0, 0.0)
    assert marks["rise_from_s"] == pytest.approx(tau * math.log(10.0 / 9.0), abs=1e-6)
    assert marks["rise_to_s"] == pytest.approx(tau * math.log(10.0), abs=1e-6)
    assert marks["rise_time_s"] == pytest.approx(tau * math.log(9.0), abs=1e-6)
    assert marks["settling_time_s"] == pytest.approx(tau * math.log(50.0), abs=1e-6)
    assert marks["band"] == pytest.approx(0.02)
    assert marks["overshoot_pct"] == 0.0


def test_step_marks_of_an_underdamped_second_order_loop():
    # y = 1 - exp(-zeta wn t) (cos wd t + zeta/sqrt(1 - zeta^2) sin wd t): peak at pi/wd, overshoot
    # exp(-zeta pi / sqrt(1 - zeta^2)) (Ogata, eq. 5-21 and 5-19).
    zeta, wn = 0.3, 2.0
    wd = wn * math.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 30.0, 300001)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2)
                                      * np.sin(wd * t))
    # a step of -2 from 3 to 1: the same shape, mirrored and scaled
    marks = parts.step_marks(t, 3.0 - 2.0 * y, 1.0, 3.0)
    assert marks["peak_s"] == pytest.approx(math.pi / wd, abs=1e-4)
    assert marks["overshoot_pct"] == pytest.approx(
        100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), rel=1e-6)
    assert marks["peak"] == pytest.approx(1.0 - 2.0 * marks["overshoot_pct"] / 100, rel=1e-9)


def test_marks_of_a_run_that_diverged_are_not_measured():
    t = np.linspace(0.0, 10.0, 101)
    y = first_order(1.0, t)
    y[60:] = np.nan
    marks = parts.step_marks(t, y, 1.0, 0.0)
    assert np.isnan(marks["rise_time_s"]) and np.isnan(marks["settling_time_s"])
    assert marks["band"] == pytest.approx(0.02)  # of the finite part
    fig, ax = plt.subplots()
    parts.mark_step([ax], t, y, 1.0, 0.0, transient_s=math.inf)
    assert ax.texts[0].get_text() == "rise –, settling –, overshoot –"
    plt.close(fig)


def test_a_map_is_constant_only_when_its_values_agree_beyond_four_digits():
    assert parts.constant_value([[1.895654, 1.895662], [1.895660, np.nan]]) == \
        pytest.approx(1.89566)
    assert parts.constant_value(np.zeros((3, 4))) == 0.0
    assert parts.constant_value([1.0, 1.01]) is None
    assert parts.constant_value([2.0, 2.0, np.inf]) is None  # '∞' cells are not constant
    assert parts.constant_value([np.nan, np.nan]) is None


def envelope_metrics(yaw_values):
    """Metrics of a 7 speed × 13 heading grid (the shipped envelope's), one sample each."""
    speeds = np.linspace(0.0, 1.5, 7)
    headings = np.arange(0.0, 181.0, 15.0)
    rows = []
    for i, speed in enumerate(speeds):
        for j, heading in enumerate(headings):
            for axis, value in (("surge", speed * (1 + j)), ("yaw", yaw_values(i, j))):
                rows.append({"objective": "balanced", "axis": axis, "unit": "m",
                             "current_speed_mps": speed, "current_heading_deg": heading,
                             "rms_error_last_100s": value})
    return pd.DataFrame(rows)


def test_envelope_says_constant_and_labels_every_other_heading():
    frame = envelope_metrics(lambda i, j: 1.895654 + 8e-6 * ((i + j) % 2))
    fig = plots.plot_envelope(frame)
    surge, yaw = fig.axes[0], fig.axes[1]
    assert "constant: 1.8957" in yaw.get_title()
    assert len(fig.axes) == 4  # two maps and their colour bars
    assert constant_bar_labels(fig.axes[3]) == ["constant\n1.8957 m"]
    assert len(set(np.ma.filled(yaw.collections[0].get_array(), np.nan).ravel())) == 1
    labels = [tick.get_text() for tick in surge.get_xticklabels()]
    assert labels == ["0", "", "30", "", "60", "", "90", "", "120", "", "150", "", "180"]
    assert len(surge.texts) == 7 * 13 and not yaw.texts  # no repeated label on one colour
    plt.close(fig)


def constant_bar_labels(ax) -> list[str]:
    """The tick labels of a colour bar's axes."""
    return [tick.get_text() for tick in ax.yaxis.get_ticklabels()]


def sensitivity_frame(n_bandwidths=13, n_margins=9, time_domain=True):
    """A sensitivity grid of the shipped size (13 bandwidths × 9 phase margins), values of
    the widths the real ones print with (``-18.3``, ``0.454``, ``∞``)."""
    rows = []
    for b in np.geomspace(0.2, 2.0, n_bandwidths):
        for m in np.linspace(30.0, 70.0, n_margins):
            row = {"axis": "surge", "bandwidth_target_rad_s": b, "phase_margin_target_deg": m,
                   "designed": True, "rise_time_s": 1.0 / b, "settling_time_s": 40.0 / b,
                   "overshoot_pct": 70.0 - m / 3, "gain_margin_db": (m - 50.0) * b,
                   "ms": 1.0 + b / 2}
            if time_domain:
                row.update({"td_rise_time_s": 1.1 / b, "td_overshoot_pct": 80.0 - m / 3,
                            "td_settling_time_s": math.inf if b < 0.5 else 45.0 / b})
            rows.append(row)
    return pd.DataFrame(rows)


def drawn_extents(fig, artists):
    renderer = fig.canvas.get_renderer()
    return [a.get_window_extent(renderer) for a in artists if a.get_visible() and a.get_text()]


def assert_no_overlap(boxes, what):
    for k, box in enumerate(boxes):
        others = [o for o in boxes[k + 1:] if box.overlaps(o)]
        assert not others, f"{what}: {box} overlaps {others[0]}"


def assert_readable(fig, maps):
    """Maps side by side within the widest figure, each map's cell labels and tick labels
    clear of one another (their extents as drawn do not overlap)."""
    fig.canvas.draw()
    assert fig.get_size_inches()[0] <= parts.FIGURE_MAX_WIDTH_IN + 1e-9
    for ax in maps:
        assert_no_overlap(drawn_extents(fig, ax.texts), f"cell labels of {ax.get_title()!r}")
        for axis in (ax.xaxis, ax.yaxis):
            assert_no_overlap(drawn_extents(fig, axis.get_ticklabels()), "tick labels")


def test_the_shipped_envelope_wraps_its_maps_into_rows_and_reads():
    """The shipped envelope's 7 speeds × 13 headings, three axes: one map per row (three side
    by side were 23 in wide), every label clear of the next."""
    frame = envelope_metrics(lambda i, j: 0.004 + 0.0013 * i * j)
    sway = frame[frame["axis"] == "surge"].assign(axis="sway")
    frame = pd.concat([frame, sway], ignore_index=True)
    fig = plots.plot_envelope(frame)
    maps = [ax for ax in fig.axes if ax.get_xlabel()]
    assert len(maps) == 3 and len({ax.get_position().y0 for ax in maps}) == 3
    assert_readable(fig, maps)
    assert any(len(t.get_text()) == 6 for ax in maps for t in ax.texts)  # '0.0056' at least
    plt.close(fig)


def test_sensitivity_maps_pair_linear_and_nonlinear_two_by_row_and_read():
    fig = plots.plot_sensitivity_heatmaps(sensitivity_frame())
    maps = [ax for ax in fig.axes if ax.get_xlabel()]
    titles = [ax.get_title().split("\n")[0] for ax in maps]
    assert titles == ["rise time [s]", "nonlinear rise time [s]", "settling time [s]",
                      "nonlinear settling time [s]", "overshoot [%]", "nonlinear overshoot [%]",
                      "gain margin [dB]", "peak sensitivity Ms (linear) [-]"]
    rows = sorted({round(ax.get_position().y0, 6) for ax in maps})
    assert len(rows) == 4  # two maps to a row
    assert_readable(fig, maps)
    plt.close(fig)


def test_a_varying_envelope_has_a_colour_bar():
    fig = plots.plot_envelope(envelope_metrics(lambda i, j: 1.0 + 0.1 * i))
    assert len(fig.axes) == 4 and "constant" not in fig.axes[1].get_title()
    plt.close(fig)


def test_sensitivity_map_of_a_constant_quantity_has_a_colour_bar_that_says_so():
    bandwidths, margins = np.geomspace(0.2, 2.0, 5), np.linspace(30.0, 70.0, 3)
    frame = pd.DataFrame([{"axis": "surge", "bandwidth_target_rad_s": b,
                           "phase_margin_target_deg": m, "designed": True,
                           "rise_time_s": 1.0 / b, "settling_time_s": 4.0 / b,
                           "overshoot_pct": 70.0 - m, "gain_margin_db": -m / 10.0, "ms": 2.0}
                          for b in bandwidths for m in margins])
    fig = plots.plot_sensitivity_heatmaps(frame)
    assert not any("constant" in ax.get_title() for ax in fig.axes)  # the four maps vary
    frame["gain_margin_db"] = -3.25
    fig2 = plots.plot_sensitivity_heatmaps(frame)
    assert "gain margin [dB]\nconstant: -3.25" in [ax.get_title() for ax in fig2.axes]
    assert len(fig2.axes) == len(fig.axes)  # a colour bar each, the constant one saying so
    labels = [constant_bar_labels(ax) for ax in fig2.axes]
    assert labels.count(["constant\n-3.25"]) == 1
    plt.close(fig)
    plt.close(fig2)


@pytest.fixture(scope="module")
def thrust_run(base_case):
    """A run whose surge command passes its limit and whose yaw moment stays far below it."""
    scenario = base_case.scenarios()[0]
    t = np.linspace(0.0, 120.0, 1201)
    command = {"tau_f_surge": 120.0 * np.exp(-t / 5.0), "tau_f_sway": 10.0 * np.sin(t),
               "tau_f_yaw": 0.2 * np.exp(-t / 2.0)}
    data = np.stack([command[name] for name in command], axis=1)[:, :, None]
    return SimulationResult([scenario], t, tuple(command), data, np.array([np.nan]))


def lines_by_label(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def test_thrust_draws_command_and_clipped_thrust_each_axis_on_its_own_scale(thrust_run):
    limits = thrust_run.scenarios[0].vehicle.thrust_limits
    fig = plots.plot_thrust(thrust_run)
    grid = np.array(fig.axes).reshape(3, 2)
    surge = lines_by_label(grid[0, 0])
    assert np.max(surge["command"].get_ydata()) == pytest.approx(120.0)
    assert np.max(surge["applied (clipped)"].get_ydata()) == pytest.approx(limits[0])
    assert "limit" in surge  # within reach: dashed at ±88.3 N
    low, high = grid[2, 0].get_ylim()
    assert high < 0.5 and low > -0.1  # yaw scaled to its 0.2 N m, not to ±17.5 N m
    assert any(f"±{limits[2]:g} N m off scale" in text.get_text() for text in grid[2, 1].texts)
    assert grid[0, 0].get_xlim()[1] <= plots.TRANSIENT_S * 1.05  # the transient panel
    assert grid[0, 1].get_xlim()[1] >= 120.0  # beside the whole record
    plt.close(fig)


def test_a_short_record_shows_its_first_half_as_transient():
    assert parts.transient_length(np.linspace(0.0, 20.0, 5)) == 10.0
    assert parts.transient_length(np.linspace(0.0, 600.0, 5)) == plots.TRANSIENT_S


@pytest.mark.parametrize("figure_format, signature", [("png", b"\x89PNG"), ("svg", b"<?xml"),
                                                      ("pdf", b"%PDF")])
def test_figures_in_each_format_are_the_same_bytes_every_time(tmp_path, thrust_run,
                                                               figure_format, signature):
    written = []
    for name in ("a", "b"):
        written.append(parts.write_all(tmp_path / name, [("thrust", plots.plot_thrust(
            thrust_run))], figure_format))
    (a,), (b,) = written
    assert a.name == f"thrust.{figure_format}"
    assert a.read_bytes().startswith(signature)
    assert a.read_bytes() == b.read_bytes()


def test_unknown_figure_format_is_refused_before_drawing(tmp_path):
    drawn = []

    def figures():
        drawn.append(1)
        yield "x", plt.figure()

    with pytest.raises(ValueError, match="png, svg, pdf"):
        parts.write_all(tmp_path, figures(), "jpg")
    assert drawn == []


def test_command_line_choices_are_the_plots_formats():
    assert tuple(f.value for f in cli.FigureFormat) == plots.FIGURE_FORMATS


def test_tune_step_figures_draw_the_step_from_the_set_point(tmp_path, monkeypatch):
    """With set-point weights the linear step of ``tune``'s figures is ``T_r = C_r P/(1 + L)``,
    the response whose overshoot the tables report (linear_step_metrics), not ``L/(1 + L)``."""
    import control

    from bluerov_cli import plots
    from bluerov_cli.config import load_case, load_gains
    from bluerov_cli.metrics import linear_step_metrics, loop_margins
    from bluerov_cli.tuning import case_plants

    case = load_case(ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml")
    plants = case_plants(case)
    gains = load_gains(ROOT / "configs" / "gains" / "balanced.toml")  # surge b = 0.22
    drawn = {}
    monkeypatch.setattr(plots.tuning, "plot_linear_steps",  # where write_tuning_plots finds it
                        lambda closed, **kw: drawn.update(closed) or plots.plt.figure())
    margins = {a: loop_margins(gains[a].transfer_function() * plants[a]) for a in plants}
    plots.write_tuning_plots(tmp_path, plants, gains, margins, None, title="t")
    t = np.linspace(0.0, 60.0, 60001)
    y = np.squeeze(control.step_response(drawn["surge"], T=t).outputs)
    expected = linear_step_metrics(plants["surge"], gains.surge)["overshoot_pct"]
    assert 100.0 * (y.max() - 1.0) == pytest.approx(expected, abs=0.05)
    one_dof = np.squeeze(control.step_response(control.feedback(
        gains.surge.transfer_function() * plants["surge"], 1), T=t).outputs)
    assert abs(one_dof.max() - y.max()) > 0.01  # the weights change the step: the test can fail


def test_thinning_a_long_record_keeps_its_peaks():
    """A 600 s record at 0.1 s with a one-sample spike: the thinned line keeps the spike and
    the trough, in time order, with about the stated number of points."""
    t = np.arange(6001) * 0.1
    y = np.sin(t / 10.0)
    y[7] = 74.9  # the thrust peak at 0.7 s
    y[4000] = -12.0
    rows = parts.extremes_kept(y, 2000)
    assert np.all(np.diff(rows) > 0) and rows[-1] == len(t) - 1
    assert len(rows) <= 2100
    assert y[rows].max() == 74.9 and y[rows].min() == -12.0
    assert np.array_equal(parts.extremes_kept(y[:100], 2000), np.arange(100))


def test_the_gain_margin_map_is_coloured_by_its_distance_from_0_db(tmp_path):
    """MATLAB's gain margin is signed (negative: a reduction margin): the map's colour is |GM|,
    larger better, and the cells keep the signed value."""
    from typer.testing import CliRunner

    out = tmp_path / "sens"
    result = CliRunner().invoke(cli.app, ["sensitivity", "--axis", "surge", "--bandwidth",
                                          "0.3:2.5:4", "--phase-margin", "40:60:3", "--out",
                                          str(out), "-q"])
    assert result.exit_code == 0, result.output
    frame = pd.read_csv(out / "sensitivity.csv")
    signed = frame["gain_margin_db"].to_numpy(dtype=float)
    assert (signed < 0).any() and (signed > 0).any()  # both kinds: the test can fail
    fig = plots.plot_sensitivity_heatmaps(frame)
    panel = next(ax for ax in fig.axes if ax.get_title().startswith("gain margin"))
    coloured = np.ma.filled(panel.collections[0].get_array(), np.nan).ravel()
    assert np.allclose(np.sort(coloured[np.isfinite(coloured)]),
                       np.sort(np.abs(signed[np.isfinite(signed)])))
    texts = {t.get_text() for t in panel.texts}
    assert any(text.startswith("-") for text in texts)
    plt.close(fig)


def test_linear_steps_start_at_the_step_and_their_marks_leave_the_curve_visible():
    """A first-order lag's step (Ogata's closed forms above): the panel starts at t = 0, not at
    the margin of the whole record (-30 s on a 600 s record), and the box of its marks lies
    below the settled response, not over it."""
    import control

    fig = plots.plot_linear_steps({"surge": control.tf([1.0], [20.0, 1.0])}, t_final=600.0)
    ax = fig.axes[0]
    assert ax.get_xlim()[0] == 0.0
    assert ax.get_xlim()[1] == pytest.approx(2 * 20.0 * math.log(50.0), rel=1e-3)
    fig.canvas.draw()
    box = ax.texts[0].get_window_extent(fig.canvas.get_renderer())
    line = ax.lines[0]
    points = ax.transData.transform(np.column_stack([line.get_xdata(), line.get_ydata()]))
    inside = ((points[:, 0] >= box.x0) & (points[:, 0] <= box.x1)
              & (points[:, 1] >= box.y0) & (points[:, 1] <= box.y1))
    assert not inside.any(), "the marks' box hides the response"
    plt.close(fig)


def test_shares_split_costs_longest_first_each_to_the_least_loaded():
    # Longest-processing-time first (Graham 1969): 0.31 alone, then 0.27 and 0.12 together.
    assert parts.shares([0.31, 0.12, 0.27], 2) == [[0], [1, 2]]
    assert parts.shares([0.31, 0.12, 0.27], 1) == [[0, 1, 2]]
    assert parts.shares([5.0, 4.0, 3.0, 3.0, 3.0], 2) == [[0, 3], [1, 2, 4]]  # 8 | 10
    assert parts.shares([1.0], 3) == [[0], [], []]


@pytest.fixture(scope="module")
def short_run(base_case):
    from bluerov_cli.studies.common import with_options
    from bluerov_cli.studies.run import RunStudy

    return RunStudy(with_options(base_case, duration_s=20.0)).run().simulation


def test_the_shares_of_the_run_figures_are_the_whole_figures_to_the_byte(tmp_path, short_run):
    whole = plots.write_run_plots(tmp_path / "whole", short_run, title="base")
    halves = [plots.write_run_plots(tmp_path / "halves", short_run, title="base",
                                    share=(k, 2)) for k in range(2)]
    assert [path.stem for path in whole] == ["positions", "track", "thrust"]
    assert sorted(path.name for half in halves for path in half) == \
        sorted(path.name for path in whole)
    assert all(halves)  # each process has a figure to draw
    for path in whole:
        assert (tmp_path / "halves" / path.name).read_bytes() == path.read_bytes()


def test_the_shares_of_the_tuning_figures_are_the_whole_figures_to_the_byte(tmp_path,
                                                                             short_run):
    from bluerov_cli.config import load_case, load_gains
    from bluerov_cli.metrics import loop_margins
    from bluerov_cli.tuning import case_plants

    case = load_case(ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml")
    plants = case_plants(case)
    gains = load_gains(ROOT / "configs" / "gains" / "balanced.toml")
    margins = {a: loop_margins(gains[a].transfer_function() * plants[a]) for a in plants}
    arguments = {"plants": plants, "gains": gains, "margins": margins, "trajectory": short_run,
                 "title": "t"}
    whole = plots.write_tuning_plots(tmp_path / "whole", **arguments)
    halves = [plots.write_tuning_plots(tmp_path / "halves", **arguments, share=(k, 2))
              for k in range(2)]
    assert [path.stem for path in whole] == ["bode", "steps", "linear-vs-nonlinear"]
    assert [[path.stem for path in half] for half in halves] == [
        ["bode"], ["steps", "linear-vs-nonlinear"]]
    for path in whole:
        assert (tmp_path / "halves" / path.name).read_bytes() == path.read_bytes()


@pytest.mark.skipif(not hasattr(os, "fork"), reason="figures drawn in two processes need fork")
def test_the_tuning_draw_in_halves_are_drawn_in_two_processes(tmp_path, monkeypatch):
    from bluerov_cli import console

    def draw(folder, function, arguments):
        path = Path(folder) / f"{arguments['share'][0]}.pid"
        path.write_text(str(os.getpid()))
        return [path]

    done = console.draw_in_halves(draw, tmp_path, "write_tuning_plots", {})
    (here,), (fork,) = done.result()
    assert int(here.read_text()) == os.getpid() != int(fork.read_text())


def test_the_shares_of_the_sensitivity_figures_are_the_whole_figures_to_the_byte(tmp_path):
    from bluerov_cli.studies.sensitivity import SensitivityStudy

    result = SensitivityStudy.from_options(bandwidth="0.5:1.5:2", phase_margin="45:65:2").run()
    arguments = {"frame": result.frame, "matrices": result.matrices, "paper": result.paper,
                 "title": "t"}
    whole = plots.write_sensitivity_plots(tmp_path / "whole", **arguments)
    halves = [plots.write_sensitivity_plots(tmp_path / "halves", **arguments, share=(k, 2))
              for k in range(2)]
    assert len(whole) == 6 and all(halves)
    assert sorted(path.name for half in halves for path in half) == \
        sorted(path.name for path in whole)
    for path in whole:
        assert (tmp_path / "halves" / path.name).read_bytes() == path.read_bytes()


def test_a_diverged_run_s_figures_draw_without_warnings(tmp_path):
    """A scenario that diverged is NaN from then on: its figures draw what there is, and
    NumPy's warnings of medians over NaN alone do not reach the user's terminal."""
    import warnings

    from bluerov_cli import config, drawing
    from bluerov_cli.simulate import simulate

    text = (ROOT / "configs" / "gains" / "paper-balanced.toml").read_text()
    assert "kd = 21.157" in text
    (tmp_path / "g.toml").write_text(text.replace("kd = 21.157", "kd = 1e308"))
    case = config.load_case(ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml").with_overrides(
        gains=config.load_gains(tmp_path / "g.toml"), duration_s=5.0, samples=2)
    result = simulate(case.scenarios())
    assert np.isnan(result.signal("x")).all(axis=1).any()  # every sample NaN at some time
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        paths = drawing.draw_figures(tmp_path / "plots", "write_run_plots",
                                     {"result": result, "title": "diverged"})
    assert [str(w.message) for w in caught] == []
    assert sorted(p.name for p in paths) == ["positions.png", "thrust.png", "track.png"]


def test_quiet_drawing_keeps_only_the_notes_that_are_no_news():
    """An unlabelled panel's empty legend warns outside quiet_drawing, not in it; any other
    warning still shows."""
    import warnings

    from bluerov_cli.drawing import quiet_drawing

    fig, ax = plt.subplots()
    ax.plot([0.0, 1.0])
    with warnings.catch_warnings(record=True) as outside:
        warnings.simplefilter("always")
        ax.legend()
        with quiet_drawing():
            ax.legend()
            np.nanmedian(np.full((2, 2), np.nan), axis=1)
            warnings.warn("something else", UserWarning, stacklevel=1)
    plt.close(fig)
    assert [str(w.message) for w in outside][0].startswith("No artists with labels found")
    assert [str(w.message) for w in outside][1:] == ["something else"]
