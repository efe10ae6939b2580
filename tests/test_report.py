"""``bluerov report``: links resolve, bytes reproduce, bad input is refused, findings computed."""

import os
import re
import shutil
import struct
import zlib

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT
from scipy import stats
from typer.testing import CliRunner

from bluerov_cli import report
from bluerov_cli.cli import app
from bluerov_cli.report.findings import (
    SIMILAR,
    combined_verdict,
    exact_verdict,
    larger_than,
    similarity,
)
from bluerov_cli.statistics import independent_comparison

runner = CliRunner()

SMALL = """
name = "small-paper"
cases = ["cases/1-30-0.1-fx-lv1.toml", "cases/1-45-0.1-fx-lv1.toml",
         "cases/1-45-0.1-tn-lv1.toml"]
base_case = "cases/1-30-0.1-fx-lv1.toml"
samples = 1
seed = 3
timeseries = "first-sample"
duration_s = 6.0

[objectives.balanced]
gains = "gains/balanced.toml"

[objectives.rapid]
gains = "gains/rapid.toml"
"""

IMAGE = re.compile(r"!\[[^\]]*\]\(([^)]+)\)")


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def tiny_png(text: bytes = b"Software\x00matplotlib version 0.0") -> bytes:
    """A valid 1 x 1 grey PNG with a text chunk (which the report must drop)."""
    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    header = struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0)
    return (report.PNG_SIGNATURE + chunk(b"IHDR", header) + chunk(b"tEXt", text)
            + chunk(b"IDAT", zlib.compress(b"\x00\x80")) + chunk(b"IEND", b""))


@pytest.fixture(scope="module")
def configs(tmp_path_factory):
    root = tmp_path_factory.mktemp("configs")
    shutil.copytree(ROOT / "configs", root / "configs")
    return root / "configs"


@pytest.fixture(scope="module")
def sweep_dir(configs, tmp_path_factory):
    """A real (short) sweep: the base case and both 45° cases, balanced and rapid."""
    path = configs / "small-paper.toml"
    path.write_text(SMALL)
    out = tmp_path_factory.mktemp("runs") / "small-paper"
    result = invoke("sweep", path, "--out", out, "--quiet")
    assert result.exit_code in (0, 1), result.output
    return out


def fake_sensitivity(folder, *, rise_slope=-1.0, axes=("surge", "yaw"), never_rises=False):
    """A sensitivity folder following the command's contract, with synthetic trends.

    Surge: rise time falls with bandwidth (``rise_slope`` < 0) and ignores phase margin (or is
    ``inf`` everywhere with ``never_rises``: an undefined trend); overshoot falls with phase
    margin; gain margin falls with bandwidth; settling has a valley in bandwidth.
    """
    from bluerov_cli import analysis

    folder.mkdir(parents=True)
    listed = ", ".join(f'"{axis}"' for axis in axes)
    (folder / "manifest.toml").write_text(
        f'command = "sensitivity"\nseed = 1\n[config]\naxes = [{listed}]\n'
        'linearisation = "still-water"\n[config.case]\nname = "1-30-0.1-fx-lv1"\n'
        '[config.table6_rule]\nr2_min = 0.25\nr2_strong = 0.45\nturn_fraction = 0.2\n')
    rows = []
    for axis in axes:
        for bw in np.geomspace(0.2, 2.0, 6):
            for pm in np.linspace(30.0, 70.0, 5):
                rise = np.inf if never_rises else 2.0 + rise_slope * bw + 0.001 * np.sin(pm)
                rows.append({"axis": axis, "bandwidth_target_rad_s": bw,
                             "phase_margin_target_deg": pm, "designed": True, "reason": "",
                             "kp": 10 * bw**2, "ki": bw**3, "kd": 5 * bw, "n": 100 * bw,
                             "rise_time_s": rise, "settling_time_s": 10 + 8 * (bw - 1.0)**2,
                             "overshoot_pct": 80.0 - pm, "gain_margin_db": 40.0 - 5 * bw,
                             "phase_margin_deg": pm, "crossover_rad_s": bw, "ms": 1.5,
                             "td_rise_time_s": rise * 1.3, "td_settling_time_s": np.inf,
                             "td_overshoot_pct": 90.0 - pm, "td_status": "ok"})
    frame = pd.DataFrame(rows)
    frame.to_csv(folder / "sensitivity.csv", index=False)
    plots = folder / "plots"
    plots.mkdir()
    for axis in axes:
        part = frame[frame["axis"] == axis]
        matrix = analysis.determination_matrix(part)
        matrix.reset_index().to_csv(folder / f"determination-{axis}.csv", index=False)
        analysis.compare_determination(matrix).to_csv(
            folder / f"determination-comparison-{axis}.csv", index=False)
        analysis.table6(part, r2_min=0.25, r2_strong=0.45).to_csv(
            folder / f"table6-{axis}.csv", index=False)
        for metric in ("rise_time", "settling_time", "overshoot", "gain_margin"):
            (plots / f"sensitivity-{axis}-{metric}.png").write_bytes(tiny_png())
        for name in ("heatmap", "determination"):
            (plots / f"{name}-{axis}.png").write_bytes(tiny_png())
    return folder


@pytest.fixture(scope="module")
def sensitivity_dir(tmp_path_factory):
    return fake_sensitivity(tmp_path_factory.mktemp("sens") / "fake-sensitivity")


def test_report_links_resolve_and_bytes_reproduce(sweep_dir, sensitivity_dir, configs,
                                                  tmp_path, monkeypatch):
    shares = tmp_path / "shares.txt"
    write = report.write_figures

    def recorded(folder, figures, arguments):  # which process writes which share
        with shares.open("a") as log:
            log.write(f"{os.getpid()} {arguments.get('share')}\n")
        return write(folder, figures, arguments)

    monkeypatch.setattr(report, "write_figures", recorded)
    first = invoke("report", sweep_dir, sensitivity_dir, "--out", tmp_path / "one",
                   "--configs", configs, "--quiet")
    assert first.exit_code == 0, first.output
    written = dict(reversed(line.split(" ", 1)) for line in shares.read_text().splitlines())
    assert sorted(written) == ["(0, 2)", "(1, 2)"] and written["(0, 2)"] == str(os.getpid())
    assert written["(1, 2)"] != str(os.getpid())  # the command's figures in two processes
    monkeypatch.setattr(report, "write_figures", write)
    text = (tmp_path / "one" / "REPORT.md").read_text()
    links = IMAGE.findall(text)
    assert len(links) >= 12  # Fig 8, 9-12, 13, 14-15, 16-18, 19-21 (x2) and more
    for link in links:
        assert not link.startswith("/"), link
        assert (tmp_path / "one" / link).is_file(), link
    assert sorted(p.name for p in (tmp_path / "one" / "figures").iterdir()) == \
        sorted(link.split("/")[-1] for link in links)
    for title in ("Table 2", "Table 3", "Tables 4-5", "Figure 8", "Figures 9-12", "Figure 13",
                  "Table 6", "Figures 14-15", "Figures 16-18", "Figures 19-21",
                  "Time-domain verification", "Findings"):
        assert f"## {title}" in text, title
    # Nothing that changes from run to run or machine to machine.
    assert str(tmp_path) not in text and str(sweep_dir.parent) not in text
    assert "git_revision" not in text and "wall_time" not in text
    # Copied PNGs lose their text chunks.
    copied = (tmp_path / "one" / "figures" / "fig09-sensitivity-surge-rise_time.png").read_bytes()
    assert b"tEXt" not in copied and copied.startswith(report.PNG_SIGNATURE)

    # The command writes its figures in two processes; the same report written in one.
    report.write_report([sweep_dir, sensitivity_dir], tmp_path / "two", configs=configs)
    one = {p.relative_to(tmp_path / "one"): p.read_bytes()
           for p in sorted((tmp_path / "one").rglob("*")) if p.is_file()}
    two = {p.relative_to(tmp_path / "two"): p.read_bytes()
           for p in sorted((tmp_path / "two").rglob("*")) if p.is_file()}
    assert one == two

    # An existing report is replaced only with --force.
    refused = invoke("report", sweep_dir, "--out", tmp_path / "one", "--quiet")
    assert refused.exit_code == 2
    assert (tmp_path / "one" / "REPORT.md").read_text() == text
    forced = invoke("report", sweep_dir, "--out", tmp_path / "one", "--force", "--quiet")
    assert forced.exit_code == 0, forced.output


