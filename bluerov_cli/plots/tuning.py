"""The figures of ``bluerov tune``: the loops' Bode plots, the linear steps and the linear
loop beside the nonlinear model."""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from bluerov_cli.metrics import setpoint_response
from bluerov_cli.plots.parts import (
    TRANSIENT_S,
    finish_time_grid,
    fixed_margins,
    mark_legend,
    mark_step,
    new_axes,
    time_grid,
    time_pair,
    transient_length,
    write_share,
)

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
