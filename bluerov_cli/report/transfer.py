"""Does the paper's conclusion transfer to another vehicle? The base case tuned and run on the
paper's model and on a measured vehicle (a sweep whose cases run on more than one vehicle,
``configs/sweeps/transfer.toml``), with the DP capability polar of each vehicle (``bluerov
capability`` folders). The sentences are in ``templates/transfer.md.j2``.

The claim tested is the paper's time-domain verdict on its two tuning objectives (Section 6.4.2,
``fig16_rapid``): rapid-response gains perform somewhat worse than balanced ones. It is decided
on each vehicle at each current as the case study decides it (rapid against balanced, paired
sample by sample over the time-domain metrics of every axis, :func:`tally_verdict`); it
transfers at a current when the other vehicle's verdict is the paper's model's. Station keeping
is compared between the vehicles at the same current: their runs draw the same current and
noise (the stream key does not hold the vehicle,
:func:`~bluerov_cli.environment.environment_stream_key`), so they are paired too.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from functools import partial

import numpy as np
import pandas as pd

from bluerov_cli import AXES, plots
from bluerov_cli.metric_registry import BY_COLUMN
from bluerov_cli.report.case_series import TIME_METRICS, _counts_words
from bluerov_cli.report.document import Document
from bluerov_cli.report.findings import (
    SIMILAR,
    majority_verdict,
    similarity,
    tally,
    tally_verdict,
)
from bluerov_cli.report.formatting import (
    LARGEST_SHARE,
    RMS_WORDS,
    _f,
    _paired_cell,
    _q,
    _share,
)
from bluerov_cli.report.inputs import DEFAULT_BASE_CASE, Context, SweepData
from bluerov_cli.report.prose import say
from bluerov_cli.statistics import BETTER, CONFIDENCE, SAME, WORSE

say_transfer = partial(say, "transfer")

RADIUS = "p95_radius_after_transient_m"
"""The station-keeping metric: p95 horizontal distance from the set-point after the transient
[m], the metric the dynamic capability bounds (on the surge row of ``metrics.csv``)."""
CONDITIONS = ("current_speed_mps", "current_heading_deg", "cv", "current_correlation_time_s",
              "noise")
"""The columns of ``metrics.csv`` two cases must share for their samples to be paired."""


def case_vehicles(manifest: dict) -> dict[str, str]:
    """``{case name: vehicle name}`` of the cases a sweep's manifest lists (its inputs of role
    ``case``, whose ``vehicle`` is resolved against its inputs of role ``vehicle``)."""
    inputs = [i for i in manifest.get("inputs", []) if isinstance(i.get("contents"), dict)]
    vehicles = {_where(i): str(i["contents"].get("name", "")) for i in inputs
                if "vehicle" in i.get("roles", ())}
    out = {}
    for item in inputs:
        contents = item["contents"]
        if "case" in item.get("roles", ()) and "vehicle" in contents:
            path = os.path.normpath(os.path.join(os.path.dirname(_where(item)),
                                                 str(contents["vehicle"])))
            out[str(contents["name"])] = vehicles.get(path, str(contents["vehicle"]))
    return out


def capability_vehicle(manifest: dict) -> str:
    """The vehicle name of a ``bluerov capability`` folder (its ``config.vehicle`` among its
    inputs of role ``vehicle``)."""
    config = manifest.get("config", {})
    vehicle = os.path.normpath(str(config.get("vehicle", "")))
    for item in manifest.get("inputs", []):
        if "vehicle" in item.get("roles", ()) and _where(item) == vehicle:
            return str(item["contents"].get("name", ""))
    return vehicle


def _where(item: dict) -> str:
    return os.path.normpath(str(item.get("absolute") or item.get("path", "")))


def is_transfer(sweep: SweepData) -> bool:
    """A sweep whose cases run on more than one vehicle."""
    return len(set(case_vehicles(sweep.source.manifest).values())) > 1


@dataclass(frozen=True)
class Capability:
    """A capability folder's polar, by vehicle."""

    folder: str
    vehicle: str
    case: str
    """The case whose gains, noise and current variation the dynamic curve ran with."""
    polar: pd.DataFrame
    max_error_m: float

    def at(self, column: str, direction_deg: float) -> float:
        """The curve ``column`` toward ``direction_deg`` off the heading (periodic linear
        interpolation between the polar's directions) [m/s]; NaN without that curve."""
        if column not in self.polar or not self.polar[column].notna().any():
            return math.nan
        return float(np.interp(direction_deg % 360.0, self.polar["direction_deg"],
                               self.polar[column], period=360.0))