def test_missing_sensitivity_says_which_command_makes_it(sweep_dir, tmp_path):
    result = invoke("report", sweep_dir, "--out", tmp_path / "r", "--quiet")
    assert result.exit_code == 0, result.output
    text = (tmp_path / "r" / "REPORT.md").read_text()
    section = text.split("## Figure 13")[1].split("## ")[0]
    assert "Not available" in section and "bluerov sensitivity" in section
    assert "## Figures 14-15" in text and "![Figure 14 (ours)" in text


@pytest.mark.parametrize("setup, message", [
    ("no-manifest", "no manifest.toml"),
    ("unknown-command", "command"),
    ("missing-table", "without metrics.csv"),
    ("a-file", "not a folder"),
    ("nowhere", "no such results folder"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, setup, message):
    folder = tmp_path / setup
    if setup == "no-manifest":
        folder.mkdir()
        (folder / "metrics.csv").write_text("a\n1\n")
    elif setup == "unknown-command":
        folder.mkdir()
        (folder / "manifest.toml").write_text('command = "frobnicate"\n')
    elif setup == "missing-table":
        folder.mkdir()
        (folder / "manifest.toml").write_text('command = "sweep"\n')
    elif setup == "a-file":
        folder.write_text("hello")
    out = tmp_path / "report"
    result = invoke("report", folder, "--out", out)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and message in lines[0], result.output
    assert not out.exists()
    assert not list(tmp_path.glob(".report*"))


@pytest.mark.parametrize("table, message", [
    ("HEADER", "not the table bluerov wrote: no rows"),
    ("a,b\n1,2\n", "not the table bluerov wrote: no column case, objective, axis, sample, "
                    "status")])
def test_a_sweep_s_metrics_emptied_or_replaced_are_one_line(sweep_dir, tmp_path, table,
                                                            message):
    copy = tmp_path / "sweep"
    shutil.copytree(sweep_dir, copy)
    header = (copy / "metrics.csv").read_text().split("\n", 1)[0] + "\n"
    (copy / "metrics.csv").write_text(header if table == "HEADER" else table)
    result = invoke("report", copy, "--out", tmp_path / "report")
    assert result.exit_code == 2, result.output
    assert result.output.replace("\n", "") == f"error: {copy / 'metrics.csv'}: {message}"
    assert not (tmp_path / "report").exists()


def test_report_folder_cannot_be_an_input(sweep_dir, tmp_path):
    copy = tmp_path / "sweep"
    shutil.copytree(sweep_dir, copy)
    result = invoke("report", copy, "--out", copy, "--force")
    assert result.exit_code == 2
    assert (copy / "metrics.csv").is_file()


def _built(*folders, configs):
    return report.build_report(report.read_inputs(folders), configs=configs)


def test_a_diverged_case_is_named_in_the_findings(sweep_dir, configs, tmp_path):
    broken = tmp_path / "diverged-sweep"
    shutil.copytree(sweep_dir, broken)
    metrics = pd.read_csv(broken / "metrics.csv")
    hit = (metrics["case"] == "1-45-0.1-tn-lv1") & (metrics["objective"] == "rapid")
    metrics.loc[hit, "status"] = "diverged"
    metrics.loc[hit, "diverged_at_s"] = 4.2
    for column in ("rise_time_s", "settling_time_s", "overshoot_pct"):
        metrics.loc[hit, column] = np.nan
    metrics.to_csv(broken / "metrics.csv", index=False)

    built = _built(broken, configs=configs)
    diverged = [f for f in built.findings if "diverged" in f.text]
    assert any("1-45-0.1-tn-lv1 (rapid)" in f.text for f in diverged), diverged
    # The paper's 45° surge instability now has a counterpart in our runs.
    at_45 = [f for f in built.findings if "unstable at 45°" in f.text]
    assert at_45 and at_45[0].verdict == "agrees" and "1-45-0.1-tn-lv1" in at_45[0].text

    clean = _built(sweep_dir, configs=configs)
    stable = [f for f in clean.findings if "surge loops at 45° are stable" in f.text]
    assert stable and stable[0].verdict == "disagrees"


def test_sensitivity_findings_follow_the_numbers(tmp_path, configs):
    agree = _built(fake_sensitivity(tmp_path / "falls", rise_slope=-0.9), configs=configs)
    rise = [f for f in agree.findings if f.topic == "Figure 9"]
    assert rise and rise[0].verdict == "agrees", rise
    assert "R² = " in rise[0].text
    gain = [f for f in agree.findings if f.topic == "Figure 12"]
    assert gain and gain[0].verdict == "agrees", gain

    # Rise time that grows with bandwidth contradicts the paper.
    against = _built(fake_sensitivity(tmp_path / "grows", rise_slope=0.9), configs=configs)
    rise = [f for f in against.findings if f.topic == "Figure 9"]
    assert rise and rise[0].verdict == "partly agrees", rise  # bandwidth wrong, PM right
    assert "`--`" in rise[0].text
    # Without a sweep the case-study sections say what makes them.
    assert "bluerov sweep configs/sweeps/paper.toml" in against.markdown


def test_png_text_chunks_are_dropped_and_pixels_kept():
    data = tiny_png()
    stripped = report._strip_png_text(data)
    assert b"tEXt" not in stripped and b"IDAT" in stripped and stripped.endswith(
        struct.pack(">I", zlib.crc32(b"IEND") & 0xFFFFFFFF))
    assert report._strip_png_text(stripped) == stripped
    assert report._strip_png_text(b"not a png") == b"not a png"


# --- review findings: nothing typed by hand, undefined values never counted or printed ------


def _finding(built, topic, needle):
    hits = [f for f in built.findings if f.topic == topic and needle in f.text]
    assert len(hits) == 1, [f.text for f in built.findings if f.topic == topic]
    return hits[0]


def test_settings_come_from_the_manifests(tmp_path, configs):
    built = _built(fake_sensitivity(tmp_path / "s"), configs=configs)
    section = built.markdown.split("## Figures 9-12")[1].split("## Figure 13")[0]
    # The folder's linearisation and Table 6 rule, not the defaults.
    assert "linearised in still water" in section and "operating point" not in section
    assert "R² is below 0.25" in section
    assert "R² ≥ 0.45" in built.markdown.split("## Table 6")[1]
    tables45 = built.markdown.split("## Tables 4-5")[1].split("## Figure 8")[0]
    assert "(its `control.linearisation` is `operating-point`)" in tables45


def test_trend_symbol_marks_undefined_trends():
    from bluerov_cli.analysis import trend_symbol

    x = np.linspace(0.0, 1.0, 9)
    assert trend_symbol(x, np.full(9, np.inf), higher_is_better=False)[0] == "n/a"
    assert trend_symbol(x[:3], x[:3], higher_is_better=False)[0] == "n/a"  # too few points
    assert trend_symbol(np.ones(9), x, higher_is_better=False)[0] == "n/a"  # one value of x
    assert trend_symbol(x, np.full(9, 3.0), higher_is_better=False)[0] == "0"  # no effect
    for missing in ("?", "nan", "", "n/a", "None"):
        assert report._symbol_class(missing) == report.UNDEFINED
        assert report._same_direction(missing, "0") is None
    assert report._same_direction("0", "0") is True
    assert report._same_direction("++", "+") is True and report._same_direction("-", "+") is False


def test_an_undefined_trend_is_not_counted_as_agreement(tmp_path, configs):
    built = _built(fake_sensitivity(tmp_path / "s", never_rises=True), configs=configs)
    # Rise time never reaches 90 %: both its trends are undefined, so Figure 9 (paper `++` and
    # `0`) gets no verdict instead of half an agreement.
    assert not [f for f in built.findings if f.topic == "Figure 9"]
    figure9 = built.markdown.split("### Figure 9")[1].split("### Figure 10")[0]
    assert "(`n/a`)" in figure9 and "not compared" in figure9
    table6 = built.markdown.split("## Table 6")[1].split("## ")[0]
    row = next(line for line in table6.splitlines() if line.startswith("| Rise time"))
    assert row == "| Rise time | `n/a` | `++` | n/a | `n/a` | `n/a` | `0` | n/a | `n/a` |"
    assert "of 6 entries point the same way as the paper's Table 6; 2 more are `n/a`" in table6


def test_no_surge_axis_gives_no_verdicts_against_the_paper(tmp_path, configs):
    built = _built(fake_sensitivity(tmp_path / "s", axes=("yaw",)), configs=configs)
    topics = {f.topic for f in built.findings}
    assert not topics & {"Figure 9", "Figure 10", "Figure 11", "Figure 12", "Figure 13"}
    assert "has no surge axis" in built.markdown
    assert "Not compared with the paper's Table 6" in built.markdown


def test_figure13_nan_is_na_and_quoted_numbers_are_checked(tmp_path, configs):
    folder = fake_sensitivity(tmp_path / "s")
    matrix = pd.read_csv(folder / "determination-surge.csv", index_col="variable")
    matrix.loc["Phase margin", "Overshoot"] = np.nan
    matrix.reset_index().to_csv(folder / "determination-surge.csv", index=False)
    built = _built(folder, configs=configs)
    overshoot = _finding(built, "Figure 13", "Phase margin → Overshoot")
    assert "Phase margin → Overshoot: ours n/a, paper 0.48 (n/a, not compared)" in \
        overshoot.text
    assert "(weaker)" not in overshoot.text.split(";")[0]
    # The paper's text quotes 0.28 for settling vs phase margin; its matrix has 0.20.
    settling = _finding(built, "Figure 13", "Phase margin → Settling time")
    assert "quotes 0.28 for Phase margin → Settling time, its Figure 13 matrix 0.20" in \
        settling.text
    gain = _finding(built, "Figure 13", "Bandwidth → Gain margin")
    assert "quotes" not in gain.text


def _sweep_copy(sweep_dir, tmp_path, name="sweep"):
    copy = tmp_path / name
    shutil.copytree(sweep_dir, copy)
    return copy, pd.read_csv(copy / "metrics.csv")


def test_linear_settling_of_unsettled_loops_is_checked(sweep_dir, configs, tmp_path):
    folder, metrics = _sweep_copy(sweep_dir, tmp_path)
    ok = metrics["status"] == "ok"
    metrics.loc[ok, "settling_time_s"] = metrics.loc[ok, "settling_time_s"].replace(np.inf, 5.0)
    metrics["linear_settling_time_s"] = metrics["linear_settling_time_s"].replace(np.inf, 4.0)
    first = (metrics["case"] == "1-45-0.1-fx-lv1") & (metrics["objective"] == "balanced") \
        & (metrics["axis"] == "sway")
    metrics.loc[first, "settling_time_s"] = np.inf
    metrics.to_csv(folder / "metrics.csv", index=False)
    settled = _finding(_built(folder, configs=configs), "Time-domain verification",
                       "never settle")
    assert "1 loop has runs that never settle" in settled.text
    assert "those of balanced sway" in settled.text
    assert "the linear model settles all of them." in settled.text
    # One row per gain set and axis: cases, runs that never settle, linear settling.
    built = _built(folder, configs=configs)
    table = built.markdown.split("| gains | axis | cases | runs that never settle |")[1]
    row = next(line for line in table.splitlines() if line.startswith("| balanced | sway |"))
    samples, cases = int(first.sum()), metrics["case"].nunique()
    linear = metrics.loc[first, "linear_settling_time_s"].iloc[0]
    assert row.startswith(f"| balanced | sway | 1 of {cases} | {samples} of {samples} |")
    assert row.endswith(f"| {linear:.3g} | 1 of 1 |")

    second = (metrics["case"] == "1-45-0.1-tn-lv1") & (metrics["objective"] == "rapid") \
        & (metrics["axis"] == "surge")
    metrics.loc[second, "settling_time_s"] = np.inf
    metrics.loc[second, "linear_settling_time_s"] = np.inf
    metrics.to_csv(folder / "metrics.csv", index=False)
    mixed = _finding(_built(folder, configs=configs), "Time-domain verification", "never settle")
    assert "all of them" not in mixed.text
    assert "2 loops have runs that never settle" in mixed.text
    assert "the linear model settles 1 of them, but not 1-45-0.1-tn-lv1 rapid surge." in \
        mixed.text


def test_an_unstable_paper_loop_at_45_degrees_withholds_the_conclusion(sweep_dir, configs,
                                                                       tmp_path):
    clean = _built(sweep_dir, configs=configs)
    stable = _finding(clean, "Figures 14-15", "surge loops at 45° are stable")
    assert "the paper's own gains are stable on our 45° surge plant too" in stable.text
    assert "So, with every loop checked here stable" in stable.text

    # Paper gains with a huge surge Kp: unstable on every plant.
    shaky = tmp_path / "configs"
    shutil.copytree(configs, shaky)
    path = shaky / "gains" / "paper-balanced.toml"
    path.write_text(path.read_text().replace("kp = 3.4619", "kp = 3.4619e6", 1))
    built = _built(sweep_dir, configs=shaky)
    flipped = _finding(built, "Figures 14-15", "surge loops at 45° are stable")
    assert flipped.verdict == "partly agrees"
    assert "the paper's own paper-balanced gains are unstable on our 45° surge plant" in \
        flipped.text
    assert "stable on our 45° surge plant too" not in flipped.text
    assert "not a property of the model" not in flipped.text


def test_nan_and_inf_are_never_printed_as_nan(sweep_dir, configs, tmp_path):
    assert all(np.isnan(report._ratio(a, b)) for a, b in
               ((1.0, 0.0), (np.nan, 2.0), (1.0, np.inf), (np.inf, 2.0), (1.0, -1.0)))
    assert report._ratio(3.0, 2.0) == 1.5
    folder, metrics = _sweep_copy(sweep_dir, tmp_path)
    # One loop without linear metrics, one without nonlinear ones: medians use the rest.
    base = metrics["case"] == "1-30-0.1-fx-lv1"
    lin = base & (metrics["objective"] == "balanced") & (metrics["axis"] == "surge")
    non = base & (metrics["objective"] == "rapid") & (metrics["axis"] == "sway")
    for column in ("linear_rise_time_s", "linear_settling_time_s", "linear_overshoot_pct"):
        metrics.loc[lin, column] = np.nan
    for column in ("rise_time_s", "settling_time_s", "overshoot_pct"):
        metrics.loc[non, column] = np.nan
    # The cv case of Figures 14-15 with a base-case settling time of zero.
    cv = metrics[base & (metrics["objective"] == "rapid")].copy()
    cv["case"] = "1-30-0.15-fx-lv1"
    cv["scenario"] += 1000
    metrics = pd.concat([metrics, cv], ignore_index=True)
    metrics.loc[base & (metrics["objective"] == "rapid") & (metrics["axis"] == "sway"),
                "linear_settling_time_s"] = 0.0
    metrics.to_csv(folder / "metrics.csv", index=False)
    built = _built(folder, configs=configs)
    assert not re.search(r"\bnan\b", built.markdown, re.IGNORECASE)
    medians = _finding(built, "Time-domain verification", "nonlinear/linear medians")
    for label in ("rise", "settling", "overshoot"):
        assert re.search(rf"{label} × \d", medians.text), medians.text
    assert "loops; the others have no finite ratio" in medians.text
    # No ratio to a zero settling time: the linear times compare exactly (longer than 0 s);
    # the nonlinear ones, undefined on the base case, leave no interval: not resolved.
    settling = _finding(built, "Figures 14-15", "rapid sway settling time of 1-30-0.15-fx-lv1")
    assert settling.verdict == "partly agrees", settling.text
    assert "× the base case's" not in settling.text
    assert "(the base case's 0 s); nonlinear" in settling.text
    assert "on the base case, difference of the means n/a" in settling.text
    assert ": not resolved (" in settling.text


def test_loops_without_an_objective_are_not_counted(sweep_dir, configs, tmp_path):
    folder, metrics = _sweep_copy(sweep_dir, tmp_path)
    metrics["objective"] = metrics["objective"].replace("rapid", "mystery")
    metrics.to_csv(folder / "metrics.csv", index=False)
    built = _built(folder, configs=configs)
    base = _finding(built, "Time-domain verification", "on the base case the gains meet")
    assert "of 3 objective × axis loops" in base.text
    assert "No bounds are known for mystery" in built.markdown


# --- typed findings, templates, both gain families, figures ----------------------------------

TEMPLATE_TAG = re.compile(r"\{#.*?#\}|\{%.*?%\}|\{\{.*?\}\}", re.DOTALL)
"""Jinja2 comments, statements and expressions: names and logic, not prose."""


def test_no_number_is_typed_into_a_template():
    from bluerov_cli.report.prose import TEMPLATES

    templates = sorted(TEMPLATES.glob("*.md.j2"))
    assert len(templates) >= 5
    for path in templates:
        prose = TEMPLATE_TAG.sub(" ", path.read_text())
        # No structural number is allowed either: every number a sentence shows is passed in.
        assert not re.search(r"\d", prose), (path.name, re.findall(r".{0,30}\d.{0,30}", prose))


def test_templates_ship_as_package_data():
    import tomllib

    document = tomllib.loads((ROOT / "pyproject.toml").read_text())
    setuptools = document["tool"]["setuptools"]
    assert "bluerov_cli.report.templates" in setuptools["packages"]
    assert "*.md.j2" in setuptools["package-data"]["bluerov_cli.report.templates"]
    assert any(d.startswith("jinja2") for d in document["project"]["dependencies"])
    assert "Jinja2==" in (ROOT / "requirements.lock").read_text()


def test_a_template_without_a_value_is_an_error():
    import jinja2

    from bluerov_cli.report.prose import say

    with pytest.raises(jinja2.UndefinedError):
        say("overview", "opening")


def test_interval_verdicts():
    from bluerov_cli.report.findings import interval_verdict, tally, tally_verdict
    from bluerov_cli.statistics import paired_comparison

    base = np.linspace(1.0, 2.0, 16)
    wobble = 0.01 * np.where(np.arange(16) % 2, 1.0, -1.0)
    lower = paired_comparison(base - 0.5 + wobble, base)
    assert lower.high < 0
    assert interval_verdict(lower, "better") == "agrees"
    assert interval_verdict(lower, "worse") == "disagrees"
    spans = paired_comparison(base + wobble, base)  # mean difference 0: the interval holds 0
    assert spans.low < 0 < spans.high
    assert interval_verdict(spans, "better") == interval_verdict(spans, "worse") == \
        "not resolved"
    same = paired_comparison(base, base)
    assert interval_verdict(same, "same") == "agrees"
    assert interval_verdict(same, "better") == "disagrees"
    assert interval_verdict(paired_comparison([1.0], [2.0]), "better") == "not resolved"
    with pytest.raises(ValueError):
        interval_verdict(lower, "faster")
    # Over many comparisons: none resolved is "not resolved"; else the majority decides.
    assert tally_verdict(tally([spans, spans, same]), "better") == "not resolved"
    assert tally_verdict(tally([lower, lower, lower, spans]), "better") == "agrees"
    assert tally_verdict(tally([lower, lower, lower]), "worse") == "disagrees"
    higher = paired_comparison(base + 0.5 + wobble, base)
    assert tally_verdict(tally([lower, higher]), "better") == "partly agrees"


def test_a_finding_refuses_an_unknown_verdict_or_kind():
    with pytest.raises(ValueError):
        report.Finding("Figure 8", "maybe", "text")
    with pytest.raises(ValueError):
        report.Finding("Figure 8", "agrees", "text", kind="opinion")


def test_identical_curves_are_grouped_within_a_line_width():
    from bluerov_cli import plots

    t = np.linspace(0.0, 10.0, 101)
    curves = {"a": np.sin(t), "b": np.sin(t) + 0.2 * plots.INDISTINGUISHABLE,
              "c": np.cos(t), "d": np.sin(t) + 10 * plots.INDISTINGUISHABLE}
    assert plots.identical_groups(curves) == [["a", "b"], ["c"], ["d"]]
    assert plots.identical_groups({}) == []


def _four_objectives(sweep_dir, tmp_path):
    """A copy of the small sweep whose balanced and rapid runs stand also for the paper's gains
    (objectives ``paper-balanced`` and ``paper-rapid``), as `make paper` runs them."""
    folder = tmp_path / "four"
    shutil.copytree(sweep_dir, folder)
    shutil.rmtree(folder / "plots", ignore_errors=True)
    for name in ("metrics.csv", "timeseries.csv"):
        frame = pd.read_csv(folder / name)
        paper = frame.copy()
        paper["objective"] = "paper-" + paper["objective"]
        if "gains" in paper:
            paper["gains"] = paper["gains"].where(~paper["gains"].isin(["balanced", "rapid"]),
                                                  "paper-" + paper["gains"])
        pd.concat([paper, frame], ignore_index=True).to_csv(folder / name, index=False)
    gains = pd.read_csv(folder / "gains.csv")
    paper = gains[gains["gains"].isin(["balanced", "rapid"])].copy()
    paper["gains"] = "paper-" + paper["gains"]
    pd.concat([gains, paper], ignore_index=True).to_csv(folder / "gains.csv", index=False)
    return folder


def test_both_gain_families_with_the_papers_first(sweep_dir, sensitivity_dir, configs,
                                                  tmp_path):
    folder = _four_objectives(sweep_dir, tmp_path)
    out = tmp_path / "report"
    result = invoke("report", folder, sensitivity_dir, "--out", out, "--configs", configs,
                    "--quiet")
    assert result.exit_code == 0, result.output
    text = (out / "REPORT.md").read_text()
    for link in IMAGE.findall(text):
        assert (out / link).is_file(), link
    names = IMAGE.findall(text)
    for objective in ("paper-balanced", "balanced"):
        assert f"figures/fig14-step-metrics-{objective}.png" in names
    for objective in ("paper-rapid", "rapid"):
        assert f"figures/fig15-step-metrics-{objective}.png" in names
    order = [n for n in names if "fixed-vs-tuned" in n]
    assert order[0].endswith("paper-balanced.png"), order
    built = _built(folder, sensitivity_dir, configs=configs)
    figure8 = [f for f in built.findings if f.topic == "Figure 8"]
    assert [("paper's gains" in f.claim, "our gains" in f.claim) for f in figure8] == \
        [(True, False), (False, True)]
    assert all(f.anchor == "#figure-8-balanced-vs-rapid-on-the-base-case" for f in figure8)
    # The paper's gains are held to the bounds of the objective they were tuned for.
    assert "No bounds are known for" not in built.markdown


def test_findings_list_one_line_each_linking_to_its_section(sweep_dir, sensitivity_dir,
                                                            configs):
    built = _built(sweep_dir, sensitivity_dir, configs=configs)
    text = built.markdown
    findings = text.split("\n## Findings\n")[1]
    anchors = {"#" + report.document._anchor(s) for s in built.sections}
    lines = [line for line in findings.splitlines() if line.startswith("- ")]
    assert len(lines) == len(built.findings)
    for line, finding in zip(lines, [f for title in ("agrees", "partly agrees", "disagrees",
                                                     "not resolved")
                                     for f in built.findings
                                     if f.kind == "claim" and f.verdict == title]):
        assert line.startswith(f"- [{finding.topic}]({finding.anchor}): {finding.claim}")
    for finding in built.findings:
        assert finding.anchor in anchors and finding.claim and finding.evidence, finding
        assert finding.claim != finding.text
    # The summary counts the paper's claims only; read-backs of Tables 2-3 are listed apart.
    claims = [f for f in built.findings if f.kind == "claim"]
    readbacks = [f for f in built.findings if f.kind == "read-back"]
    assert {f.topic for f in readbacks} == {"Table 2", "Table 3", "Tables 4-5"}
    assert not {f.topic for f in claims} & {"Table 2", "Table 3"}
    summary = next(line for line in text.splitlines() if line.startswith("**Summary:**"))
    assert summary.startswith(f"**Summary:** of {len(claims)} claims of the paper")
    assert f"{len(readbacks)} read-backs of the configuration" in summary


def test_desired_ranges_and_both_gain_margins_in_tables_4_5(configs):
    from bluerov_cli.config import load_gains
    from bluerov_cli.report import tables
    from bluerov_cli.report.inputs import Context, load_reference
    from bluerov_cli.tuning import evaluate_gains

    ctx = Context(configs=configs, reference=load_reference(None), sweep=None, more_sweeps=[],
                  sensitivity=None, others=[])
    linear = evaluate_gains(ctx.plants("1-30-0.1-fx-lv1"),
                            load_gains(configs / "gains" / "balanced.toml"))
    doc = report.Document()
    tables._tables45(doc, ctx)
    text = doc.markdown()
    assert "| GM | GM up | GM down |" in text
    section = text.split("### Desired ranges")[1]
    ranges = ctx.reference["desired_ranges"]
    # Our balanced surge loop: MATLAB's margin (the crossing closest to 0 dB), checked against
    # the paper's desired range.
    gm = float(linear["surge"]["gain_margin_db"])
    low, high = ranges["gain_margin_db"]
    mark = "✓" if low <= gm <= high else "✗"
    row = next(line for line in section.splitlines() if line.startswith("| `balanced` | surge"))
    assert row.endswith(f"| {report.formatting._f(gm)} {mark} |"), row
    finding = next(f for f in doc.findings if f.claim.startswith("the paper's gains lie in"))
    assert finding.kind == "claim" and finding.paper == "inside"


def test_curves_of_different_lengths_are_never_grouped():
    from bluerov_cli import plots

    assert plots.identical_groups({"a": np.zeros(5), "b": np.zeros(7)}) == [["a"], ["b"]]


def test_a_paired_difference_is_worded_with_its_interval():
    from bluerov_cli.report.formatting import _interval, _paired_cell
    from bluerov_cli.statistics import PairedComparison

    comparison = PairedComparison(-0.012, -0.02, -0.004, 0.95, 32, 0, "better")
    assert _interval(comparison, "m") == ("mean paired difference -0.012 m (95 % interval "
                                          "-0.02 m to -0.004 m, 32 pairs)")
    assert _paired_cell(comparison, 0.1) == "-12 % (-20 % to -4 %) better"
    # Without a finite reference mean the cell keeps the metric's unit.
    assert _paired_cell(comparison, 0.0, "m") == "-0.012 m (-0.02 m to -0.004 m) better"
    # Nor, where asked, where a share would pass a bound (+1200 % to +2000 % beyond 1000 %).
    worse = PairedComparison(0.016, 0.012, 0.02, 0.95, 32, 0, "worse")
    assert _paired_cell(worse, 0.001, "m", 10.0) == "0.016 m (0.012 m to 0.02 m) worse"
    assert _paired_cell(worse, 0.001, "m") == "+1600 % (+1200 % to +2000 %) worse"
    assert _paired_cell(worse, 0.01, "m", 10.0) == "+160 % (+120 % to +200 %) worse"
    same = PairedComparison(0.0, 0.0, 0.0, 0.95, 32, 0, "same")
    assert _paired_cell(same, 1.0) == "identical runs: same"


# --- paired claims: decided on the interval of the paired differences --------------------------

RETUNE_METRICS = ("iae", "rms_error_last_100s", "settling_time_s")


def _paired_sweep(sweep_dir, tmp_path, *, factor, spread=0.0, identical_gains=False,
                  samples=8):
    """A copy of the small sweep with ``samples`` samples per run set whose re-tuned runs
    (``1-45-0.1-tn-lv1``) have ``factor`` × the fixed runs' metrics plus an alternating
    ``spread`` (mean 0), sample by sample; with ``identical_gains`` the re-tuned case runs the
    fixed gains and the same metrics."""
    folder = tmp_path / f"paired-{factor}-{spread}-{identical_gains}"
    shutil.copytree(sweep_dir, folder)
    frame = pd.read_csv(folder / "metrics.csv")
    frames = []
    for sample in range(samples):
        copy = frame.copy()
        copy["sample"] = sample
        for metric in RETUNE_METRICS:
            copy[metric] = 1.0 + 0.1 * sample
        tuned = copy["case"] == "1-45-0.1-tn-lv1"
        if identical_gains:
            fixed = copy[copy["case"] == "1-45-0.1-fx-lv1"]
            copy.loc[tuned, "gains"] = fixed["gains"].to_numpy()
            # Equal runs may round to either side of the tables' last digit (10 significant).
            copy.loc[tuned, "settling_time_s"] *= 1.0 + 4e-10 * (sample % 2)
        else:
            wobble = spread * (1 if sample % 2 else -1)
            for metric in RETUNE_METRICS:
                copy.loc[tuned, metric] = copy.loc[tuned, metric] * factor + wobble
        frames.append(copy)
    pd.concat(frames, ignore_index=True).to_csv(folder / "metrics.csv", index=False)
    return folder


def _retune_findings(built):
    return [f for f in built.findings if f.topic == "Figures 19-21"]


def test_a_paired_claim_whose_interval_contains_zero_is_not_resolved(sweep_dir, configs,
                                                                     tmp_path):
    built = _built(_paired_sweep(sweep_dir, tmp_path, factor=1.0, spread=0.05), configs=configs)
    [finding] = _retune_findings(built)
    assert finding.verdict == "not resolved", finding.text
    assert "not resolved in" in finding.ours
    section = built.markdown.split("## Figures 19-21")[1].split("## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| `1-45-0.1-fx-lv1`")]
    assert rows and all(line.count("not resolved") == len(RETUNE_METRICS) for line in rows)
    # The interval is in the table: the mean difference 0 and bounds either side of it.
    assert "+0 % (-" in rows[0] and " to +" in rows[0]


@pytest.mark.parametrize(("factor", "verdict", "word"), [(0.8, "agrees", "better"),
                                                         (1.25, "disagrees", "worse")])
def test_a_paired_claim_whose_interval_excludes_zero_gives_the_direction(
        sweep_dir, configs, tmp_path, factor, verdict, word):
    built = _built(_paired_sweep(sweep_dir, tmp_path, factor=factor, spread=0.001),
                   configs=configs)
    [finding] = _retune_findings(built)
    assert finding.verdict == verdict, finding.text
    section = built.markdown.split("## Figures 19-21")[1].split("## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| `1-45-0.1-fx-lv1`")]
    assert rows and all(line.count(f") {word}") == len(RETUNE_METRICS) for line in rows)
    change = f"{(factor - 1) * 100:+.0f} %"  # the rows' mean difference, a share of fixed's mean
    assert all(f"| {change} (" in line for line in rows), rows


