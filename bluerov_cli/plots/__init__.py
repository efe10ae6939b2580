"""Every figure of bluerov. Each takes ``ax=None`` (or ``axes=None``) and returns the figure.

The Agg backend is used throughout (:mod:`bluerov_cli.plots.parts`); nothing is ever shown on
screen.
"""

from __future__ import annotations

import math
from functools import partial

import matplotlib

matplotlib.use("Agg")  # before pyplot is imported, here and in .parts
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap, LogNorm, Normalize  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter  # noqa: E402

from bluerov_cli.dynamics import applied_thrust, thruster_thrusts  # noqa: E402
from bluerov_cli.layout import TAU_F_SIGNALS  # noqa: E402
from bluerov_cli.metrics import setpoint_response  # noqa: E402
from bluerov_cli.plots.parts import (  # noqa: E402
    CONSTANT_COLOURS,
    FIGURE_COSTS_S,
    THRUSTER_ROW_COST_S,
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
    mark_legend,
    mark_step,
    new_axes,
    text_colour,
    time_grid,
    time_pair,
    transient_length,
    write_all,
    write_share,
)
from bluerov_cli.plots.parts import FIGURE_FORMATS as FIGURE_FORMATS  # noqa: E402 (re-exported)
from bluerov_cli.plots.parts import save as save  # noqa: E402 (re-exported: the report's figures)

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


AXIS_TITLES = {"surge": "surge (x)", "sway": "sway (y)", "yaw": "yaw (heading)"}


