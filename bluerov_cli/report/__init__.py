"""The paper-reproduction report (``bluerov report``).

One Markdown file, ``REPORT.md``, with its figures in ``figures/``, that follows Sections 3-7 of
the paper in order: Table 2 (vehicle), Table 3 (cases), Tables 4-5 (base-case gains), Figure 8,
Figures 9-12 and 13 with Table 6 (sensitivity study), Figures 14-21 (the case study), the
time-domain verification, and findings.

Every number in the report is read from the results folders it is given (each recognised by the
``command`` of its ``manifest.toml``: ``sweep``, ``sensitivity``, ``tune``, ``run``,
``capability``) and from the
configuration files, or computed from them here (linearisations, margins, comparisons). The
paper's statements appear as quotes beside what our numbers show, and every finding is a typed
record of a comparison computed in this package, worded by its section's template; the
thresholds that turn numbers into verdicts are the constants of
:mod:`~bluerov_cli.report.findings`. A section whose input is missing says which command
produces it.

The output holds no time stamp, wall time, absolute path or git revision, and copied PNGs lose
their text chunks, so the same inputs give the same bytes.

Modules, each importing only those above it:

- ``paper``: the paper's statements, quoted;
- ``prose``: the sentences, from the Jinja2 templates of ``templates/``, one per section;
- ``findings``: the :class:`~bluerov_cli.report.findings.Finding` record, verdicts, thresholds
  and comparisons (paired comparisons of two controllers turned into verdicts among them);
- ``inputs``: results folders (each plant reading of a sensitivity folder), their tables and
  paired samples, the configuration folder and the paper's values;
- ``formatting``: numbers, settings and paired comparisons in words;
- ``document``: the Markdown being assembled, its figures;
- ``tables``, ``sensitivity``, ``case_steps``, ``case_series``, ``verification``: the sections,
  in the paper's order; ``transfer``: the base case on the paper's model and on a measured
  vehicle, with their capability polars; ``overview``: the header, other results, findings list
  and summary;
- this module: building and writing the report.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from bluerov_cli.config import dump_toml
from bluerov_cli.drawing import call_now
from bluerov_cli.errors import ConfigError
from bluerov_cli.report.case_series import _figure8, _retune_figures, _series_figures
from bluerov_cli.report.case_steps import _step_figures
from bluerov_cli.report.document import PNG_SIGNATURE as PNG_SIGNATURE
from bluerov_cli.report.document import Document, write_figures
from bluerov_cli.report.document import _strip_png_text as _strip_png_text
from bluerov_cli.report.findings import KINDS, VERDICTS, Finding
from bluerov_cli.report.findings import _ratio as _ratio
from bluerov_cli.report.inputs import (
    DEFAULT_CONFIGS,
    Context,
    ResultsInput,
    SensitivityData,
    SweepData,
    load_reference,
    read_inputs,
)
from bluerov_cli.report.overview import _findings, _header, _others, _summary
from bluerov_cli.report.sensitivity import UNDEFINED as UNDEFINED
from bluerov_cli.report.sensitivity import _same_direction as _same_direction
from bluerov_cli.report.sensitivity import _sensitivity, best_reading
from bluerov_cli.report.sensitivity import _symbol_class as _symbol_class
from bluerov_cli.report.tables import _table2, _table3, _tables45
from bluerov_cli.report.transfer import Capability, _transfer, capability_vehicle, is_transfer
from bluerov_cli.report.verification import _verification
from bluerov_cli.results import (
    atomic_write_text,
    check_destination,
    package_versions,
    staged_folder,
)
from bluerov_cli.studies.load import load_results

__all__ = ["Finding", "Report", "ResultsInput", "build_report", "load_reference", "read_inputs",
           "write_report"]
# The ``name as name`` imports above re-export the helpers tests/test_report.py checks directly.


@dataclass(frozen=True)
class Report:
    """A built report: the Markdown, its figures and findings, and the manifest document."""

    markdown: str
    figures: tuple
    findings: tuple
    sections: tuple
    manifest: dict


def build_report(inputs, *, configs=None, reference=None) -> Report:
    """Assemble the report from checked inputs (:func:`read_inputs`).

    Parameters
    ----------
    inputs : list of ResultsInput
        The first sweep folder is the case study (Figures 8, 14-21); further sweeps are listed
        under "Other results" and consulted for the 45° finding. The first sensitivity folder
        gives Figures 9-13 and Table 6: of the plant reading that agrees best with the paper
        when it holds several (``--linearisation all``), each reading's agreement stated.
        A sweep whose cases run on more than one vehicle is the transfer study (section
        "Transfer", with the polars of the ``capability`` folders), not the case study.
    configs : path, optional
        Configuration folder (``vehicles/``, ``cases/``, ``gains/``, ``objectives/``); the
        repository's ``configs/`` by default.
    reference : path, optional
        Folder with ``paper_values.toml``; ``configs/reference`` of the repository by
        default, if present.
    """
    configs = Path(configs) if configs is not None else DEFAULT_CONFIGS
    if not (configs / "cases").is_dir():
        raise ConfigError(configs, None, "not a configuration folder (no cases/)")
    sweeps = [SweepData.read(i) for i in inputs if i.command == "sweep"]
    transfers = [s for s in sweeps if is_transfer(s)]
    sweeps = [s for s in sweeps if not is_transfer(s)]
    sensitivities = [i for i in inputs if i.command == "sensitivity"]
    readings = SensitivityData.read_all(sensitivities[0]) if sensitivities else []
    ctx = Context(configs=configs, reference=load_reference(reference),
                  sweep=sweeps[0] if sweeps else None, more_sweeps=sweeps[1:],
                  sensitivity=best_reading(readings) if readings else None,
                  others=[i for i in inputs if i.command in ("tune", "run")],
                  readings=readings, transfer=transfers[0] if transfers else None,
                  capabilities=[_capability(i) for i in inputs if i.command == "capability"])
    doc = Document()
    _header(doc, ctx, inputs)
    _table2(doc, ctx)
    _table3(doc, ctx)
    _tables45(doc, ctx)
    _figure8(doc, ctx)
    _sensitivity(doc, ctx)
    _step_figures(doc, ctx)
    _series_figures(doc, ctx)
    _retune_figures(doc, ctx)
    _verification(doc, ctx)
    _transfer(doc, ctx)
    _others(doc, ctx)
    _findings(doc)
    markdown = doc.markdown().replace("@@SUMMARY@@", _summary(doc), 1)
    manifest = {
        "command": "report",
        "inputs": [{"folder": i.name, "command": i.command, "config": i.config_name,
                    "seed": i.manifest.get("seed", "")} for i in inputs],
        "versions": package_versions(),
        "sections": list(doc.sections),
        "figures": [f.name for f in doc.figures],
        # The paper's claims by verdict; read-backs and verification findings counted apart.
        "findings": {**{v: sum(f.kind == "claim" and f.verdict == v for f in doc.findings)
                        for v in VERDICTS if v != "verification"},
                     **{k: sum(f.kind == k for f in doc.findings)
                        for k in KINDS if k != "claim"}},
    }
    return Report(markdown, tuple(doc.figures), tuple(doc.findings), tuple(doc.sections),
                  manifest)


def _capability(item: ResultsInput) -> Capability:
    """A capability folder's polar and bound (:func:`~bluerov_cli.studies.load_results`)."""
    result = load_results(item.path)
    return Capability(item.name, capability_vehicle(result.manifest), result.name, result.polar,
                      float(result.manifest["capability"]["max_error_m"]))


