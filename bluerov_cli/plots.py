"""Every figure of bluerov. Each takes ``ax=None`` (or ``axes=None``) and returns the figure.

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


def _finish_time_panels(fig, axes, title):
    """Legend on the first panel, time label on the last, title on top."""
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    return fig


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
    setpoint = result.scenarios[0].target
    for ax, name, target in zip(axes, ("x", "y", "psi"), setpoint):
        _spread(ax, t, _display(name, result.signal(name)), color, label)
        ax.axhline(_display(name, target), color="k", ls="--", lw=0.9, label="set-point")
        ax.set_ylabel(POSITION_LABELS[name])
    return _finish_time_panels(fig, axes, title)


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
    return _finish_time_panels(fig, axes, title)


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


AXIS_TITLES = {"surge": "surge (x)", "sway": "sway (y)", "yaw": "yaw (heading)"}


def plot_loop_bode(loops: dict, *, margins: dict, axes=None, title=None):
    """Bode plot of each axis's open loop ``L = C G`` with gain crossover and margins marked.

    Parameters
    ----------
    loops : dict
        ``{axis: control LTI}`` open loops.
    margins : dict
        ``{axis: loop_margins(...)}`` (crossover, phase margin, phase crossover, gain margin).
    """
    import control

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
        omega = np.logspace(np.log10(wc) - 3, np.log10(wc) + 3, 800)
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
        wpc = m.get("phase_crossover_rad_s", math.nan)
        if np.isfinite(m["gain_margin_db"]) and np.isfinite(wpc):
            top.annotate("", xy=(wpc, -m["gain_margin_db"]), xytext=(wpc, 0.0),
                         arrowprops={"arrowstyle": "<->", "color": "C3"})
            top.axvline(wpc, color="C3", ls=":", lw=0.9)
            label += f"\nGM {m['gain_margin_db']:.1f} dB at {wpc:.3g} rad/s"
        else:
            label += "\nGM inf"
        bottom.text(0.03, 0.05, label, transform=bottom.transAxes, fontsize=8,
                    bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})
        bottom.set_xlabel("frequency [rad/s]")
        bottom.set_ylabel("phase [deg]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_linear_steps(closed_loops: dict, *, axes=None, title=None, t_final=None, labels=None):
    """Unit step responses of the closed loops ``T = L/(1 + L)``, one panel per axis.

    ``closed_loops`` maps axis -> LTI, or axis -> list of LTIs (one line each, ``labels``).
    """
    import control

    names = list(closed_loops)
    fig, panels = _new_axes(axes, len(names), sharex=False, figsize=(9, 2.5 * len(names) + 0.6))
    for ax, axis in zip(panels, names):
        systems = closed_loops[axis]
        systems = systems if isinstance(systems, list | tuple) else [systems]
        for k, system in enumerate(systems):
            response = control.step_response(system, T=t_final)
            ax.plot(response.time, np.squeeze(response.outputs), color=f"C{k}", lw=1.2,
                    label=None if labels is None else labels[k])
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{AXIS_TITLES.get(axis, axis)} [-]")
        ax.set_xlabel("time [s]")
    if labels is not None:
        panels[0].legend(loc="best", fontsize=8)
    if title:
        panels[0].set_title(title)
    fig.tight_layout()
    return fig


def plot_linear_vs_nonlinear(closed_loops: dict, result, *, axes=None, title=None):
    """The linear step response of each axis beside the nonlinear run of the same gains.

    Both are normalised by the step (0 at the start, 1 at the set-point), so the difference the
    paper warns of — current, saturation, coupling — shows directly.
    """
    import control

    names = list(closed_loops)
    fig, panels = _new_axes(axes, len(names), sharex=True)
    t = result.time_s
    sc = result.scenarios[0]
    for ax, axis, name, i in zip(panels, names, ("x", "y", "psi"), range(3)):
        y = result.signal(name)[:, 0]
        step = sc.target[i] - sc.initial_state[i]
        response = control.step_response(closed_loops[axis], T=t)
        ax.plot(t, np.squeeze(response.outputs), color="C0", lw=1.2, label="linear model")
        ax.plot(t, (y - sc.initial_state[i]) / step, color="C1", lw=1.2,
                label="nonlinear, with current")
        ax.axhline(1.0, color="k", ls="--", lw=0.8)
        ax.set_ylabel(f"{AXIS_TITLES[axis]} [-]")
    return _finish_time_panels(fig, panels, title)


def write_tuning_plots(folder, plants: dict, gains, margins: dict, trajectory, *, title):
    """The figures of ``bluerov tune``: Bode plot with margins, linear step responses and, with a
    nonlinear run, linear against nonlinear response."""
    from pathlib import Path

    import control

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    loops = {axis: gains[axis].transfer_function() * plants[axis] for axis in plants}
    closed = {axis: control.feedback(loop, 1) for axis, loop in loops.items()}
    save(plot_loop_bode(loops, margins=margins, title=f"{title}: open loop"), folder / "bode.png")
    save(plot_linear_steps(closed, title=f"{title}: linear step responses"), folder / "steps.png")
    if trajectory is not None:
        save(plot_linear_vs_nonlinear(closed, trajectory, title=f"{title}: linear vs nonlinear"),
             folder / "linear-vs-nonlinear.png")


# --- sweeps ---------------------------------------------------------------------------------

STEP_PANELS = (("rise_time_s", "rise time [s]"), ("settling_time_s", "settling time [s]"),
               ("overshoot_pct", "overshoot [%]"), ("gain_margin_db", "gain margin [dB]"))
SERIES = {"x_m": "x [m]", "y_m": "y [m]", "psi_deg": "heading [deg]"}


def plot_case_step_metrics(metrics, objective: str, *, axes=None, title=None):
    """Step-response metrics per case for one objective (the paper's Figures 14-15).

    Bars: the linear step response of each case's gains on its own linearised plant (what the
    paper plots); dots: the same metric from the nonlinear run (median over samples), which the
    paper does not show. Non-finite values (unstable, never settled) are marked with a cross at
    the top of the panel.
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
        ax.set_xticks(x, cases, rotation=35, ha="right", fontsize=8)
        ax.set_ylabel(label)
    panels[0].legend(fontsize=8, loc="best")
    fig.suptitle(title or f"{objective}: step-response metrics per case "
                 "(bars linear, dots nonlinear; x = unstable or not settled)")
    fig.tight_layout()
    return fig


