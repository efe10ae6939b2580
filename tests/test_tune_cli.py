"""Tuning of cases: re-tuned ``tuned`` cases, ``bluerov tune`` and ``--evaluate``."""

import shutil
import tomllib

import control
import numpy as np
import pytest
from conftest import ROOT
from numpy.testing import assert_allclose
from typer.testing import CliRunner

from bluerov_cli.cli import app
from bluerov_cli.config import load_case, load_gains, load_objective
from bluerov_cli.errors import ConfigError
from bluerov_cli.selection import STATISTICS
from bluerov_cli.studies.common import run_gains
from bluerov_cli.studies.tune import TuneResult, meets_margins
from bluerov_cli.tables import read_csv
from bluerov_cli.tuning import achieved_targets, case_plants

runner = CliRunner()
CASES = ROOT / "configs" / "cases"


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def base(base_case):
    return base_case, achieved_targets(case_plants(base_case), base_case.gains)


@pytest.mark.parametrize(("name", "moves"), [("1.5-30-0.1-tn-lv1", True),
                                             ("1-45-0.1-tn-lv1", True),
                                             ("1-30-0.15-tn-lv1", False),
                                             ("1-30-0.1-tn-lv2", False)])
def test_tuned_cases_really_retune(base, name, moves):
    """Re-tuned gains restore the base case's bandwidth and phase margin on the case's own plant
    (checked with control.stability_margins); they differ from the base gains exactly where the
    operating point differs (surge and sway; yaw sees no current)."""
    base_case, targets = base
    case = load_case(CASES / f"{name}.toml")
    gains = run_gains(case)
    plants = case_plants(case)
    for axis in ("surge", "sway", "yaw"):
        loop = gains[axis].transfer_function() * plants[axis]
        gm, pm, sm, wpc, wgc, wms = control.stability_margins(loop)
        assert_allclose(wgc, targets[axis]["bandwidth_rad_s"], rtol=1e-3)
        assert abs(pm - targets[axis]["phase_margin_deg"]) < 0.1
        assert np.all(np.real(control.poles(control.feedback(loop, 1))) < 0)
        same = np.allclose(gains[axis].as_tuple(), base_case.gains[axis].as_tuple(), rtol=1e-9)
        assert same == (axis == "yaw" or not moves), axis


def test_run_a_tuned_case(tmp_path):
    result = invoke("run", CASES / "1.5-30-0.1-tn-lv1.toml", "--out", tmp_path / "r",
                    "--duration", 10, "--quiet")
    assert result.exit_code == 0, result.output
    gains = (tmp_path / "r" / "gains.csv").read_text()
    assert "re-tuned from paper-balanced" in gains
    assert "3.4619," not in gains  # the surge Kp moved with the operating point


@pytest.fixture
def quick_configs(tmp_path):
    """The configs with a 30 s base case and a 3 x 3 balanced grid, to keep tuning quick."""
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    case = tmp_path / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"
    case.write_text(case.read_text().replace("duration_s = 600.0", "duration_s = 30.0"))
    objective = tmp_path / "configs" / "objectives" / "quick.toml"
    text = (ROOT / "configs" / "objectives" / "balanced.toml").read_text()
    text = text.replace('name = "balanced"', 'name = "quick"')
    text = text.replace("bandwidth_rad_s = [0.3, 3.0, 12]", "bandwidth_rad_s = [0.5, 2.0, 3]")
    text = text.replace("phase_margin_deg = [40.0, 80.0, 9]", "phase_margin_deg = [50.0, 70.0, 3]")
    objective.write_text(text)
    return tmp_path / "configs"


