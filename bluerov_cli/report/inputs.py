"""What the report reads: results folders (each recognised by the ``command`` of its
``manifest.toml``), their tables, the configuration folder and the paper's transcribed values."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from bluerov_cli import AXES
from bluerov_cli.columns import CSV_FLOAT_FORMAT
from bluerov_cli.config import load_case, load_objective, read_toml
from bluerov_cli.errors import ConfigError
from bluerov_cli.metric_registry import SUMMARY_METRICS
from bluerov_cli.shipped import CONFIGS, REFERENCE
from bluerov_cli.statistics import (
    IndependentComparison,
    PairedComparison,
    independent_comparison,
    paired_comparison,
)
from bluerov_cli.studies.sensitivity import reading_suffix
from bluerov_cli.tuning import PAPER_OBJECTIVES, case_plants

DEFAULT_CONFIGS = CONFIGS
"""The shipped configuration folder (vehicle, cases, gains, objectives)."""
DEFAULT_REFERENCE = REFERENCE
"""Where ``paper_values.toml`` (the paper's values, transcribed) is looked for by default."""
DEFAULT_BASE_CASE = "1-30-0.1-fx-lv1"

REQUIRED_FILES = {"sweep": "metrics.csv", "sensitivity": "sensitivity.csv",
                  "tune": "evaluation.csv", "run": "metrics.csv", "capability": "capability.csv"}
"""The commands whose results folders the report reads, and the file each must hold (a
sensitivity folder of several plant readings holds ``sensitivity-READING.csv`` for each,
:func:`required_files`)."""

TABLE_PRECISION = 10.0 ** (1 - int(re.fullmatch(r"%\.(\d+)g", CSV_FLOAT_FORMAT)[1]))
"""Relative precision of the floats in results tables (one unit in the last of the significant
digits of ``columns.CSV_FLOAT_FORMAT``); paired values closer than this are the same."""

GAIN_FAMILIES = (("paper", "paper-"), ("ours", ""))
"""The gain families of the case study and the prefix of their objectives' names in a sweep:
the paper's Tables 4-5 (``paper-balanced``, ``paper-rapid``) and ours (``balanced``, ``rapid``)."""

PRODUCERS = {
    "sweep": "bluerov sweep configs/sweeps/paper.toml --out results/paper-study",
    "sensitivity": "bluerov sensitivity configs/cases/1-30-0.1-fx-lv1.toml --axis all "
                   "--time-domain --linearisation all --out results/paper-sensitivity",
    "transfer": "bluerov sweep configs/sweeps/transfer.toml --out results/paper-transfer",
    "capability": "bluerov capability configs/cases/transfer/heavy-0.5-30-0.1-tn-lv1.toml "
                  "--out results/paper-capability-heavy",
}
"""The commands that produce the folders the paper's sections need (quoted when missing)."""


@dataclass(frozen=True)
class ResultsInput:
    """A results folder given to the report.

    Attributes
    ----------
    path : Path
    command : str
        ``command`` of its ``manifest.toml``.
    manifest : dict
    """

    path: Path
    command: str
    manifest: dict = field(compare=False, repr=False)

    @property
    def name(self) -> str:
        """The folder's name (never its absolute path, so the report stays relocatable)."""
        return self.path.resolve().name

    @property
    def config_name(self) -> str:
        config = self.manifest.get("config", {})
        name = config.get("name") if isinstance(config, dict) else None
        if not name and isinstance(config, dict) and isinstance(config.get("case"), dict):
            name = config["case"].get("name")
        return str(name or "")


def read_inputs(paths) -> list[ResultsInput]:
    """Check and read the results folders; one-line :class:`ConfigError` on bad input."""
    if not paths:
        raise ConfigError(None, None, "give at least one results folder")
    inputs = []
    for path in map(Path, paths):
        if not path.exists():
            raise ConfigError(path, None, "no such results folder")
        if not path.is_dir():
            raise ConfigError(path, None, "not a folder; give a results folder")
        manifest_path = path / "manifest.toml"
        if not manifest_path.is_file():
            raise ConfigError(path, None, "no manifest.toml: not a bluerov results folder")
        document = read_toml(manifest_path)
        command = document.get("command")
        if command not in REQUIRED_FILES:
            raise ConfigError(manifest_path, "command",
                              f"the report reads {', '.join(REQUIRED_FILES)} results, got "
                              f"{command!r}")
        for name in required_files(command, document):
            if not (path / name).is_file():
                raise ConfigError(path, None, f"a {command} folder without {name}")
        inputs.append(ResultsInput(path, command, document))
    return inputs


def readings(manifest: dict) -> list[str] | None:
    """The plant readings of a sensitivity folder made with several (its manifest's
    ``config.linearisations``, ``--linearisation all``), or None for a folder of one."""
    config = manifest.get("config", {})
    listed = config.get("linearisations") if isinstance(config, dict) else None
    return [str(r) for r in listed] if isinstance(listed, list) and listed else None


def required_files(command: str, manifest: dict) -> list[str]:
    """The files a results folder of ``command`` must hold: :data:`REQUIRED_FILES`, one per
    plant reading for a sensitivity folder of several (:func:`reading_suffix`)."""
    several = readings(manifest) if command == "sensitivity" else None
    if several is None:
        return [REQUIRED_FILES[command]]
    return [f"sensitivity{reading_suffix(r)}.csv" for r in several]


@dataclass
class SweepData:
    """A sweep's tables (``metrics.csv`` and, where present, ``gains.csv``, ``timeseries.csv``)."""

    source: ResultsInput
    metrics: pd.DataFrame
    gains: pd.DataFrame | None
    series_path: Path

    @classmethod
    def read(cls, source: ResultsInput) -> SweepData:
        metrics = _read_csv(source.path / "metrics.csv", required=SWEEP_COLUMNS)
        gains_path = source.path / "gains.csv"
        gains = _read_csv(gains_path) if gains_path.is_file() else None
        return cls(source, metrics, gains, source.path / "timeseries.csv")

    @property
    def objectives(self) -> list[str]:
        return list(dict.fromkeys(self.metrics["objective"]))

    @property
    def families(self) -> list[tuple[str, tuple[str, str]]]:
        """``(owner, (balanced, rapid))`` of each gain family the sweep ran both objectives of,
        in :data:`GAIN_FAMILIES` order: the paper's gains first, ours after."""
        present = set(self.objectives)
        out = []
        for owner, prefix in GAIN_FAMILIES:
            pair = (f"{prefix}balanced", f"{prefix}rapid")
            if set(pair) <= present:
                out.append((owner, pair))
        return out

    @property
    def cases(self) -> list[str]:
        return list(dict.fromkeys(self.metrics["case"]))

    @property
    def base_case(self) -> str:
        config = self.source.manifest.get("config", {})
        base = Path(str(config.get("base_case", ""))).stem
        return base if base in self.cases else (DEFAULT_BASE_CASE if DEFAULT_BASE_CASE in
                                                 self.cases else self.cases[0])

    def table(self) -> pd.DataFrame:
        """One row per objective × case × axis: parameters, linear metrics (first sample),
        nonlinear metrics (median over samples), samples, diverged and unsettled counts."""
        keys = ["objective", "case", "axis"]
        m = self.metrics
        grouped = m.groupby(keys, sort=False)
        first = grouped.first()
        nonlinear = [c for c in SUMMARY_METRICS if c in m]
        out = first.drop(columns=[c for c in nonlinear if c in first])
        out = out.join(grouped[nonlinear].median())
        out["samples"] = grouped.size()
        out["diverged"] = (m["status"] != "ok").groupby([m[k] for k in keys], sort=False).sum()
        settling = m["settling_time_s"].astype(float)
        out["unsettled"] = (~np.isfinite(settling) & (m["status"] == "ok")).groupby(
            [m[k] for k in keys], sort=False).sum()
        return out

    def samples(self, objective: str, case: str, axis: str, metric: str) -> pd.Series:
        """One metric of the runs of one objective, case and axis, indexed by sample."""
        m = self.metrics
        rows = m[(m["objective"] == objective) & (m["case"] == case) & (m["axis"] == axis)]
        return rows.set_index("sample")[metric].astype(float)

    def paired(self, candidate: tuple[str, str], reference: tuple[str, str], axis: str,
               metric: str) -> tuple[PairedComparison, float]:
        """``candidate`` against ``reference`` (each ``(objective, case)``) on one axis's
        ``metric``, sample by sample (:func:`~bluerov_cli.statistics.paired_comparison`; lower
        is better), and the reference's mean over the finite pairs.

        Sample ``s`` of two run sets is paired: scenarios that differ only in their controller
        draw the same current and noise (streams keyed by the environment,
        :func:`~bluerov_cli.environment.environment_stream_key`), so the pairs are those of
        cases with the same conditions (fixed against re-tuned, one objective against another,
        the paper's gains against ours). Samples only one side has are left out; values within
        :data:`TABLE_PRECISION` of each other count as equal.
        """
        a = self.samples(*candidate, axis, metric)
        b = self.samples(*reference, axis, metric)
        common = a.index.intersection(b.index)
        a, b = a.loc[common].to_numpy(), b.loc[common].to_numpy()
        # Two values the tables cannot tell apart are one: rounding to the last stored digit
        # can put equal runs, a few ulps apart, on either side of it.
        a = np.where(np.isclose(a, b, rtol=TABLE_PRECISION, atol=0.0), b, a)
        finite = np.isfinite(a) & np.isfinite(b)
        return (paired_comparison(a, b),
                float(np.mean(b[finite])) if finite.any() else float("nan"))

    def independent(self, candidate: tuple[str, str], reference: tuple[str, str], axis: str,
                    metric: str) -> tuple[IndependentComparison, float]:
        """``candidate`` against ``reference`` (each ``(objective, case)``, two cases under
        different conditions) on one axis's ``metric``, as independent samples
        (:func:`~bluerov_cli.statistics.independent_comparison`, Welch's interval; lower is
        better), and the reference's mean over its finite values.

        Two cases whose current or noise conditions differ have different stream keys
        (:func:`~bluerov_cli.environment.environment_stream_key`): sample ``s`` of one shares
        nothing with sample ``s`` of the other, so their runs are not paired.
        """
        a = self.samples(*candidate, axis, metric).to_numpy()
        b = self.samples(*reference, axis, metric).to_numpy()
        finite = b[np.isfinite(b)]
        return (independent_comparison(a, b),
                float(np.mean(finite)) if finite.size else float("nan"))

    def series(self, case=None) -> pd.DataFrame | None:
        if not self.series_path.is_file():
            return None
        frame = _read_csv(self.series_path)
        return frame if case is None else frame[frame["case"] == case]

    def gain_values(self, label: str) -> dict | None:
        """``{axis: (kp, ki, kd, n)}`` of a gain set in ``gains.csv``."""
        if self.gains is None:
            return None
        rows = self.gains[self.gains["gains"] == label]
        if rows.empty:
            return None
        return {r.axis: (r.kp, r.ki, r.kd, r.n) for r in rows.itertuples()}


@dataclass
class SensitivityData:
    """One plant reading of a sensitivity folder: ``sensitivity.csv`` and the per-axis tables
    and figures (``...-READING.csv`` and ``plots/READING/`` in a folder of several readings).

    Attributes
    ----------
    source : ResultsInput
    table : pandas.DataFrame
        Every grid point of every axis.
    reading : str or None
        The plant reading (``linearisation``) its plants used; None if the manifest records
        none.
    suffix : str
        What its file names end in before ``.csv`` (empty in a folder of one reading).
    """

    source: ResultsInput
    table: pd.DataFrame
    reading: str | None = None
    suffix: str = ""

    @classmethod
    def read(cls, source: ResultsInput) -> SensitivityData:
        """The folder's first (or only) reading."""
        return cls.read_all(source)[0]

    @classmethod
    def read_all(cls, source: ResultsInput) -> list[SensitivityData]:
        """Each plant reading of the folder, in the manifest's order."""
        several = readings(source.manifest)
        if several is None:
            return [cls(source, _read_csv(source.path / "sensitivity.csv"),
                        _linearisation(source.manifest))]
        return [cls(source, _read_csv(source.path / f"sensitivity{reading_suffix(r)}.csv"), r,
                    reading_suffix(r)) for r in several]

    def path(self, name: str) -> Path:
        """The folder's table ``name`` (``determination-surge.csv``) of this reading."""
        stem, dot, extension = name.rpartition(".")
        return self.source.path / f"{stem}{self.suffix}{dot}{extension}"

    def plot(self, name: str) -> Path:
        """The folder's figure ``name`` (``determination-surge.png``) of this reading."""
        folder = self.source.path / "plots"
        return (folder / self.suffix[1:] if self.suffix else folder) / name

    def evidence(self, name: str) -> str:
        """``folder/file`` of the table ``name`` of this reading, for a finding's evidence."""
        return f"{self.source.name}/{self.path(name).name}"

    @property
    def axes(self) -> list[str]:
        present = set(self.table["axis"])
        return [a for a in AXES if a in present]

    @property
    def case_name(self) -> str:
        config = self.source.manifest.get("config", {})
        case = config.get("case") if isinstance(config, dict) else None
        if isinstance(case, dict):
            return str(case.get("name", ""))
        return Path(str(case)).stem if case else ""

    def rows(self, axis: str) -> pd.DataFrame:
        frame = self.table[self.table["axis"] == axis]
        if "designed" in frame:
            frame = frame[frame["designed"].astype(str).str.lower().isin(["true", "1"])]
        return frame

    def optional(self, name: str) -> pd.DataFrame | None:
        """The table ``name`` of this reading (:meth:`path`), or None if the folder has none."""
        path = self.path(name)
        return _read_csv(path) if path.is_file() else None


SWEEP_COLUMNS = ("case", "objective", "axis", "sample", "status")
"""Columns of a sweep's ``metrics.csv`` the report cannot do without."""


def _read_csv(path, required=(), **options) -> pd.DataFrame:
    """A CSV table (``options`` go to :func:`pandas.read_csv`; only empty fields are missing
    values, so that a name such as ``NA`` stays a name); one-line :class:`ConfigError` when it
    cannot be read, or lacks rows or a ``required`` column."""
    try:
        table = pd.read_csv(path, **{"keep_default_na": False, "na_values": [""], **options})
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise ConfigError(path, None, f"not a readable CSV table ({type(exc).__name__})") \
            from None
    missing = [column for column in required if column not in table]
    if missing:
        raise ConfigError(path, None, f"not the table bluerov wrote: no column "
                          f"{', '.join(missing)}")
    if required and table.empty:
        raise ConfigError(path, None, "not the table bluerov wrote: no rows")
    return table


def _row(table, objective, case, axis):
    """The row of :meth:`SweepData.table` for one objective, case and axis, or None."""
    try:
        return table.loc[(objective, case, axis)]
    except KeyError:
        return None


def _linearisation(manifest: dict) -> str | None:
    """The ``linearisation`` a sensitivity folder's plants used (its manifest), or None."""
    config = manifest.get("config", {})
    if not isinstance(config, dict):
        return None
    kind = config.get("linearisation")
    if not kind and isinstance(config.get("case"), dict):
        control = config["case"].get("control", {})
        kind = control.get("linearisation") if isinstance(control, dict) else None
    return str(kind) if kind else None


@dataclass
class Context:
    """What the sections read: the inputs by role, the configuration folder, the paper's values,
    and a cache of the cases, plants and objectives loaded from that folder.

    ``sensitivity`` is the plant reading of the sensitivity folder that the headline comparison
    uses; ``readings`` are all its readings (one, or each of ``--linearisation all``)."""

    configs: Path
    reference: dict | None
    sweep: SweepData | None
    more_sweeps: list
    sensitivity: SensitivityData | None
    others: list
    readings: list = field(default_factory=list)
    transfer: SweepData | None = None
    """The sweep of the base case on more than one vehicle (the transfer section)."""
    capabilities: list = field(default_factory=list)
    """The capability polars (:class:`~bluerov_cli.report.transfer.Capability`)."""
    cache: dict = field(default_factory=dict)

    @property
    def base_case_name(self) -> str:
        return self.sweep.base_case if self.sweep is not None else DEFAULT_BASE_CASE

    def case(self, name: str):
        key = ("case", name)
        if key not in self.cache:
            path = self.configs / "cases" / f"{name}.toml"
            self.cache[key] = load_case(path) if path.is_file() else None
        return self.cache[key]

    def plants(self, name: str, linearisation: str | None = None):
        key = ("plants", name, linearisation)
        if key not in self.cache:
            case = self.case(name)
            self.cache[key] = None if case is None else case_plants(case, linearisation)
        return self.cache[key]

    def objective(self, name: str):
        key = ("objective", name)
        if key not in self.cache:
            path = self.configs / "objectives" / f"{name}.toml"
            if path.is_file():
                self.cache[key] = load_objective(path)[0]
            elif name in PAPER_OBJECTIVES:
                self.cache[key] = PAPER_OBJECTIVES[name]
            else:  # the paper's gains of an objective are held to that objective's bounds
                prefix = dict(GAIN_FAMILIES)["paper"]
                self.cache[key] = (self.objective(name.removeprefix(prefix))
                                   if name.startswith(prefix) else None)
        return self.cache[key]


def load_reference(reference) -> dict | None:
    """``paper_values.toml`` of a reference folder (or a path to the file), or None."""
    if reference is None:
        path = DEFAULT_REFERENCE / "paper_values.toml"
        return read_toml(path) if path.is_file() else None
    path = Path(reference)
    if path.is_dir():
        path = path / "paper_values.toml"
    return read_toml(path)
