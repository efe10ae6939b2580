"""The figures of ``bluerov sweep`` and of the report's sweeps: step metrics per case, the
cases' time series, fixed against tuned gains, Monte Carlo bands, the envelope map."""

from __future__ import annotations

import math
from functools import partial

import matplotlib.pyplot as plt
import numpy as np

from bluerov_cli.plots.parts import (
    CONSTANT_COLOURS,
    MAP_LABEL_PT,
    SERIES,
    TRANSIENT_S,
    category_ticks,
    cell_text,
    constant_norm,
    constant_panel,
    constant_value,
    facet_grid,
    finish_time_grid,
    fixed_margins,
    label_time_columns,
    text_colour,
    time_grid,
    time_pair,
    transient_length,
    write_share,
)

STEP_PANELS = (("rise_time_s", "rise time [s]"), ("settling_time_s", "settling time [s]"),
               ("overshoot_pct", "overshoot [%]"), ("gain_margin_db", "gain margin [dB]"))


def plot_case_step_metrics(metrics, objective: str, *, axes=None, title=None):
    """Step-response metrics per case for one objective (the paper's Figures 14-15).

    Bars: the linear step response of each case's gains on its own linearised plant (what the
    paper plots); dots: the same metric from the nonlinear run (median over samples), which the
    paper does not show. Non-finite values (unstable, never settled) are marked with a cross at
    the top of the panel: in the bar's colour for the linear model, black for the nonlinear run.
    """
    frame = metrics[metrics["objective"] == objective]
    cases = list(dict.fromkeys(frame["case"]))
    axes_names = [a for a in ("surge", "sway", "yaw") if a in set(frame["axis"])]
    if axes is None:
        fig, grid = plt.subplots(2, 2, figsize=(13, 8.5))
        panels = grid.ravel()
    else:
        panels = np.ravel(axes)
        fig = panels[0].figure
    width = 0.8 / max(len(axes_names), 1)
    x = np.arange(len(cases))
    for ax, (metric, label) in zip(panels, STEP_PANELS):
        top = 0.0
        for k, axis in enumerate(axes_names):
            rows = frame[frame["axis"] == axis].groupby("case", sort=False)
            linear = rows[f"linear_{metric}"].first().reindex(cases).to_numpy(dtype=float)
            finite = np.where(np.isfinite(linear), linear, np.nan)
            top = max(top, np.nanmax(np.r_[finite, 0.0]))
            ax.bar(x + (k - (len(axes_names) - 1) / 2) * width, np.nan_to_num(finite), width,
                   color=f"C{k}", label=f"{axis} (linear)")
            bad = ~np.isfinite(linear)
            if bad.any():
                ax.plot(x[bad] + (k - (len(axes_names) - 1) / 2) * width,
                        np.full(bad.sum(), 1.0), "x", color=f"C{k}", ms=9, mew=2,
                        transform=ax.get_xaxis_transform())
            if metric in frame:
                nonlinear = rows[metric].median().reindex(cases).to_numpy(dtype=float)
                shown = np.where(np.isfinite(nonlinear), nonlinear, np.nan)
                ax.plot(x + (k - (len(axes_names) - 1) / 2) * width, shown, "o", color="k",
                        ms=4, label="nonlinear run" if k == 0 else None)
                never = ~np.isfinite(nonlinear) & ~np.isnan(nonlinear)  # inf: never settled
                if never.any():
                    ax.plot(x[never] + (k - (len(axes_names) - 1) / 2) * width,
                            np.full(never.sum(), 0.96), "x", color="k", ms=6, mew=1.5,
                            transform=ax.get_xaxis_transform(),
                            label="nonlinear: never" if k == 0 else None)
        ax.set_xticks(x, cases, rotation=35, ha="right", fontsize=8)
        ax.set_ylabel(label)
    panels[0].legend(fontsize=8, loc="best")
    fig.suptitle(title or f"{objective}: step-response metrics per case "
                 "(bars linear, dots nonlinear; x at the top = unstable or never settled)")
    fig.tight_layout()
    return fig