@dataclass(frozen=True)
class TransferCase:
    """A case of the transfer sweep: its vehicle and mean current."""

    name: str
    vehicle: str
    speed_mps: float
    direction_deg: float
    """The direction the current flows toward, off the set-point heading [deg]."""
    conditions: tuple


def _cases(sweep: SweepData) -> list[TransferCase]:
    vehicles = case_vehicles(sweep.source.manifest)
    setpoints = {str(i["contents"]["name"]): float(i["contents"].get("setpoint", {})
                                                   .get("heading_deg", 0.0))
                 for i in sweep.source.manifest.get("inputs", [])
                 if "case" in i.get("roles", ()) and isinstance(i.get("contents"), dict)}
    out = []
    for name in sweep.cases:
        row = sweep.metrics[sweep.metrics["case"] == name].iloc[0]
        out.append(TransferCase(name, vehicles.get(name, ""), float(row["current_speed_mps"]),
                                float(row["current_heading_deg"]) - setpoints.get(name, 0.0),
                                tuple(row[c] for c in CONDITIONS if c in row)))
    return out


def _paper_vehicle(ctx: Context) -> str | None:
    case = ctx.case(DEFAULT_BASE_CASE)
    return None if case is None else case.vehicle.name


def _transfer(doc: Document, ctx: Context) -> None:
    doc.section("Transfer: the base case on a measured vehicle")
    doc.quote("fig16_rapid")
    doc.quote("conclusion_robust")
    if ctx.transfer is None:
        doc.missing("vehicle-transfer sweep", "transfer")
        return
    sweep, paper = ctx.transfer, _paper_vehicle(ctx)
    cases = _cases(sweep)
    capabilities = {c.vehicle: c for c in ctx.capabilities}
    vehicles = list(dict.fromkeys(c.vehicle for c in cases))
    others = [v for v in vehicles if v != paper]
    doc.add(say_transfer("intro", paper=paper or "n/a", others=others, cases=len(cases),
                         objectives=sweep.objectives, samples=sweep.metrics["sample"].nunique(),
                         folder=sweep.source.name))
    _capabilities(doc, cases, capabilities)
    balanced, rapid = "balanced", "rapid"
    if not {balanced, rapid} <= set(sweep.objectives):
        doc.add(say_transfer("no_objectives", balanced=balanced, rapid=rapid))
        return
    _station_keeping(doc, sweep, cases, capabilities)
    verdicts = _rapid_claims(doc, sweep, cases, balanced, rapid)
    _transfer_findings(doc, sweep, cases, verdicts, paper, capabilities)
    _vehicle_differences(doc, sweep, cases, paper, capabilities)


