"""``TuneStudy``: one PID per axis for an objective (or given gains), chosen and checked on the
nonlinear model.

The linear grid of :func:`bluerov_cli.tuning.tune_case` generates the candidates; every one that
meets the linear bounds runs on the nonlinear model over Monte Carlo samples
(:func:`bluerov_cli.selection.nonlinear_selection`), optionally refined by differential evolution
(:func:`bluerov_cli.selection.refine`) under the linear gain-margin bound; the gains are then
checked as a whole (:func:`bluerov_cli.selection.check_gains`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cached_property, partial
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli import config, results, selection, tables, tuning
from bluerov_cli.config_schema import MAX_SAMPLES
from bluerov_cli.drawing import call_now, draw_figures
from bluerov_cli.errors import ConfigError
from bluerov_cli.metrics import loop_margins
from bluerov_cli.pid import GainSet
from bluerov_cli.shipped import DEFAULT_CASE
from bluerov_cli.studies.common import (
    Progress,
    check_linearisation,
    default_folder,
    elapsed,
    stage,
    warn_beyond_capability,
)
from bluerov_cli.tables import read_csv, read_optional_csv

REFINE_ORDER = ("yaw", "surge", "sway")
"""Order in which ``--refine`` refines the axes, each with those before it refined."""

DEFAULT_OBJECTIVE = "balanced"
"""The objective tuned for when none is named (and the gains file names none)."""


def check_analysable(gains: GainSet, path) -> None:
    """Refuse gains whose controllers' transfer functions overflow (finite gains such as
    ``kd = 1e308``: ``Kd N`` is infinite), naming the gains file and the axis."""
    for axis in ("surge", "sway", "yaw"):
        tf = gains[axis].transfer_function()
        coefficients = np.concatenate([np.ravel(tf.num[0][0]), np.ravel(tf.den[0][0])])
        if not np.all(np.isfinite(coefficients)):
            raise ConfigError(path, axis, "the controller's transfer function has non-finite "
                              "coefficients (a gain too large to analyse)")


@dataclass(frozen=True)
class TuneStudy:
    """Tune (or, with ``evaluate``, evaluate) gains on a case's linearised plants.

    Attributes
    ----------
    case : Case
    objective : Objective
        Bounds the design must meet (and the misses marked in the tables).
    objective_path : Path
        Where the objective was read (for the manifest).
    design : dict
        Design options of the objective file, passed to :func:`bluerov_cli.tuning.tune_case`.
    linearisation : str, optional
        ``operating-point``, ``still-water`` or ``snapshot[:T]``; the case's by default.
    evaluate : GainSet, optional
        Evaluate these gains instead of tuning.
    verify : bool
        Choose and check the gains on the nonlinear model (without it: the linear choice,
        unchecked).
    samples : int
        Monte Carlo draws of current and noise per candidate (common random numbers).
    statistic : str
        Statistic over the samples the bounds are checked on (:data:`selection.STATISTICS`).
    refine : bool
        Refine each axis by differential evolution from its chosen candidate (or, when none
        passes, from its linear choice).
    seed : int
        Seed of the refinement's evolution.
    allow_miss : bool
        Give gains even when the nonlinear bounds are missed: per axis the nonlinear choice
        where there is one (the refined design with ``refine``), else the linear choice.
    envelope : tuple of Case
        Cases whose conditions (current, noise; re-tuned gains for ``tuned`` cases) the
        nonlinear samples cycle through (``--robust``); empty: the case's own.
    refinement : RefineSettings
        How ``refine`` searches (the objective file's ``[refine]`` table).
    """

    case: config.Case
    objective: tuning.Objective
    objective_path: Path
    design: dict
    linearisation: str | None = None
    evaluate: GainSet | None = None
    verify: bool = True
    samples: int = 16
    statistic: str = "p95"
    refine: bool = False
    seed: int = 0
    allow_miss: bool = False
    envelope: tuple = ()
    refinement: selection.RefineSettings = selection.RefineSettings()

    @classmethod
    def from_files(cls, case_file=None, *, objective=None, linearisation=None, evaluate=None,
                   verify=True, robust=None, **selection_options) -> TuneStudy:
        """The study of the files named on the command line.

        ``objective`` is a shipped name or a file; by default the one the ``evaluate`` gains
        file names, else :data:`DEFAULT_OBJECTIVE`. ``case_file`` defaults to the paper's base
        case. ``robust`` is a sweep file whose cases' distinct conditions (current, noise) make
        the envelope. ``selection_options`` are ``samples``, ``statistic``, ``refine``, ``seed``
        and ``allow_miss``.
        """
        check_linearisation(linearisation)
        samples = selection_options.get("samples", cls.samples)
        if samples > MAX_SAMPLES:  # as a case's samples are bounded
            raise ConfigError(None, "--samples", f"must be at most {MAX_SAMPLES}, got {samples}")
        statistic = selection_options.get("statistic", "p95")
        if statistic not in selection.STATISTICS:
            raise ConfigError(None, "--statistic", f"must be one of "
                              f"{', '.join(selection.STATISTICS)}; got {statistic!r}")
        case = config.load_case(case_file or DEFAULT_CASE)
        check_linearisation(linearisation, case.duration_s, case.dt_s)
        gains = config.load_gains(evaluate) if evaluate is not None else None
        if gains is not None:
            check_analysable(gains, evaluate)
        if objective is None:
            objective = str((gains.provenance if gains else {}).get("objective",
                                                                    DEFAULT_OBJECTIVE))
        objective_path = config.resolve_objective(objective)
        goal, design = config.load_objective(objective_path)
        envelope = envelope_cases(config.load_sweep(robust)) if robust is not None else ()
        _check_options(samples=samples, envelope=envelope, evaluate=evaluate is not None,
                       verify=verify, refine=selection_options.get("refine", False))
        return cls(case, goal, objective_path, design, linearisation, gains, verify,
                   envelope=envelope, refinement=config.load_refinement(objective_path),
                   **selection_options)

    @property
    def label(self) -> str:
        """``tune-CASE-OBJECTIVE``, or ``evaluate-GAINS-CASE`` for given gains."""
        if self.evaluate is not None:
            return f"evaluate-{self.evaluate.name}-{self.case.name}"
        return f"tune-{self.case.name}-{self.objective.name}"

    def default_folder(self, *, objective_given: bool = False) -> Path:
        """``results/LABEL`` (:attr:`label`) and each option given that changes the results:
        the linearisation, ``no-verify``, and for an evaluation an objective named on the
        command line (:func:`~bluerov_cli.studies.common.default_folder`)."""
        named = objective_given and self.evaluate is not None
        tuned = self.verify and self.evaluate is None
        return default_folder(self.label, objective=self.objective.name if named else None,
                              linearisation=self.linearisation, no_verify=not self.verify,
                              samples=self.samples if self.samples != 16 else None,
                              statistic=self.statistic if self.statistic != "p95" else None,
                              refine=self.refine and tuned,
                              seed=self.seed if self.refine and tuned and self.seed else None,
                              robust=f"{len(self.envelope)}-conditions" if self.envelope
                              else None)

    def run(self, progress: Progress = None, *, note=None) -> TuneResult:
        """Design (or take) the gains and evaluate them, a stage each: the linear grid; on the
        nonlinear model the selection among its candidates and the refinement (tuning with
        ``verify``); the check of the whole gain set over the same samples. ``note(line)`` of a
        current beyond the static capability."""
        started = time.perf_counter()
        case, goal = self.case, self.objective
        warn_beyond_capability([case], note)
        lin = self.linearisation or case.linearisation
        plants = tuning.case_plants(case, lin)
        grid = choice = None
        with stage(progress, "tuning" if self.evaluate is None else "evaluating") as update:
            update(0, 1)
            if self.evaluate is None:
                outcome = tuning.tune_case(case, goal, linearisation=lin,
                                           **self.design)
                gains, grid = outcome.gains, pd.DataFrame(outcome.grid_records())
            else:
                gains = self.evaluate
            update(1, 1)
        if self.verify and self.evaluate is None:
            choice = self._choose(outcome, plants, progress)
            gains = choice.gains
        check = trajectory = None
        if self.verify:
            with stage(progress, "checking", unit="scenarios") as update:
                check = selection.check_gains(case.scenarios(gains)[0], gains, goal,
                                              progress=update, **self._options())
            trajectory = tuning.verify(case, gains)[1]  # the figure's one full-length run
            if choice is not None:
                gains = replace(gains, provenance=_provenance(
                gains.provenance, choice, check, self.seed, [c.name for c in self.envelope],
                self.refinement))
        linear = tuning.evaluate_gains(plants, gains)
        still = None
        if self.evaluate is not None and lin == "operating-point":
            still = pd.DataFrame(tuning.evaluation_rows(
                gains, tuning.evaluate_gains(tuning.case_plants(case, "still-water"), gains),
                None, goal))
        targets = tuning.achieved_targets(plants, gains) if self.evaluate is None else None
        figures = {"plants": plants, "gains": gains, "margins": linear,
                   "trajectory": trajectory, "title": f"{gains.name} on {case.name} ({lin})"}
        nonlinear_label = (f"nonlinear model, {self.statistic} of {self.samples} samples over "
                           f"{check.duration_s:g} s" if check is not None else "")
        if self.envelope and check is not None:
            nonlinear_label += f" across {len(self.envelope)} conditions"
        return TuneResult(
            evaluation=pd.DataFrame(tuning.evaluation_rows(
                gains, linear, check.statistics if check is not None else None, goal)),
            coupling=pd.DataFrame(tuning.coupling_terms(case, lin),
                                  columns=["state", "from", "value"]),
            evaluation_still_water=still, grid=grid,
            nonlinear=pd.DataFrame(choice.rows) if choice is not None else None,
            misses=_misses_frame(choice, check, goal) if check is not None else None,
            gains=config.gains_to_dict(gains, targets=targets),
            manifest=results.manifest(
                command="tune", config={"case": case.to_dict(),
                                        "objective": str(self.objective_path),
                                        "linearisation": lin, "design": self.design,
                                        "nonlinear": {"verify": self.verify,
                                                      "samples": self.samples,
                                                      "statistic": self.statistic,
                                                      "refine": self.refine, "seed": self.seed,
                                                      "allow_miss": self.allow_miss,
                                                      "envelope": [c.name for c in
                                                                   self.envelope]}},
                seed=case.seed, wall_time_s=elapsed(started),
                inputs=[*results.case_files(case), ("objective", self.objective_path)]),
            description=f"bluerov tune --objective {goal.name}"
                        + (f" --refine --seed {self.seed}" if choice and choice.refined else "")
                        + f" on {case.name}",
            title=f"{gains.name} on {case.name} ({lin}); objective {goal.name}",
            nonlinear_label=nonlinear_label, figures=figures,
            withheld=choice is not None and not check.met and not self.allow_miss)

    def _options(self) -> dict:
        """Samples, statistic and envelope of every nonlinear experiment of the study."""
        return {"samples": self.samples, "statistic": self.statistic,
                "envelope": self._conditions}

    @cached_property
    def _conditions(self) -> tuple:
        """The envelope's cases as :class:`~bluerov_cli.selection.Condition` (made once: each
        keeps the re-tuned designs it has computed)."""
        return tuple(envelope_condition(c) for c in self.envelope)

    def _choose(self, outcome: tuning.TuningResult, plants: dict, progress: Progress) -> _Choice:
        """The nonlinear selection among the linear candidates, then (``refine``) the
        refinement of each axis in turn (:data:`REFINE_ORDER`), from its chosen candidate
        (else its linear choice), the axes before it at their refined gains and those after it
        at their starts; then, once, of each axis the gain set as a whole still misses."""
        goal, options = self.objective, self._options()
        candidates = {axis: selection.linear_candidates(search)
                      for axis, search in outcome.searches.items()}
        with stage(progress, "nonlinear selection", unit="scenarios") as update:
            chosen = selection.nonlinear_selection(self.case.scenarios(outcome.gains)[0],
                                                   candidates, goal, progress=update, **options)
        rows = [{"source": "grid", **row} for row in chosen.rows()]
        starts = {axis: a.chosen if a.chosen is not None else a.linear_choice
                  for axis, a in chosen.axes.items()}
        if not self.refine:
            return _Choice(chosen.gains, chosen, {}, starts, rows, ())
        gains = replace(outcome.gains, **{axis: chosen.axes[axis].candidates[k].gains
                                          for axis, k in starts.items()})
        refined, passes = {}, []
        # Yaw first: the heading moves the surge and sway loops, hardly the reverse. An axis the
        # set as a whole still misses is refined once more with every other axis final.
        order = [*REFINE_ORDER, *REFINE_ORDER]
        with stage(progress, "refinement", unit="axes") as update:
            for done, axis in enumerate(order):
                update(done, len(order))
                if done >= len(REFINE_ORDER) and not selection.check_gains(
                        self.case.scenarios(gains)[0], gains, goal, **options).violations[axis]:
                    continue
                keeps = partial(meets_margins, plants[axis], goal,
                                ms_max=self.design.get("ms_max"))
                refined[axis] = selection.refine(
                    self.case.scenarios(gains)[0], axis, goal, start=gains[axis],
                    seed=self.seed, admissible=keeps, cost=self.refinement.cost,
                    setpoint_weights=self.refinement.setpoint_weights,
                    back_calculation=self.case.anti_windup == "back-calculation", **options)
                gains = replace(gains, **{axis: refined[axis].gains})
                passes.append(refined[axis])
            update(len(order), len(order))
        for r in passes:
            g = r.gains
            rows.append({"source": "refined", "axis": r.axis, "kp": g.kp, "ki": g.ki,
                         "kd": g.kd, "n": g.n, "b": g.b, "c": g.c,
                         **{f"nonlinear_{m}": v for m, v in r.statistics.items()},
                         "nonlinear_passes": not r.violations,
                         "nonlinear_misses": "; ".join(r.violations),
                         "chosen": r is refined[r.axis]})
        return _Choice(gains, chosen, refined, starts, rows, tuple(passes))


def _check_options(*, samples: int, envelope: tuple, evaluate: bool, verify: bool,
                   refine: bool) -> None:
    """Refuse options that contradict each other, before any work: ``--refine`` refines the
    nonlinear selection of a tuning (nothing without it, nor of given gains), and ``--robust``
    cycles the samples through its conditions (fewer samples would leave some out)."""
    if refine and (evaluate or not verify):
        raise ConfigError(None, "--refine", "refines the nonlinear selection of a tuning: not "
                          f"with {'--evaluate' if evaluate else '--no-verify'}")
    if envelope and samples < len(envelope):
        raise ConfigError(None, "--samples", f"at least the {len(envelope)} conditions of "
                          f"--robust (sample s runs condition s mod {len(envelope)}), got "
                          f"{samples}")


def envelope_cases(sweep: config.Sweep) -> tuple:
    """The cases of a sweep with distinct conditions (vehicle, current, noise, and whether the
    case re-tunes its gains), first of each: the envelope of ``--robust``. A sweep with a grid
    is refused (its points are not cases)."""
    if sweep.grid:
        raise ConfigError(sweep.path, "grid", "--robust takes the sweep's cases as the "
                          "envelope; a grid is not supported here")
    distinct = {}
    for case in sweep.cases:
        scenario = case.scenarios()[0]
        key = repr((case.vehicle, scenario.current, scenario.noise_sigma, case.control_mode,
                    case.linearisation, case.base_case_path))
        distinct.setdefault(key, case)
    return tuple(distinct.values())


def envelope_condition(case: config.Case) -> selection.Condition:
    """A case as a condition of the envelope: its scenario, and for a ``tuned`` case the
    plants its gains are re-tuned between (as :func:`~bluerov_cli.studies.common.run_gains`
    re-tunes them)."""
    plants = None
    if case.control_mode == "tuned":
        base = (config.load_case(case.base_case_path) if case.base_case_path is not None
                else case)
        plants = (tuning.case_plants(base, case.linearisation), tuning.case_plants(case))
    return selection.Condition(case.scenarios()[0], plants)


def meets_margins(plant, objective: tuning.Objective, gains, *, ms_max: float | None = None
                  ) -> bool:
    """Whether a PID keeps a stable loop, the objective's gain-margin bounds (both ways) and
    the peak-sensitivity bound ``ms_max`` [-] (none if None) on ``plant``
    (:func:`bluerov_cli.metrics.loop_margins`): what a refined design must keep, as every
    grid design does."""
    margins = loop_margins(gains.transfer_function() * plant)
    return (bool(margins["closed_loop_stable"])
            and (ms_max is None or margins["ms"] <= ms_max)
            and not objective.violations({key: margins[key] for key in
                                          ("gain_increase_margin_db",
                                           "gain_reduction_margin_db")}))


@dataclass(frozen=True)
class _Choice:
    """What the nonlinear selection (and refinement) chose, and the candidates' table."""

    gains: GainSet
    selection: selection.SelectionResult
    refined: dict
    starts: dict
    rows: list
    passes: tuple


