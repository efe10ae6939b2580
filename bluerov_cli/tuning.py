"""The objective search of Section 3.3 / 6.2 and the tuning of cases.

:func:`grid_search` runs :func:`bluerov_cli.design.design_pid` over a grid of bandwidths and
phase margins and picks a point that meets an :class:`Objective` (the paper's "balanced" and
"rapid" tuning goals); :func:`tune_case` does so for each axis of a case, and :func:`retune`
restores a case's bandwidth and phase margin on another operating point (Section 5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from bluerov_cli import __version__
from bluerov_cli.design import (
    DesignResult,
    _design,
    _optional_positive,
    _validate_design_inputs,
    _validate_plant,
    design_pid,
    filter_coefficient,
)
from bluerov_cli.errors import InfeasibleDesign
from bluerov_cli.integrate import RK4_REAL_STABILITY_LIMIT
from bluerov_cli.linearize import axis_plants, case_operating_point, numerical_linearisation
from bluerov_cli.metrics import (
    _closed_loop_step_metrics,
    linear_step_metrics,
    loop_margins,
    setpoint_loop,
)
from bluerov_cli.pid import GainSet
from bluerov_cli.simulate import simulate

N_MAX_STEP_FRACTION = 0.5
"""Default cap of the filter coefficient as a fraction of RK4's real-axis stability limit at the
case's step, ``N <= 0.5 * 2.78/dt``: there one RK4 step damps the filter mode by 0.28 against
the exact 0.25, where at the limit itself the mode would not decay at all."""

SELECT_RULES = ("max-integral-gain", "min-rise-time", "min-settling-time")
"""How :func:`grid_search` picks among the grid points that meet an objective."""



# --- objective search -----------------------------------------------------------------------


def _grid(name, grid, *, lower, upper):
    try:
        lo, hi, n = grid
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be (lo, hi, n), got {grid!r}") from None
    lo, hi = float(lo), float(hi)
    if isinstance(n, bool) or int(n) != n or int(n) < 1:
        raise ValueError(f"{name}: n must be a positive integer, got {n!r}")
    n = int(n)
    if not (math.isfinite(lo) and math.isfinite(hi) and lower < lo <= hi < upper):
        raise ValueError(f"{name} needs {lower:g} < lo <= hi < {upper:g}, got ({lo}, {hi})")
    if n == 1 and lo != hi:
        raise ValueError(f"{name}: a single point needs lo == hi, got ({lo}, {hi})")
    if n > 1 and lo == hi:  # n copies of one design
        raise ValueError(f"{name}: {n} points need lo < hi, got lo = hi = {lo:g}")
    return (lo, hi, n)


@dataclass(frozen=True)
class Objective:
    """Tuning goal: bounds on the linear closed loop and a grid to search (Section 3.3).

    Parameters
    ----------
    name : str
        Short name, e.g. ``balanced``.
    rise_time_max_s : float or None
        Upper bound on the 10-90 % rise time [s]; None for no bound.
    settling_time_max_s : float or None
        Upper bound on the 2 % settling time [s].
    overshoot_max_pct : float or None
        Upper bound on the overshoot of eq. (7) [%].
    gain_margin_min_db : float or None
        Lower bound on ``|GM|`` [dB], in both directions: the gain-increase margin must be at
        least this and the gain-reduction margin at most minus this (equivalently, MATLAB's gain
        margin, the one closest to 0 dB, at least this in magnitude).
    gain_reduction_margin_min_db : float or None
        Its own bound [dB] on the gain-reduction margin, which must then be at most minus this
        (``gain_margin_min_db`` then bounds the increase margin only); None: as
        ``gain_margin_min_db``.
    select : str
        Rule among the points meeting every bound: ``"max-integral-gain"`` (largest ``Ki``;
        integral action rejects a steady current), ``"min-rise-time"`` or
        ``"min-settling-time"``.
    bandwidth_grid : tuple (lo, hi, n)
        Crossover frequencies [rad/s], ``n`` points spaced logarithmically from ``lo`` to ``hi``.
    phase_margin_grid : tuple (lo, hi, n)
        Phase margins [deg], ``n`` points spaced linearly, within (0, 180).
    """

    name: str
    rise_time_max_s: float | None = None
    settling_time_max_s: float | None = None
    overshoot_max_pct: float | None = None
    gain_margin_min_db: float | None = None
    gain_reduction_margin_min_db: float | None = None
    select: str = "max-integral-gain"
    bandwidth_grid: tuple = (0.3, 3.0, 12)
    phase_margin_grid: tuple = (40.0, 80.0, 9)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        for key in ("rise_time_max_s", "settling_time_max_s"):
            object.__setattr__(self, key, _optional_positive(key, getattr(self, key)))
        object.__setattr__(self, "overshoot_max_pct",
                           _optional_positive("overshoot_max_pct", self.overshoot_max_pct,
                                              allow_zero=True))
        for key in ("gain_margin_min_db", "gain_reduction_margin_min_db"):
            object.__setattr__(self, key, _optional_positive(key, getattr(self, key),
                                                             allow_zero=True))
        if self.select not in SELECT_RULES:
            raise ValueError(f"select must be one of {', '.join(SELECT_RULES)}, got "
                             f"{self.select!r}")
        object.__setattr__(self, "bandwidth_grid",
                           _grid("bandwidth_grid", self.bandwidth_grid, lower=0.0,
                                 upper=math.inf))
        object.__setattr__(self, "phase_margin_grid",
                           _grid("phase_margin_grid", self.phase_margin_grid, lower=0.0,
                                 upper=180.0))

    @property
    def bandwidths_rad_s(self) -> np.ndarray:
        """The bandwidth grid [rad/s], logarithmically spaced."""
        lo, hi, n = self.bandwidth_grid
        return np.geomspace(lo, hi, n)

    @property
    def phase_margins_deg(self) -> np.ndarray:
        """The phase-margin grid [deg], linearly spaced."""
        lo, hi, n = self.phase_margin_grid
        return np.linspace(lo, hi, n)

    def violations(self, metrics: dict) -> list[str]:
        """The bounds that ``metrics`` miss, one short sentence each (empty if all are met).

        Parameters
        ----------
        metrics : dict
            Any of ``rise_time_s`` [s], ``settling_time_s`` [s], ``overshoot_pct`` [%],
            ``gain_increase_margin_db`` and ``gain_reduction_margin_db`` [dB], from the linear
            closed loop (:func:`bluerov_cli.metrics.linear_step_metrics`) or from a time-domain
            run; without the two directional margins, MATLAB's ``gain_margin_db`` is checked
            in magnitude. Missing or None entries are not checked; a NaN value misses its bound.

        Returns
        -------
        list of str
            E.g. ``["rise 1.8 s > 1.5 s", "gain reduction margin -3.2 dB > -5 dB"]``.
        """
        reduction_bound = (self.gain_margin_min_db if self.gain_reduction_margin_min_db is None
                           else self.gain_reduction_margin_min_db)
        directional = any(metrics.get(key) is not None for key in
                          ("gain_increase_margin_db", "gain_reduction_margin_db"))
        magnitude = metrics.get("gain_margin_db")
        checks = [
            ("rise", metrics.get("rise_time_s"), self.rise_time_max_s, "s", "max"),
            ("settling", metrics.get("settling_time_s"), self.settling_time_max_s, "s", "max"),
            ("overshoot", metrics.get("overshoot_pct"), self.overshoot_max_pct, "%", "max"),
        ]
        if directional:
            checks += [
                ("gain increase margin", metrics.get("gain_increase_margin_db"),
                 self.gain_margin_min_db, "dB", "min"),
                ("gain reduction margin", metrics.get("gain_reduction_margin_db"),
                 None if reduction_bound is None else -reduction_bound, "dB", "max"),
            ]
        else:
            checks.append(("|gain margin|", None if magnitude is None else abs(float(magnitude)),
                           self.gain_margin_min_db, "dB", "min"))
        out = []
        for label, value, bound, unit, kind in checks:
            if bound is None or value is None:
                continue
            value = float(value)
            if math.isnan(value):
                out.append(f"{label} undefined (NaN)")
            elif kind == "max" and not value <= bound:
                out.append(f"{label} {value:.3g} {unit} > {bound:g} {unit}")
            elif kind == "min" and not value >= bound:
                out.append(f"{label} {value:.3g} {unit} < {bound:g} {unit}")
        return out


PAPER_OBJECTIVES = {
    "balanced": Objective("balanced", rise_time_max_s=1.5, settling_time_max_s=30.0,
                          overshoot_max_pct=30.0, gain_margin_min_db=5.0),
    "rapid": Objective("rapid", rise_time_max_s=1.0, settling_time_max_s=10.0),
}
"""The two tuning goals of Section 3.3 of the paper (with this module's default grids)."""


_BOUND_LABELS = ("gain increase margin", "gain reduction margin", "|gain margin|")
"""Labels of :meth:`Objective.violations` of more than one word (the others are one word)."""

_METRIC_KEYS = ("rise_time_s", "settling_time_s", "overshoot_pct", "gain_margin_db",
                "gain_increase_margin_db", "gain_reduction_margin_db", "phase_margin_deg",
                "crossover_rad_s", "ms", "closed_loop_stable")


@dataclass(frozen=True)
class GridSearchResult:
    """Every grid point of :func:`grid_search` and the chosen one.

    Parameters
    ----------
    objective : Objective
        The objective searched for.
    records : list of dict
        One flat record per grid point, in grid order (bandwidth outer, phase margin inner):
        ``bandwidth_target_rad_s``, ``phase_margin_target_deg``, ``i_bandwidth``,
        ``i_phase_margin``, ``designed`` (a PID exists), ``meets_objective``, ``reason`` (why the
        design failed, or the bounds missed, ``"; "``-joined), the gains ``kp``, ``ki``, ``kd``,
        ``n``, ``alpha``, and the linear metrics ``rise_time_s``, ``settling_time_s``,
        ``overshoot_pct``, ``gain_margin_db`` (MATLAB's, closest to 0 dB),
        ``gain_increase_margin_db``, ``gain_reduction_margin_db``, ``phase_margin_deg``,
        ``crossover_rad_s``, ``ms``, ``closed_loop_stable``; NaN where there is no design.
    best_index : int
        Index of the chosen record.
    best : DesignResult
        The chosen design.
    setpoint_weights : tuple of float
        The set-point weights ``(b, c)`` every design of the grid has.
    """

    objective: Objective
    records: list = field(repr=False)
    best_index: int
    best: DesignResult
    setpoint_weights: tuple = (1.0, 1.0)

    @property
    def best_record(self) -> dict:
        """The record of the chosen grid point."""
        return self.records[self.best_index]


def _select(records, indices, rule):
    if rule == "max-integral-gain":
        values = [-records[i]["ki"] for i in indices]
    elif rule == "min-rise-time":
        values = [records[i]["rise_time_s"] for i in indices]
    else:
        values = [records[i]["settling_time_s"] for i in indices]
    return indices[int(np.argmin(values))]  # first of equals: grid order decides ties


_POINT_KEYS = ("kp", "ki", "kd", "n", "alpha") + _METRIC_KEYS
"""Gains and linear metrics of one design point, in the column order of the records."""


def design_point(plant, bandwidth, phase_margin_deg, *, n_factor=100.0, ms_max=2.0, alpha=None,
                 single_crossover=True, max_filter_rad_s=None,
                 n_max_rad_s=None) -> tuple[dict, DesignResult | None]:
    """:func:`design_pid` at one (bandwidth, phase margin) with the linear metrics of the result.

    The step through which :func:`grid_search` (and the sensitivity study of
    :mod:`bluerov_cli.analysis`) evaluates each grid point.

    Parameters
    ----------
    plant : control.LTI
        Continuous-time SISO plant.
    bandwidth : float
        Gain-crossover frequency [rad/s].
    phase_margin_deg : float
        Phase margin [deg].
    n_factor, ms_max, alpha, single_crossover
        As for :func:`design_pid`.
    max_filter_rad_s : float, optional
        Refuse the point if its ``N`` reaches this [rad/s].
    n_max_rad_s : float, optional
        Cap on the filter coefficient, ``N = min(n_factor * bandwidth, n_max_rad_s)`` [rad/s].

    Returns
    -------
    record : dict
        ``designed`` (a PID exists), ``reason`` (why not, else ""), ``kp``, ``ki``, ``kd``,
        ``n``, ``alpha`` and the linear metrics ``rise_time_s`` [s], ``settling_time_s`` [s],
        ``overshoot_pct`` [%], ``gain_margin_db`` (MATLAB's), ``gain_increase_margin_db``,
        ``gain_reduction_margin_db`` [dB], ``phase_margin_deg`` [deg],
        ``crossover_rad_s`` [rad/s], ``ms`` [-], ``closed_loop_stable``; NaN without a design.
    design : DesignResult or None
    """
    plant_tf = _validate_plant(plant)
    bandwidth, phase_margin_deg, n_factor, ms_max, alpha = _validate_design_inputs(
        bandwidth, phase_margin_deg, n_factor, ms_max, alpha)
    return _design_point(plant_tf, bandwidth, phase_margin_deg, n_factor, ms_max, alpha,
                         single_crossover, max_filter_rad_s,
                         _optional_positive("n_max_rad_s", n_max_rad_s))


def _design_point(plant_tf, bandwidth, pm, n_factor, ms_max, alpha, single_crossover,
                  max_filter_rad_s, n_max_rad_s=None, setpoint_weights=(1.0, 1.0)):
    """:func:`design_point` on validated inputs; the step from the set-point of the design
    with the set-point weights ``(b, c)``."""
    n = filter_coefficient(bandwidth, n_factor, n_max_rad_s)
    if max_filter_rad_s is not None and n >= max_filter_rad_s:
        reason = (f"N = {n:.4g} rad/s is too fast for the simulation step "
                  f"(N must stay below {max_filter_rad_s:.4g})")
        design = None
    else:
        try:
            design, margins = _design(plant_tf, bandwidth, pm, n, ms_max, alpha,
                                      single_crossover)
        except InfeasibleDesign as exc:
            reason, design = str(exc), None
    if design is None:
        record = {"designed": False, "reason": reason, **dict.fromkeys(_POINT_KEYS, math.nan)}
        record["closed_loop_stable"] = False
        return record, None
    b, c = setpoint_weights
    weighted = replace(design.gains, b=b, c=c)
    metrics = _closed_loop_step_metrics(design.gains.transfer_function() * plant_tf, margins,
                                        setpoint_loop=setpoint_loop(weighted, plant_tf))
    g = design.gains
    record = {"designed": True, "reason": "", "kp": g.kp, "ki": g.ki, "kd": g.kd, "n": g.n,
              "alpha": design.alpha, **{key: metrics[key] for key in _METRIC_KEYS}}
    return record, design


def grid_search(plant, objective, *, n_factor=100.0, ms_max=2.0, alpha=None,
                single_crossover=True, max_filter_rad_s=None,
                n_max_rad_s=None, setpoint_weights=(1.0, 1.0)) -> GridSearchResult:
    """Design a PID at every (bandwidth, phase margin) of the objective's grid and pick one.

    At each grid point :func:`design_pid` is tried; the linear closed loop of a design
    is measured by :func:`bluerov_cli.metrics.linear_step_metrics` and checked against the
    objective's bounds. Among the points that meet all bounds the objective's ``select`` rule
    chooses (DESIGN §4, Section 6.2 of the paper).

    Parameters
    ----------
    plant : control.LTI
        Continuous-time SISO plant of one axis, e.g. force [N] to position [m].
    objective : Objective
        Bounds, selection rule and grid.
    n_factor : float
        ``N = n_factor * bandwidth`` [-].
    ms_max : float or None
        Bound on the peak sensitivity of each design [-].
    alpha : float, optional
        Fixed ``Td/Ti`` of every design [-]; by default each design maximises ``Ki``.
    single_crossover : bool
        Passed to :func:`design_pid`.
    max_filter_rad_s : float, optional
        Skip grid points whose filter coefficient ``N`` would exceed this [rad/s], e.g. the
        largest ``N`` a simulation step keeps inside RK4's stability region.
    n_max_rad_s : float, optional
        Cap on the filter coefficient, ``N = min(n_factor * bandwidth, n_max_rad_s)`` [rad/s],
        so that high bandwidths are designed with a slower filter instead of skipped.
    setpoint_weights : tuple of float
        ``(b, c)`` of the 2-DOF controller the designs are measured with (their step from the
        set-point; the margins are those of the feedback loop, the same for every ``b``, ``c``).

    Returns
    -------
    GridSearchResult
        All records and the chosen design.

    Raises
    ------
    InfeasibleDesign
        If no grid point meets the objective; the exception's ``records`` attribute holds the
        records of the search, so that they can still be written out.
    """
    if not isinstance(objective, Objective):
        raise ValueError(f"objective must be an Objective, got {type(objective).__name__}")
    plant_tf = _validate_plant(plant)
    _, _, n_factor, ms_max, alpha = _validate_design_inputs(1.0, 1.0, n_factor, ms_max, alpha)
    n_max_rad_s = _optional_positive("n_max_rad_s", n_max_rad_s)

    records, designs = [], {}
    for i, bandwidth in enumerate(objective.bandwidths_rad_s):
        for j, pm in enumerate(objective.phase_margins_deg):
            record = {"bandwidth_target_rad_s": float(bandwidth),
                      "phase_margin_target_deg": float(pm),
                      "i_bandwidth": i, "i_phase_margin": j}
            point, design = _design_point(plant_tf, float(bandwidth), float(pm), n_factor, ms_max,
                                          alpha, single_crossover, max_filter_rad_s,
                                          n_max_rad_s, setpoint_weights)
            missed = objective.violations(point) if design is not None else []
            record.update(designed=point["designed"],
                          meets_objective=design is not None and not missed,
                          reason=point["reason"] if design is None else "; ".join(missed))
            record.update({key: point[key] for key in _POINT_KEYS})
            if design is not None:
                designs[len(records)] = design
            records.append(record)

    meeting = [k for k, r in enumerate(records) if r["meets_objective"]]
    if not meeting:
        n_designed = sum(r["designed"] for r in records)
        missed = {}
        for r in records:
            if r["designed"]:
                for violation in r["reason"].split("; "):
                    label = next((name for name in _BOUND_LABELS if violation.startswith(name)),
                                 violation.split(" ")[0])
                    missed[label] = missed.get(label, 0) + 1
        detail = ", ".join(f"{label} {count}" for label, count in missed.items())
        err = InfeasibleDesign(
            f"no point of the {objective.name} grid meets its bounds: {len(records) - n_designed}"
            f" of {len(records)} have no admissible PID, the other {n_designed} miss a bound"
            + (f" (missed: {detail})" if detail else ""))
        err.records = records
        raise err
    best = _select(records, meeting, objective.select)
    return GridSearchResult(objective=objective, records=records, best_index=best,
                            best=designs[best], setpoint_weights=tuple(setpoint_weights))


# --- cases: plants, evaluation, objective tuning, re-tuning ---------------------------------


def case_plants(case, linearisation: str | None = None) -> dict:
    """Per-axis plants ``{axis: G_i(s)}`` of a case at its linearisation (DESIGN §4)."""
    return axis_plants(case.vehicle, case_operating_point(case, linearisation))


def coupling_terms(case, linearisation: str | None = None) -> list:
    """Cross-axis terms of the full model's Jacobian at the case's operating point.

    ``[(state, from, value), ...]`` for every entry the decoupled per-axis plants leave out
    (:meth:`bluerov_cli.linearize.NumericalLinearisation.coupling_terms`).
    """
    op = case_operating_point(case, linearisation)
    return numerical_linearisation(case.vehicle, op).coupling_terms(case.vehicle, op)


def evaluate_gains(plants: dict, gains) -> dict:
    """Linear metrics of a gain set on per-axis plants: ``{axis: linear_step_metrics(...)}``."""
    return {axis: linear_step_metrics(plants[axis], gains[axis]) for axis in plants}


def achieved_targets(plants: dict, gains) -> dict:
    """Bandwidth (gain crossover) [rad/s] and phase margin [deg] each axis's gains achieve."""
    out = {}
    for axis, plant in plants.items():
        margins = loop_margins(gains[axis].transfer_function() * plant)
        out[axis] = {"bandwidth_rad_s": margins["crossover_rad_s"],
                     "phase_margin_deg": margins["phase_margin_deg"]}
    return out


def retune_axis(gains, base_plant, own_plant):
    """Re-tune one axis's PID from the base case's plant to another plant (paper Section 5).

    The design keeps the bandwidth and phase margin ``gains`` achieve on ``base_plant``, and
    their filter coefficient ``N``, ratio ``alpha = Td/Ti``, set-point weights and
    back-calculation gain; it is redone on ``own_plant``. On the same plant (equal
    coefficients) the gains come back as they are, so that the re-tuned runs of such a case
    are the fixed runs bit for bit. Where ``alpha`` cannot hold the
    crossover there, the max-``Ki`` design is taken. The peak sensitivity is not bounded (the
    paper restores bandwidth and phase margin only).

    Parameters
    ----------
    gains : PIDGains
    base_plant, own_plant : control.TransferFunction
        The axis's plant at the base case's and at the case's operating point.

    Returns
    -------
    tuple
        ``(PIDGains, free_parameter, targets)``: the re-tuned gains, how the free parameter
        was chosen, and ``{"bandwidth_rad_s", "phase_margin_deg"}`` restored.

    Raises
    ------
    InfeasibleDesign
        If neither design exists on ``own_plant``.
    """
    margins = loop_margins(gains.transfer_function() * base_plant)
    wc, pm = margins["crossover_rad_s"], margins["phase_margin_deg"]
    if not (math.isfinite(wc) and wc > 0 and 0 < pm < 180):
        raise InfeasibleDesign(f"the gains have no crossover with a positive phase margin on "
                               f"the base plant (crossover {wc:.4g} rad/s, phase margin "
                               f"{pm:.4g} deg): there is nothing to restore")
    targets = {"bandwidth_rad_s": wc, "phase_margin_deg": pm}
    if _same_plant(base_plant, own_plant):  # the design would return the gains, up to rounding
        return gains, "unchanged (the same plant)", targets
    alpha = gains.kd * gains.ki / gains.kp**2
    try:
        result = design_pid(own_plant, wc, pm, n_factor=gains.n / wc, alpha=alpha,
                            ms_max=None, single_crossover=False)
        choice = f"alpha {alpha:.4g} of the base gains"
    except InfeasibleDesign as first:
        try:
            result = design_pid(own_plant, wc, pm, n_factor=gains.n / wc)
        except InfeasibleDesign as exc:
            raise InfeasibleDesign(f"{first}; max-Ki: {exc}") from None
        choice = f"max-integral-gain (the base alpha {alpha:.4g} fails: {first})"
    return replace(result.gains, b=gains.b, c=gains.c, kb=gains.kb), choice, targets


def _same_plant(a, b) -> bool:
    """Whether two transfer functions have the same coefficients, bit for bit."""
    return all(np.array_equal(np.ravel(x[0][0]), np.ravel(y[0][0]))
               for x, y in ((a.num, b.num), (a.den, b.den)))


def retune(case, base_gains, base_case):
    """Re-tune ``base_gains`` for ``case`` as the paper does (Section 5): each axis by
    :func:`retune_axis` from the base case's plant to the case's own. Where the two plants
    coincide, the gains come back unchanged.

    Returns
    -------
    GainSet
        With provenance naming the base gains, the base case and the targets.
    """
    base_plants = case_plants(base_case, case.linearisation)
    own_plants = case_plants(case)
    designed, choices, targets = [], {}, {}
    for axis in base_plants:
        try:
            gains, choices[axis], targets[axis] = retune_axis(base_gains[axis],
                                                              base_plants[axis], own_plants[axis])
        except InfeasibleDesign as exc:
            raise InfeasibleDesign(f"re-tuning {case.name} {axis}: {exc}") from None
        designed.append(gains)
    provenance = {"source": f"re-tuned from {base_gains.name}", "base_case": base_case.name,
                  "case": case.name, "linearisation": case.linearisation,
                  "free_parameter": choices, "targets": targets}
    return GainSet(*designed, name=f"{base_gains.name}@{case.name}", provenance=provenance)


@dataclass
class TuningResult:
    """Outcome of tuning a case for an objective, per axis.

    Attributes
    ----------
    case_name : str
    objective : Objective
    linearisation : str
    searches : dict
        ``{axis: GridSearchResult}``.
    gains : GainSet
    linear : dict
        ``{axis: metrics}`` of the chosen gains on the linear plant.
    """

    case_name: str
    objective: Objective
    linearisation: str
    searches: dict
    gains: object
    linear: dict
    def grid_records(self) -> list[dict]:
        """Every grid point of every axis's search, one flat record each (``axis`` first)."""
        return [{"axis": axis, **record} for axis, search in self.searches.items()
                for record in search.records]


STEP_KEYS = ("rise_time_s", "settling_time_s", "overshoot_pct")


def evaluation_rows(gains, linear: dict, nonlinear: dict | None, objective=None) -> list:
    """Per-axis rows of gains, linear metrics and (optionally) nonlinear ones beside them."""
    rows = []
    for axis, lin in linear.items():
        g = gains[axis]
        row = {"axis": axis, "kp": g.kp, "ki": g.ki, "kd": g.kd, "n": g.n, "b": g.b, "c": g.c,
               "bandwidth_rad_s": lin["crossover_rad_s"],
               "phase_margin_deg": lin["phase_margin_deg"],
               "gain_margin_db": lin["gain_margin_db"],
               "gain_increase_margin_db": lin["gain_increase_margin_db"],
               "gain_reduction_margin_db": lin["gain_reduction_margin_db"], "ms": lin["ms"],
               **{f"linear_{k}": lin[k] for k in STEP_KEYS}}
        if objective is not None:
            row["linear_misses"] = "; ".join(objective.violations(lin))
        if nonlinear is not None:
            row.update({f"nonlinear_{k}": nonlinear[axis][k] for k in STEP_KEYS})
            if objective is not None:
                row["nonlinear_misses"] = "; ".join(objective.violations(nonlinear[axis]))
        rows.append(row)
    return rows


def verify(case, gains) -> tuple[dict, object]:
    """Run ``gains`` on the nonlinear model under the case's current and noise (one sample).

    Returns ``({axis: time-domain metrics}, SimulationResult)``; heading metrics in degrees are
    not converted (radians), step metrics are unit-free or in seconds.
    """
    scenario = case.scenarios(gains)[0]
    result = simulate([scenario])
    metrics = {axis: {k: float(v[0]) for k, v in m.items()}
               for axis, m in result.axis_metrics().items()}
    return metrics, result


def search_axis(plant, objective: Objective, *, n_factor=100.0, ms_max=2.0,
                alphas=(None,), max_filter_rad_s=None, n_max_rad_s=None,
                setpoint_weights=(1.0, 1.0)) -> GridSearchResult:
    """:func:`grid_search` with each free-parameter choice of ``alphas`` in turn.

    ``None`` or ``"max-integral-gain"`` is the max-Ki choice. The first choice with a grid point
    meeting the objective wins; its result keeps the records of the choices tried before it.
    Max-Ki designs of a double integrator (yaw, or any axis in still water) overshoot 29-37 %
    at Ms <= 2, so the shipped objectives fall back to a fixed ``alpha``.
    """
    tried = []
    for alpha in alphas:
        alpha = None if alpha in (None, "max-integral-gain") else float(alpha)
        try:
            result = grid_search(plant, objective, n_factor=n_factor, ms_max=ms_max, alpha=alpha,
                                 max_filter_rad_s=max_filter_rad_s, n_max_rad_s=n_max_rad_s,
                                 setpoint_weights=setpoint_weights)
        except InfeasibleDesign as exc:
            tried.extend({**r, "alpha_choice": _alpha_label(alpha)}
                         for r in getattr(exc, "records", []))
            last = exc
            continue
        records = tried + [{**r, "alpha_choice": _alpha_label(alpha)} for r in result.records]
        return GridSearchResult(objective=result.objective, records=records,
                                best_index=len(tried) + result.best_index, best=result.best)
    raise last


def _alpha_label(alpha) -> str:
    return "max-integral-gain" if alpha is None else f"{alpha:g}"


def tune_case(case, objective: Objective, *, n_factor=100.0, ms_max=2.0, alphas=(None,),
              linearisation=None, n_max_rad_s=None,
              setpoint_weights=(1.0, 1.0)) -> TuningResult:
    """Grid-search each axis of a case for an objective on its linearised plants (the choice
    on the nonlinear model is :mod:`bluerov_cli.selection`'s, in the tune study).

    Parameters
    ----------
    case : Case
    objective : Objective
    n_factor, ms_max : float
        Design settings (``N = n_factor * bandwidth``; the peak-sensitivity bound).
    alphas : sequence of float or None
        Free-parameter choices tried in turn per axis (None: max Ki), see :func:`search_axis`.
    linearisation : str, optional
        ``operating-point`` or ``still-water``; the case's by default.
    n_max_rad_s : float, optional
        Cap on the filter coefficient, ``N = min(n_factor * bandwidth, n_max_rad_s)`` [rad/s];
        by default :data:`N_MAX_STEP_FRACTION` of the largest ``N`` RK4 keeps stable at the
        case's step, ``0.5 * 2.78/dt`` (139 rad/s at dt = 0.01 s).
    setpoint_weights : tuple of float
        ``(b, c)`` of every axis's 2-DOF controller, fixed; ``(1, 1)`` is the paper's PID.
    """
    linearisation = linearisation or case.linearisation
    plants = case_plants(case, linearisation)
    max_filter = RK4_REAL_STABILITY_LIMIT / case.dt_s  # designs must be simulable at the case's dt
    if n_max_rad_s is None:
        n_max_rad_s = N_MAX_STEP_FRACTION * max_filter
    searches = {}
    for axis, plant in plants.items():
        try:
            searches[axis] = search_axis(plant, objective, n_factor=n_factor, ms_max=ms_max,
                                         alphas=alphas, max_filter_rad_s=max_filter,
                                         n_max_rad_s=n_max_rad_s,
                                         setpoint_weights=setpoint_weights)
        except InfeasibleDesign as exc:
            raise InfeasibleDesign(f"{axis} of {case.name}: {exc}") from None
    targets = {axis: {"bandwidth_rad_s": s.best.target_bandwidth_rad_s,
                      "phase_margin_deg": s.best.target_phase_margin_deg}
               for axis, s in searches.items()}
    provenance = {"source": "bluerov tune", "objective": objective.name, "case": case.name,
                  "linearisation": linearisation, "n_factor": n_factor,
                  "n_max_rad_s": n_max_rad_s, "ms_max": ms_max,
                  "select": objective.select, "version": __version__,
                  "free_parameter": {axis: s.best.method if s.best.alpha_target is None
                                     else f"alpha {s.best.alpha_target:g}"
                                     for axis, s in searches.items()},
                  "targets": targets}
    b, c = setpoint_weights
    gains = GainSet(*(replace(searches[axis].best.gains, b=b, c=c) for axis in plants),
                    name=objective.name, provenance=provenance)
    linear = evaluate_gains(plants, gains)
    return TuningResult(case.name, objective, linearisation, searches, gains, linear)
