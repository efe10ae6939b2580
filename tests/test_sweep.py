"""``bluerov sweep``: invariance to workers, chunking and executor; resume; bad input."""

import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import control
import pandas as pd
import pytest
from conftest import ROOT
from numpy.testing import assert_allclose
from typer.testing import CliRunner

from bluerov_cli.cli import app
from bluerov_cli.config import load_case, load_gains
from bluerov_cli.config import load_sweep as load_sweep_file
from bluerov_cli.errors import ConfigError
from bluerov_cli.tuning import achieved_targets, case_plants

runner = CliRunner()


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


SMALL = """
name = "small"
cases = ["cases/1-30-0.1-fx-lv1.toml", "cases/1.5-30-0.1-tn-lv1.toml"]
base_case = "cases/1-30-0.1-fx-lv1.toml"
samples = 3
seed = 11
timeseries = "first-sample"
duration_s = {duration}

[objectives.paper]
gains = "gains/paper-balanced.toml"

[grid]
cv = [0.0, 0.15]
noise = ["lv1", "lv2"]
"""


@pytest.fixture
def configs(tmp_path):
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    return tmp_path / "configs"


def small_sweep(configs, duration=8.0):
    path = configs / "small.toml"
    path.write_text(SMALL.format(duration=duration))
    return path


def test_metrics_identical_across_workers_chunking_and_dask(configs, tmp_path):
    sweep = small_sweep(configs)  # 2 cases x 4 grid points x 3 samples = 24 scenarios
    one = invoke("sweep", sweep, "--out", tmp_path / "one", "--quiet")
    assert one.exit_code == 0, one.output
    two = invoke("sweep", sweep, "--out", tmp_path / "two", "--workers", 2, "--batch-size", 7,
                 "--quiet")
    assert two.exit_code == 0, two.output
    single = invoke("sweep", sweep, "--out", tmp_path / "single", "--batch-size", 1, "--quiet")
    assert single.exit_code == 0, single.output
    reference = (tmp_path / "one" / "metrics.csv").read_bytes()
    assert reference == (tmp_path / "two" / "metrics.csv").read_bytes()
    assert reference == (tmp_path / "single" / "metrics.csv").read_bytes()
    assert (tmp_path / "one" / "timeseries.csv").read_bytes() == \
        (tmp_path / "two" / "timeseries.csv").read_bytes()
    assert len(reference.decode().splitlines()) == 1 + 24 * 3

    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask_run = invoke("sweep", sweep, "--out", tmp_path / "dask", "--batch-size", 5,
                          "--scheduler", cluster.scheduler_address, "--quiet")
    assert dask_run.exit_code == 0, dask_run.output
    assert reference == (tmp_path / "dask" / "metrics.csv").read_bytes()

    for name in ("summary.csv", "gains.csv", "manifest.toml", "plots"):
        assert (tmp_path / "one" / name).exists(), name


def _interrupt_then_resume(configs, tmp_path, sig):
    # Chunks long enough (2 x 900 s) that the nine left after the third take a few seconds:
    # the signal must reach the sweep while it runs, not after it has finished. The sweep is
    # stopped (SIGSTOP) the moment three chunks are seen, so that how long the signal takes to
    # follow does not depend on how busy the machine is.
    sweep = small_sweep(configs, duration=900.0)
    out = tmp_path / f"interrupted-{sig}"
    command = [sys.executable, "-m", "bluerov_cli", "sweep", str(sweep), "--out", str(out),
               "--batch-size", "2", "--quiet"]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    chunks = out.with_name(out.name + ".partial") / "chunks"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        done = list(chunks.glob("metrics-*.csv")) if chunks.exists() else []
        if len(done) >= 3:
            process.send_signal(signal.SIGSTOP)
            break
        time.sleep(0.01)
    assert process.poll() is None, "the sweep finished before it could be interrupted"
    process.send_signal(sig)
    process.send_signal(signal.SIGCONT)
    process.wait(timeout=60)
    assert process.returncode != 0
    assert not out.exists()  # nothing under the final name
    leftovers = [p.name for p in chunks.iterdir()]
    assert leftovers and all(n.endswith(".csv") or n.endswith(".tmp") for n in leftovers)
    finished = sorted(n for n in leftovers if n.startswith("metrics-"))
    assert 0 < len(finished) < 12  # part-way: 24 scenarios in chunks of 2
    resumed = invoke("sweep", sweep, "--out", out, "--batch-size", 2, "--resume")
    assert resumed.exit_code == 0, resumed.output
    assert "chunks resumed" in resumed.output
    straight = invoke("sweep", sweep, "--out", tmp_path / f"straight-{sig}", "--batch-size", 2,
                      "--quiet")
    assert straight.exit_code == 0
    assert (out / "metrics.csv").read_bytes() == \
        (tmp_path / f"straight-{sig}" / "metrics.csv").read_bytes()
    assert not out.with_name(out.name + ".partial").exists()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_interrupted_sweep_resumes_to_the_same_metrics(configs, tmp_path, sig):
    _interrupt_then_resume(configs, tmp_path, sig)