def test_identical_gains_on_paired_streams_are_the_same(sweep_dir, configs, tmp_path):
    built = _built(_paired_sweep(sweep_dir, tmp_path, factor=1.0, identical_gains=True),
                   configs=configs)
    [finding] = _retune_findings(built)
    assert "are identical, sample by sample: the same" in finding.text
    assert finding.verdict == "not resolved"  # nothing re-tuned: no evidence either way
    section = built.markdown.split("## Figures 19-21")[1].split("## ")[0]
    rows = [line for line in section.splitlines() if line.startswith("| `1-45-0.1-fx-lv1`")]
    assert rows and all(line.count("identical runs: same") == len(RETUNE_METRICS)
                        for line in rows)


def test_the_transient_window_comes_from_the_settling_times():
    from bluerov_cli.report.case_series import _transient_window
    from bluerov_cli.report.inputs import SweepData

    def window(*settling, sample=0):
        metrics = pd.DataFrame({"objective": "balanced", "case": "c", "axis": "surge",
                                "sample": sample, "settling_time_s": list(settling)})
        return _transient_window(SweepData(None, metrics, None, None), ["balanced"])

    assert window(4.4, 1.2) == 10.0          # at least 10 s
    assert window(4.4, 23.0) == 30.0         # the longest, rounded up to 10 s
    assert window(4.4, 30.0) == 30.0
    assert window(59.5, np.inf) == 60.0      # a run that never settles is not counted ...
    assert window(np.inf) == 60.0            # ... but with none settled, the longest window
    assert window(466.0, 4.0) == 60.0        # at most 60 s