MAX_LINE_POINTS = 2000
"""Long records are thinned to this many points per line for drawing (no visible change)."""


def _thin(rows):
    step = max(1, len(rows) // MAX_LINE_POINTS)
    return rows.iloc[::step]


def plot_case_series(series, variable: str, objectives, *, axes=None, title=None):
    """One variable of every case (first sample), one panel per objective (Figures 16-18)."""
    fig, panels = _new_axes(axes, len(objectives), sharex=True)
    for ax, objective in zip(panels, objectives):
        frame = series[(series["objective"] == objective) & (series["sample"] == 0)]
        for k, (case, rows) in enumerate(frame.groupby("case", sort=False)):
            rows = _thin(rows)
            ax.plot(rows["time_s"], rows[variable], lw=1.0, color=f"C{k % 10}", label=case)
        ax.set_ylabel(SERIES.get(variable, variable))
        ax.set_title(f"{objective}", fontsize=10)
    panels[0].legend(fontsize=7, ncol=3, loc="best")
    panels[-1].set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


def tuned_pairs(cases) -> list[tuple[str, str]]:
    """``(fixed, tuned)`` case names that differ only by ``-fx-`` / ``-tn-``."""
    names = set(cases)
    return [(c.replace("-tn-", "-fx-"), c) for c in cases
            if "-tn-" in c and c.replace("-tn-", "-fx-") in names]


def plot_fixed_vs_tuned(series, objective: str, *, axes=None, title=None):
    """Fixed against re-tuned gains (Figures 19-21): a row per case pair, x, y and heading."""
    frame = series[(series["objective"] == objective) & (series["sample"] == 0)]
    pairs = tuned_pairs(list(dict.fromkeys(frame["case"]))) or [(None, None)]
    if axes is None:
        fig, grid = plt.subplots(len(pairs), len(SERIES), figsize=(15, 2.6 * len(pairs) + 0.8),
                                 sharex=True, squeeze=False)
    else:
        grid = np.asarray(axes).reshape(len(pairs), len(SERIES))
        fig = grid[0, 0].figure
    for row, (fixed, tuned) in enumerate(pairs):
        for col, variable in enumerate(SERIES):
            ax = grid[row, col]
            for name, color, label in ((fixed, "C0", "fixed"), (tuned, "C1", "re-tuned")):
                rows = _thin(frame[frame["case"] == name])
                ax.plot(rows["time_s"], rows[variable], color=color, lw=1.0,
                        label=f"{label}: {name}")
            ax.set_ylabel(SERIES[variable])
            if col == 0:
                ax.legend(fontsize=7, loc="best")
    for ax in grid[-1]:
        ax.set_xlabel("time [s]")
    fig.suptitle(title or f"{objective}: fixed vs re-tuned gains")
    fig.tight_layout()
    return fig


def plot_monte_carlo(series, case: str, objective: str, *, axes=None, title=None):
    """Median and 5-95 % band over the samples of one case, x, y and heading."""
    frame = series[(series["case"] == case) & (series["objective"] == objective)]
    fig, panels = _new_axes(axes, 3, sharex=True)
    for ax, variable in zip(panels, SERIES):
        table = frame.pivot_table(index="time_s", columns="sample", values=variable)
        _spread(ax, table.index.to_numpy(), table.to_numpy(), "C0", variable)
        ax.set_ylabel(SERIES[variable])
    return _finish_time_panels(
        fig, panels, title or f"{case}, {objective}: {frame['sample'].nunique()} samples")


def plot_envelope(metrics, metric: str = "rms_error_last_100s", *, objective=None, axes=None,
                  title=None):
    """Median of a metric over current speed × heading, one map per axis."""
    frame = metrics if objective is None else metrics[metrics["objective"] == objective]
    axes_names = [a for a in ("surge", "sway", "yaw") if a in set(frame["axis"])]
    if axes is None:
        fig, panels = plt.subplots(1, len(axes_names), figsize=(5.2 * len(axes_names), 4.4),
                                   squeeze=False)
        panels = panels[0]
    else:
        panels = np.ravel(axes)
        fig = panels[0].figure
    for ax, axis in zip(panels, axes_names):
        rows = frame[frame["axis"] == axis]
        table = rows.pivot_table(index="current_speed_mps", columns="current_heading_deg",
                                 values=metric, aggfunc="median")
        values = np.ma.masked_invalid(table.to_numpy(dtype=float))
        mesh = ax.pcolormesh(np.arange(table.shape[1] + 1), np.arange(table.shape[0] + 1),
                             values, cmap="viridis", shading="flat")
        ax.set_xticks(np.arange(table.shape[1]) + 0.5, [f"{v:g}" for v in table.columns])
        ax.set_yticks(np.arange(table.shape[0]) + 0.5, [f"{v:g}" for v in table.index])
        ax.set_xlabel("current heading [deg]")
        ax.set_ylabel("current speed [m/s]")
        unit = rows["unit"].iloc[0] if "unit" in rows and len(rows) else ""
        fig.colorbar(mesh, ax=ax, label=f"{metric} [{unit}]")
        ax.set_title(axis)
        for (r, c), v in np.ndenumerate(table.to_numpy(dtype=float)):
            ax.text(c + 0.5, r + 0.5, f"{v:.2g}" if np.isfinite(v) else "–", ha="center",
                    va="center", fontsize=7, color="w")
    fig.suptitle(title or f"median {metric} over speed × heading"
                 + (f" ({objective})" if objective else ""))
    fig.tight_layout()
    return fig


def write_sweep_plots(folder, results_folder, metrics) -> list:
    """Every figure a sweep's results support; returns the paths written."""
    from pathlib import Path

    import pandas as pd

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []

    def keep(fig, name):
        save(fig, folder / name)
        written.append(folder / name)

    objectives = list(dict.fromkeys(metrics["objective"]))
    grid_sweep = metrics.groupby(["current_speed_mps", "current_heading_deg"]).ngroups > 4
    if grid_sweep:
        for objective in objectives:
            keep(plot_envelope(metrics, objective=objective), f"envelope-{objective}.png")
    else:
        for objective in objectives:
            keep(plot_case_step_metrics(metrics, objective), f"step-metrics-{objective}.png")
    series_path = Path(results_folder) / "timeseries.csv"
    if series_path.is_file() and not grid_sweep:
        series = pd.read_csv(series_path)
        for variable in SERIES:
            keep(plot_case_series(series, variable, objectives,
                                  title=f"{SERIES[variable]} of every case"),
                 f"cases-{variable.split('_')[0]}.png")
        if tuned_pairs(list(dict.fromkeys(series["case"]))):
            for objective in objectives:
                keep(plot_fixed_vs_tuned(series, objective), f"fixed-vs-tuned-{objective}.png")
        if series["sample"].nunique() > 1:
            for (case, objective), _ in series.groupby(["case", "objective"], sort=False):
                keep(plot_monte_carlo(series, case, objective),
                     f"monte-carlo-{case}-{objective}.png")
    return written