def test_partial_sweep_is_not_silently_replaced(configs, tmp_path):
    sweep = small_sweep(configs)
    out = tmp_path / "run"
    (tmp_path / "run.partial").mkdir()
    result = invoke("sweep", sweep, "--out", out, "--quiet")
    assert result.exit_code == 2
    assert "--resume" in result.output


BAD = [
    ("unknown grid key", "[grid]\ncv = [0.0, 0.15]\nnoise = [\"lv1\", \"lv2\"]",
     "[grid]\ncurrent_speed = [1.0]", ["small.toml", "grid.current_speed", "unknown case key"]),
    ("empty grid key", "cv = [0.0, 0.15]", "cv = []", ["grid.cv", "non-empty"]),
    ("empty grid", "[grid]\ncv = [0.0, 0.15]\nnoise = [\"lv1\", \"lv2\"]", "[grid]",
     ["grid", "empty grid"]),
    ("glob matching nothing", '"cases/1-30-0.1-fx-lv1.toml", ', '"cases/nothing-*.toml", ',
     ["cases", "matches no file"]),
    ("negative samples", "samples = 3", "samples = -2", ["samples", "at least 1"]),
    ("bad noise level", 'noise = ["lv1", "lv2"]', 'noise = ["lv9"]', ["grid.noise", "lv9"]),
    ("absurd grid speed", "cv = [0.0, 0.15]", "cv = [0.0, 0.15]\nspeed_mps = [1e300]",
     ["grid.speed_mps", "at most 20"]),
    ("duration too short", "duration_s = 8.0", "duration_s = 0.001", ["duration_s", "two record"]),
    ("missing objective", '[objectives.paper]\ngains = "gains/paper-balanced.toml"',
     '[objectives.paper]\ngains = "gains/nothing.toml"\nobjective = "nope"',
     ["small.toml", "objectives.paper.objective", "objective not found"]),
    ("a grid value twice", "cv = [0.0, 0.15]", "cv = [0.15, 0.15]",
     ["grid.cv", "values must differ, got 0.15 more than once"]),
    ("an objective that cannot name a figure", "[objectives.paper]", '[objectives."v1/fast"]',
     ["objectives", "'v1/fast'", "plain folder name"]),
]


@pytest.mark.parametrize(("what", "old", "new", "fragments"), BAD, ids=[b[0] for b in BAD])
def test_bad_sweep_files_exit_2_and_write_nothing(configs, tmp_path, what, old, new, fragments):
    sweep = small_sweep(configs)
    text = sweep.read_text()
    assert old in text
    sweep.write_text(text.replace(old, new, 1))
    out = tmp_path / "out"
    result = invoke("sweep", sweep, "--out", out)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    for fragment in fragments:
        assert fragment in lines[0]
    assert not out.exists() and not Path(str(out) + ".partial").exists()