def _provenance(provenance: dict, choice: _Choice, check: selection.GainsCheck,
                seed: int, envelope: list, refinement: selection.RefineSettings) -> dict:
    """The linear tuning's provenance and the nonlinear statistics the gains were chosen on."""
    chosen = {}
    for axis, a in choice.selection.axes.items():
        start = f"grid candidate {choice.starts[axis]}"
        if axis in choice.refined:
            chosen[axis] = f"refined from {start}"
        else:
            chosen[axis] = start if a.chosen is not None else "linear choice (no candidate passes)"
    nonlinear = {"model": "nonlinear", "statistic": check.statistic, "samples": check.samples,
                 "duration_s": check.duration_s, "met": check.met, "envelope": envelope,
                 "candidate_scenarios": choice.selection.n_simulated
                 + sum(r.n_simulated for r in choice.passes), "chosen": chosen,
                 **{axis: {key: stats[key] for key in (*selection.BOUND_METRICS, "iae",
                                                         "saturation_time_s")}
                    for axis, stats in check.statistics.items()}}
    if choice.refined:
        weights = refinement.cost
        nonlinear["refine"] = {
            "method": "differential_evolution", "seed": seed,
            "bound_weight": weights.bound_weight, "saturation_weight": weights.saturation_weight,
            "setpoint_weights": refinement.setpoint_weights,
            "generations": [f"{r.axis} {r.generations}" for r in choice.passes]}
    return {**provenance, "selection": nonlinear}