INDISTINGUISHABLE = 0.005
"""Two curves of a panel whose largest difference is at most this share of the panel's range
(about a line width) are drawn once, and labelled with every case they stand for."""
CONTROLLER_STYLES = ({"color": "C0", "ls": "-", "lw": 1.3},
                     {"color": "C3", "ls": "--", "lw": 1.3})
"""The two controllers of a comparison (balanced / rapid, fixed / re-tuned): contrasting colour
and dash, readable in grey print."""


def identical_groups(curves: dict) -> list[list[str]]:
    """Names of curves (``{name: values}``) grouped when indistinguishable
    (:data:`INDISTINGUISHABLE`), in the order given; curves of different lengths never are."""
    names = list(curves)
    if not names:
        return []
    stacked = np.concatenate([np.asarray(curves[n], dtype=float).ravel() for n in names])
    finite = stacked[np.isfinite(stacked)]
    scale = float(np.ptp(finite)) if finite.size else 0.0
    groups: list[list[str]] = []
    for name in names:
        for group in groups:
            a, b = np.asarray(curves[group[0]], dtype=float), np.asarray(curves[name], dtype=float)
            if a.shape == b.shape and np.allclose(a, b, rtol=0.0, atol=INDISTINGUISHABLE * scale,
                                                  equal_nan=True):
                group.append(name)
                break
        else:
            groups.append([name])
    return groups


def _group_label(group, total) -> str:
    if len(group) == 1:
        return group[0]
    if len(group) == total:
        return f"all {total} cases (indistinguishable)"
    return " = ".join(group)


def plot_case_series(series, variable: str, objectives, *, transient_s=TRANSIENT_S, axes=None,
                     title=None):
    """One variable of every case (first sample), a row per objective (Figures 16-18): the
    transient beside the whole record; curves that cannot be told apart drawn once."""
    if axes is None:
        fig, grid = plt.subplots(len(objectives), 2, figsize=(13, 2.6 * len(objectives) + 0.9),
                                 squeeze=False, sharex="col")
    else:
        grid = np.asarray(axes).reshape(len(objectives), 2)
        fig = grid[0, 0].figure
    for row, objective in enumerate(objectives):
        frame = series[(series["objective"] == objective) & (series["sample"] == 0)]
        by_case = {case: rows for case, rows in frame.groupby("case", sort=False)}
        groups = identical_groups({c: r[variable].to_numpy() for c, r in by_case.items()})
        for k, group in enumerate(groups):
            rows = by_case[group[0]]
            time_pair(grid[row], rows["time_s"].to_numpy(), rows[variable].to_numpy(),
                       transient_s=transient_s, color=f"C{k % 10}", lw=1.0,
                       label=_group_label(group, len(by_case)))
        grid[row, 0].set_ylabel(f"{objective}\n{SERIES.get(variable, variable)}", fontsize=9)
        grid[row, 0].legend(fontsize=6, ncol=3, loc="best")
    label_time_columns(grid, transient_s)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def tuned_pairs(cases) -> list[tuple[str, str]]:
    """``(fixed, tuned)`` case names that differ only by ``-fx-`` / ``-tn-``."""
    names = set(cases)
    return [(c.replace("-tn-", "-fx-"), c) for c in cases
            if "-tn-" in c and c.replace("-tn-", "-fx-") in names]


def shared_pair_variables(series, objective: str) -> list[str]:
    """The recorded variables (columns of :data:`~bluerov_cli.plots.parts.SERIES`) that every
    fixed/re-tuned pair of an objective draws as one indistinguishable curve (e.g. heading,
    when no pair re-tunes yaw): Figures 19-21 draw them in the first row only."""
    frame = series[(series["objective"] == objective) & (series["sample"] == 0)]
    by_case = {name: rows for name, rows in frame.groupby("case", sort=False)}
    names = [n for pair in tuned_pairs(list(by_case)) for n in pair]
    if not names:
        return []
    return [variable for variable in SERIES
            if len(identical_groups({n: by_case[n][variable].to_numpy() for n in names})) == 1]