def _capabilities(doc, cases, capabilities) -> None:
    doc.sub("DP capability")
    if not capabilities:
        doc.missing("capability", "capability")
        return
    rows = []
    for vehicle, cap in capabilities.items():
        for case in (c for c in cases if c.vehicle == vehicle):
            static = cap.at("static_applied_mps", case.direction_deg)
            dynamic = cap.at("dynamic_mps", case.direction_deg)
            rows.append([vehicle, f"`{case.name}`", _q(case.speed_mps, "m/s"),
                         _q(case.direction_deg, "°"), _q(static, "m/s"), _q(dynamic, "m/s"),
                         say_transfer("holds", held=case.speed_mps <= static),
                         say_transfer("holds", held=case.speed_mps <= dynamic)
                         if math.isfinite(dynamic) else "n/a"])
    doc.add(say_transfer("capability_intro", bound=_q(_first(capabilities).max_error_m, "m"),
                         radius=BY_COLUMN[RADIUS].label,
                         polars=[f"{v}: `{c.case}`" for v, c in capabilities.items()]))
    doc.table(["vehicle", "case", "current", "toward (off heading)", "static", "dynamic",
               "held statically", "held dynamically"], rows)
    ranges = [say_transfer("capability_range", vehicle=v, static_low=_f(c.polar[
        "static_applied_mps"].min()), static_high=_f(c.polar["static_applied_mps"].max()),
        dynamic=_dynamic_range(c)) for v, c in capabilities.items()]
    doc.add(say_transfer("capability_ranges", ranges=ranges))
    doc.figure("transfer-capability.png", say_transfer("capability_caption", vehicles=list(
        capabilities), bound=_q(_first(capabilities).max_error_m, "m"),
        radius=BY_COLUMN[RADIUS].label),
        draw=lambda: plots.plot_capability_polars(
            {f"{vehicle} [m/s]": cap.polar for vehicle, cap in capabilities.items()}))
    unheld = [(c, capabilities[c.vehicle].at("static_applied_mps", c.direction_deg))
              for c in cases if c.vehicle in capabilities
              and c.speed_mps > capabilities[c.vehicle].at("static_applied_mps", c.direction_deg)]
    held = [c.speed_mps for c in cases
            if c.vehicle in capabilities and all(
                c.speed_mps <= cap.at("static_applied_mps", c.direction_deg)
                for cap in capabilities.values())]
    doc.find("Transfer", "verification",
             say_transfer("capability_finding", unheld=[
                 say_transfer("unheld", vehicle=c.vehicle, speed=_q(c.speed_mps, "m/s"),
                              direction=_q(c.direction_deg, "°"), static=_q(s, "m/s"))
                 for c, s in unheld], common=_q(max(held), "m/s") if held else ""),
             claim=say_transfer("capability_claim"),
             ours=", ".join(f"{v}: {_dynamic_range(c, 'static_applied_mps')}"
                            for v, c in capabilities.items()),
             evidence=[f"{c.folder}/capability.csv" for c in capabilities.values()])


def _first(capabilities: dict) -> Capability:
    return next(iter(capabilities.values()))


def _dynamic_range(cap: Capability, column: str = "dynamic_mps") -> str:
    values = cap.polar[column] if column in cap.polar else None
    if values is None or not values.notna().any():
        return "n/a"
    return f"{_f(values.min())}–{_f(values.max())} m/s"


def _station_keeping(doc, sweep, cases, capabilities) -> None:
    doc.sub("Station keeping")
    bound = _first(capabilities).max_error_m if capabilities else math.nan
    table, rows = sweep.table(), []
    for case in cases:
        for objective in sweep.objectives:
            radius = sweep.samples(objective, case.name, "surge", RADIUS)
            cells = [case.vehicle, f"`{case.name}`", objective, _f(radius.median()),
                     f"{int((radius <= bound).sum())}/{len(radius)}"
                     if math.isfinite(bound) else "n/a"]
            cells += [_f(table.loc[(objective, case.name, axis), "rms_error_last_100s"])
                      for axis in AXES]
            cells.append(int(table.loc[(objective, case.name, AXES[0]), "diverged"]))
            rows.append(cells)
    doc.add(say_transfer("station_intro", bound=_q(bound, "m"), rms=RMS_WORDS,
                         radius=BY_COLUMN[RADIUS].label))
    doc.table(["vehicle", "case", "gains", "p95 radius [m]", "within bound"]
              + [f"RMS {a} [{BY_COLUMN['rms_error_last_100s'].unit(a)}]" for a in AXES]
              + ["diverged"], rows)


def _rapid_claims(doc, sweep, cases, balanced, rapid) -> dict:
    """Rapid against balanced on each case: ``{case name: (verdict, counts)}``."""
    rows, verdicts = [], {}
    for case in cases:
        comparisons = [sweep.paired((rapid, case.name), (balanced, case.name), axis, metric)[0]
                       for axis in AXES for metric, _ in TIME_METRICS]
        counts = tally(comparisons)
        verdicts[case.name] = (tally_verdict(counts, WORSE), _counts_words(counts))
        words = verdicts[case.name][1]
        rows.append([case.vehicle, f"`{case.name}`", words["better"], words["worse"],
                     words["same"], words["unresolved"], verdicts[case.name][0]])
    doc.sub("Rapid against balanced on each vehicle")
    doc.add(say_transfer("rapid_intro", rapid=rapid, balanced=balanced,
                         metrics=[label for _, label in TIME_METRICS], level=_share(CONFIDENCE)))
    doc.table(["vehicle", "case", f"{rapid} better", f"{rapid} worse", "same", "not resolved",
               "the paper's claim"], rows)
    return verdicts


