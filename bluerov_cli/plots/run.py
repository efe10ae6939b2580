"""The figures of ``bluerov run``: positions and heading, track, thrust and thrusters."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from bluerov_cli.dynamics import applied_thrust, thruster_thrusts
from bluerov_cli.layout import TAU_F_SIGNALS
from bluerov_cli.plots.parts import (
    FIGURE_COSTS_S,
    THRUSTER_ROW_COST_S,
    TRANSIENT_S,
    finish_time_grid,
    fixed_margins,
    mark_legend,
    mark_step,
    time_grid,
    time_pair,
    transient_length,
    write_share,
)

POSITION_LABELS = {"x": "x [m]", "y": "y [m]", "psi": "heading [deg]"}
THRUST_LABELS = {"tau_f_surge": "surge force [N]", "tau_f_sway": "sway force [N]",
                 "tau_f_yaw": "yaw moment [N m]"}


def _display(name, values):
    return np.degrees(values) if name == "psi" else values


def plot_positions(result, *, axes=None, title=None, label="response", color="C0",
                   transient_s=TRANSIENT_S):
    """x, y and heading against time, with the set-point, one row each: the transient with
    its rise, settling and overshoot marked beside the whole record.

    Parameters
    ----------
    result : SimulationResult
        Scenarios of one case; several samples give the median and the 5-95 % band (the
        marks are then those of the median).
    axes : array of matplotlib Axes, shape (3, 2), optional
    title : str, optional
    label, color : str
        Legend label and colour of the response.
    transient_s : float
        Length of the transient [s] (:func:`transient_length`).
    """
    fig, grid = time_grid(axes, 3)
    t = result.time_s
    transient_s = transient_length(t, transient_s)
    sc = result.scenarios[0]
    for row, (name, target, start) in enumerate(zip(("x", "y", "psi"), sc.target,
                                                    sc.initial_state)):
        values = result.signal(name)
        time_pair(grid[row], t, _display(name, values), transient_s=transient_s, color=color,
                   label=label)
        for ax in grid[row]:
            ax.axhline(_display(name, target), color="k", ls="--", lw=0.9,
                       label="set-point" if ax is grid[0, 0] else None)
        mark_step(grid[row], t, np.nanmedian(values, axis=1), target, start,
                   transient_s=transient_s, color=color, scale=float(_display(name, 1.0)))
        grid[row, 0].set_ylabel(POSITION_LABELS[name])
    mark_legend(grid[0, 0])
    return finish_time_grid(fig, grid, title, transient_s, legend=False)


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
    tip = (origin[0] + arrow * math.cos(heading), origin[1] + arrow * math.sin(heading))
    ax.annotate("", xy=tip, xytext=origin, arrowprops={"arrowstyle": "->", "color": "C3", "lw": 2})
    ax.plot([], [], color="C3", lw=2,
            label=f"current {current.speed_mps:g} m/s toward {current.heading_deg:g}°")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"{sc.name}: track", y=1.0)  # at the top: see label_time_columns
    fixed_margins(fig, left=0.8, right=0.15, top=0.35, bottom=0.45)
    return fig


LIMIT_IN_REACH = 0.5
"""A thrust panel draws its limits when the thrust reaches this share of them [-]; below, the
panel is scaled to the thrust and the limits are named in it."""


def plot_thrust(result, *, axes=None, title=None, transient_s=TRANSIENT_S):
    """Thrust per axis, each row on its own scale: the command (the low-passed PID output
    before saturation, recorded) and the applied thrust (the command clipped at the limits,
    the model's per-axis saturation, or for a vehicle with thrusters their mixed force against
    the mixing's per-axis reach), the limits dashed where the thrust comes near them and named
    otherwise; the transient beside the whole record.

    Parameters
    ----------
    result : SimulationResult
        Several samples give the median and the 5-95 % band of each.
    axes : array of matplotlib Axes, shape (3, 2), optional
    title : str, optional
    transient_s : float
        Length of the transient [s] (:func:`transient_length`).
    """
    fig, grid = time_grid(axes, 3, sharey=True)
    t = result.time_s
    transient_s = transient_length(t, transient_s)
    vehicle = result.scenarios[0].vehicle
    limits = vehicle.axis_thrust_limits
    commands = np.stack([result.signal(name) for name in THRUST_LABELS])
    applied_all = applied_thrust(vehicle, commands.reshape(3, -1)).reshape(commands.shape)
    kind = "applied (clipped)" if vehicle.thrusters is None else "applied (mixed)"
    for row, (name, limit) in enumerate(zip(THRUST_LABELS, limits)):
        command, applied = commands[row], applied_all[row]
        time_pair(grid[row], t, command, transient_s=transient_s, color="C1", lw=1.6,
                   label="command" if row == 0 else None)
        time_pair(grid[row], t, applied, transient_s=transient_s, color="C0", lw=1.0,
                   ls="--", label=kind if row == 0 else None)
        peak = float(np.nanmax(np.abs(command))) if np.isfinite(command).any() else 0.0
        unit = THRUST_LABELS[name].split("[")[1].rstrip("]")
        if peak >= LIMIT_IN_REACH * limit:
            for ax in grid[row]:
                for sign in (1, -1):
                    ax.axhline(sign * limit, color="C3", ls="--", lw=0.9,
                               label="limit" if sign == 1 and row == 0 and ax is grid[0, 0]
                               else None)
        else:
            grid[row, 1].text(0.99, 0.95, f"limits ±{limit:g} {unit} off scale "
                              f"(peak {peak:.3g} {unit}, {100 * peak / limit:.0f} %)",
                              transform=grid[row, 1].transAxes, ha="right", va="top",
                              fontsize=7, color="C3")
        grid[row, 0].set_ylabel(THRUST_LABELS[name])
    return finish_time_grid(fig, grid, title, transient_s)


def plot_thrusters(result, *, axes=None, title=None, transient_s=TRANSIENT_S):
    """Each thruster's thrust against its forward and reverse limits (dashed), one row per
    thruster, for a vehicle with thrusters: the mixing of the recorded low-passed thrust
    (:func:`bluerov_cli.dynamics.thruster_thrusts`, what the simulation applied); the transient
    beside the whole record.

    Parameters
    ----------
    result : SimulationResult
        Its scenarios' vehicle has thrusters; several samples give the median and the 5-95 %
        band.
    axes : array of matplotlib Axes, shape (n_thrusters, 2), optional
    title : str, optional
    transient_s : float
        Length of the transient [s] (:func:`transient_length`).
    """
    vehicle = result.scenarios[0].vehicle
    units = vehicle.thrusters.thrusters
    tau_f = np.stack([result.signal(name) for name in TAU_F_SIGNALS])  # (3, t, samples)
    thrust = thruster_thrusts(vehicle, tau_f.reshape(3, -1)).reshape(len(units), *tau_f.shape[1:])
    fig, grid = time_grid(axes, len(units), sharey=True, row_height=1.9)
    t = result.time_s
    transient_s = transient_length(t, transient_s)
    for row, unit in enumerate(units):
        time_pair(grid[row], t, thrust[row], transient_s=transient_s, color="C0",
                  label="thrust" if row == 0 else None)
        for ax in grid[row]:
            for limit, name in ((unit.forward_limit_n, "forward limit"),
                                (-unit.reverse_limit_n, "reverse limit")):
                ax.axhline(limit, color="C3" if limit > 0 else "C4", ls="--", lw=0.9,
                           label=name if row == 0 and ax is grid[0, 0] else None)
        grid[row, 0].set_ylabel(f"{unit.name} [N]", fontsize=8)
    return finish_time_grid(fig, grid, title, transient_s)


def write_run_plots(folder, result, *, title, figure_format="png", share=(0, 1)) -> list:
    """The figures of ``bluerov run`` into ``folder``: positions, track and thrust, and for a
    vehicle with thrusters each thruster's thrust against its limits.

    ``share`` ``(k, n)`` draws only the ``k``-th of ``n`` shares of about equal cost
    (:func:`~bluerov_cli.plots.parts.write_share`), for drawing them in ``n`` processes at
    once. Returns the paths written.
    """
    draw = {
        "positions": lambda: plot_positions(result, title=f"{title}: position and heading"),
        "track": lambda: plot_track(result, title=f"{title}: track"),
        "thrust": lambda: plot_thrust(result, title=f"{title}: thrust, command and applied")}
    costs = dict(FIGURE_COSTS_S)
    thrusters = result.scenarios[0].vehicle.thrusters
    if thrusters is not None:
        draw["thrusters"] = lambda: plot_thrusters(result, title=f"{title}: thrusters")
        costs["thrusters"] = THRUSTER_ROW_COST_S * len(thrusters.thrusters)
    return write_share(folder, draw, share, figure_format, costs)