def plot_fixed_vs_tuned(series, objective: str, *, transient_s=TRANSIENT_S, axes=None,
                        title=None):
    """Fixed against re-tuned gains (Figures 19-21): a row per case pair, x, y and heading, each
    as its transient beside the whole record; fixed solid, re-tuned dashed, and one line when
    the two cannot be told apart, and in the first row only when every pair draws the same."""
    frame = series[(series["objective"] == objective) & (series["sample"] == 0)]
    pairs = tuned_pairs(list(dict.fromkeys(frame["case"]))) or [(None, None)]
    columns = 2 * len(SERIES)
    if axes is None:
        fig, grid = plt.subplots(len(pairs), columns, figsize=(19, 2.5 * len(pairs) + 0.9),
                                 squeeze=False, sharex="col")
    else:
        grid = np.asarray(axes).reshape(len(pairs), columns)
        fig = grid[0, 0].figure
    shared = shared_pair_variables(series, objective)
    for row, (fixed, tuned) in enumerate(pairs):
        runs = {name: frame[frame["case"] == name] for name in (fixed, tuned)}
        for col, variable in enumerate(SERIES):
            pair_axes = grid[row, 2 * col:2 * col + 2]
            if row > 0 and variable in shared and len(pairs) > 1:
                for ax in pair_axes:
                    ax.axis("off")
                pair_axes[0].text(0.5, 0.5, "as in the first row:\nevery pair draws the same "
                                  "curve", transform=pair_axes[0].transAxes, ha="center",
                                  va="center", fontsize=8, color="0.35")
                continue
            groups = identical_groups({n: r[variable].to_numpy() for n, r in runs.items()})
            for style, (name, word) in zip(CONTROLLER_STYLES, ((fixed, "fixed"),
                                                               (tuned, "re-tuned"))):
                if len(groups) == 1 and name == tuned:
                    continue
                rows = runs[name]
                label = (f"fixed = re-tuned: {fixed}, {tuned}" if len(groups) == 1
                         else f"{word}: {name}")
                time_pair(pair_axes, rows["time_s"].to_numpy(), rows[variable].to_numpy(),
                           transient_s=transient_s, label=label, **style)
            pair_axes[0].set_ylabel(SERIES[variable], fontsize=9)
            if variable in shared and len(pairs) > 1:  # the panels below it are empty
                for ax in pair_axes:
                    ax.tick_params(labelbottom=True)
                    ax.set_xlabel("time [s]")
            if col == 0 or len(groups) == 1:
                pair_axes[0].legend(fontsize=6, loc="best")
            if row == 0:
                pair_axes[0].set_title(f"first {transient_s:g} s", fontsize=9)
                pair_axes[1].set_title("whole record", fontsize=9)
    for ax in grid[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title or f"{objective}: fixed (solid) vs re-tuned (dashed) gains")
    fig.tight_layout()
    return fig


def plot_monte_carlo(series, case: str, objective: str, *, axes=None, title=None,
                     transient_s=TRANSIENT_S):
    """Median and 5-95 % band over the samples of one case, x, y and heading, the transient
    beside the whole record."""
    frame = series[(series["case"] == case) & (series["objective"] == objective)]
    fig, grid = time_grid(axes, len(SERIES))
    t = np.unique(frame["time_s"].to_numpy(dtype=float))
    transient_s = transient_length(t, transient_s)
    for row, variable in enumerate(SERIES):
        table = frame.pivot_table(index="time_s", columns="sample", values=variable)
        time_pair(grid[row], table.index.to_numpy(), table.to_numpy(), transient_s=transient_s,
                   color="C0", label=variable if row == 0 else None)
        grid[row, 0].set_ylabel(SERIES[variable])
    return finish_time_grid(
        fig, grid, title or f"{case}, {objective}: {frame['sample'].nunique()} samples",
        transient_s)


ENVELOPE_CELL_IN = (0.55, 0.36)
"""Width and height of a cell of the envelope map [in]: room for its six-character label at
:data:`~bluerov_cli.plots.parts.MAP_LABEL_PT`."""

