"""Every figure of bluerov. Each takes ``ax=None`` (or ``axes=None``) and returns the figure.

The figures are in one module per command (:mod:`.run`, :mod:`.tuning`, :mod:`.sweep`,
:mod:`.compare`, :mod:`.sensitivity`, :mod:`.capability`) over the pieces they share
(:mod:`.parts`), and all of them are here, so that ``plots.plot_positions`` is the figure
whichever module draws it (a command's drawing process calls ``plots.write_run_plots`` by name:
:func:`bluerov_cli.drawing.draw_figures`).

The Agg backend is used throughout (set here, before any of the modules imports pyplot);
nothing is ever shown on screen.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # before pyplot is imported, here and in .parts
import matplotlib.pyplot as plt  # noqa: E402

from bluerov_cli.plots import parts  # noqa: E402
from bluerov_cli.plots.capability import (  # noqa: E402
    plot_capability,
    plot_capability_polars,
    write_capability_plot,
)
from bluerov_cli.plots.compare import (  # noqa: E402
    plot_compare,
    write_compare_plots,
)
from bluerov_cli.plots.parts import (
    FIGURE_FORMATS,  # noqa: E402
    TRANSIENT_S,  # noqa: E402
    save,  # noqa: E402
)
from bluerov_cli.plots.run import (  # noqa: E402
    LIMIT_IN_REACH,
    POSITION_LABELS,
    THRUST_LABELS,
    plot_positions,
    plot_thrust,
    plot_thrusters,
    plot_track,
    write_run_plots,
)
from bluerov_cli.plots.sensitivity import (  # noqa: E402
    HEATMAP_CELL_IN,
    SENSITIVITY_METRICS,
    plot_determination,
    plot_sensitivity,
    plot_sensitivity_heatmaps,
    write_sensitivity_plots,
)
from bluerov_cli.plots.sweep import (  # noqa: E402
    CONTROLLER_STYLES,
    ENVELOPE_CELL_IN,
    INDISTINGUISHABLE,
    STEP_PANELS,
    VARIABLE_AXES,
    identical_groups,
    plot_case_series,
    plot_case_step_metrics,
    plot_envelope,
    plot_fixed_vs_tuned,
    plot_monte_carlo,
    plot_objectives_series,
    shared_pair_variables,
    tuned_pairs,
    write_sweep_plots,
)
from bluerov_cli.plots.tuning import (  # noqa: E402
    AXIS_TITLES,
    LINEAR_STEP_POINTS,
    plot_linear_steps,
    plot_linear_vs_nonlinear,
    plot_loop_bode,
    write_tuning_plots,
)

__all__ = [
    "AXIS_TITLES", "CONTROLLER_STYLES", "ENVELOPE_CELL_IN", "FIGURE_FORMATS",
    "HEATMAP_CELL_IN", "INDISTINGUISHABLE", "LIMIT_IN_REACH", "LINEAR_STEP_POINTS",
    "POSITION_LABELS", "SENSITIVITY_METRICS", "STEP_PANELS", "THRUST_LABELS", "TRANSIENT_S",
    "VARIABLE_AXES", "identical_groups", "parts", "plot_capability", "plot_capability_polars",
    "plot_case_series", "plot_case_step_metrics", "plot_compare", "plot_determination",
    "plot_envelope", "plot_fixed_vs_tuned", "plot_linear_steps", "plot_linear_vs_nonlinear",
    "plot_loop_bode", "plot_monte_carlo", "plot_objectives_series", "plot_positions",
    "plot_sensitivity", "plot_sensitivity_heatmaps", "plot_thrust", "plot_thrusters",
    "plot_track", "plt", "save", "shared_pair_variables", "tuned_pairs",
    "write_capability_plot", "write_compare_plots", "write_run_plots",
    "write_sensitivity_plots", "write_sweep_plots", "write_tuning_plots"]