# --- plant readings: the report states which agrees best and uses it ------------------------------


def fake_readings(folder, slopes: dict):
    """A sensitivity folder of several plant readings (``--linearisation all``'s layout: files
    ``NAME-READING.csv``, figures in ``plots/READING/``), each reading a :func:`fake_sensitivity`
    whose rise time changes with bandwidth by its slope in ``slopes``."""
    folder.mkdir(parents=True)
    for reading, slope in slopes.items():
        single = fake_sensitivity(folder.parent / f"{folder.name}-{reading}", rise_slope=slope,
                                  axes=("surge",))
        for path in single.glob("*.csv"):
            path.rename(folder / f"{path.stem}-{reading}.csv")
        (folder / "plots").mkdir(exist_ok=True)
        (single / "plots").rename(folder / "plots" / reading)
        manifest = (single / "manifest.toml").read_text()
    listed = ", ".join(f'"{r}"' for r in slopes)
    (folder / "manifest.toml").write_text(manifest.replace(
        'linearisation = "still-water"', f"linearisations = [{listed}]"))
    return folder


def _best_statement(built):
    section = built.markdown.split("### Plant readings")[1].split("### ")[0]
    return next(line for line in section.splitlines() if "agrees best with the paper" in line)


def test_the_reading_that_agrees_best_is_computed_and_heads_the_sections(tmp_path, configs):
    agreeing, contrary = -0.9, 0.9  # the paper's rise time falls with bandwidth
    first = _built(fake_readings(tmp_path / "a", {"operating-point": contrary,
                                                  "still-water": agreeing}), configs=configs)
    statement = _best_statement(first)
    assert statement.startswith("The `still-water` reading")
    assert "against `operating-point`" in statement
    rise = next(f for f in first.findings if f.topic == "Figure 9")
    assert rise.verdict == "agrees" and rise.evidence == ("a/sensitivity-still-water.csv",)
    assert "figures/fig09-sensitivity-surge-rise_time.png" in first.markdown
    # Each reading's Table 6 beside the paper's, with its count.
    table6 = first.markdown.split("## Table 6")[1].split("\n## ")[0]
    assert "| variable | parameter | paper | `operating-point` | `still-water` |" in table6

    # The same readings with the slopes swapped: the statement follows the numbers.
    second = _built(fake_readings(tmp_path / "b", {"operating-point": agreeing,
                                                   "still-water": contrary}), configs=configs)
    assert _best_statement(second).startswith("The `operating-point` reading")
    counts = {}
    for built in (first, second):
        row = next(line for line in built.markdown.splitlines()
                   if line.startswith("| `still-water` | "))
        counts[built is first] = row.split(" | ")[1]
    assert counts[True] != counts[False]