def plot_envelope(metrics, metric: str = "rms_error_last_100s", *, objective=None, axes=None,
                  title=None):
    """Median of a metric over current speed × heading, one map per axis, wrapped into rows
    (:func:`~bluerov_cli.plots.parts.facet_grid`); a map whose values are all the same is
    drawn in one colour and its title and colour bar say so."""
    frame = metrics if objective is None else metrics[metrics["objective"] == objective]
    axes_names = [a for a in ("surge", "sway", "yaw") if a in set(frame["axis"])]
    tables = {axis: frame[frame["axis"] == axis].pivot_table(
        index="current_speed_mps", columns="current_heading_deg", values=metric,
        aggfunc="median") for axis in axes_names}
    columns = max((t.shape[1] for t in tables.values()), default=1)
    rows = max((t.shape[0] for t in tables.values()), default=1)
    if axes is None:
        cell_width, cell_height = ENVELOPE_CELL_IN
        fig, panels = facet_grid(len(axes_names), max(4.6, cell_width * columns + 2.6),
                                 max(3.2, cell_height * rows + 1.5))
    else:
        panels = np.ravel(axes)
        fig = panels[0].figure
    for ax, axis in zip(panels, axes_names):
        table = tables[axis]
        values = table.to_numpy(dtype=float)
        unit = frame.loc[frame["axis"] == axis, "unit"].iloc[0] if "unit" in frame else ""
        constant = constant_value(values)
        colours, norm = plt.get_cmap("viridis").with_extremes(bad="0.85"), None
        if constant is not None:  # one colour: the value itself where there is one
            values = np.where(np.isnan(values), np.nan, constant)
            colours, norm = CONSTANT_COLOURS, constant_norm(constant)
        mesh = ax.pcolormesh(np.arange(table.shape[1] + 1), np.arange(table.shape[0] + 1),
                             np.ma.masked_invalid(values), cmap=colours, norm=norm,
                             shading="flat")
        category_ticks(ax.xaxis, table.columns)
        category_ticks(ax.yaxis, table.index)
        ax.set_xlabel("current heading [deg]")
        ax.set_ylabel("current speed [m/s]")
        ax.grid(False)
        if constant is not None:
            constant_panel(ax, axis, constant, unit)
            continue
        colorbar = fig.colorbar(mesh, ax=ax, label=f"{metric} [{unit}]", pad=0.02)
        colorbar.formatter.set_useOffset(False)  # values, not offsets from one
        ax.set_title(axis)
        for (r, c), v in np.ndenumerate(values):
            ax.text(c + 0.5, r + 0.5, cell_text(v), ha="center", va="center",
                    fontsize=MAP_LABEL_PT,
                    color=text_colour(colours(mesh.norm(v))) if np.isfinite(v) else "k")
    fig.suptitle(title or f"median {metric} over speed × heading"
                 + (f" ({objective})" if objective else ""))
    if axes is None:  # 300 cell labels: a tight layout would cost a whole extra draw
        fixed_margins(fig, left=0.8, right=0.2, top=0.85, bottom=0.6, hspace=0.55,
                      wspace=0.45)
    return fig


def write_sweep_plots(folder, metrics, series=None, *, figure_format="png",
                      share=(0, 1)) -> list:
    """Every figure a sweep's ``metrics`` and time ``series`` (None: not kept) support;
    returns the paths written. ``share`` ``(k, n)`` draws the ``k``-th of ``n`` shares
    (:func:`~bluerov_cli.plots.parts.write_share`)."""
    return write_share(folder, _sweep_figures(metrics, series), share, figure_format)


def _sweep_figures(metrics, series) -> dict:
    """``{stem: function drawing the figure}`` of every figure of a sweep."""
    from bluerov_cli.tables import current_grid  # lazy: pandas, not for the figures of a run

    objectives = list(dict.fromkeys(metrics["objective"]))
    grid_sweep = current_grid(metrics)
    draw = {}
    for objective in objectives:
        if grid_sweep:
            draw[f"envelope-{objective}"] = partial(plot_envelope, metrics, objective=objective)
        else:
            draw[f"step-metrics-{objective}"] = partial(plot_case_step_metrics, metrics,
                                                        objective)
    if series is None or grid_sweep:
        return draw
    for variable in SERIES:
        draw[f"cases-{variable.split('_')[0]}"] = partial(
            plot_case_series, series, variable, objectives,
            title=f"{SERIES[variable]} of every case")
    if tuned_pairs(list(dict.fromkeys(series["case"]))):
        for objective in objectives:
            draw[f"fixed-vs-tuned-{objective}"] = partial(plot_fixed_vs_tuned, series, objective)
    if series["sample"].nunique() > 1:
        for (case, objective), _ in series.groupby(["case", "objective"], sort=False):
            draw[f"monte-carlo-{case}-{objective}"] = partial(plot_monte_carlo, series, case,
                                                              objective)
    return draw