def _counterpart(case: TransferCase, cases, vehicle) -> TransferCase | None:
    """The case of ``vehicle`` under the same conditions as ``case`` (paired samples)."""
    return next((c for c in cases if c.vehicle == vehicle and c.conditions == case.conditions
                 and c.direction_deg == case.direction_deg), None)


def _transfer_findings(doc, sweep, cases, verdicts, paper, capabilities) -> None:
    for case in (c for c in cases if c.vehicle != paper):
        reference = _counterpart(case, cases, paper)
        verdict, words = verdicts[case.name]
        cap = capabilities.get(case.vehicle)
        static = cap.at("static_applied_mps", case.direction_deg) if cap else math.nan
        doc.find("Transfer", verdict, say_transfer(
            "rapid_finding", vehicle=case.vehicle, case=case.name, speed=_q(case.speed_mps, "m/s"),
            counts=words, paper=paper or "n/a", reference=reference.name if reference else "",
            reference_verdict=verdicts[reference.name][0] if reference else "",
            transfers=reference is not None and verdicts[reference.name][0] == verdict,
            held=case.speed_mps <= static if math.isfinite(static) else None),
            claim=say_transfer("rapid_claim", vehicle=case.vehicle,
                               speed=_q(case.speed_mps, "m/s")),
            ours=say_transfer("rapid_ours", counts=words),
            paper=say_transfer("rapid_paper"), quote="fig16_rapid",
            evidence=(f"{sweep.source.name}/metrics.csv",))


def _vehicle_differences(doc, sweep, cases, paper, capabilities) -> None:
    """Each other vehicle against the paper's model at the same current, paired over the
    samples: the p95 radius and each axis's RMS error, with each objective's gains."""
    rows = []
    bound = _first(capabilities).max_error_m if capabilities else math.nan
    metrics = [("surge", RADIUS)] + [(axis, "rms_error_last_100s") for axis in AXES]
    for case in (c for c in cases if c.vehicle != paper):
        reference = _counterpart(case, cases, paper)
        if reference is None:
            continue
        pro = contra = within = runs = 0
        for objective in sweep.objectives:
            radius = sweep.samples(objective, case.name, "surge", RADIUS)
            within, runs = within + int((radius <= bound).sum()), runs + len(radius)
            cells = [case.vehicle, f"`{case.name}`", objective]
            for axis, metric in metrics:
                comparison, mean = sweep.paired((objective, case.name),
                                                (objective, reference.name), axis, metric)
                alike = similarity(comparison, mean)
                pro += comparison.verdict in (BETTER, SAME) or alike == "similar"
                contra += comparison.verdict == WORSE and alike == "different"
                cells.append(_paired_cell(comparison, mean, BY_COLUMN[metric].unit(axis),
                                          LARGEST_SHARE))
            rows.append(cells)
        doc.find("Transfer", "verification", say_transfer(
            "vehicle_finding", vehicle=case.vehicle, paper=paper, case=case.name,
            reference=reference.name, pro=pro, contra=contra,
            verdict=majority_verdict(pro, contra), within=within, runs=runs,
            bound=_q(bound, "m"), radius=BY_COLUMN[RADIUS].label),
            claim=say_transfer("vehicle_claim", vehicle=case.vehicle,
                               speed=_q(case.speed_mps, "m/s")),
            ours=say_transfer("vehicle_ours", pro=pro, contra=contra),
            evidence=(f"{sweep.source.name}/metrics.csv",))
    if rows:
        doc.sub("Station keeping against the paper's model at the same current")
        doc.add(say_transfer("vehicle_intro", paper=paper, similar=_share(SIMILAR),
                             largest=_share(LARGEST_SHARE)))
        doc.table(["vehicle", "case", "gains", "p95 radius", "RMS surge", "RMS sway",
                   "RMS yaw"], rows)

