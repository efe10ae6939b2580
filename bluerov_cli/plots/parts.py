"""The pieces the figures of :mod:`bluerov_cli.plots` are made of: the Agg backend and the
style, saving in a file format, the transient beside the whole record, the marks of a step
response, and the colour scales and labels of maps.

The package sets the Agg backend before this module is imported; nothing is ever shown on
screen.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from bluerov_cli.metrics import (
    RISE_LIMITS,
    SETTLING_FRACTION,
    _first_crossing,
    step_metrics,
)

BAND = (5.0, 95.0)
"""Percentiles of the Monte Carlo band [%]."""

plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3,
                     "axes.spines.top": False, "axes.spines.right": False,
                     "svg.hashsalt": "bluerov"})  # SVG element ids the same in every run


def new_axes(axes, n, *, sharex=True, figsize=None):
    if axes is None:
        fig, axes = plt.subplots(n, 1, sharex=sharex, figsize=figsize or (9, 2.4 * n + 0.6),
                                 squeeze=False)
        return fig, list(axes[:, 0])
    axes = list(np.atleast_1d(axes))
    return axes[0].figure, axes


def fixed_margins(fig, *, left=0.9, right=0.25, top=0.45, bottom=0.55, hspace=0.3,
                   wspace=None):
    """Margins in inches, set directly: ``tight_layout`` would draw the whole figure (long
    time series) once more just to measure it."""
    width, height = fig.get_size_inches()
    fig.subplots_adjust(left=left / width, right=1 - right / width, top=1 - top / height,
                        bottom=bottom / height, hspace=hspace, wspace=wspace)


SERIES = {"x_m": "x [m]", "y_m": "y [m]", "psi_deg": "heading [deg]"}
"""The position and heading columns of the sweeps' and comparisons' time series, and their
axis labels."""

MAP_LABEL_PT = 7.0
"""Size of the labels in the cells of maps [pt]."""

MAX_LINE_POINTS = 2000
"""Long records are thinned to this many points per line for drawing (no visible change)."""

TRANSIENT_S = 30.0
"""Length of the transient drawn beside a whole record [s] (the paper's step responses settle
within it on the base case); a record shorter than twice this shows its first half."""


def transient_length(t, transient_s=TRANSIENT_S) -> float:
    """The transient a figure draws beside the whole record ``t`` [s]: ``transient_s``, or
    the first half of a record shorter than twice that."""
    span = float(t[-1] - t[0]) if len(t) else transient_s
    return min(transient_s, 0.5 * span) if span > 0 else transient_s


def time_grid(axes, rows, *, row_height=2.4, sharey=False):
    """``rows`` × 2 axes: the transient (left, narrower) beside the whole record (right)."""
    if axes is None:
        fig, grid = plt.subplots(rows, 2, figsize=(13, row_height * rows + 1.0), squeeze=False,
                                 sharex="col", sharey="row" if sharey else False,
                                 gridspec_kw={"width_ratios": (1.0, 1.6)})
        return fig, grid
    grid = np.asarray(axes).reshape(rows, 2)
    return grid[0, 0].figure, grid


def draw_series(ax, t, values, *, label=None, color="C0", **style):
    """One line; for a 2-D ``values`` of several samples (columns) the median and the 5-95 %
    band."""
    values = np.asarray(values, dtype=float)
    if values.ndim == 1 or values.shape[1] == 1:
        return ax.plot(t, values.reshape(len(t), -1)[:, 0], label=label, color=color,
                       **{"lw": 1.2, **style})
    lo, mid, hi = np.nanpercentile(values, [BAND[0], 50.0, BAND[1]], axis=1)
    ax.fill_between(t, lo, hi, color=color, alpha=0.25, lw=0,
                    label=None if label is None else f"{label} {BAND[0]:g}-{BAND[1]:g} %")
    return ax.plot(t, mid, color=color, label=None if label is None else f"{label} median",
                   **{"lw": 1.2, **style})


def time_pair(axes_pair, t, values, *, transient_s, **style):
    """The transient (first ``transient_s`` seconds) on the left axes, the whole record on the
    right one; ``values`` one line, or several samples (columns) as median and band."""
    values = np.asarray(values)
    keep = t <= transient_s
    lines = draw_series(axes_pair[0], t[keep], values[keep], **style)
    rows = extremes_kept(values, MAX_LINE_POINTS)
    draw_series(axes_pair[1], t[rows], values[rows],
                **{k: v for k, v in style.items() if k != "label"})
    return lines


def extremes_kept(values, max_points: int) -> np.ndarray:
    """Row indices that thin a long record to about ``max_points`` for drawing and keep its
    peaks: of each block of rows, the smallest and the largest value (of a 2-D record, of its
    median across the columns), in time order, and the last row."""
    values = np.asarray(values, dtype=float)
    line = values if values.ndim == 1 else np.nanmedian(values.reshape(len(values), -1), axis=1)
    block = max(1, 2 * len(line) // max(max_points, 2))
    if block == 1:
        return np.arange(len(line))
    n_blocks = len(line) // block
    body = line[:n_blocks * block].reshape(n_blocks, block)
    finite = np.where(np.isnan(body), 0.0, body)  # an all-NaN block keeps its first row
    starts = np.arange(n_blocks) * block
    rows = np.concatenate([starts + np.argmin(finite, axis=1), starts + np.argmax(finite, axis=1),
                           np.arange(n_blocks * block, len(line)), [len(line) - 1]])
    return np.unique(rows)


def label_time_columns(grid, transient_s):
    # At the axes' top (y=1), where they are drawn anyway: matplotlib's automatic placement
    # measures every tick label of the axes at each draw to keep clear of ticks on top,
    # which these axes do not have.
    grid[0, 0].set_title(f"first {transient_s:g} s", fontsize=9, y=1.0)
    grid[0, 1].set_title("whole record", fontsize=9, y=1.0)
    for ax in grid[-1]:
        ax.set_xlabel("time [s]")


def finish_time_grid(fig, grid, title, transient_s, *, legend=True):
    """Legend on the first transient panel, column titles, time labels, title on top.

    The legend goes to the lower right, clear of a step response's transient; finding the
    "best" place costs a search over every point of every line.
    """
    if legend:
        grid[0, 0].legend(loc="lower right", fontsize=7)
    grid[0, 0].set_xlim(-0.02 * transient_s, 1.02 * transient_s)  # records start at 0 s
    label_time_columns(grid, transient_s)
    if title:
        fig.suptitle(title)
    fixed_margins(fig, top=0.75, wspace=0.18)
    return fig


def step_marks(t, y, final, initial):
    """Where a step response's metrics lie, for marking them (:func:`bluerov_cli.metrics.
    step_metrics`'s definitions, Section 3.3 of the paper).

    Parameters
    ----------
    t : numpy.ndarray, shape (n_t,)
        Sample times [s], the step at ``t[0]``.
    y : numpy.ndarray, shape (n_t,)
        The response [unit of the output].
    final, initial : float
        Set-point and value before the step.

    Returns
    -------
    dict
        The metrics (``rise_time_s``, ``settling_time_s``, ``overshoot_pct``), ``rise_from_s``
        and ``rise_to_s`` (10 % and 90 % of the step reached [s], ``inf`` if never),
        ``band`` (half-width of the settling band, 2 % of the peak error) and ``peak_s``,
        ``peak`` (time [s] and value of the largest excursion toward and past the set-point).
    """
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    metrics = step_metrics(t, y, final, initial=initial)
    step = final - initial
    progress = ((y - initial) / step if step else np.zeros_like(y))[:, None]
    rise_from, rise_to = (float(_first_crossing(t, level, progress)[0]) for level in RISE_LIMITS)
    finite = np.isfinite(progress[:, 0])
    k = int(np.nanargmax(np.where(finite, progress[:, 0], np.nan))) if finite.any() else 0
    band = SETTLING_FRACTION * float(np.max(np.abs(y[finite] - final))) if finite.any() else 0.0
    return {**metrics, "rise_from_s": rise_from, "rise_to_s": rise_to, "band": band,
            "peak_s": float(t[k]), "peak": float(y[k])}


def _fmt(value, unit) -> str:
    """A mark's value: ``∞`` never reached or settled, ``–`` not measured (a diverged run)."""
    if math.isnan(value):
        return "–"
    return f"{value:.3g} {unit}" if math.isfinite(value) else "∞"


def mark_step(pair, t, y, final, initial, *, transient_s, color="k", scale=1.0, where=0):
    """Rise (the 10-90 % span shaded), settling (the 2 % band and a dotted line at the
    settling time) and overshoot (a triangle at the peak) of one step response on a transient
    panel and its whole record (``pair``; a single panel when ``pair`` has one axes); the
    values in a box, ``where``-th from the top (one per response of a panel).

    ``scale`` converts the response's unit to the panel's (degrees for a heading in rad).
    """
    marks = step_marks(t, y, final, initial)
    first = pair[0]
    if math.isfinite(marks["rise_to_s"]):
        first.axvspan(marks["rise_from_s"], min(marks["rise_to_s"], t[0] + transient_s),
                      color=color, alpha=0.12, lw=0)
    for ax in pair:
        ax.axhspan(scale * (final - marks["band"]), scale * (final + marks["band"]),
                   color="0.55", alpha=0.18, lw=0)
    settling = marks["settling_time_s"]
    if math.isfinite(settling):
        for ax in pair if settling <= transient_s or len(pair) == 1 else pair[1:]:
            ax.axvline(t[0] + settling, color=color, ls=":", lw=1.2)
    if marks["overshoot_pct"] > 0:
        for ax in pair if marks["peak_s"] <= t[0] + transient_s else pair[1:]:
            ax.plot([marks["peak_s"]], [scale * marks["peak"]], "v", color=color, ms=6)
    text = (f"rise {_fmt(marks['rise_time_s'], 's')}, settling "
            f"{_fmt(marks['settling_time_s'], 's')}, overshoot "
            f"{_fmt(marks['overshoot_pct'], '%')}")
    # On the side the response leaves once it has risen (below a step up), not over it.
    up = final >= initial
    first.text(0.98, 0.04 + 0.13 * where if up else 0.96 - 0.13 * where, text,
               transform=first.transAxes, ha="right", va="bottom" if up else "top",
               fontsize=7, color=color, bbox={"facecolor": "white", "alpha": 0.8, "lw": 0,
                                              "pad": 1.5})
    return marks


def mark_legend(ax):
    """Legend entries of the marks of :func:`mark_step` (added to ``ax``'s own)."""
    handles, labels = ax.get_legend_handles_labels()
    handles += [Patch(color="0.3", alpha=0.25, label="rise, 10-90 %"),
                Patch(color="0.55", alpha=0.35, label="settling band, 2 % of peak error"),
                Line2D([], [], color="0.3", ls=":", label="settling time"),
                Line2D([], [], color="0.3", ls="none", marker="v", label="peak (overshoot)")]
    ax.legend(handles=handles, loc="best", fontsize=7)  # clear of the curves and the boxes


FIGURE_FORMATS = ("png", "svg", "pdf")
"""The file formats of the figures (``--figure-format``)."""

METADATA = {"png": {"Software": None}, "svg": {"Date": None, "Creator": None},
            "pdf": {"Creator": None, "Producer": None, "CreationDate": None}}
"""Metadata left out of each format, so that the same figure gives the same bytes."""


def save(fig, path) -> None:
    """Save a figure in the format of ``path``'s suffix (PNG, SVG or PDF, without dates or
    software names) and close it."""
    path = Path(path)
    fig.savefig(path, dpi=110, metadata=METADATA[path.suffix.lstrip(".").lower()])
    plt.close(fig)


def write_all(folder, figures, figure_format: str) -> list:
    """Save each ``(stem, figure)`` of ``figures`` as ``folder/STEM.FORMAT``, in turn (a
    generator draws each only once the one before is saved and closed); returns the paths
    written."""
    if figure_format not in FIGURE_FORMATS:
        raise ValueError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}, "
                         f"got {figure_format!r}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, fig in figures:
        save(fig, folder / f"{stem}.{figure_format}")
        paths.append(folder / f"{stem}.{figure_format}")
    return paths


def shares(costs, n: int) -> list[list[int]]:
    """Indices of ``costs`` split into ``n`` shares of about equal total cost, for drawing
    figures in ``n`` processes: the costliest first, each to the share with the least so far
    (longest-processing-time first); each share's indices in their order in ``costs``."""
    totals, split = [0.0] * n, [[] for _ in range(n)]
    for k in sorted(range(len(costs)), key=lambda k: -costs[k]):
        least = totals.index(min(totals))
        totals[least] += costs[k]
        split[least].append(k)
    return [sorted(indices) for indices in split]


FIGURE_COSTS_S = {
    "positions": 0.31, "track": 0.12, "thrust": 0.27,  # bluerov run
    "bode": 0.65, "steps": 0.21, "linear": 0.38,  # bluerov tune
    "envelope": 1.0, "step": 0.37, "cases": 0.52, "fixed": 0.91, "monte": 0.5,  # bluerov sweep
    "sensitivity": 0.36, "heatmap": 2.13, "determination": 0.63,  # bluerov sensitivity
}
"""About what drawing and saving each kind of figure takes [s] (PNG, a quiet machine; the base
case, the paper's sweep and grid), by the first word of its stem (the ``heatmap`` of
``heatmap-surge``), for sharing a command's figures between processes (:func:`write_share`);
the thrusters' figure of a run takes :data:`THRUSTER_ROW_COST_S` a row."""

THRUSTER_ROW_COST_S = 0.05
"""About what a row of the thrusters' figure takes to draw and save [s]."""


def write_share(folder, draw: dict, share, figure_format: str, costs=FIGURE_COSTS_S) -> list:
    """Save the ``share`` ``(k, n)`` of the figures ``draw`` (stem: a function that makes the
    figure), split by their ``costs`` (:data:`FIGURE_COSTS_S`; :func:`shares`), so that ``n``
    processes draw them at once; returns the paths written."""
    stems = list(draw)
    chosen = [stems[k] for k in shares([costs[stem.split("-")[0]] for stem in stems],
                                       share[1])[share[0]]]
    # One figure at a time: each is drawn once the one before is saved and closed.
    return write_all(folder, ((stem, draw[stem]()) for stem in chosen), figure_format)


CONSTANT_SHARE = 1e-4
"""A map whose values all lie within this share of their size of each other (beyond the four
digits read off a map) is drawn in one colour and called constant: a colour bar over it would
show only the fifth digit and below."""


def constant_value(values) -> float | None:
    """The value of a map whose values (NaN left out) are all finite and the same to
    :data:`CONSTANT_SHARE` (their median); None if they differ, one is infinite or none is
    there."""
    finite = np.asarray(values, dtype=float)
    finite = finite[~np.isnan(finite)]
    if finite.size == 0 or not np.isfinite(finite).all():
        return None
    lo, hi = float(finite.min()), float(finite.max())
    return float(np.median(finite)) if hi - lo <= CONSTANT_SHARE * max(abs(lo), abs(hi)) \
        else None


def constant_panel(ax, label: str, value: float, unit: str = "") -> None:
    """Title of a map drawn in one colour (:data:`CONSTANT_COLOURS`, norm
    :func:`constant_norm`), and its colour bar: one colour, one tick that says the value is
    constant."""
    text = f"{value:.5g}{' ' + unit if unit else ''}"
    ax.set_title(f"{label}\nconstant: {text}", fontsize=9)
    mappable = plt.cm.ScalarMappable(norm=constant_norm(value), cmap=CONSTANT_COLOURS)
    bar = ax.figure.colorbar(mappable, ax=ax, pad=0.02)
    bar.set_ticks([value], labels=[f"constant\n{text}"])


CONSTANT_COLOURS = ListedColormap([plt.get_cmap("viridis")(0.5)]).with_extremes(bad="0.85")
"""The one colour of a constant map (grey where there is no value)."""


def constant_norm(value: float) -> Normalize:
    """A colour scale with ``value`` in its middle (a constant map's)."""
    return Normalize(value - 1.0, value + 1.0)


FIGURE_MAX_WIDTH_IN = 14.0
"""Widest figure of side-by-side maps [in] (1540 px at 110 dpi, a screen's width); more maps
wrap into rows."""


def facet_grid(n: int, panel_width_in: float, panel_height_in: float, *, max_columns=None):
    """A figure of ``n`` panels of about ``panel_width_in`` × ``panel_height_in`` [in], as many
    side by side as :data:`FIGURE_MAX_WIDTH_IN` allows (at most ``max_columns``), the others
    wrapped into rows; returns the figure and its ``n`` axes, row by row."""
    columns = max(1, min(n, max_columns or n, int(FIGURE_MAX_WIDTH_IN // panel_width_in)))
    rows = -(-n // columns)
    fig, grid = plt.subplots(rows, columns, squeeze=False,
                             figsize=(panel_width_in * columns, panel_height_in * rows))
    panels = list(grid.ravel())
    for ax in panels[n:]:  # the last row's empty places
        ax.remove()
    return fig, panels[:n]


MAX_TICK_LABELS = 8
"""Most labelled ticks on an axis of categories (every other one labelled beyond)."""


def category_ticks(axis, values) -> None:
    """A tick at the middle of each cell of ``values``, every ``k``-th labelled so that at
    most :data:`MAX_TICK_LABELS` are, their text with ``%g``."""
    every = math.ceil(len(values) / MAX_TICK_LABELS)
    axis.set_ticks(np.arange(len(values)) + 0.5,
                   [f"{v:g}" if k % every == 0 else "" for k, v in enumerate(values)])


def cell_text(value: float, digits: int = 2) -> str:
    """A cell's value with ``digits`` significant digits, exponents short (``1.2e-5``); '–'
    for NaN, '∞' for infinite."""
    if not np.isfinite(value):
        return "–" if np.isnan(value) else ("∞" if value > 0 else "−∞")
    return f"{value:.{digits}g}".replace("e-0", "e-").replace("e+0", "e")


def text_colour(rgba):
    r, g, b = rgba[:3]
    return "k" if 0.299 * r + 0.587 * g + 0.114 * b > 0.55 else "w"