def _two_cases(metrics, objective, case, shift, *, linear_factor=1.1, samples=16, seed=0):
    """The sweep's base-case runs of ``objective`` as ``samples`` runs each of the base case
    and of ``case``, drawn independently: sway rise times 1 s (base) and ``1 + shift`` s with a
    normal scatter of 0.05 s, and ``case``'s linear sway rise time ``linear_factor`` times the
    base case's. Returns the new metrics table and the two cases' nonlinear rise times."""
    rng = np.random.default_rng(seed)
    base_name = "1-30-0.1-fx-lv1"
    keep = (metrics["case"] == base_name) & (metrics["objective"] == objective)
    template = metrics[keep]
    frames, drawn = [metrics[~keep]], {base_name: [], case: []}
    for sample in range(samples):
        for name, offset in ((base_name, 0.0), (case, shift)):
            rows = template.copy()
            rows["case"], rows["sample"] = name, sample
            sway = rows["axis"] == "sway"
            value = 1.0 + offset + rng.normal(0.0, 0.05)
            rows.loc[sway, "rise_time_s"] = value
            drawn[name].append(value)
            if name == case:
                rows.loc[sway, "linear_rise_time_s"] *= linear_factor
            frames.append(rows)
    return pd.concat(frames, ignore_index=True), drawn


