"""``bluerov report``: links resolve, bytes reproduce, bad input is refused, findings computed."""

import re
import shutil
import struct
import zlib

import numpy as np
import pandas as pd
import pytest
from conftest import ROOT
from typer.testing import CliRunner

from bluerov_cli import report
from bluerov_cli.cli import app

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


def fake_sensitivity(folder, *, rise_slope=-1.0):
    """A sensitivity folder following the command's contract, with synthetic trends.

    Surge: rise time falls with bandwidth (``rise_slope`` < 0) and ignores phase margin;
    overshoot falls with phase margin; gain margin falls with bandwidth; settling has a valley
    in bandwidth.
    """
    from bluerov_cli import analysis

    folder.mkdir(parents=True)
    (folder / "manifest.toml").write_text(
        'command = "sensitivity"\nseed = 1\n[config]\naxes = ["surge", "yaw"]\n'
        '[config.case]\nname = "1-30-0.1-fx-lv1"\n')
    rows = []
    for axis in ("surge", "yaw"):
        for bw in np.geomspace(0.2, 2.0, 6):
            for pm in np.linspace(30.0, 70.0, 5):
                rise = 2.0 + rise_slope * bw + 0.001 * np.sin(pm)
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
    for axis in ("surge", "yaw"):
        part = frame[frame["axis"] == axis]
        matrix = analysis.determination_matrix(part)
        matrix.reset_index().to_csv(folder / f"determination-{axis}.csv", index=False)
        analysis.compare_determination(matrix).to_csv(
            folder / f"determination-comparison-{axis}.csv", index=False)
        analysis.table6(part).to_csv(folder / f"table6-{axis}.csv", index=False)
        for metric in ("rise_time", "settling_time", "overshoot", "gain_margin"):
            (plots / f"sensitivity-{axis}-{metric}.png").write_bytes(tiny_png())
        for name in ("heatmap", "determination"):
            (plots / f"{name}-{axis}.png").write_bytes(tiny_png())
    return folder


@pytest.fixture(scope="module")
def sensitivity_dir(tmp_path_factory):
    return fake_sensitivity(tmp_path_factory.mktemp("sens") / "fake-sensitivity")


def test_report_links_resolve_and_bytes_reproduce(sweep_dir, sensitivity_dir, configs,
                                                  tmp_path):
    first = invoke("report", sweep_dir, sensitivity_dir, "--out", tmp_path / "one",
                   "--configs", configs, "--quiet")
    assert first.exit_code == 0, first.output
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

    again = invoke("report", sweep_dir, sensitivity_dir, "--out", tmp_path / "two",
                   "--configs", configs, "--quiet")
    assert again.exit_code == 0, again.output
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