def test_tune_writes_gains_with_provenance(quick_configs, tmp_path):
    """With --allow-miss the gains are written although the quick grid's designs miss the
    balanced bounds on the nonlinear model; the file records the statistics they were chosen
    on, as nonlinear.csv has them."""
    gains_file = tmp_path / "tuned.toml"
    result = invoke("tune", quick_configs / "cases" / "1-30-0.1-fx-lv1.toml", "--objective",
                    quick_configs / "objectives" / "quick.toml", "--gains-out", gains_file,
                    "--out", tmp_path / "res", "--samples", 2, "--allow-miss")
    assert result.exit_code == 0, result.output
    assert "nonlinear" in result.output and "misses" in result.output
    document = tomllib.loads(gains_file.read_text())
    assert document["provenance"]["objective"] == "quick"
    chosen_on = document["provenance"]["selection"]
    assert (chosen_on["statistic"], chosen_on["samples"], chosen_on["duration_s"]) == (
        "p95", 2, 30.0)
    assert chosen_on["met"] is False
    evaluation = read_csv(tmp_path / "res" / "evaluation.csv").set_index("axis")
    for axis in ("surge", "sway", "yaw"):
        for key in ("rise_time_s", "settling_time_s", "overshoot_pct"):
            assert float(chosen_on[axis][key]) == pytest.approx(  # CSV: 10 digits; TOML: "inf"
                evaluation.loc[axis, f"nonlinear_{key}"], rel=1e-9)
    assert document["provenance"]["case"] == "1-30-0.1-fx-lv1"
    assert document["provenance"]["linearisation"] == "operating-point"
    gains = load_gains(gains_file)
    plants = case_plants(load_case(quick_configs / "cases" / "1-30-0.1-fx-lv1.toml"))
    for axis in ("surge", "sway", "yaw"):
        loop = gains[axis].transfer_function() * plants[axis]
        _, pm, _, _, wgc, _ = control.stability_margins(loop)
        assert_allclose(wgc, document[axis]["bandwidth_rad_s"], rtol=1e-3)
        assert abs(pm - document[axis]["phase_margin_deg"]) < 0.1
    assert "cross-axis terms" in result.output
    coupling = (tmp_path / "res" / "coupling.csv").read_text()
    assert "u,psi," in coupling and "v,psi," in coupling
    for name in ("evaluation.csv", "grid.csv", "nonlinear.csv", "misses.csv", "gains.toml",
                 "manifest.toml", "plots/bode.png",
                 "plots/steps.png", "plots/linear-vs-nonlinear.png"):
        assert (tmp_path / "res" / name).is_file(), name
    grid = (tmp_path / "res" / "grid.csv").read_text().splitlines()
    assert len(grid) >= 1 + 3 * 9  # every grid point of every axis is kept
    assert document["description"] == "bluerov tune --objective quick on 1-30-0.1-fx-lv1"
    saved = tomllib.loads((tmp_path / "res" / "gains.toml").read_text())
    assert saved == {k: v for k, v in document.items() if k != "description"}


def test_tune_result_saves_what_it_loads(quick_configs, tmp_path):
    """save -> load -> save gives the same bytes for every file but the figures (a loaded result
    has no plants to draw)."""
    first = tmp_path / "first"
    result = invoke("tune", quick_configs / "cases" / "1-30-0.1-fx-lv1.toml", "--objective",
                    quick_configs / "objectives" / "quick.toml", "--out", first, "--quiet",
                    "--samples", 2)
    assert result.exit_code == 1, result.output  # missed on the nonlinear model: still saved
    loaded = TuneResult.load(first)
    assert loaded.grid is not None and loaded.evaluation_still_water is None
    loaded.save(tmp_path / "again")
    names = sorted(p.name for p in (tmp_path / "again").iterdir())
    assert names == ["coupling.csv", "evaluation.csv", "gains.toml", "grid.csv", "manifest.toml",
                     "misses.csv", "nonlinear.csv"]
    for name in names:
        assert (tmp_path / "again" / name).read_bytes() == (first / name).read_bytes(), name


def test_out_is_the_results_folder_and_the_default_names_the_options(quick_configs, tmp_path,
                                                                     monkeypatch):
    """Every command's --out is a folder; without it the folder's name carries the options
    that change the results, so that two tunings of one case do not meet."""
    monkeypatch.chdir(tmp_path)
    case = quick_configs / "cases" / "1-30-0.1-fx-lv1.toml"
    objective = quick_configs / "objectives" / "quick.toml"
    for extra in ((), ("--linearisation", "still-water")):
        result = invoke("tune", case, "--objective", objective, "--no-verify", "--quiet", *extra)
        assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == [
        "tune-1-30-0.1-fx-lv1-quick-linearisation-still-water-no-verify",
        "tune-1-30-0.1-fx-lv1-quick-no-verify"]