@pytest.mark.parametrize("shift, expected", [(0.3, "agrees"), (0.0, "partly agrees")])
def test_the_rise_claim_is_decided_by_welchs_interval(sweep_dir, configs, tmp_path, shift,
                                                      expected):
    """The 1.5 m/s case and the base case draw different currents: their runs are compared as
    independent samples, by the interval of scipy's Welch test, and a difference the interval
    cannot resolve leaves only the (computed) linear increase: partly agrees."""
    folder, metrics = _sweep_copy(sweep_dir, tmp_path)
    case = "1.5-30-0.1-fx-lv1"
    table, drawn = _two_cases(metrics, "balanced", case, shift)
    table.to_csv(folder / "metrics.csv", index=False)
    built = _built(folder, configs=configs)
    rise = _finding(built, "Figures 14-15", f"balanced sway rise time of {case}")
    assert rise.verdict == expected, rise.text
    welch = stats.ttest_ind(drawn[case], drawn["1-30-0.1-fx-lv1"], equal_var=False)
    interval = welch.confidence_interval(0.95)
    assert (interval.low > 0) == (shift > 0) and (interval.low <= 0 <= interval.high) == (
        shift == 0)
    assert f"Welch interval {interval.low:.3g} s to {interval.high:.3g} s, 16 and 16 runs" \
        in rise.text
    assert "linear" in rise.text and "(+10 %)" in rise.text
    assert (": longer" if shift else ": not resolved") in rise.text