VARIABLE_AXES = {"x_m": "surge", "y_m": "sway", "psi_deg": "yaw"}
"""The loop each recorded variable belongs to."""


def plot_objectives_series(series, case: str, families, *, setpoint=None, marks=None,
                           transient_s=TRANSIENT_S, axes=None, title=None):
    """x, y and heading of one case, balanced against rapid for each gain family (Figure 8).

    Per family two columns: the transient (first ``transient_s`` seconds), with the rise time
    (triangle) and settling time (dotted line) of each run marked, beside the whole record.

    Parameters
    ----------
    series : pandas.DataFrame
        A sweep's ``timeseries.csv`` (first sample of each case and objective is drawn).
    case : str
    families : sequence of (str, sequence of str)
        ``(title, objectives)``: the paper's gains first, ours beside; the objectives of a
        family in :data:`CONTROLLER_STYLES`.
    setpoint : tuple of float, optional
        (x [m], y [m], heading [deg]), drawn thin black.
    marks : dict, optional
        ``{(objective, axis): (rise [s], settling [s])}``; non-finite times are not drawn.
    transient_s : float
        Length of the transient [s].
    axes : array of matplotlib Axes, shape (3, 2 * len(families)), optional
    """
    columns = 2 * len(families)
    if axes is None:
        fig, grid = plt.subplots(len(SERIES), columns, figsize=(5.0 * columns, 7.8),
                                 squeeze=False, sharex="col")
    else:
        grid = np.asarray(axes).reshape(len(SERIES), columns)
        fig = grid[0, 0].figure
    frame = series[(series["case"] == case) & (series["sample"] == 0)]
    marks = marks or {}
    for f, (family, objectives) in enumerate(families):
        for row, variable in enumerate(SERIES):
            pair_axes = grid[row, 2 * f:2 * f + 2]
            for style, objective in zip(CONTROLLER_STYLES, objectives):
                rows = frame[frame["objective"] == objective]
                t, values = rows["time_s"].to_numpy(), rows[variable].to_numpy()
                time_pair(pair_axes, t, values, transient_s=transient_s, label=objective,
                           **style)
                rise, settling = marks.get((objective, VARIABLE_AXES[variable]),
                                           (math.nan, math.nan))
                if math.isfinite(rise) and rise <= transient_s and t.size:
                    pair_axes[0].plot([rise], [np.interp(rise, t, values)], "^",
                                      color=style["color"], ms=7)
                if math.isfinite(settling):
                    for ax in pair_axes if settling <= transient_s else pair_axes[1:]:
                        ax.axvline(settling, color=style["color"], ls=":", lw=1.1)
            if setpoint is not None:
                for ax in pair_axes:
                    ax.axhline(setpoint[row], color="k", lw=0.6)
            pair_axes[0].set_ylabel(SERIES[variable])
        grid[0, 2 * f].set_title(f"{family}: first {transient_s:g} s", fontsize=9)
        grid[0, 2 * f + 1].set_title(f"{family}: whole record", fontsize=9)
        grid[0, 2 * f].plot([], [], "^", color="0.3", label="rise time")
        grid[0, 2 * f].plot([], [], ":", color="0.3", label="settling time")
        grid[0, 2 * f].legend(fontsize=7, loc="lower right")
    for ax in grid[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title or f"{case}: balanced vs rapid")
    fig.tight_layout()
    return fig


# --- sensitivity study (paper Sections 6.2-6.3, Figures 9-13) -------------------------------