def test_impossible_objective_exits_1_with_the_reason(quick_configs, tmp_path):
    objective = quick_configs / "objectives" / "quick.toml"
    objective.write_text(objective.read_text().replace("rise_time_max_s = 1.5",
                                                       "rise_time_max_s = 0.001"))
    result = invoke("tune", quick_configs / "cases" / "1-30-0.1-fx-lv1.toml", "--objective",
                    objective, "--out", tmp_path / "res", "--no-verify")
    assert result.exit_code == 1, result.output
    assert "no point of the quick grid meets its bounds" in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "res").exists()


def test_evaluate_the_papers_gains(tmp_path):
    result = invoke("tune", "--evaluate", ROOT / "configs" / "gains" / "paper-balanced.toml",
                    "--out", tmp_path / "ev", "--no-verify")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "ev" / "evaluation-still-water.csv").is_file()
    rows = (tmp_path / "ev" / "evaluation.csv").read_text().splitlines()
    header = rows[0].split(",")
    surge = dict(zip(header, rows[1].split(",")))
    # Table 4 surge gains on the operating-point plant, checked with stability_margins
    base = load_case(CASES / "1-30-0.1-fx-lv1.toml")
    loop = base.gains.surge.transfer_function() * case_plants(base)["surge"]
    _, pm, _, _, wgc, _ = control.stability_margins(loop)
    assert_allclose(float(surge["bandwidth_rad_s"]), wgc, rtol=1e-6)
    assert_allclose(float(surge["phase_margin_deg"]), pm, atol=1e-4)


def test_bad_linearisation_option_exits_2(tmp_path):
    result = invoke("tune", "--linearisation", "sideways", "--out", tmp_path / "x")
    assert result.exit_code == 2
    assert "--linearisation" in result.output


def test_no_design_meeting_the_nonlinear_bounds_exits_1_with_what_was_missed(quick_configs,
                                                                           tmp_path):
    """The quick grid's surge designs all overshoot on the nonlinear model (thrust saturation
    winds the integrator up): exit 1, a table of the misses, the results folder with every
    candidate's statistics, no gains file. Each miss's best value is the smallest statistic
    of its axis in nonlinear.csv, the gains' own statistic among them."""
    gains_file = tmp_path / "tuned.toml"
    result = invoke("tune", quick_configs / "cases" / "1-30-0.1-fx-lv1.toml", "--objective",
                    quick_configs / "objectives" / "quick.toml", "--gains-out", gains_file,
                    "--out", tmp_path / "res", "--samples", 2)
    assert result.exit_code == 1, result.output
    assert "missed on the nonlinear model, p95 of 2 samples over 30 s" in result.output
    assert "--allow-miss" in result.output and "Traceback" not in result.output
    assert not gains_file.exists()
    quiet = invoke("tune", quick_configs / "cases" / "1-30-0.1-fx-lv1.toml", "--objective",
                   quick_configs / "objectives" / "quick.toml", "--out", tmp_path / "quiet",
                   "--samples", 2, "--quiet")
    assert quiet.exit_code == 1
    lines = [line for line in quiet.output.splitlines() if line.strip()]
    assert lines[0].startswith("error: no design meets the bounds") and "misses.csv" in \
        quiet.output and "missed on the nonlinear model" not in quiet.output
    misses = read_csv(tmp_path / "res" / "misses.csv")
    candidates = read_csv(tmp_path / "res" / "nonlinear.csv")
    evaluation = read_csv(tmp_path / "res" / "evaluation.csv").set_index("axis")
    assert len(misses) > 0 and set(misses["designs_meeting"]) == {0}
    for _, miss in misses.iterrows():
        mine = candidates[candidates["axis"] == miss["axis"]][f"nonlinear_{miss['metric']}"]
        own = evaluation.loc[miss["axis"], f"nonlinear_{miss['metric']}"]
        assert miss["best"] == min(mine.min(), own)
        assert miss["excess"] == pytest.approx(miss["best"] - miss["bound"])
        assert miss["best"] > miss["bound"]
    missed = candidates["axis"].isin(misses["axis"])
    assert not candidates[missed]["nonlinear_passes"].any()


