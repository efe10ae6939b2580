"""Every figure of bluerov. Each function takes ``ax=None`` (or ``axes=None``) and returns the figure.

The Agg backend is used throughout; nothing is ever shown on screen.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

POSITION_LABELS = {"x": "x [m]", "y": "y [m]", "psi": "heading [deg]"}
THRUST_LABELS = {"tau_f_surge": "surge force [N]", "tau_f_sway": "sway force [N]",
                 "tau_f_yaw": "yaw moment [N m]"}
BAND = (5.0, 95.0)
"""Percentiles of the Monte Carlo band [%]."""

plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3,
                     "axes.spines.top": False, "axes.spines.right": False})


def _display(name, values):
    return np.degrees(values) if name == "psi" else values


def _new_axes(axes, n, *, sharex=True, figsize=None):
    if axes is None:
        fig, axes = plt.subplots(n, 1, sharex=sharex, figsize=figsize or (9, 2.4 * n + 0.6),
                                 squeeze=False)
        return fig, list(axes[:, 0])
    axes = list(np.atleast_1d(axes))
    return axes[0].figure, axes


def _spread(ax, t, values, color, label):
    """One line for one sample; the median and the 5-95 % band for several."""
    if values.shape[1] == 1:
        ax.plot(t, values[:, 0], color=color, lw=1.2, label=label)
        return
    lo, mid, hi = np.nanpercentile(values, [BAND[0], 50.0, BAND[1]], axis=1)
    ax.fill_between(t, lo, hi, color=color, alpha=0.25, lw=0,
                    label=f"{label} {BAND[0]:g}-{BAND[1]:g} %")
    ax.plot(t, mid, color=color, lw=1.2, label=f"{label} median")


def plot_positions(result, *, axes=None, title=None, label="response", color="C0"):
    """x, y and heading against time, with the set-point (one panel each).

    Parameters
    ----------
    result : SimulationResult
        Scenarios of one case; several samples give the median and the 5-95 % band.
    axes : sequence of three matplotlib Axes, optional
    title : str, optional
    label, color : str
        Legend label and colour of the response.
    """
    fig, axes = _new_axes(axes, 3)
    t = result.time_s
    setpoint = result.scenarios[0].setpoint
    for ax, name, target in zip(axes, ("x", "y", "psi"), setpoint):
        _spread(ax, t, _display(name, result.signal(name)), color, label)
        ax.axhline(_display(name, target), color="k", ls="--", lw=0.9, label="set-point")
        ax.set_ylabel(POSITION_LABELS[name])
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return fig


def plot_track(result, *, ax=None, title=None):
    """The XY track with the set-point, the start and the mean current's direction."""
    if ax is None:
        fig, ax = plt.subplots(figsize=(6.2, 6))
    else:
        fig = ax.figure
    x, y = result.signal("x"), result.signal("y")
    for k in range(x.shape[1]):
        ax.plot(x[:, k], y[:, k], color="C0", lw=0.9, alpha=1.0 if x.shape[1] == 1 else 0.35,
                label="track" if k == 0 else None)
    sc = result.scenarios[0]
    ax.plot(sc.initial_state[0], sc.initial_state[1], "o", color="C2", label="start")
    ax.plot(sc.setpoint[0], sc.setpoint[1], "x", color="k", ms=10, mew=2, label="set-point")
    current = sc.current
    span = max(np.nanmax(np.abs(np.r_[x.ravel(), y.ravel()])), 1.0)
    arrow = 0.25 * span
    heading = math.radians(current.heading_deg)
    origin = (sc.setpoint[0] - 0.5 * arrow * math.cos(heading),
              sc.setpoint[1] - 0.5 * arrow * math.sin(heading))
    ax.annotate("", xy=(origin[0] + arrow * math.cos(heading), origin[1] + arrow * math.sin(heading)),
                xytext=origin, arrowprops={"arrowstyle": "->", "color": "C3", "lw": 2})
    ax.plot([], [], color="C3", lw=2,
            label=f"current {current.speed_mps:g} m/s toward {current.heading_deg:g}°")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{sc.name}: track")
    fig.tight_layout()
    return fig


def plot_thrust(result, *, axes=None, title=None):
    """Filtered thrust commands against their saturation limits (one panel per axis)."""
    fig, axes = _new_axes(axes, 3)
    t = result.time_s
    limits = result.scenarios[0].vehicle.thrust_limits
    for ax, name, limit in zip(axes, THRUST_LABELS, limits):
        _spread(ax, t, result.signal(name), "C1", "command")
        for sign in (1, -1):
            ax.axhline(sign * limit, color="C3", ls="--", lw=0.9,
                       label="limit" if sign == 1 else None)
        ax.set_ylabel(THRUST_LABELS[name])
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return fig


def save(fig, path) -> None:
    """Save a figure as PNG (deterministic metadata) and close it."""
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)



def write_run_plots(folder, result, *, title) -> list:
    """The figures of ``bluerov run`` into ``folder``: positions, track and thrust.

    Returns the paths written.
    """
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    figures = {"positions.png": plot_positions(result, title=f"{title}: position and heading"),
               "track.png": plot_track(result, title=f"{title}: track"),
               "thrust.png": plot_thrust(result, title=f"{title}: thrust commands")}
    paths = []
    for name, fig in figures.items():
        save(fig, folder / name)
        paths.append(folder / name)
    return paths
