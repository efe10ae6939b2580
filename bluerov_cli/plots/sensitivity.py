"""The figures of ``bluerov sensitivity``: metrics against bandwidth and phase margin, their
maps over the design grid and the determination matrices (paper Figures 9-13)."""

from __future__ import annotations

from functools import partial

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap, LogNorm, Normalize
from matplotlib.lines import Line2D
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from bluerov_cli.plots.parts import (
    CONSTANT_COLOURS,
    MAP_LABEL_PT,
    cell_text,
    constant_norm,
    constant_panel,
    constant_value,
    facet_grid,
    text_colour,
    write_share,
)

SENSITIVITY_METRICS = {
    "rise_time": ("rise_time_s", "rise time [s]", False),
    "settling_time": ("settling_time_s", "settling time [s]", False),
    "overshoot": ("overshoot_pct", "overshoot [%]", False),
    "gain_margin": ("gain_margin_db", "gain margin [dB]", True),
}
"""``{name: (column, label, higher is better)}`` of the metrics of Figures 9-12."""


def _grid_table(frame, column):
    """``column`` over bandwidth (rows) × phase margin (columns); non-finite values as NaN."""
    table = frame.pivot_table(index="bandwidth_target_rad_s", columns="phase_margin_target_deg",
                              values=column, aggfunc="first", dropna=False)
    values = table.to_numpy(dtype=float)
    return table.index.to_numpy(dtype=float), table.columns.to_numpy(dtype=float), values


def _geometric_edges(values):
    """Cell edges around log-spaced centres (a lone value gets a factor-2 cell)."""
    values = np.asarray(values, dtype=float)
    if values.size == 1:
        return np.array([values[0] / np.sqrt(2.0), values[0] * np.sqrt(2.0)])
    inner = np.sqrt(values[1:] * values[:-1])
    return np.r_[values[0] ** 2 / inner[0], inner, values[-1] ** 2 / inner[-1]]


def _linear_edges(values):
    values = np.asarray(values, dtype=float)
    if values.size == 1:
        return np.array([values[0] - 2.5, values[0] + 2.5])
    inner = 0.5 * (values[1:] + values[:-1])
    return np.r_[2 * values[0] - inner[0], inner, 2 * values[-1] - inner[-1]]


def _plain_log_axis(ax, axis="x"):
    """Log scale with plain tick labels (0.2, 0.5, 1, 2) instead of powers of ten."""
    target = ax.xaxis if axis == "x" else ax.yaxis
    (ax.set_xscale if axis == "x" else ax.set_yscale)("log")
    target.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    target.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    target.set_minor_formatter(NullFormatter())


def _plain_log_colorbar(bar):
    """Plain tick labels on a colour bar with a logarithmic norm."""
    bar.ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    bar.ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    bar.ax.yaxis.set_minor_formatter(NullFormatter())


def _wants_log(values):
    finite = np.asarray(values, dtype=float)
    finite = finite[np.isfinite(finite)]
    return finite.size > 1 and np.all(finite > 0) and finite.max() / finite.min() > 20.0


