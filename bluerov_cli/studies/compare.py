"""``CompareStudy``: two or more gain sets on one case and the same random draws, their metrics
paired sample by sample.

Every gain set runs the case's Monte Carlo samples in one vectorised batch; sample ``k`` of every
set draws the same current and noise (its stream depends on the seed and the sample, not on the
controller: common random numbers), so each metric gives paired samples and the difference of
each set from the first is judged by :func:`bluerov_cli.statistics.paired_comparison`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli import AXES, config, results, shipped, tables
from bluerov_cli.drawing import draw_figures
from bluerov_cli.errors import ConfigError
from bluerov_cli.metric_registry import BY_COLUMN, SUMMARY_METRICS
from bluerov_cli.pid import GainSet, PIDGains
from bluerov_cli.simulate import simulate
from bluerov_cli.statistics import CONFIDENCE, paired_comparison
from bluerov_cli.studies.common import (
    Progress,
    check_step,
    default_folder,
    elapsed,
    stage,
    step_source,
    with_options,
)
from bluerov_cli.tables import read_csv

DEFAULT_SAMPLES = 16
"""Monte Carlo samples of a comparison unless told otherwise (as ``bluerov tune``'s)."""

DIFFERENCE_COLUMNS = ("reference", "candidate", "axis", "metric", "unit", "reference_mean",
                      "candidate_mean", "mean_difference", "low", "high", "confidence",
                      "n_pairs", "n_excluded", "verdict")
"""Columns of ``differences.csv``: one row per candidate, axis and metric; the difference is
candidate − reference, its interval ``[low, high]`` at ``confidence``."""


def read_gains(path) -> tuple[GainSet, Path]:
    """The gain set of a gains file or of a results folder, and the TOML file that says where
    it came from (for the manifest).

    A ``bluerov tune`` folder gives its ``gains.toml``; a ``bluerov run`` folder the gains it
    ran (``gains.csv``: kp, ki, kd, n), with the set-point weights and back-calculation gains of
    the gains file its ``manifest.toml`` records (the defaults where it records none).
    """
    path = Path(path)
    if not path.is_dir():
        return config.load_gains(path), path
    manifest_path = path / "manifest.toml"
    if not manifest_path.is_file():
        raise ConfigError(path, None, "neither a gains file nor a results folder (no "
                          "manifest.toml)")
    manifest = config.read_toml(manifest_path)
    if (path / "gains.toml").is_file():
        gains = config.load_gains(path / "gains.toml")
        return GainSet(*gains.axes, name=path.name, provenance=gains.provenance), \
            path / "gains.toml"
    if manifest.get("command") != "run" or not (path / "gains.csv").is_file():
        raise ConfigError(manifest_path, "command", "a results folder of bluerov run or tune "
                          "is needed (its gains.toml or gains.csv)")
    table = read_csv(path / "gains.csv").set_index("axis")
    recorded = next((entry.get("contents", {}) for entry in manifest.get("inputs", [])
                     if "gains" in entry.get("roles", ())), {})
    axes = [PIDGains(kp=float(table.loc[axis, "kp"]), ki=float(table.loc[axis, "ki"]),
                     kd=float(table.loc[axis, "kd"]), n=float(table.loc[axis, "n"]),
                     **{key: float(value) for key, value in recorded.get(axis, {}).items()
                        if key in ("b", "c", "kb")})
            for axis in AXES]
    return GainSet(*axes, name=path.name), manifest_path


def unique_labels(names) -> tuple[str, ...]:
    """``names`` with the second and later of equal names numbered: ``a``, ``a (2)``."""
    seen: dict[str, int] = {}
    labels = []
    for name in names:
        seen[name] = seen.get(name, 0) + 1
        labels.append(name if seen[name] == 1 else f"{name} ({seen[name]})")
    return tuple(labels)


@dataclass(frozen=True)
class CompareStudy:
    """Two or more gain sets on one case and the same random draws.

    Attributes
    ----------
    case : Case
        With the samples, seed and duration of the comparison.
    gains : tuple of GainSet
        The first is the reference every other is compared with.
    labels : tuple of str
        Unique names of the gain sets (tables, figure).
    sources : tuple of Path
        The TOML file each gain set comes from (:func:`read_gains`).
    """

    case: config.Case
    gains: tuple
    labels: tuple
    sources: tuple = field(default=(), compare=False)

    def __post_init__(self):
        if len(self.gains) < 2 or len(self.labels) != len(self.gains):
            raise ValueError("a comparison needs two or more gain sets, each with a label")

    @classmethod
    def from_inputs(cls, inputs, *, case_file=None, samples=DEFAULT_SAMPLES, seed=None,
                    duration=None) -> CompareStudy:
        """The study of gains files or results folders (:func:`read_gains`) on a case file
        (the paper's base case by default); ``seed`` and ``duration`` [s] None: the case's."""
        if len(inputs) < 2:
            raise ConfigError(None, "INPUTS", "give two or more gains files or results folders")
        read = [read_gains(path) for path in inputs]
        case = with_options(config.load_case(case_file or shipped.DEFAULT_CASE),
                            samples=samples, seed=seed, duration_s=duration)
        return cls(case, tuple(g for g, _ in read), unique_labels(g.name for g, _ in read),
                   tuple(source for _, source in read))

    def default_folder(self) -> Path:
        """``results/compare-FIRST-SECOND[-...]-CASE`` (``a (2)`` as ``a-2``)."""
        names = [label.replace(" (", "-").rstrip(")") for label in self.labels]
        return default_folder("-".join(["compare", *names, self.case.name]))

    def run(self, progress: Progress = None) -> CompareResult:
        """Run every gain set's samples in one batch (one stage of integration steps)."""
        started = time.perf_counter()
        case = self.case
        # Each set's sample k has stream index k: the same draws for every set.
        scenarios = [sc for gains in self.gains for sc in case.scenarios(gains)]
        check_step(scenarios, source=step_source(case))
        with stage(progress, f"{len(self.gains)} gain sets × {case.samples} samples on "
                   f"{case.name}") as update:
            simulation = simulate(scenarios, progress=update)
        inputs = [{"input": label} for label in self.labels for _ in range(case.samples)]
        metrics = tables.metrics_frame(simulation, labels=inputs)
        first = [k * case.samples for k in range(len(self.gains))]  # sample 0 of each set
        series = tables.timeseries_frame(simulation, first)
        series.insert(0, "input", np.repeat(self.labels, len(simulation.time_s)))
        return CompareResult(
            differences=paired_differences(metrics, self.labels), metrics=metrics,
            timeseries=series,
            gains=tables.gains_frame(dict(zip(self.labels, self.gains))),
            manifest=results.manifest(
                command="compare", config={
                    "case": case.to_dict(), "inputs": list(self.labels), "confidence": CONFIDENCE,
                    "gains": {label: config.gains_to_dict(gains)
                              for label, gains in zip(self.labels, self.gains)}},
                seed=case.seed, wall_time_s=elapsed(started),
                inputs=[*results.case_files(case),
                        *(("compared", source) for source in self.sources)]))


def paired_differences(metrics: pd.DataFrame, labels, *,
                       confidence: float = CONFIDENCE) -> pd.DataFrame:
    """Each input against the first, per axis and summarised metric: the mean of the paired
    differences candidate − reference over the samples and its Student t interval
    (:func:`~bluerov_cli.statistics.paired_comparison`; lower is better for every metric).

    Parameters
    ----------
    metrics : pandas.DataFrame
        Rows of :func:`bluerov_cli.tables.metrics_frame` with an ``input`` column, the same
        samples for every input.
    labels : sequence of str
        The inputs, the reference first.

    Returns
    -------
    pandas.DataFrame
        :data:`DIFFERENCE_COLUMNS`; a metric no sample of either input has (NaN throughout,
        e.g. the horizontal radius off the surge row) is left out.
    """
    reference, *candidates = labels
    rows = []
    for candidate in candidates:
        for axis in AXES:
            pair = [metrics[(metrics["input"] == name) & (metrics["axis"] == axis)]
                    .sort_values("sample") for name in (reference, candidate)]
            if pair[0].empty:
                continue
            for column in SUMMARY_METRICS:
                ref, cand = (p[column].to_numpy(dtype=float) for p in pair)
                if np.isnan(ref).all() and np.isnan(cand).all():
                    continue
                outcome = paired_comparison(cand, ref, confidence=confidence)
                rows.append(dict(zip(DIFFERENCE_COLUMNS, (
                    reference, candidate, axis, column, BY_COLUMN[column].unit(axis),
                    _finite_mean(ref), _finite_mean(cand), outcome.mean_difference,
                    outcome.low, outcome.high, outcome.confidence, outcome.n_pairs,
                    outcome.n_excluded, outcome.verdict))))
    return pd.DataFrame(rows, columns=list(DIFFERENCE_COLUMNS))


def _finite_mean(values) -> float:
    """Mean of the finite values, what a table shows beside a difference; ``inf`` where every
    defined value is infinite (never settled), NaN where none is defined."""
    finite = values[np.isfinite(values)]
    if finite.size:
        return float(finite.mean())
    infinite = values[np.isinf(values)]
    return float(infinite[0]) if infinite.size and np.all(infinite == infinite[0]) \
        else float("nan")


@dataclass(frozen=True, eq=False)  # tables inside: equal results compare by their files
class CompareResult:
    """The tables of a comparison.

    Attributes
    ----------
    differences : pandas.DataFrame
        Each input against the first (``differences.csv``, :data:`DIFFERENCE_COLUMNS`).
    metrics : pandas.DataFrame
        One row per input, sample and axis (``metrics.csv``: an ``input`` column, then those of
        ``bluerov run``'s).
    timeseries : pandas.DataFrame
        Sample 0 of every input, long format (``timeseries.csv``: ``input``, then ``bluerov
        run``'s columns).
    gains : pandas.DataFrame
        Every input's gains (``gains.csv``).
    manifest : dict
    """

    differences: pd.DataFrame
    metrics: pd.DataFrame
    timeseries: pd.DataFrame
    gains: pd.DataFrame
    manifest: dict

    @property
    def labels(self) -> list[str]:
        """The inputs, the reference first."""
        return list(self.manifest["config"]["inputs"])

    @property
    def diverged(self) -> bool:
        """Whether any scenario diverged."""
        return bool((self.metrics["status"] != "ok").any())

    def save(self, folder, *, figure_format="png") -> None:
        """Write differences.csv, metrics.csv, timeseries.csv, gains.csv, plots/transients
        (``figure_format`` png, svg or pdf) and manifest.toml."""
        folder = Path(folder)
        for name in ("differences", "metrics", "timeseries", "gains"):
            tables.atomic_write_csv(folder / f"{name}.csv", getattr(self, name))
        case = self.manifest["config"]["case"]
        draw_figures(folder / "plots", "write_compare_plots",
                     {"series": self.timeseries, "labels": self.labels,
                      "setpoint": tuple(case["setpoint"].values()),
                      "title": f"{', '.join(self.labels)} on {case['name']}",
                      "figure_format": figure_format})
        results.write_manifest(folder, self.manifest)

    @classmethod
    def load(cls, folder) -> CompareResult:
        """The result saved in ``folder``."""
        folder = Path(folder)
        return cls(**{name: read_csv(folder / f"{name}.csv")
                      for name in ("differences", "metrics", "timeseries", "gains")},
                   manifest=config.read_toml(folder / "manifest.toml"))