def plot_loop_bode(loops: dict, *, margins: dict, axes=None, title=None):
    """Bode plot of each axis's open loop ``L = C G`` with gain crossover and margins marked.

    Parameters
    ----------
    loops : dict
        ``{axis: control LTI}`` open loops.
    margins : dict
        ``{axis: loop_margins(...)}``: crossover and phase margin, and the gain-increase and
        gain-reduction margins at their phase crossovers, each marked by an arrow from 0 dB to
        ``|L|`` there; the label names both and which one MATLAB's ``margin`` reports (the one
        closest to 0 dB).
    """
    import control  # lazy: python-control costs start-up that the figures of a run do not need

    names = list(loops)
    if axes is None:
        fig, grid = plt.subplots(2, len(names), figsize=(4.2 * len(names), 6.2), sharex="col",
                                 squeeze=False)
    else:
        grid = np.asarray(axes).reshape(2, len(names))
        fig = grid[0, 0].figure
    for k, axis in enumerate(names):
        m = margins[axis]
        wc = m["crossover_rad_s"]
        marks = [(kind, m.get(f"gain_{kind}_margin_db", math.nan),
                  m.get(f"gain_{kind}_crossover_rad_s", math.nan))
                 for kind in ("increase", "reduction")]
        marks = [(kind, gm, w) for kind, gm, w in marks if np.isfinite(gm) and np.isfinite(w)]
        # Three decades around the crossover, widened to show every marked phase crossover.
        crossings = [w for _, _, w in marks]
        omega = np.geomspace(min([wc / 1e3] + [w / 3.0 for w in crossings]),
                             max([wc * 1e3] + [w * 3.0 for w in crossings]), 800)
        response = control.frequency_response(loops[axis], omega)
        mag_db = 20 * np.log10(np.abs(response.complex).ravel())
        phase = np.degrees(np.unwrap(np.angle(response.complex).ravel()))
        phase -= 360.0 * np.round((phase[np.argmin(np.abs(omega - wc))] + 180.0
                                   - m["phase_margin_deg"]) / 360.0)
        top, bottom = grid[0, k], grid[1, k]
        top.semilogx(omega, mag_db, color="C0")
        top.axhline(0.0, color="k", lw=0.8)
        top.axvline(wc, color="C2", ls="--", lw=0.9)
        top.set_title(AXIS_TITLES.get(axis, axis))
        top.set_ylabel("|L| [dB]")
        bottom.semilogx(omega, phase, color="C0")
        bottom.axhline(-180.0, color="k", lw=0.8)
        bottom.axvline(wc, color="C2", ls="--", lw=0.9)
        bottom.annotate("", xy=(wc, -180.0 + m["phase_margin_deg"]), xytext=(wc, -180.0),
                        arrowprops={"arrowstyle": "<->", "color": "C2"})
        label = f"PM {m['phase_margin_deg']:.1f}° at {wc:.3g} rad/s"
        for kind, gm, wpc in marks:
            color = "C3" if kind == "increase" else "C1"
            top.annotate("", xy=(wpc, -gm), xytext=(wpc, 0.0),
                         arrowprops={"arrowstyle": "<->", "color": color})
            top.axvline(wpc, color=color, ls=":", lw=0.9)
            reported = " (margin)" if gm == m["gain_margin_db"] else ""
            label += f"\nGM {gm:+.1f} dB at {wpc:.3g} rad/s{reported}"
        if not marks:
            label += "\nGM inf"
        bottom.text(0.03, 0.05, label, transform=bottom.transAxes, fontsize=8,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        bottom.set_xlabel("frequency [rad/s]")
        bottom.set_ylabel("phase [deg]")
    if title:
        fig.suptitle(title)
    if axes is None:
        fixed_margins(fig, top=0.75, hspace=0.12, wspace=0.32)
    return fig


LINEAR_STEP_POINTS = 4001
"""Samples of a drawn linear step response of given length."""


def plot_linear_steps(closed_loops: dict, *, axes=None, title=None, t_final=None, labels=None):
    """Unit step responses of the closed loops ``T = L/(1 + L)``, one panel per axis, with
    each response's rise, settling and overshoot marked (:func:`step_marks`).

    ``closed_loops`` maps axis -> LTI, or axis -> list of LTIs (one line each, ``labels``);
    ``t_final`` [s] the length of the records, one for all or ``{axis: length}`` (e.g. the
    ``t_final_s`` of :func:`bluerov_cli.metrics.linear_step_metrics`, inside which the
    response settles), by default python-control's choice.
    """
    import control  # lazy: python-control costs start-up that the figures of a run do not need

    names = list(closed_loops)
    fig, panels = new_axes(axes, len(names), sharex=False, figsize=(9, 2.5 * len(names) + 0.6))
    for ax, axis in zip(panels, names):
        systems = closed_loops[axis]
        systems = systems if isinstance(systems, list | tuple) else [systems]
        length = t_final.get(axis) if isinstance(t_final, dict) else t_final
        grid = (np.linspace(0.0, length, LINEAR_STEP_POINTS)
                if length is not None and np.isfinite(length) else None)
        settled = 0.0  # twice the latest settling time [s]
        for k, system in enumerate(systems):
            response = control.step_response(system, T=grid)
            y = np.squeeze(response.outputs)
            ax.plot(response.time, y, color=f"C{k}", lw=1.2,
                    label=None if labels is None else labels[k])
            marks = mark_step([ax], response.time, y, 1.0, 0.0, transient_s=math.inf,
                               color=f"C{k}", where=k)
            settled = max(settled, 2.0 * marks["settling_time_s"])
        # From the step (the margins of the whole record would start it before 0); the
        # record may go on long after the settling: show the step.
        ax.set_xlim(0.0, min(settled, float(response.time[-1])) if 0.0 < settled < math.inf
                    else float(response.time[-1]))
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{AXIS_TITLES.get(axis, axis)} [-]")
        ax.set_xlabel("time [s]")
    mark_legend(panels[0])
    if title:
        panels[0].set_title(title)
    if axes is None:
        fixed_margins(fig, top=0.4, hspace=0.38)
    return fig


def plot_linear_vs_nonlinear(closed_loops: dict, result, *, axes=None, title=None,
                             transient_s=TRANSIENT_S):
    """The linear step response of each axis beside the nonlinear run of the same gains, the
    transient (rise, settling and overshoot of both marked) beside the whole record.

    Both are normalised by the step (0 at the start, 1 at the set-point), so the difference the
    paper warns of — current, saturation, coupling — shows directly.
    """
    import control  # lazy: python-control costs start-up that the figures of a run do not need

    names = list(closed_loops)
    fig, grid = time_grid(axes, len(names))
    t = result.time_s
    transient_s = transient_length(t, transient_s)
    sc = result.scenarios[0]
    for row, (axis, name, i) in enumerate(zip(names, ("x", "y", "psi"), range(3))):
        step = sc.target[i] - sc.initial_state[i]
        curves = {"linear model": np.squeeze(control.step_response(closed_loops[axis],
                                                                   T=t).outputs),
                  "nonlinear, with current": (result.signal(name)[:, 0] - sc.initial_state[i])
                  / step}
        for k, (label, y) in enumerate(curves.items()):
            time_pair(grid[row], t, y, transient_s=transient_s, color=f"C{k}", label=label)
            mark_step(grid[row], t, y, 1.0, 0.0, transient_s=transient_s, color=f"C{k}",
                       where=k)
        for ax in grid[row]:
            ax.axhline(1.0, color="k", ls="--", lw=0.8)
        grid[row, 0].set_ylabel(f"{AXIS_TITLES[axis]} [-]")
    mark_legend(grid[0, 0])
    return finish_time_grid(fig, grid, title, transient_s, legend=False)


def write_tuning_plots(folder, plants: dict, gains, margins: dict, trajectory, *, title,
                       figure_format="png", share=(0, 1)) -> list:
    """The figures of ``bluerov tune``: Bode plot with margins, linear step responses and, with a
    nonlinear run, linear against nonlinear response; returns the paths written.

    ``share`` ``(k, n)`` draws only the ``k``-th of ``n`` shares of about equal cost
    (:func:`~bluerov_cli.plots.parts.write_share`).
    """
    loops = {axis: gains[axis].transfer_function() * plants[axis] for axis in plants}
    closed = {axis: setpoint_response(gains[axis], plants[axis]) for axis in plants}
    draw = {"bode": lambda: plot_loop_bode(loops, margins=margins, title=f"{title}: open loop"),
            "steps": lambda: plot_linear_steps(
                closed, title=f"{title}: linear step responses",
                t_final={axis: margins[axis].get("t_final_s") for axis in closed})}
    if trajectory is not None:
        draw["linear-vs-nonlinear"] = lambda: plot_linear_vs_nonlinear(
            closed, trajectory, title=f"{title}: linear vs nonlinear")
    return write_share(folder, draw, share, figure_format)


# --- sweeps ---------------------------------------------------------------------------------

STEP_PANELS = (("rise_time_s", "rise time [s]"), ("settling_time_s", "settling time [s]"),
               ("overshoot_pct", "overshoot [%]"), ("gain_margin_db", "gain margin [dB]"))
SERIES = {"x_m": "x [m]", "y_m": "y [m]", "psi_deg": "heading [deg]"}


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
    """The recorded variables (columns of :data:`SERIES`) that every fixed/re-tuned pair of an
    objective draws as one indistinguishable curve (e.g. heading, when no pair re-tunes yaw):
    Figures 19-21 draw them in the first row only."""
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
:data:`MAP_LABEL_PT`."""

MAP_LABEL_PT = 7.0
"""Size of the labels in the cells of maps [pt]."""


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