def plot_sensitivity(frame, metric: str, *, axes=None, title=None):
    """One metric against bandwidth and against phase margin (the paper's Figures 9-12).

    Left: the metric against the bandwidth (log axis), one line per phase margin; right: against
    the phase margin, one line per bandwidth; line colour codes the other parameter. Solid lines
    are the linear closed loop; with time-domain columns (``td_<metric>``), dashed lines of the
    same colour are the nonlinear run under the case's current. Gaps: no PID meets the targets,
    or the metric is infinite.

    Parameters
    ----------
    frame : pandas.DataFrame
        Rows of :func:`bluerov_cli.analysis.sensitivity_grid` for one axis.
    metric : str
        ``rise_time``, ``settling_time``, ``overshoot`` or ``gain_margin``.
    axes : two matplotlib Axes, optional
    title : str, optional
    """
    column, label, higher = SENSITIVITY_METRICS[metric]
    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(13, 4.8))
    fig = np.ravel(axes)[0].figure
    left, right = np.ravel(axes)[:2]
    bandwidths, margins, values = _grid_table(frame, column)
    td_column = f"td_{column}"
    nonlinear = None
    if td_column in frame and np.isfinite(frame[td_column].to_numpy(dtype=float)).any():
        nonlinear = _grid_table(frame, td_column)[2]
    shown = [values] + ([nonlinear] if nonlinear is not None else [])
    shown = [np.where(np.isfinite(v), v, np.nan) for v in shown]

    pm_norm = Normalize(margins.min(), margins.max() if margins.max() > margins.min()
                        else margins.min() + 1.0)
    bw_norm = LogNorm(bandwidths.min(), bandwidths.max() if bandwidths.max() > bandwidths.min()
                      else bandwidths.min() * 2.0)
    pm_cmap = plt.get_cmap("viridis")
    bw_cmap = ListedColormap(plt.get_cmap("plasma")(np.linspace(0.0, 0.85, 256)))
    for k, data in enumerate(shown):
        style = {"ls": "-", "lw": 1.5, "marker": "o", "ms": 3} if k == 0 else \
            {"ls": "--", "lw": 1.1, "marker": "x", "ms": 3}
        for j, pm in enumerate(margins):
            left.plot(bandwidths, data[:, j], color=pm_cmap(pm_norm(pm)), **style)
        for i, bw in enumerate(bandwidths):
            right.plot(margins, data[i, :], color=bw_cmap(bw_norm(bw)), **style)
    _plain_log_axis(left, "x")
    left.set_xlabel("bandwidth (gain crossover) [rad/s]")
    right.set_xlabel("phase margin [deg]")
    better = "higher is better" if higher else "lower is better"
    for ax in (left, right):
        ax.set_ylabel(f"{label}, {better}")
        if _wants_log(np.concatenate([v.ravel() for v in shown])):
            _plain_log_axis(ax, "y")
    mappable = plt.cm.ScalarMappable(norm=pm_norm, cmap=pm_cmap)
    fig.colorbar(mappable, ax=left, label="phase margin [deg]", pad=0.01)
    mappable = plt.cm.ScalarMappable(norm=bw_norm, cmap=bw_cmap)
    _plain_log_colorbar(fig.colorbar(mappable, ax=right, label="bandwidth [rad/s]", pad=0.01))
    left.set_title(f"{label.split(' [')[0]} against bandwidth", fontsize=10)
    right.set_title(f"{label.split(' [')[0]} against phase margin", fontsize=10)
    handles = [Line2D([], [], color="0.3", ls="-", marker="o", ms=3, label="linear model")]
    if nonlinear is not None:
        handles.append(Line2D([], [], color="0.3", ls="--", marker="x", ms=3,
                              label="nonlinear run, case's current"))
    undesigned = int((~frame["designed"].astype(bool)).sum())
    if undesigned:
        handles.append(Line2D([], [], color="none",
                              label=f"{undesigned} point(s) without a PID (gaps)"))
    left.legend(handles=handles, fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def _heatmap(ax, bandwidths, margins, values, *, cmap, norm, annotate=True, labels=None):
    """One metric as cells over bandwidth × phase margin, each labelled with ``labels``
    (``values`` by default).

    NaN (no design) is grey with '–'; ``inf`` takes the colour of the top of the scale (the
    worst settling time, the best gain margin) and is marked '∞'.
    """
    labels = values if labels is None else labels
    x_edges, y_edges = _geometric_edges(bandwidths), _linear_edges(margins)
    shown = np.where(np.isposinf(values), norm.vmax, np.where(np.isneginf(values), norm.vmin,
                                                              values))
    colours = plt.get_cmap(cmap).with_extremes(bad="0.85")
    mesh = ax.pcolormesh(x_edges, y_edges, np.ma.masked_invalid(shown.T), cmap=colours,
                         norm=norm, shading="flat")
    _plain_log_axis(ax, "x")
    ax.set_xlim(x_edges[0], x_edges[-1])
    ax.set_ylim(y_edges[0], y_edges[-1])
    ax.grid(False)
    if annotate and values.size <= 300:
        for (i, j), v in np.ndenumerate(values):
            colour = "k" if np.isnan(v) else text_colour(colours(norm(shown[i, j])))
            ax.text(bandwidths[i], margins[j], cell_text(labels[i, j], 3), ha="center",
                    va="center", fontsize=MAP_LABEL_PT if values.size <= 130 else 6,
                    color=colour)
    ax.set_xlabel("bandwidth [rad/s]")
    ax.set_ylabel("phase margin [deg]")
    return mesh


HEATMAP_CELL_IN = (0.4, 0.3)
"""Width and height of a cell of a sensitivity map [in]: room for its five-character label."""


def plot_sensitivity_heatmaps(frame, *, axes=None, title=None):
    """The four metrics of Figures 9-12 as maps over bandwidth × phase margin, two side by
    side.

    Colour runs from dark (worse) to yellow (better) for every metric; grey cells have no PID,
    '∞' marks a loop that never settles or has no phase crossing. With time-domain columns
    the nonlinear run's rise time, settling time and overshoot are each beside the linear one,
    on the same colour scale, and the linear peak sensitivity ``Ms`` beside the gain margin
    (eight maps; four otherwise).
    """
    has_td = any(f"td_{c}" in frame and np.isfinite(frame[f"td_{c}"].to_numpy(dtype=float)).any()
                 for c in ("rise_time_s", "settling_time_s", "overshoot_pct"))
    linear = list(SENSITIVITY_METRICS.values())
    jobs = [(column, label, higher, column) for column, label, higher in linear]
    if has_td:  # each nonlinear map beside its linear one, Ms beside the gain margin
        jobs = [job for (column, label, higher, _), nonlinear in zip(jobs, [
            (f"td_{column}", f"nonlinear {label}", higher, column)
            for column, label, higher in linear[:3]]
            + [("ms", "peak sensitivity Ms (linear) [-]", False, "ms")])
            for job in ((column, label, higher, column), nonlinear)]
    if axes is None:
        width = HEATMAP_CELL_IN[0] * frame["bandwidth_target_rad_s"].nunique() + 1.8
        height = HEATMAP_CELL_IN[1] * frame["phase_margin_target_deg"].nunique() + 1.6
        fig, panels = facet_grid(len(jobs), max(5.4, width), max(3.4, height), max_columns=2)
    else:
        panels = list(np.ravel(axes))
        fig = panels[0].figure
    for ax, (column, label, higher, scale_of) in zip(panels, jobs):
        bandwidths, margins, labels = _grid_table(frame, column)
        # MATLAB's gain margin is signed (negative: a reduction margin); its distance from
        # 0 dB is what is better when larger, so the colour is |GM| and the cells keep the sign.
        signed = scale_of == "gain_margin_db"
        values = np.abs(labels) if signed else labels
        constant = constant_value(labels)  # said with its sign
        if constant is not None:  # one colour: the value itself where there is one
            _heatmap(ax, bandwidths, margins, np.where(np.isnan(values), np.nan, constant),
                     cmap=CONSTANT_COLOURS, norm=constant_norm(constant), annotate=False)
            constant_panel(ax, label, constant)
            continue
        pool = [frame[scale_of].to_numpy(dtype=float)]
        if f"td_{scale_of}" in frame:
            pool.append(frame[f"td_{scale_of}"].to_numpy(dtype=float))
        pool = np.abs(np.concatenate(pool)) if signed else np.concatenate(pool)
        pool = pool[np.isfinite(pool)]
        if pool.size == 0:  # no finite value: grey cells
            pool = np.array([0.0, 1.0])
        lo, hi = float(pool.min()), float(pool.max())
        if scale_of == "ms":
            lo = min(lo, 1.0)  # Ms >= 1 for these loops
        norm = LogNorm(lo, hi) if _wants_log(pool) else Normalize(lo, hi)
        mesh = _heatmap(ax, bandwidths, margins, values, labels=labels,
                        cmap="viridis" if higher else "viridis_r", norm=norm)
        bar = fig.colorbar(mesh, ax=ax, pad=0.01)
        if isinstance(norm, LogNorm):
            _plain_log_colorbar(bar)
        better = ("|GM| larger is better, yellow; cells signed" if signed else
                  f"{'higher' if higher else 'lower'} is better, yellow")
        ax.set_title(f"{label}\n({better})", fontsize=9)
    fig.suptitle(title or "sensitivity to bandwidth and phase margin")
    fig.tight_layout()
    return fig


def plot_determination(matrix, paper=None, *, axes=None, title=None):
    """Annotated determination matrix (the paper's Figure 13), beside the paper's if given.

    Row = predictor, column = response: the entry is ``R²`` of the quadratic fit of the column
    variable on the row variable. With ``paper``, three panels: ours, the paper's and ours minus
    the paper's (red: ours higher).
    """
    panels_data = [("ours", matrix, "Blues", Normalize(0.0, 1.0))]
    if paper is not None:
        paper = paper.reindex(index=matrix.index, columns=matrix.columns)
        panels_data.append(("paper (Figure 13)", paper, "Blues", Normalize(0.0, 1.0)))
        panels_data.append(("ours − paper", matrix - paper, "RdBu_r", Normalize(-1.0, 1.0)))
    n = len(panels_data)
    if axes is None:
        fig, panels = plt.subplots(1, n, figsize=(6.6 * n, 6.4), squeeze=False)
        panels = panels[0]
    else:
        panels = np.ravel(axes)
        fig = panels[0].figure
    labels = list(matrix.columns)
    for ax, (name, data, cmap, norm) in zip(panels, panels_data):
        values = data.to_numpy(dtype=float)
        colours = plt.get_cmap(cmap).with_extremes(bad="0.85")
        image = ax.imshow(np.ma.masked_invalid(values), cmap=colours, norm=norm)
        for (i, j), v in np.ndenumerate(values):
            text = f"{v:.2f}" if np.isfinite(v) else "–"
            colour = text_colour(colours(norm(v))) if np.isfinite(v) else "k"
            ax.text(j, i, text, ha="center", va="center", fontsize=8, color=colour,
                    fontweight="bold" if i != j and np.isfinite(v) and abs(v) >= 0.5 else None)
        ax.set_xticks(np.arange(len(labels)), labels, rotation=40, ha="right", fontsize=8)
        ax.set_yticks(np.arange(len(data.index)), list(data.index), fontsize=8)
        ax.set_xlabel("response (fitted)")
        ax.set_ylabel("predictor")
        ax.grid(False)
        ax.set_title(name, fontsize=10)
        fig.colorbar(image, ax=ax, fraction=0.046, pad=0.03,
                     label="R²" if cmap == "Blues" else "difference of R²")
    fig.suptitle(title or "determination matrix: R² of quadratic fits, row → column")
    fig.tight_layout()
    return fig


def write_sensitivity_plots(folder, frame, matrices: dict, *, paper=None, title="",
                            figure_format="png", share=(0, 1)) -> list:
    """The figures of ``bluerov sensitivity`` into ``folder``; returns the paths written.

    Per axis: ``sensitivity-<axis>-<metric>`` (metric rise_time, settling_time, overshoot,
    gain_margin), ``heatmap-<axis>`` and ``determination-<axis>``, each ``.FORMAT``; ``share``
    ``(k, n)`` the ``k``-th of ``n`` shares (:func:`~bluerov_cli.plots.parts.write_share`).
    """
    draw = {}
    for axis, rows in frame.groupby("axis", sort=False):
        where = f"{title}, {axis}" if title else axis
        for metric, (_, label, _) in SENSITIVITY_METRICS.items():
            draw[f"sensitivity-{axis}-{metric}"] = partial(
                plot_sensitivity, rows, metric, title=f"{where}: {label.split(' [')[0]}")
        draw[f"heatmap-{axis}"] = partial(plot_sensitivity_heatmaps, rows,
                                          title=f"{where}: metrics over the design grid")
        draw[f"determination-{axis}"] = partial(
            plot_determination, matrices[axis], paper, title=f"{where}: determination matrix, "
            "R² of quadratic fits (row predicts column); the paper's is for surge")
    return write_share(folder, draw, share, figure_format)