def _misses_frame(choice: _Choice | None, check: selection.GainsCheck,
                  goal: tuning.Objective) -> pd.DataFrame | None:
    """What the gains miss on the nonlinear model, one row per axis and bound: the bound, the
    best statistic any design tried reached (grid candidates, refined design, the gains as a
    whole) and by how much it misses; None if nothing is missed."""
    rows = []
    for axis, missed in check.violations.items():
        if not missed:
            continue
        tried = {key: [check.statistics[axis][key]] for key in check.statistics[axis]}
        if choice is not None and axis in choice.selection.axes:
            for key, values in choice.selection.axes[axis].statistics.items():
                tried[key].extend(values)
            if axis in choice.refined:
                for key, value in choice.refined[axis].statistics.items():
                    tried[key].append(value)
        statistics = {key: np.asarray(values, dtype=float) for key, values in tried.items()}
        for shortfall in selection.shortfalls(statistics, goal):
            rows.append({"axis": axis, "metric": shortfall.metric, "bound": shortfall.bound,
                         "best": shortfall.best, "excess": shortfall.excess,
                         "designs_meeting": shortfall.n_meeting,
                         "gains_value": check.statistics[axis][shortfall.metric],
                         "statement": shortfall.describe()})
    return pd.DataFrame(rows) if rows else None