def test_two_gains_sets_of_one_name_in_a_grid_are_refused(configs, tmp_path):
    """A gains set is known by its name in metrics.csv and gains.csv: two of one name would be
    one set there."""
    (configs / "gains" / "copy").mkdir()
    shutil.copy(configs / "gains" / "paper-balanced.toml", configs / "gains" / "copy")
    sweep = configs / "named.toml"
    sweep.write_text('name = "named"\ncases = ["cases/1-30-0.1-fx-lv1.toml"]\n\n[grid]\ngains = '
                     '["gains/paper-balanced.toml", "gains/copy/paper-balanced.toml"]\n')
    result = invoke("sweep", sweep, "--out", tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert "grid.gains: the names of its gains files must differ, got 'paper-balanced' more " \
        "than once" in result.output.replace("\n", "")
    assert not (tmp_path / "out").exists()


def test_one_gains_file_twice_in_a_grid_is_refused_however_written(configs, tmp_path):
    sweep = configs / "twice.toml"
    sweep.write_text('name = "twice"\ncases = ["cases/1-30-0.1-fx-lv1.toml"]\n\n[grid]\ngains = '
                     '["gains/paper-balanced.toml", "./gains/../gains/paper-balanced.toml"]\n')
    result = invoke("sweep", sweep, "--out", tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert "grid.gains: values must differ" in result.output.replace("\n", "")


@pytest.mark.parametrize("grid", [
    "correlation_time_s = [5.0, 60.0]",
    'gains = ["gains/paper-balanced.toml", "gains/paper-rapid.toml"]'])
def test_every_grid_key_tells_its_points_apart_in_the_tables(configs, tmp_path, grid):
    """Each point of a grid is its own condition: metrics.csv names it and summary.csv has a
    row per point and axis, over the sweep's samples (not the points' samples merged)."""
    path = configs / "one.toml"
    path.write_text(f'name = "one"\ncases = ["cases/1-30-0.1-fx-lv1.toml"]\nsamples = 2\n'
                    f'duration_s = 10.0\ntimeseries = "none"\n\n[grid]\n{grid}\n')
    out = tmp_path / "out"
    result = invoke("sweep", path, "--out", out, "--quiet")
    assert result.exit_code == 0, result.output
    metrics = pd.read_csv(out / "metrics.csv")
    column = "current_correlation_time_s" if "correlation" in grid else "gains"
    assert metrics[column].nunique() == 2
    summary = pd.read_csv(out / "summary.csv")
    assert len(summary) == 2 * 3 and (summary["samples"] == 2).all()
    assert summary[column].nunique() == 2


def test_retuned_gains_of_the_sweep_restore_the_base_targets(configs, tmp_path):
    sweep = small_sweep(configs, duration=2.0)
    assert invoke("sweep", sweep, "--out", tmp_path / "s", "--quiet").exit_code == 0
    rows = (tmp_path / "s" / "gains.csv").read_text().splitlines()
    header = rows[0].split(",")
    retuned = [dict(zip(header, r.split(","))) for r in rows[1:] if "retuned" in r]
    assert {r["axis"] for r in retuned} == {"surge", "sway", "yaw"}
    base = load_case(configs / "cases" / "1-30-0.1-fx-lv1.toml")
    targets = achieved_targets(case_plants(base), load_gains(configs / "gains" /
                                                             "paper-balanced.toml"))
    plants = case_plants(load_case(configs / "cases" / "1.5-30-0.1-tn-lv1.toml"))
    from bluerov_cli.pid import PIDGains

    for r in retuned:
        gains = PIDGains(float(r["kp"]), float(r["ki"]), float(r["kd"]), float(r["n"]))
        _, pm, _, _, wgc, _ = control.stability_margins(gains.transfer_function()
                                                        * plants[r["axis"]])
        assert_allclose(wgc, targets[r["axis"]]["bandwidth_rad_s"], rtol=1e-3)
        assert abs(pm - targets[r["axis"]]["phase_margin_deg"]) < 0.1


def test_cases_with_other_steps_keep_scenario_order(configs, tmp_path):
    """Cases with different record intervals run in separate groups of a chunk; the tables still
    come out in scenario order, whatever the chunking."""
    other = configs / "cases" / "coarse.toml"
    other.write_text((configs / "cases" / "1-30-0.1-fx-lv1.toml").read_text()
                     .replace('name = "1-30-0.1-fx-lv1"', 'name = "coarse"')
                     .replace("record_interval_s = 0.1", "record_interval_s = 0.2"))
    sweep = configs / "mixed.toml"
    sweep.write_text(f"""
name = "mixed"
cases = ["cases/1-30-0.1-fx-lv1.toml", "{other}", "cases/1-30-0.1-fx-lv2.toml"]
samples = 2
duration_s = 3.0
timeseries = "all"
""")
    for size in (1024, 1):
        result = invoke("sweep", sweep, "--out", tmp_path / f"m{size}", "--batch-size", size,
                        "--quiet")
        assert result.exit_code == 0, result.output
    for name in ("metrics.csv", "timeseries.csv"):
        assert (tmp_path / "m1024" / name).read_bytes() == (tmp_path / "m1" / name).read_bytes()
    bands = sorted(p.name for p in (tmp_path / "m1" / "plots").glob("monte-carlo-*.png"))
    assert bands == ["monte-carlo-1-30-0.1-fx-lv1-case.png", "monte-carlo-1-30-0.1-fx-lv2-case.png",
                     "monte-carlo-coarse-case.png"]


def test_grid_sweep_maps_the_envelope(configs, tmp_path):
    sweep = configs / "grid.toml"
    sweep.write_text("""
name = "grid"
cases = ["cases/1-30-0.1-fx-lv1.toml"]
duration_s = 2.0
timeseries = "none"
[grid]
speed_mps = [0.0, 0.5, 1.0]
heading_deg = [0.0, 90.0]
""")
    result = invoke("sweep", sweep, "--out", tmp_path / "g", "--quiet")
    assert result.exit_code == 0, result.output
    assert (tmp_path / "g" / "plots" / "envelope-case.png").is_file()
    assert not (tmp_path / "g" / "timeseries.csv").exists()
    summary = (tmp_path / "g" / "summary.csv").read_text().splitlines()
    assert len(summary) == 1 + 6 * 3  # grid points x axes


def test_shipped_sweeps_validate():
    for name in ("paper", "paper-gains", "envelope"):
        result = invoke("validate", ROOT / "configs" / "sweeps" / f"{name}.toml")
        assert result.exit_code == 0, result.output
    document = tomllib.loads((ROOT / "configs" / "sweeps" / "envelope.toml").read_text())
    n = 1
    for values in document["grid"].values():
        n *= len(values)
    assert n * len(document["objectives"]) * document["samples"] > 4000
    assert os.path.exists(ROOT / "configs" / "sweeps" / "paper.toml")


def test_missing_objective_gains_are_tuned_first(configs, tmp_path):
    objective = configs / "objectives" / "quick.toml"
    text = (configs / "objectives" / "balanced.toml").read_text()
    text = text.replace("bandwidth_rad_s = [0.3, 3.0, 12]", "bandwidth_rad_s = [0.5, 2.0, 3]")
    objective.write_text(text.replace("phase_margin_deg = [40.0, 80.0, 9]",
                                      "phase_margin_deg = [50.0, 70.0, 3]"))
    sweep = configs / "tuned-first.toml"
    sweep.write_text("""
name = "tuned-first"
cases = ["cases/1-30-0.1-fx-lv1.toml"]
base_case = "cases/1-30-0.1-fx-lv1.toml"
duration_s = 3.0
[objectives.quick]
gains = "gains/quick.toml"
objective = "objectives/quick.toml"
""")
    assert not (configs / "gains" / "quick.toml").exists()
    result = invoke("sweep", sweep, "--out", tmp_path / "s")
    assert result.exit_code == 0, result.output
    gains = load_gains(configs / "gains" / "quick.toml")
    assert gains.provenance["source"] == "bluerov tune"
    assert "quick" in (tmp_path / "s" / "gains.csv").read_text()


def test_summary_statistics_equal_numpys_on_each_group_with_nan_and_inf_left_in():
    """summary_frame against the definition, group by group: NaN dropped, inf kept (the mean
    inf, the std NaN), np.percentile's linear interpolation, groups in order of appearance."""
    import numpy as np
    import pandas as pd

    from bluerov_cli.sweep import SUMMARY_METRICS, summary_frame

    rng = np.random.default_rng(4)
    n = 7 * 3 * 40
    metrics = pd.DataFrame({"case": np.repeat(["b", "a", "c"], n // 3),
                            "objective": "paper",
                            "axis": np.tile(["surge", "sway", "yaw"], n // 3),
                            "status": np.where(rng.uniform(size=n) < 0.05, "diverged", "ok")})
    in_a, in_c = (metrics["case"] == "a").to_numpy(), (metrics["case"] == "c").to_numpy()
    for k, name in enumerate(SUMMARY_METRICS):  # a: NaN (and inf in some), b: inf, c: neither
        values = rng.lognormal(size=n)
        values[in_a & (rng.uniform(size=n) < 0.05)] = np.nan
        values[~in_c & (k % 2 == 0 or ~in_a) & (rng.uniform(size=n) < 0.03)] = np.inf
        metrics[name] = values
    metrics.loc[metrics["axis"] == "yaw", "overshoot_pct"] = np.nan  # a metric never defined
    summary = summary_frame(metrics)

    assert list(summary["case"]) == ["b"] * 3 + ["a"] * 3 + ["c"] * 3
    checked = set()
    for _, row in summary.iterrows():
        group = metrics[(metrics["case"] == row["case"]) & (metrics["axis"] == row["axis"])]
        assert row["samples"] == len(group)
        assert row["diverged"] == (group["status"] != "ok").sum()
        for name in SUMMARY_METRICS:
            kept = group[name].dropna().to_numpy()
            got = [row[f"{name}_{s}"] for s in ("mean", "std", "p5", "p95")]
            if kept.size == 0:
                assert np.isnan(got).all()
                continue
            with np.errstate(invalid="ignore"):
                expected = [np.mean(kept), np.std(kept) if np.isfinite(kept).all() else np.nan,
                            np.percentile(kept, 5), np.percentile(kept, 95)]
            np.testing.assert_array_equal(got, expected)
            checked.add(("inf" if np.isinf(kept).any() else "finite", kept.size == len(group)))
    assert checked == {("inf", False), ("finite", False), ("inf", True), ("finite", True)}


def test_chunks_cover_the_scenarios_in_order_in_sizes_equal_within_one():
    from bluerov_cli.sweep import chunk_ranges

    assert chunk_ranges(0, 5) == []
    assert chunk_ranges(10000, 1024) == [(1000 * i, 1000 * (i + 1)) for i in range(10)]
    for n, batch in [(1, 5), (6, 5), (2049, 1024), (7, 1), (1023, 1024), (4097, 7)]:
        ranges = chunk_ranges(n, batch)
        sizes = [stop - start for start, stop in ranges]
        assert ranges[0][0] == 0 and ranges[-1][1] == n
        assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
        assert len(ranges) == -(-n // batch) and max(sizes) <= batch
        assert max(sizes) - min(sizes) <= 1


def test_fingerprint_is_the_digest_of_each_items_fields(configs):
    """The digest is sha256 over the repr of each item's tuple of fields, whatever is shared
    between items; a changed field changes it."""
    import hashlib
    from dataclasses import replace

    from bluerov_cli.config import load_sweep
    from bluerov_cli.studies.sweep import SweepStudy
    from bluerov_cli.sweep import fingerprint

    spec = load_sweep(configs / "sweeps" / "paper.toml")
    items = SweepStudy(spec, configs / "unused").items()
    digest = hashlib.sha256()
    for item in items:
        sc = item.scenario
        digest.update(repr((sc.index, sc.name, sc.sample, sc.seed, sc.current, sc.noise_sigma,
                            sc.setpoint, sc.initial_state, sc.duration_s, sc.dt_s,
                            sc.record_interval_s, sc.anti_windup, sc.stream, sc.metrics,
                            sc.vehicle,
                            sc.gains.matrix().tobytes() + sc.gains.weights().tobytes(),
                            sorted(item.labels.items()),
                            item.keep_timeseries, item.linearisation)).encode())
    assert fingerprint(items) == digest.hexdigest()
    changed = items[:-1] + [replace(items[-1], keep_timeseries=not items[-1].keep_timeseries)]
    assert fingerprint(changed) != fingerprint(items)
    last = items[-1].scenario
    weighted = replace(last.gains.surge, c=0.0)  # the derivative's set-point weight alone
    reweighted = replace(last, gains=replace(last.gains, surge=weighted))
    assert fingerprint(items[:-1] + [replace(items[-1], scenario=reweighted)]) != \
        fingerprint(items)


def test_resume_refuses_chunks_cut_another_way(configs, tmp_path):
    """Chunk files are numbered: a partial sweep whose chunks start elsewhere (the same
    scenarios and --batch-size, cut differently) must not be resumed into duplicate rows."""
    from bluerov_cli.config import dump_toml, load_sweep
    from bluerov_cli.studies.sweep import SweepStudy
    from bluerov_cli.sweep import STREAM_VERSION, fingerprint

    sweep = small_sweep(configs)  # 24 scenarios: chunks of 5 start at 0, 4, 9, 14, 19
    spec = load_sweep(sweep)
    items = SweepStudy(spec, tmp_path / "run").items()
    partial = tmp_path / "run.partial"
    (partial / "chunks").mkdir(parents=True)
    (partial / "sweep-state.toml").write_text(dump_toml({
        "fingerprint": fingerprint(items), "batch_size": 5, "n_scenarios": len(items),
        "chunk_starts": [0, 5, 10, 15, 20], "streams": STREAM_VERSION}))
    result = invoke("sweep", sweep, "--out", tmp_path / "run", "--batch-size", 5, "--resume")
    assert result.exit_code == 2
    assert "--resume: the interrupted sweep" in result.output and "other chunks" in result.output
    assert not (tmp_path / "run").exists()
    (partial / "sweep-state.toml").write_text("junk = [\n")
    result = invoke("sweep", sweep, "--out", tmp_path / "run", "--batch-size", 5, "--resume")
    assert result.exit_code == 2
    assert "sweep-state.toml: not a sweep's state" in result.output.replace("\n", "")
    assert "Traceback" not in result.output and not (tmp_path / "run").exists()


def test_resume_refuses_a_chunk_cut_short_and_runs_it_again_once_deleted(configs, tmp_path):
    """A stored chunk that is not what the sweep wrote (a line cut, a row missing) is named
    when the chunks are joined; deleted, the resume runs it again, to the same metrics."""
    from bluerov_cli.studies.sweep import SweepStudy
    from bluerov_cli.sweep import run_chunks

    sweep = small_sweep(configs, duration=2.0)
    items = SweepStudy(load_sweep_file(sweep), tmp_path / "run").items()
    work = tmp_path / "run.partial"
    whole = run_chunks(items, work, batch_size=7).metrics_csv
    chunk = work / "chunks" / "metrics-000001.csv"
    text = chunk.read_text()
    for damaged in (text[:-20], text[:text.rindex("\n", 0, -1) + 1]):  # a line cut, a row gone
        chunk.write_text(damaged)
        with pytest.raises(ConfigError, match="metrics-000001.csv: not the chunk this sweep "
                                              "stored"):
            run_chunks(items, work, batch_size=7, resume=True)
    chunk.unlink()
    assert run_chunks(items, work, batch_size=7, resume=True).metrics_csv == whole


def test_a_grid_of_gains_files_runs_each_and_the_result_saves_what_it_loads(configs, tmp_path,
                                                                            monkeypatch):
    """The grid's gains files are read by the study and passed to the expansion; save -> load
    -> save gives the same bytes."""
    from bluerov_cli import plots
    from bluerov_cli.studies.sweep import SweepResult

    sweep = configs / "gains-grid.toml"
    sweep.write_text("""
name = "gains-grid"
cases = ["cases/1-30-0.1-fx-lv1.toml"]
duration_s = 2.0
[grid]
gains = ["gains/paper-balanced.toml", "gains/paper-rapid.toml"]
""")
    first = tmp_path / "first"
    result = invoke("sweep", sweep, "--out", first, "--quiet")
    assert result.exit_code == 0, result.output
    names = [load_gains(configs / "gains" / f"paper-{o}.toml").name for o in ("balanced", "rapid")]
    metrics = (first / "metrics.csv").read_text().splitlines()
    column = metrics[0].split(",").index("gains")
    assert [row.split(",")[column] for row in metrics[1:]] == [names[0]] * 3 + [names[1]] * 3
    drawn = []
    monkeypatch.setattr(plots, "write_sweep_plots", lambda *args, **kwargs: drawn.append(args))
    SweepResult.load(first).save(tmp_path / "again")
    assert len(drawn) == 1
    saved = sorted(p.name for p in (tmp_path / "again").iterdir())
    assert saved == ["gains.csv", "manifest.toml", "metrics.csv", "summary.csv", "timeseries.csv"]
    for name in saved:
        assert (tmp_path / "again" / name).read_bytes() == (first / name).read_bytes(), name


def test_unstable_step_of_a_swept_case_names_its_file_and_key(configs, tmp_path):
    coarse = configs / "cases" / "coarse.toml"
    text = (configs / "cases" / "1-30-0.1-fx-lv1.toml").read_text()
    coarse.write_text(text.replace("dt_s = 0.01", "dt_s = 0.05").replace(
        'name = "1-30-0.1-fx-lv1"', 'name = "coarse"'))
    sweep = configs / "coarse-sweep.toml"
    sweep.write_text(SMALL.format(duration=8.0).replace(
        '"cases/1-30-0.1-fx-lv1.toml", "cases/1.5-30-0.1-tn-lv1.toml"', '"cases/coarse.toml"'))
    result = invoke("sweep", sweep, "--out", tmp_path / "out", "--quiet")
    assert result.exit_code == 2, result.output
    assert f"{coarse.resolve()}: simulation.dt_s: scenario" in result.output.replace("\n", "")
    assert not (tmp_path / "out").exists()


def test_the_readme_sweep_listing_is_the_shipped_envelope_file():
    """The README's sweep-file listing parses to the shipped configs/sweeps/envelope.toml (its
    comments aside), so the scenario count it states is the file's."""
    import re
    import tomllib

    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    start = readme.index("A **sweep file** (the shipped `configs/sweeps/envelope.toml`")
    listing = re.search(r"```toml\n(.*?)```", readme[start:], re.S).group(1)
    shipped = tomllib.loads((ROOT / "configs" / "sweeps" / "envelope.toml").read_text())
    assert tomllib.loads(listing) == shipped
    grid = shipped["grid"]
    count = (len(grid["speed_mps"]) * len(grid["heading_deg"]) * len(grid["cv"])
             * len(shipped["objectives"]) * shipped["samples"])
    assert f"= {count:,} scenarios" in readme[start:start + 3000]


def test_the_shares_of_a_sweeps_figures_are_the_whole_figures_to_the_byte(configs, tmp_path):
    from bluerov_cli import plots
    from bluerov_cli.studies.sweep import SweepResult

    result = invoke("sweep", small_sweep(configs, duration=4.0), "--out", tmp_path / "s",
                    "--quiet")
    assert result.exit_code == 0, result.output
    saved = SweepResult.load(tmp_path / "s")
    arguments = {"metrics": saved.metrics, "series": saved.to_frame()}
    whole = plots.write_sweep_plots(tmp_path / "whole", **arguments)
    halves = [plots.write_sweep_plots(tmp_path / "halves", **arguments, share=(k, 2))
              for k in range(2)]
    assert {path.stem.split("-")[0] for path in whole} == {"step", "cases"}
    assert all(halves)
    assert sorted(path.name for half in halves for path in half) == \
        sorted(path.name for path in whole)
    for path in whole:
        assert (tmp_path / "halves" / path.name).read_bytes() == path.read_bytes()
        assert (tmp_path / "s" / "plots" / path.name).read_bytes() == path.read_bytes()


def test_a_re_tuning_that_fails_names_the_grid_s_current(configs, tmp_path):
    """At 0.3 m/s the tuned 45-degree case needs more phase lead than a PID gives: the sweep
    exits 1 in one line that says at which current of the grid."""
    sweep = configs / "retune.toml"
    sweep.write_text('name = "retune"\ncases = ["cases/1-45-0.1-tn-lv1.toml"]\n'
                     'base_case = "cases/1-30-0.1-fx-lv1.toml"\nduration_s = 10.0\n'
                     '[objectives.balanced]\ngains = "gains/paper-balanced.toml"\n'
                     '[grid]\nspeed_mps = [0.3, 1.0]\n')
    result = invoke("sweep", sweep, "--out", tmp_path / "out", "--quiet")
    assert result.exit_code == 1, result.output
    assert "re-tuning 1-45-0.1-tn-lv1 surge" in result.output
    assert "(at a current of 0.3 m/s toward 45 deg" in result.output.replace("\n", " ")
    assert not (tmp_path / "out").exists()


def test_chunks_of_vehicles_with_and_without_thrusters_join_as_one_chunk(configs, tmp_path):
    """The time series of a vehicle with thrusters has each thruster's thrust, the paper's
    vehicle none: a sweep of both, chunk by chunk, writes the tables one chunk of all the
    scenarios writes (the thrusts empty for the paper's vehicle), whatever the chunks."""
    base = configs / "cases" / "1-30-0.1-fx-lv1.toml"
    text = base.read_text()
    assert 'vehicle = "../vehicles/bluerov2-paper.toml"' in text
    (configs / "cases" / "heavy.toml").write_text(
        text.replace("bluerov2-paper.toml", "bluerov2-heavy.toml")
        .replace('name = "1-30-0.1-fx-lv1"', 'name = "heavy"'))
    sweep = configs / "mixed.toml"
    sweep.write_text('name = "mixed"\ncases = ["cases/1-30-0.1-fx-lv1.toml", "cases/heavy.toml"]\n'
                     'samples = 2\nduration_s = 2.0\ntimeseries = "all"\n')
    outs = []
    for batch in (1, 3, 100):
        outs.append(tmp_path / f"b{batch}")
        result = invoke("sweep", sweep, "--out", outs[-1], "--batch-size", batch, "--quiet")
        assert result.exit_code == 0, result.output
    series = pd.read_csv(outs[0] / "timeseries.csv")
    thrusts = [c for c in series if c.startswith("thrust_")]
    assert len(thrusts) == 4
    assert series.loc[series["case"] == "heavy", thrusts].notna().all().all()
    assert series.loc[series["case"] != "heavy", thrusts].isna().all().all()
    for out in outs[1:]:
        for name in ("timeseries.csv", "metrics.csv", "summary.csv"):
            assert (out / name).read_bytes() == (outs[0] / name).read_bytes(), (out, name)


def test_a_gains_set_named_na_keeps_its_rows_in_the_summary(configs, tmp_path):
    """pandas reads NA, None or nan as missing by default: a gains set of that name would
    leave the summary (a group key missing). It stays a name."""
    text = (configs / "gains" / "paper-balanced.toml").read_text()
    assert 'name = "paper-balanced"' in text
    (configs / "gains" / "NA.toml").write_text(text.replace('name = "paper-balanced"',
                                                            'name = "NA"'))
    sweep = configs / "na.toml"
    sweep.write_text('name = "na"\ncases = ["cases/1-30-0.1-fx-lv1.toml"]\nsamples = 2\n'
                     'duration_s = 2.0\ntimeseries = "none"\n[grid]\n'
                     'gains = ["gains/NA.toml", "gains/paper-rapid.toml"]\n')
    result = invoke("sweep", sweep, "--out", tmp_path / "out", "--quiet")
    assert result.exit_code == 0, result.output
    summary = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    assert len(summary) == 1 + 2 * 3 and sum(",NA," in line for line in summary) == 3
