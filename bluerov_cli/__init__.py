"""bluerov: dynamic-positioning case studies of a BlueROV2 in ocean currents.

The Python API (README, "Python API")::

    import bluerov_cli as br

    case = br.load_case("configs/cases/1-30-0.1-fx-lv1.toml")
    result = br.RunStudy(case.with_overrides(samples=4)).run()
    frame = result.to_frame()          # timeseries.csv's columns and units
    dataset = result.to_xarray()       # the same, on (scenario, time_s)

Its names are imported on first use (PEP 562 module ``__getattr__``), so that ``import
bluerov_cli`` and ``bluerov --help`` do not load NumPy, SciPy, pandas or python-control.
"""

from importlib import import_module

__version__ = "0.1.0"

AXES = ("surge", "sway", "yaw")
"""The three controlled axes, in state order (x, y, heading)."""

_API = {
    # bluerov_cli.simulate is the module: its function is br.simulate_scenarios.
    "load_case": "bluerov_cli.config",
    "load_gains": "bluerov_cli.config",
    "load_vehicle": "bluerov_cli.config",
    "load_objective": "bluerov_cli.config",
    "load_sweep": "bluerov_cli.config",
    "simulate_scenarios": ("bluerov_cli.simulate", "simulate"),
    "RunStudy": "bluerov_cli.studies.run",
    "RunResult": "bluerov_cli.studies.run",
    "TuneStudy": "bluerov_cli.studies.tune",
    "TuneResult": "bluerov_cli.studies.tune",
    "SensitivityStudy": "bluerov_cli.studies.sensitivity",
    "SensitivityResult": "bluerov_cli.studies.sensitivity",
    "SweepStudy": "bluerov_cli.studies.sweep",
    "SweepResult": "bluerov_cli.studies.sweep",
    "load_results": "bluerov_cli.studies.load",
    "closed_loop_nlsys": "bluerov_cli.export",
    "metrics_frame": "bluerov_cli.tables",
    "timeseries_frame": "bluerov_cli.tables",
    "timeseries_dataset": "bluerov_cli.tables",
    "metrics_dataset": "bluerov_cli.tables",
}
"""The API's names and the modules that define them (or ``(module, name there)``)."""

__all__ = ["AXES", "__version__", *_API]


def __getattr__(name: str):
    """An API name, imported from its module on first use and kept here (PEP 562)."""
    if name not in _API:
        raise AttributeError(f"module 'bluerov_cli' has no attribute {name!r}")
    module, attribute = _API[name] if isinstance(_API[name], tuple) else (_API[name], name)
    value = getattr(import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))