@dataclass(frozen=True, eq=False)  # tables inside: equal results compare by their files
class TuneResult:
    """The tables and gains file of a tuning or an evaluation.

    Attributes
    ----------
    evaluation : pandas.DataFrame
        Per axis: gains, linear margins and step metrics, nonlinear step metrics and the bounds
        each misses (``evaluation.csv``).
    coupling : pandas.DataFrame
        Cross-axis terms the per-axis plants leave out (``coupling.csv``).
    evaluation_still_water : pandas.DataFrame or None
        The same gains on the still-water plants, for an evaluation at the operating point.
    grid : pandas.DataFrame or None
        Every grid point of every axis's search (tuning only, ``grid.csv``).
    nonlinear : pandas.DataFrame or None
        Every candidate tried on the nonlinear model, grid candidates and refined designs, with
        the statistic of each time-domain metric, pass or fail and the bounds missed
        (``nonlinear.csv``; tuning with the nonlinear check only).
    misses : pandas.DataFrame or None
        The bounds the gains miss on the nonlinear model: per axis and bound the best value any
        design tried reached and by how much it misses (``misses.csv``); None if none is missed
        or without the nonlinear check.
    gains : dict
        The TOML document of the gains (``gains.toml``).
    manifest : dict
    description : str
        Description of the gains file :meth:`write_gains` writes.
    title : str
        Title of the tables.
    nonlinear_label : str
        What the nonlinear columns are, e.g. ``nonlinear model, p95 of 16 samples over 120 s``.
    withheld : bool
        A tuning whose gains miss the nonlinear bounds without ``allow_miss``: the gains are
        not to be written for use (not saved; False for a loaded result).
    figures : dict or None
        Arguments of :func:`bluerov_cli.plots.write_tuning_plots`; None for a loaded result.
    """

    evaluation: pd.DataFrame
    coupling: pd.DataFrame
    evaluation_still_water: pd.DataFrame | None
    grid: pd.DataFrame | None
    gains: dict
    manifest: dict
    nonlinear: pd.DataFrame | None = None
    misses: pd.DataFrame | None = None
    description: str = ""
    title: str = ""
    nonlinear_label: str = ""
    withheld: bool = False
    figures: dict | None = field(default=None, repr=False)

    @property
    def met(self) -> bool:
        """Whether the gains meet every bound on the nonlinear model (True if unchecked)."""
        return self.misses is None

    def save(self, folder, *, submit=None, figure_format="png") -> None:
        """Write evaluation.csv, coupling.csv, evaluation-still-water.csv, grid.csv,
        nonlinear.csv and misses.csv (when there), gains.toml, plots/ (with the figures'
        inputs; ``figure_format`` png, svg or pdf) and manifest.toml.

        ``submit(function, *args)`` returning a future draws the figures elsewhere (e.g. in
        two processes, :func:`bluerov_cli.console.draw_in_halves`); by default here.
        """
        folder = Path(folder)
        tables.atomic_write_csv(folder / "evaluation.csv", self.evaluation)
        tables.atomic_write_csv(folder / "coupling.csv", self.coupling)
        for name, frame in (("evaluation-still-water", self.evaluation_still_water),
                            ("grid", self.grid), ("nonlinear", self.nonlinear),
                            ("misses", self.misses)):
            if frame is not None:
                tables.atomic_write_csv(folder / f"{name}.csv", frame)
        results.atomic_write_text(folder / "gains.toml", config.dump_toml(self.gains))
        if self.figures is not None:
            (submit or call_now)(draw_figures, folder / "plots", "write_tuning_plots",
                                 {**self.figures, "figure_format": figure_format}).result()
        results.write_manifest(folder, self.manifest)

    def write_gains(self, path) -> None:
        """The gains file with :attr:`description`, for use elsewhere (``--gains-out``)."""
        document = {"name": self.gains["name"], "description": self.description,
                    **{k: v for k, v in self.gains.items() if k not in ("name", "description")}}
        results.atomic_write_text(Path(path), config.dump_toml(document))

    @classmethod
    def load(cls, folder) -> TuneResult:
        """The result saved in ``folder`` (without the figures' inputs)."""
        folder = Path(folder)
        return cls(evaluation=read_csv(folder / "evaluation.csv"),
                   coupling=read_csv(folder / "coupling.csv"),
                   evaluation_still_water=read_optional_csv(
                       folder / "evaluation-still-water.csv"),
                   grid=read_optional_csv(folder / "grid.csv"),
                   nonlinear=read_optional_csv(folder / "nonlinear.csv"),
                   misses=read_optional_csv(folder / "misses.csv"),
                   gains=config.read_toml(folder / "gains.toml"),
                   manifest=config.read_toml(folder / "manifest.toml"))