def test_lenient_bounds_pick_the_largest_integral_gain_that_passes(quick_configs, tmp_path):
    """Bounds the nonlinear model meets (overshoot < 95 %): exit 0, and each axis's gains are
    the passing candidate of nonlinear.csv with the largest Ki (the objective's rule)."""
    objective = quick_configs / "objectives" / "quick.toml"
    objective.write_text(objective.read_text()
                         .replace("overshoot_max_pct = 30.0", "overshoot_max_pct = 95.0")
                         .replace("settling_time_max_s = 30.0", "settling_time_max_s = 60.0")
                         .replace("rise_time_max_s = 1.5", "rise_time_max_s = 5.0"))
    gains_file = tmp_path / "tuned.toml"
    result = invoke("tune", quick_configs / "cases" / "1-30-0.1-fx-lv1.toml", "--objective",
                    objective, "--gains-out", gains_file, "--out", tmp_path / "res",
                    "--samples", 2, "--statistic", "max", "--quiet")
    assert result.exit_code == 0, result.output
    gains = load_gains(gains_file)
    assert gains.provenance["selection"]["met"] is True
    assert gains.provenance["selection"]["statistic"] == "max"
    candidates = read_csv(tmp_path / "res" / "nonlinear.csv")
    assert not (tmp_path / "res" / "misses.csv").exists()
    for axis in ("surge", "sway", "yaw"):
        mine = candidates[(candidates["axis"] == axis) & candidates["nonlinear_passes"]]
        best = mine.loc[mine["ki"].idxmax()]
        assert best["chosen"]
        assert_allclose(gains[axis].as_tuple(), [best[k] for k in ("kp", "ki", "kd", "n")],
                        rtol=1e-9)  # the CSV has 10 digits


def test_refined_gains_keep_the_linear_gain_margins(quick_configs, tmp_path):
    """--refine: each axis's refined design (the rows of nonlinear.csv marked refined) is the
    gains file's, keeps |GM| >= 5 dB both ways on the case's plant (control.stability_margins
    with returnall: every phase crossing's 1/|L| at least 5 dB from 0 dB), and the same seed
    gives the same file."""
    case = quick_configs / "cases" / "1-30-0.1-fx-lv1.toml"
    objective = quick_configs / "objectives" / "quick.toml"
    files = []
    for k in range(2):
        files.append(tmp_path / f"refined{k}.toml")
        result = invoke("tune", case, "--objective", objective, "--gains-out", files[-1],
                        "--out", tmp_path / f"res{k}", "--samples", 1, "--refine", "--seed", 3,
                        "--allow-miss", "--quiet")
        assert result.exit_code == 0, result.output
    assert files[0].read_text() == files[1].read_text()
    gains = load_gains(files[0])
    assert gains.provenance["selection"]["refine"]["seed"] == 3
    plants = case_plants(load_case(case))
    rows = read_csv(tmp_path / "res0" / "nonlinear.csv")
    for axis in ("surge", "sway", "yaw"):
        refined = rows[(rows["source"] == "refined") & (rows["axis"] == axis) & rows["chosen"]]
        assert len(refined) == 1
        refined = refined.iloc[0]
        assert_allclose(gains[axis].as_tuple(), [refined[k] for k in ("kp", "ki", "kd", "n")],
                        rtol=1e-9)
        loop = gains[axis].transfer_function() * plants[axis]
        gm, _, _, _, _, _ = control.stability_margins(loop, returnall=True)
        assert np.all(np.abs(20 * np.log10(gm)) >= 5.0 - 1e-9), (axis, gm)
        assert meets_margins(plants[axis], load_objective(objective)[0], gains[axis])


def test_statistic_choices_are_the_selections_and_shown_in_help():
    from bluerov_cli.cli import Statistic

    assert tuple(s.value for s in Statistic) == STATISTICS
    result = invoke("tune", "--help")
    assert "p95|median|mean|max" in result.output
    bad = invoke("tune", "--statistic", "p99", "--out", "x")
    assert bad.exit_code == 2


