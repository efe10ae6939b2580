"""``load_results``: any results folder of the studies, read back by its manifest's command."""

from __future__ import annotations

from pathlib import Path

from bluerov_cli import config
from bluerov_cli.studies.capability import CapabilityResult
from bluerov_cli.studies.run import RunResult
from bluerov_cli.studies.sensitivity import SensitivityResult
from bluerov_cli.studies.sweep import SweepResult
from bluerov_cli.studies.tune import TuneResult

RESULTS = {"run": RunResult, "tune": TuneResult, "sensitivity": SensitivityResult,
           "sweep": SweepResult, "capability": CapabilityResult}
"""The result class of each command's folder (``command`` in its ``manifest.toml``)."""


def load_results(folder):
    """A results folder of ``bluerov run``, ``tune``, ``sensitivity``, ``sweep`` or
    ``capability`` read back (CSV or Parquet tables), as the result class of its command.

    Parameters
    ----------
    folder : str or Path

    Returns
    -------
    RunResult, TuneResult, SensitivityResult, SweepResult or CapabilityResult
    """
    command = config.read_toml(Path(folder) / "manifest.toml").get("command")
    if command not in RESULTS:
        raise ValueError(f"{folder}: not a results folder of run, tune, sensitivity, sweep or "
                         f"capability (manifest command {command!r})")
    return RESULTS[command].load(folder)