def test_verdicts_of_computed_numbers_and_of_similarity():
    assert exact_verdict(2.0, 1.0) == "worse" and exact_verdict(1.0, 2.0) == "better"
    assert exact_verdict(1.0, 1.0 + 1e-9, rtol=1e-6) == "same"
    assert exact_verdict(np.inf, np.inf) == "same" and exact_verdict(np.nan, 1.0) == "not resolved"
    assert exact_verdict(2.0, 1.0, lower_is_better=False) == "better"
    assert combined_verdict(["agrees", "agrees"]) == "agrees"
    assert combined_verdict(["agrees", "not resolved"]) == "partly agrees"
    assert combined_verdict(["disagrees", "not resolved"]) == "disagrees"
    assert combined_verdict(["not resolved", "not resolved"]) == "not resolved"
    # A computed number: within the margin or not.
    assert similarity(SIMILAR, np.nan) == "similar"
    assert similarity(-1.01 * SIMILAR, np.nan) == "different"
    assert similarity(np.inf, np.nan) == "different" and similarity(np.nan, 0) == "not resolved"
    # Samples: the whole interval must lie within the margin (or wholly outside it).
    rng = np.random.default_rng(1)
    base = rng.normal(1.0, 0.01, 32)
    assert similarity(independent_comparison(base * 1.1, base[::-1]), 1.0) == "similar"
    assert similarity(independent_comparison(base * 1.5, base[::-1]), 1.0) == "different"
    wide = independent_comparison(rng.normal(1.25, 0.5, 8), base)
    assert wide.low < SIMILAR < wide.high and similarity(wide, 1.0) == "not resolved"
    # Nonlinear against linear differences between two cases.
    shifted = independent_comparison(base + 0.3, base[::-1])
    assert larger_than(shifted, 1.0, 0.1) == "larger"
    assert larger_than(shifted, 1.0, 0.5) == "smaller"
    assert larger_than(shifted, 1.0, 0.3) == "not resolved"
    assert larger_than(independent_comparison([1.0] * 3, [1.0] * 3), 1.0, 0.0) == "same"


# --- transfer: the base case on the paper's model and on the BlueROV2 Heavy ------------------

SMALL_TRANSFER = """
name = "small-transfer"
cases = ["cases/transfer/*.toml"]
samples = 4
seed = 3
timeseries = "none"
duration_s = 8.0

[objectives.balanced]
gains = "gains/balanced.toml"

[objectives.rapid]
gains = "gains/rapid.toml"
"""
TRANSFER_CASES = {"paper-1-30-0.1-fx-lv1": "BlueROV2 (paper Table 2)",
                  "paper-0.5-30-0.1-fx-lv1": "BlueROV2 (paper Table 2)",
                  "heavy-1-30-0.1-tn-lv1": "BlueROV2 Heavy (von Benzon et al. 2022)",
                  "heavy-0.5-30-0.1-tn-lv1": "BlueROV2 Heavy (von Benzon et al. 2022)"}


@pytest.fixture(scope="module")
def transfer_dirs(configs, tmp_path_factory):
    """A short transfer sweep and the capability folders of both vehicles' base cases."""
    path = configs / "small-transfer.toml"
    path.write_text(SMALL_TRANSFER)
    runs = tmp_path_factory.mktemp("transfer")
    result = invoke("sweep", path, "--out", runs / "transfer", "--quiet")
    assert result.exit_code in (0, 1), result.output
    folders = [runs / "transfer"]
    for case in ("paper-1-30-0.1-fx-lv1", "heavy-0.5-30-0.1-tn-lv1"):
        out = runs / f"capability-{case}"
        result = invoke("capability", configs / "cases" / "transfer" / f"{case}.toml",
                        "--speeds", 2, "--samples", 2, "--duration", 10, "--out", out, "--quiet")
        assert result.exit_code == 0, result.output
        folders.append(out)
    return folders


