"""The figures of ``bluerov capability``: the DP capability polar (DNV-ST-0111)."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from bluerov_cli.plots.parts import write_all


def plot_capability(polar, *, ax=None, title=None):
    """The DP capability polar (DNV-ST-0111 style): per direction the current [m/s] held, the
    static curves (per-axis clip; thrusters, where given) and the dynamic one.

    ``polar`` is the table of :class:`~bluerov_cli.studies.capability.CapabilityResult`;
    directions are those the current flows toward, 0 deg at the bow, clockwise to starboard.
    """
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.4, 6.4), subplot_kw={"projection": "polar"})
    else:
        fig = ax.figure
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    closed = np.radians(np.append(polar["direction_deg"], polar["direction_deg"].iloc[0]))
    mixing = "static_thrusters_mps" in polar and polar["static_thrusters_mps"].notna().any()
    curves = (("static_clip_mps", "static, per-axis clip", "C0", ":" if mixing else "-"),
              ("static_thrusters_mps", "static, thrusters (optimal allocation)", "C2", ":"),
              ("static_applied_mps", "static, thrusters (ArduSub mixing, as simulated)", "C1",
               "-") if mixing else (None, None, None, None),
              ("dynamic_mps", "dynamic (time domain, as simulated)", "C3", "--"))
    for column, label, color, style in curves:
        if column is not None and column in polar and polar[column].notna().any():
            values = polar[column].to_numpy()
            ax.plot(closed, np.append(values, values[0]), style, color=color, label=label)
    ax.set_rlim(0, None)
    ax.set_rlabel_position(112.5)
    # Below the axes and their 180 deg label, however many curves the legend lists.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), fontsize="small", frameon=False)
    ax.set_title(title or "DP capability [m/s]", fontsize="medium")
    fig.tight_layout()
    return fig


def plot_capability_polars(polars: dict):
    """Capability polars side by side on one radial scale: ``{title: polar}``, each a table of
    :func:`plot_capability`."""
    fig, axes = plt.subplots(1, len(polars), figsize=(6.0 * len(polars), 6.4),
                             subplot_kw={"projection": "polar"}, squeeze=False)
    top = max(float(np.nanmax(polar.iloc[:, 1:].to_numpy(dtype=float)))
              for polar in polars.values())
    for ax, (title, polar) in zip(axes[0], polars.items()):
        plot_capability(polar, ax=ax, title=title)
        ax.set_rlim(0, 1.05 * top)
    fig.tight_layout()  # again, with every panel's title and legend in place
    return fig


def write_capability_plot(folder, polar, *, title, figure_format="png") -> list:
    """``capability.FORMAT`` of ``bluerov capability`` into ``folder``; returns the path
    written."""
    return write_all(folder, [("capability", plot_capability(polar, title=f"{title} [m/s]"))],
                     figure_format)
