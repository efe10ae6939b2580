"""The figure of ``bluerov compare``: gain sets' responses on one case."""

from __future__ import annotations

import numpy as np

from bluerov_cli.plots.parts import (
    SERIES,
    TRANSIENT_S,
    finish_time_grid,
    mark_legend,
    mark_step,
    time_grid,
    time_pair,
    transient_length,
    write_all,
)


def plot_compare(series, labels, *, setpoint, transient_s=TRANSIENT_S, axes=None, title=None):
    """x, y and heading of each input of a comparison, overlaid (sample 0: the same current
    and noise for all), the transient with each input's rise, settling and overshoot marked
    beside the whole record.

    Parameters
    ----------
    series : pandas.DataFrame
        ``timeseries.csv`` of :class:`bluerov_cli.studies.compare.CompareResult`.
    labels : sequence of str
        The inputs, the reference first.
    setpoint : tuple of float
        (x [m], y [m], heading [deg]).
    """
    fig, grid = time_grid(axes, len(SERIES))
    t = np.unique(series["time_s"].to_numpy(dtype=float))
    transient_s = transient_length(t, transient_s)
    for k, label in enumerate(labels):
        rows = series[series["input"] == label]
        for row, (variable, target) in enumerate(zip(SERIES, setpoint)):
            values = rows[variable].to_numpy(dtype=float)
            time_pair(grid[row], rows["time_s"].to_numpy(dtype=float), values,
                      transient_s=transient_s, color=f"C{k % 10}",
                      label=label if row == 0 else None, ls="-" if k == 0 else "--")
            mark_step(grid[row], rows["time_s"].to_numpy(dtype=float), values, target,
                      values[0], transient_s=transient_s, color=f"C{k % 10}", where=k)
    for row, (variable, target) in enumerate(zip(SERIES, setpoint)):
        for ax in grid[row]:
            ax.axhline(target, color="k", lw=0.6)
        grid[row, 0].set_ylabel(SERIES[variable])
    mark_legend(grid[0, 0])
    return finish_time_grid(fig, grid, title, transient_s, legend=False)


def write_compare_plots(folder, series, labels, *, setpoint, title, figure_format="png"
                        ) -> list:
    """The figure of ``bluerov compare``: ``transients``, the inputs overlaid."""
    return write_all(folder, [("transients", plot_compare(
        series, labels, setpoint=setpoint, title=f"{title}: sample 0 of each, same draws"))],
        figure_format)


# --- reproduction report ---------------------------------------------------------------------