def test_the_robust_envelope_is_the_sweeps_distinct_conditions():
    """configs/sweeps/paper.toml: nine cases of five conditions (1 m/s 30° cv 0.1 with lv1 and
    lv2 noise, cv 0.15, 45°, 1.5 m/s), each fixed and re-tuned except lv1 at the base: a
    re-tuned case runs other gains than the fixed one of its condition, so it counts apart."""
    from bluerov_cli.config import load_sweep
    from bluerov_cli.studies.tune import envelope_cases

    cases = envelope_cases(load_sweep(ROOT / "configs" / "sweeps" / "paper.toml"))
    assert sorted(c.name for c in cases) == sorted(p.stem for p in (ROOT / "configs" /
                                                                   "cases").glob("*.toml"))


def test_a_retuned_condition_runs_what_the_case_runs():
    """A tuned case in the envelope runs a candidate's gains re-tuned exactly as the case
    itself re-tunes them (studies.common.run_gains): the same bits."""
    from dataclasses import replace

    from bluerov_cli.studies.common import run_gains
    from bluerov_cli.studies.tune import envelope_condition

    case = load_case(ROOT / "configs" / "cases" / "1.5-30-0.1-tn-lv1.toml")
    gains = load_gains(ROOT / "configs" / "gains" / "rapid.toml")
    condition = envelope_condition(case)
    assert condition.gains_for(gains) == run_gains(replace(case, gains=gains))
    assert condition.gains_for(gains) != gains  # the re-tuning changes them: the test can fail
    fixed = envelope_condition(load_case(ROOT / "configs" / "cases" / "1.5-30-0.1-fx-lv1.toml"))
    assert fixed.gains_for(gains) is gains


def test_samples_past_a_million_are_refused_as_for_a_run(tmp_path):
    result = invoke("tune", "--samples", 2_000_000, "--out", tmp_path / "t")
    assert result.exit_code == 2
    assert "--samples: must be at most 1000000, got 2000000" in result.output
    assert not (tmp_path / "t").exists()


def test_an_objective_name_that_cannot_name_a_folder_is_refused(tmp_path):
    text = (ROOT / "configs" / "objectives" / "balanced.toml").read_text()
    assert 'name = "balanced"' in text
    evil = tmp_path / "evil.toml"
    evil.write_text(text.replace('name = "balanced"', 'name = "../../ESCAPE"'))
    result = invoke("tune", "--evaluate", ROOT / "configs" / "gains" / "paper-balanced.toml",
                    "--objective", evil, "--samples", 1, "--out", tmp_path / "t")
    assert result.exit_code == 2
    assert f"{evil}: name: must be a plain folder name" in result.output.replace("\n", "")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["evil.toml"]


def test_gains_out_where_a_folder_is_is_refused_before_any_work(tmp_path):
    (tmp_path / "adir").mkdir()
    result = invoke("tune", "--no-verify", "--gains-out", tmp_path / "adir", "--out",
                    tmp_path / "t", "--force")
    assert result.exit_code == 2, result.output
    assert "adir: is a folder" in result.output and not (tmp_path / "t").exists()


def test_an_objective_grid_of_one_value_many_times_is_refused(tmp_path):
    text = (ROOT / "configs" / "objectives" / "balanced.toml").read_text()
    assert "bandwidth_rad_s = [0.3, 3.0, 12]" in text
    same = tmp_path / "same.toml"
    same.write_text(text.replace("bandwidth_rad_s = [0.3, 3.0, 12]",
                                 "bandwidth_rad_s = [1.0, 1.0, 4]"))
    with pytest.raises(ConfigError) as error:
        load_objective(same)
    assert str(error.value) == (f"{same}: grid.bandwidth_rad_s: 4 points need lo < hi, got "
                                "lo = hi = 1")


@pytest.mark.parametrize("options, message", [
    (("--no-verify", "--refine"), "--refine: refines the nonlinear selection of a tuning: not "
                                  "with --no-verify"),
    (("--evaluate", ROOT / "configs" / "gains" / "paper-balanced.toml", "--refine"),
     "--refine: refines the nonlinear selection of a tuning: not with --evaluate"),
    (("--robust", ROOT / "configs" / "sweeps" / "paper.toml", "--samples", 4),
     "--samples: at least the 9 conditions of --robust")])
def test_options_that_contradict_each_other_are_refused_before_any_work(tmp_path, options,
                                                                        message):
    result = invoke("tune", *options, "--out", tmp_path / "t")
    assert result.exit_code == 2, result.output
    assert message in result.output.replace("\n", "")
    assert not (tmp_path / "t").exists()