def write_report(paths, out, *, force: bool = False, configs=None, reference=None,
                 submit=None) -> Report:
    """Check the inputs, build the report and write ``out/REPORT.md``, ``out/figures/*.png``
    and ``out/manifest.toml`` atomically (nothing is written on bad input).

    ``submit(function, folder, figures, arguments)`` returning a finished future writes the
    figures, here or in a fork of this process too (:func:`bluerov_cli.console.draw_in_halves`:
    the figures hold the functions that draw them, which do not pickle to another process); by
    default here.

    Raises
    ------
    ConfigError
        A folder without ``manifest.toml``, an unknown command, a missing required file, or an
        output folder that is one of the inputs.
    ResultsExistError
        ``out`` exists and ``force`` is False.
    """
    inputs = read_inputs(paths)
    out = Path(out)
    for item in inputs:
        if out.resolve() == item.path.resolve():
            raise ConfigError(out, None, "the report folder cannot be one of its inputs")
    check_destination(out, force=force)
    report = build_report(inputs, configs=configs, reference=reference)
    with staged_folder(out) as staging:
        figures = staging / "figures"
        figures.mkdir()
        (submit or call_now)(write_figures, figures, list(report.figures), {}).result()
        atomic_write_text(staging / "REPORT.md", report.markdown)
        atomic_write_text(staging / "manifest.toml", dump_toml(report.manifest))
    return report