def test_transfer_sweep_maps_cases_to_vehicles(transfer_dirs):
    from bluerov_cli.report.inputs import SweepData
    from bluerov_cli.report.transfer import case_vehicles, is_transfer

    sweep = SweepData.read(report.read_inputs(transfer_dirs[:1])[0])
    assert case_vehicles(sweep.source.manifest) == TRANSFER_CASES
    assert is_transfer(sweep)


def _paired_verdict(a, b) -> str:
    """The paired t interval's verdict of ``a - b`` (lower is better), from scipy."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if np.array_equal(a, b, equal_nan=True):
        return "same"
    finite = np.isfinite(a) & np.isfinite(b)
    d = a[finite] - b[finite]
    if d.size < 2:
        return "not resolved"
    if np.all(d == d[0]):
        low = high = d[0]
    else:
        low, high = stats.t.interval(0.95, d.size - 1, loc=d.mean(), scale=stats.sem(d))
    return "worse" if low > 0 else "better" if high < 0 else "not resolved"


def _sample_values(metrics, objective, case, axis, metric) -> np.ndarray:
    rows = metrics[(metrics["case"] == case) & (metrics["axis"] == axis)
                   & (metrics["objective"] == objective)]
    return rows.sort_values("sample")[metric].to_numpy(float)


def test_transfer_section_verdicts_are_computed(transfer_dirs, configs):
    from bluerov_cli import capability, config

    built = report.build_report(report.read_inputs(transfer_dirs), configs=configs)
    title = "Transfer: the base case on a measured vehicle"
    assert title in built.sections
    section = built.markdown.split(f"## {title}")[1].split("\n## ")[0]
    metrics = pd.read_csv(transfer_dirs[0] / "metrics.csv")
    # Rapid against balanced, each case: the majority rule over the paired comparisons of
    # every axis and time-domain metric, recomputed here from metrics.csv with scipy.
    verdicts = {}
    for case in TRANSFER_CASES:
        counts = {"better": 0, "worse": 0}
        for axis in ("surge", "sway", "yaw"):
            for metric in ("iae", "rms_error_last_100s", "settling_time_s", "overshoot_pct"):
                a, b = (_sample_values(metrics, objective, case, axis, metric)
                        for objective in ("rapid", "balanced"))
                b = np.where(np.isclose(a, b, rtol=1e-9, atol=0.0), a, b)
                verdict = _paired_verdict(a, b)
                counts[verdict] = counts.get(verdict, 0) + 1
        pro, contra = counts["worse"], counts["better"]
        verdicts[case] = ("not resolved" if pro + contra == 0 else "agrees" if pro > 2 * contra
                          else "disagrees" if contra > 2 * pro else "partly agrees")
        row = next(line for line in section.splitlines() if f"| `{case}` |" in line
                   and line.endswith(f"| {verdicts[case]} |"))
        assert f"| {counts['better']} | {counts['worse']} |" in row
    findings = [f for f in built.findings if f.topic == "Transfer" and f.kind == "claim"]
    assert len(findings) == 2
    for finding, speed, reference in zip(sorted(findings, key=lambda f: f.claim),
                                         ("0.5 m/s", "1 m/s"),
                                         ("paper-0.5-30-0.1-fx-lv1", "paper-1-30-0.1-fx-lv1")):
        case = f"heavy-{speed.split()[0]}-30-0.1-tn-lv1"
        assert finding.verdict == verdicts[case]
        assert speed in finding.claim
        transfers = verdicts[case] == verdicts[reference]
        assert ("the conclusion transfers" in finding.text) == transfers
        assert ("does not transfer" in finding.text) == (not transfers)
    # The Heavy cannot hold the base case's 1 m/s toward 20 deg off its heading: its static
    # capability there, of what the simulation applies (its thrusters' mixing).
    heavy = config.load_vehicle(ROOT / "configs" / "vehicles" / "bluerov2-heavy.toml")
    held = capability.static_speed(heavy, 20.0, capability.force_limits(heavy, "applied"))
    assert held < 1.0
    (verification,) = [f for f in built.findings if f.claim.startswith("the base case's mean")]
    assert f"cannot hold 1 m/s toward 20 ° off its heading (static capability {held:.3g} m/s)" \
        in verification.text
    assert "also made at 0.5 m/s" in verification.text
    assert "BlueROV2 (paper Table 2) cannot hold" not in verification.text
    assert "figures/transfer-capability.png" in section


def test_transfer_section_reproduces_and_names_its_producer(transfer_dirs, sweep_dir, tmp_path,
                                                            configs):
    folders = [sweep_dir, *transfer_dirs]
    first = report.write_report(folders, tmp_path / "a", configs=configs)
    report.write_report(folders, tmp_path / "b", configs=configs)
    for name in ("REPORT.md", "figures/transfer-capability.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    # The transfer sweep is not the case study: the paper's sections read the other sweep.
    assert f"`{sweep_dir.name}`" in first.markdown.split("## Transfer")[0]
    alone = report.build_report(report.read_inputs([sweep_dir]), configs=configs)
    assert "configs/sweeps/transfer.toml" in alone.markdown.split("## Transfer")[1]


def test_the_figures_shares_are_every_figure_once_the_drawn_ones_spread(tmp_path):
    """Two shares of a report's figures: each figure in one of them, the drawn ones (costlier
    than the copies) one in each."""
    import matplotlib.pyplot as plt

    from bluerov_cli.report.document import Figure, write_figures

    source = tmp_path / "copied.png"
    source.write_bytes(report.PNG_SIGNATURE)
    figures = [Figure(f"copy{k}.png", source=source) for k in range(3)]
    figures += [Figure(f"drawn{k}.png", draw=plt.figure) for k in range(2)]
    written = [write_figures(tmp_path, figures, {"share": (k, 2)}) for k in range(2)]
    assert sorted(p.name for share in written for p in share) == sorted(f.name for f in figures)
    assert [sum(p.name.startswith("drawn") for p in share) for share in written] == [1, 1]


@pytest.mark.parametrize("where", ["here", "fork"])
def test_a_figure_that_fails_in_either_process_leaves_no_report(sweep_dir, sensitivity_dir,
                                                                configs, tmp_path, monkeypatch,
                                                                where):
    """A drawn figure that fails, in this process's share or the fork's: the command fails
    and leaves neither the report nor its staging folder."""
    from bluerov_cli.report.document import Figure

    command, write = os.getpid(), Figure.write

    def failing(self, path):
        if self.source is None and (os.getpid() == command) == (where == "here"):
            raise RuntimeError("a figure failed")
        write(self, path)

    monkeypatch.setattr(Figure, "write", failing)
    (tmp_path / "out").mkdir()
    result = invoke("report", sweep_dir, sensitivity_dir, "--out", tmp_path / "out" / "report",
                    "--configs", configs, "--quiet")
    assert result.exit_code != 0
    assert "a figure failed" in str(result.exception) + result.output
    assert list((tmp_path / "out").iterdir()) == []
