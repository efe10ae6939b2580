"""``bluerov run`` and ``bluerov validate`` through typer's CliRunner."""

import os
import shutil
import time
from pathlib import Path

import pytest
from conftest import ROOT
from typer.testing import CliRunner

from bluerov_cli import console
from bluerov_cli.cli import app
from bluerov_cli.columns import CSV_FLOAT_FORMAT
from bluerov_cli.config import load_case
from bluerov_cli.studies.common import with_options
from bluerov_cli.studies.run import RunResult, RunStudy

runner = CliRunner()
CASES = ROOT / "configs" / "cases"
BASE = CASES / "1-30-0.1-fx-lv1.toml"


@pytest.fixture
def configs(tmp_path):
    """A private copy of configs/ to break."""
    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    return tmp_path / "configs"


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def run_short(case, out, *extra):
    return invoke("run", case, "--out", out, "--duration", 20, "--quiet", *extra)


def test_run_writes_results_folder(tmp_path):
    out = tmp_path / "base"
    result = invoke("run", BASE, "--out", out, "--duration", 20, "--samples", 3)
    assert result.exit_code == 0, result.output
    for name in ("manifest.toml", "metrics.csv", "timeseries.csv", "gains.csv",
                 "plots/positions.png", "plots/track.png", "plots/thrust.png"):
        assert (out / name).is_file(), name
    metrics = (out / "metrics.csv").read_text().splitlines()
    assert len(metrics) == 1 + 3 * 3  # header + samples x axes
    assert "results in" in result.output
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_same_seed_gives_byte_identical_csv(tmp_path):
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    for folder, seed in ((a, 5), (b, 5), (c, 6)):
        assert run_short(BASE, folder, "--samples", 2, "--seed", seed).exit_code == 0
    for name in ("metrics.csv", "timeseries.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    assert (a / "timeseries.csv").read_bytes() != (c / "timeseries.csv").read_bytes()


def test_existing_results_are_kept_without_force(tmp_path):
    out = tmp_path / "base"
    assert run_short(BASE, out).exit_code == 0
    before = (out / "metrics.csv").read_bytes()
    again = run_short(BASE, out, "--seed", 9)
    assert again.exit_code == 2
    assert "--force" in again.output
    assert (out / "metrics.csv").read_bytes() == before
    forced = run_short(BASE, out, "--seed", 9, "--force")
    assert forced.exit_code == 0


def edit(path: Path, old: str, new: str):
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, 1))


BAD_INPUTS = [
    # (what, file to edit relative to configs/, old, new, expected fragments of the message)
    ("unknown key", "cases/1-30-0.1-fx-lv1.toml", "cv = 0.1", "cv = 0.1\nspeeed = 2",
     ["1-30-0.1-fx-lv1.toml", "current.speeed", "unknown key"]),
    ("TOML syntax", "cases/1-30-0.1-fx-lv1.toml", "cv = 0.1", "cv = = 0.1",
     ["1-30-0.1-fx-lv1.toml", "TOML syntax error", "line"]),
    ("wrong type", "cases/1-30-0.1-fx-lv1.toml", "speed_mps = 1.0", 'speed_mps = "fast"',
     ["current.speed_mps", "must be a number"]),
    ("negative speed", "cases/1-30-0.1-fx-lv1.toml", "speed_mps = 1.0", "speed_mps = -1.0",
     ["current.speed_mps", "at least 0"]),
    ("negative dt", "cases/1-30-0.1-fx-lv1.toml", "dt_s = 0.01", "dt_s = -0.01",
     ["simulation.dt_s", "positive"]),
    ("negative cv", "cases/1-30-0.1-fx-lv1.toml", "cv = 0.1", "cv = -0.1",
     ["current.cv", "at least 0"]),
    ("NaN", "cases/1-30-0.1-fx-lv1.toml", "heading_deg = 30.0", "heading_deg = nan",
     ["current.heading_deg", "finite"]),
    ("missing gains file", "cases/1-30-0.1-fx-lv1.toml", "paper-balanced.toml", "nowhere.toml",
     ["control.gains", "file not found", "nowhere.toml"]),
    ("missing value", "cases/1-30-0.1-fx-lv1.toml", "speed_mps = 1.0\n", "",
     ["current.speed_mps", "missing value"]),
    ("bad gains file", "gains/paper-balanced.toml", "kp = 3.4619", "kp = [3.4619]",
     ["paper-balanced.toml", "surge.kp", "must be a number"]),
    ("bad vehicle", "vehicles/bluerov2-paper.toml", "mass_kg = 10.565", "mass_kg = 0",
     ["bluerov2-paper.toml", "mass_kg", "positive"]),
    ("empty name", "cases/1-30-0.1-fx-lv1.toml", 'name = "1-30-0.1-fx-lv1"', 'name = ""',
     ["name", "plain folder name"]),
    ("path as name", "cases/1-30-0.1-fx-lv1.toml", 'name = "1-30-0.1-fx-lv1"', 'name = "../x"',
     ["name", "plain folder name"]),
    ("huge number", "cases/1-30-0.1-fx-lv1.toml", "duration_s = 600.0",
     "duration_s = 1" + "0" * 400, ["simulation.duration_s", "too large"]),
    ("absurd speed", "cases/1-30-0.1-fx-lv1.toml", "speed_mps = 1.0", "speed_mps = 1e300",
     ["current.speed_mps", "at most 20"]),
    ("record not a multiple of dt", "cases/1-30-0.1-fx-lv1.toml", "record_interval_s = 0.1",
     "record_interval_s = 0.015", ["simulation.record_interval_s", "whole number of steps"]),
    ("tuned without base case", "cases/1-30-0.1-tn-lv2.toml",
     'base_case = "1-30-0.1-fx-lv1.toml"\n', "", ["control.base_case", "needs the base case"]),
]


@pytest.mark.parametrize(("what", "target", "old", "new", "fragments"), BAD_INPUTS,
                         ids=[b[0] for b in BAD_INPUTS])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(configs, tmp_path, what, target, old,
                                                            new, fragments):
    edit(configs / target, old, new)
    out = tmp_path / "out"
    case = configs / target if target.startswith("cases/") else \
        configs / "cases" / "1-30-0.1-fx-lv1.toml"
    result = run_short(case, out)
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1, result.output
    for fragment in fragments:
        assert fragment in lines[0], (fragment, lines[0])
    assert "Traceback" not in result.output
    assert not out.exists()
    # validate finds the same problem, also with exit 2
    check = invoke("validate", case)
    assert check.exit_code == 2
    assert fragments[-1] in check.output


def test_force_never_replaces_a_folder_that_is_not_results(tmp_path):
    precious = tmp_path / "precious"
    precious.mkdir()
    (precious / "thesis.tex").write_text("years of work")
    result = run_short(BASE, precious, "--force")
    assert result.exit_code == 2
    assert "not a bluerov results folder" in result.output
    assert (precious / "thesis.tex").read_text() == "years of work"


def test_missing_case_file(tmp_path):
    result = run_short(tmp_path / "nope.toml", tmp_path / "out")
    assert result.exit_code == 2
    assert "nope.toml: file not found" in result.output
    assert not (tmp_path / "out").exists()


def test_a_path_is_printed_as_typed_colons_and_all(tmp_path):
    """``:fire:`` in a path is no emoji code: an error names the file as typed."""
    result = run_short(tmp_path / "my:fire:case.toml", tmp_path / "out")
    assert result.exit_code == 2
    assert "my:fire:case.toml: file not found" in result.output


def test_missing_gains_option_file(tmp_path):
    result = run_short(BASE, tmp_path / "out", "--gains", tmp_path / "none.toml")
    assert result.exit_code == 2
    assert "none.toml: file not found" in result.output
    assert not (tmp_path / "out").exists()


def test_unstable_step_is_refused_before_running(tmp_path):
    result = run_short(BASE, tmp_path / "out", "--dt", 0.05)
    assert result.exit_code == 2
    assert "derivative filter N" in result.output and "use dt below" in result.output
    assert "error: --dt: scenario" in result.output  # the option that set the step
    assert not (tmp_path / "out").exists()


def test_unstable_step_of_a_case_file_names_the_file_and_key(tmp_path):
    case = tmp_path / "coarse.toml"
    text = BASE.read_text().replace("../", f"{BASE.parent.parent}/")
    assert "dt_s = 0.01" in text
    case.write_text(text.replace("dt_s = 0.01", "dt_s = 0.05"))
    result = run_short(case, tmp_path / "out")
    assert result.exit_code == 2, result.output
    assert f"{case}: simulation.dt_s: scenario" in result.output.replace("\n", "")
    assert not (tmp_path / "out").exists()


def test_failure_midway_leaves_no_half_written_file(tmp_path, monkeypatch):
    import bluerov_cli.results as results

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(results, "write_manifest", broken)  # the last file, after the figures
    out = tmp_path / "out"
    result = run_short(BASE, out)
    assert result.exit_code == 1
    assert "disk full" in result.output and "Traceback" not in result.output
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_validate_accepts_every_shipped_file():
    files = [f for kind in ("cases", "gains", "vehicles", "objectives", "sweeps")
             for f in sorted((ROOT / "configs" / kind).glob("*.toml"))]
    result = invoke("validate", *files)
    assert result.exit_code == 0, result.output
    assert result.output.count("ok ") == len(files)


def test_validate_refuses_a_case_whose_step_its_gains_cannot_take(tmp_path):
    """validate checks a case's step as a run does before any work: a derivative filter too
    fast for the step is exit 2 for both, naming the step's file and key and the filter."""
    gains = tmp_path / "fast.toml"
    gains.write_text((ROOT / "configs" / "gains" / "paper-balanced.toml").read_text()
                     .replace("n = 109.48", "n = 1e12", 1))
    assert "n = 1e12" in gains.read_text()
    case = tmp_path / "fast-case.toml"
    case.write_text(BASE.read_text().replace("../", f"{BASE.parent.parent}/")
                    .replace(f"{BASE.parent.parent}/gains/paper-balanced.toml", str(gains)))
    assert str(gains) in case.read_text()
    for command in (("validate", case), ("run", case, "--duration", 5, "--quiet", "--out",
                                         tmp_path / "out")):
        result = invoke(*command)
        assert result.exit_code == 2, result.output
        line = result.output.replace("\n", "")
        assert f"{case}: simulation.dt_s" in line and "surge derivative filter N" in line
        assert "or a smaller N" in line
    assert not (tmp_path / "out").exists()


def test_validate_names_a_gains_file_s_missing_axis(tmp_path):
    text = (ROOT / "configs" / "gains" / "paper-balanced.toml").read_text()
    start, end = text.index("[yaw]"), text.index("[provenance]")
    (tmp_path / "g.toml").write_text(text[:start] + text[end:])
    (tmp_path / "e.toml").write_text("")
    result = invoke("validate", tmp_path / "g.toml", tmp_path / "e.toml")
    assert result.exit_code == 2
    assert "g.toml: yaw: missing value" in result.output
    assert "e.toml: cannot tell what kind of file this is" in result.output
    assert "objective" in result.output and "sweep" in result.output


@pytest.mark.parametrize("name, why", [("tab\there", "plain folder name"),
                                        ("x" * 101, "at most 100 characters")])
def test_a_case_name_that_cannot_name_a_folder_is_refused(tmp_path, name, why):
    case = tmp_path / "named.toml"
    text = BASE.read_text().replace("../", f"{BASE.parent.parent}/")
    assert 'name = "1-30-0.1-fx-lv1"' in text
    case.write_text(text.replace('name = "1-30-0.1-fx-lv1"', f'name = "{name}"'.replace(
        "\t", "\\t")))
    for command in (("validate", case), ("run", case, "--quiet", "--out", tmp_path / "out")):
        result = invoke(*command)
        assert result.exit_code == 2
        assert f"{case}: name: " in result.output.replace("\n", "") and why in result.output
    assert not (tmp_path / "out").exists()


def test_run_result_saves_what_it_loads(tmp_path):
    """save -> load -> save gives the same bytes for every file but the figures (a loaded result
    has no simulation to draw)."""
    first = tmp_path / "first"
    assert run_short(BASE, first, "--samples", 2).exit_code == 0
    loaded = RunResult.load(first)
    assert (loaded.case_name, loaded.samples, loaded.diverged) == ("1-30-0.1-fx-lv1", 2, False)
    loaded.save(tmp_path / "again")
    names = sorted(p.name for p in (tmp_path / "again").iterdir())
    assert names == ["gains.csv", "manifest.toml", "metrics.csv", "timeseries.csv"]
    for name in names:
        assert (tmp_path / "again" / name).read_bytes() == (first / name).read_bytes(), name


def test_default_folder_names_the_options_given(tmp_path, monkeypatch):
    """Without --out, results/CASE plus each option that changes the results, in a fixed order:
    runs that differ in them do not meet in one folder."""
    monkeypatch.chdir(tmp_path)
    rapid = ROOT / "configs" / "gains" / "paper-rapid.toml"
    for extra in (("--duration", 20), ("--seed", 3, "--dt", 0.005, "--duration", 20.5),
                  ("--samples", 2, "--gains", rapid, "--duration", 20)):
        result = invoke("run", BASE, "--quiet", *extra)
        assert result.exit_code == 0, result.output
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == [
        "1-30-0.1-fx-lv1-duration-20", "1-30-0.1-fx-lv1-gains-paper-rapid-samples-2-duration-20",
        "1-30-0.1-fx-lv1-seed-3-duration-20.5-dt-0.005"]


@pytest.mark.parametrize("command", ["run", "validate", "tune", "sensitivity", "sweep",
                                     "report"])
def test_help_has_an_example(command):
    result = invoke(command, "--help")
    assert result.exit_code == 0
    assert "Example" in result.output and "bluerov" in result.output


def test_python_dash_m_works():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-m", "bluerov_cli", "--version"], capture_output=True,
                          text=True, check=True)
    assert done.stdout.startswith("bluerov ")


def test_the_figures_process_is_forked_before_the_run_loads_pandas_and_the_numerics(tmp_path):
    """``bluerov run`` forks its figures' process first, so that matplotlib's import overlaps
    the case's: nothing on the way there (the command line, the error handling, the pool)
    loads pandas, numba or the studies."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from bluerov_cli import cli, processes\n"
            "fork = processes.forked_pool\n"
            "def forked_pool(*args, **options):\n"
            "    print(sorted({'pandas', 'numba', 'bluerov_cli.studies.run'} & set(sys.modules)))\n"
            "    return fork(*args, **options)\n"
            "processes.forked_pool = forked_pool\n"
            "cli.app(sys.argv[1:])\n")
    done = subprocess.run([sys.executable, "-c", code, "run", str(BASE), "--out",
                           str(tmp_path / "run"), "--duration", "5", "--quiet"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
    assert (tmp_path / "run" / "plots" / "positions.png").is_file()


def test_a_run_loads_no_pandas(tmp_path):
    """A run writes its CSV tables without pandas (:mod:`bluerov_cli.columns`), and prints
    its metrics without it; the tables are pandas' text of the frames the API gives."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from bluerov_cli import cli\n"
            "try:\n"
            "    cli.app(sys.argv[1:])\n"
            "except SystemExit as exit:\n"
            "    print(exit.code, 'pandas' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code, "run", str(BASE), "--out",
                           str(tmp_path / "run"), "--duration", "30"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "0 False"
    assert "median over 1 sample(s)" in done.stdout
    result = RunStudy(with_options(load_case(BASE), duration_s=30.0)).run()
    frames = {"metrics": result.metrics, "timeseries": result.timeseries, "gains": result.gains}
    for name, frame in frames.items():
        text = frame.to_csv(index=False, float_format=CSV_FLOAT_FORMAT, lineterminator="\n")
        assert (tmp_path / "run" / f"{name}.csv").read_text() == text


def test_table_headers_keep_their_units_and_nothing_is_cut(tmp_path):
    """The run's table at CliRunner's 80 columns: the units in brackets are text, not rich
    markup, and a header too wide for its column wraps instead of ending in an ellipsis."""
    result = invoke("run", BASE, "--out", tmp_path / "out", "--duration", 20)
    assert result.exit_code == 0, result.output
    header = result.output.split("┡")[0]
    assert "[s]" in header and "[%]" in header
    assert "…" not in result.output


def _draw_share(folder, function, arguments):
    """A stand-in for ``draw_figures``: writes the share's name; ``fail`` the shares that
    raise."""
    k, n = arguments["share"]
    if k in arguments["fail"]:
        raise ValueError(f"share {k} of {n} failed")
    path = Path(folder) / f"{function}-{k}-of-{n}"
    path.write_text(str(os.getpid()))
    return [path]


@pytest.mark.skipif(not hasattr(os, "fork"), reason="figures drawn in two processes need fork")
def test_the_figures_process_draws_half_in_a_fork_of_itself(tmp_path):
    (first,), (second,) = console._draw_halves(_draw_share, tmp_path, "figures", {"fail": ()})
    assert [first.name, second.name] == ["figures-0-of-2", "figures-1-of-2"]
    here, fork = (int(path.read_text()) for path in (first, second))
    assert here == os.getpid() and fork != here


@pytest.mark.skipif(not hasattr(os, "fork"), reason="figures drawn in two processes need fork")
@pytest.mark.parametrize("fail", [(0,), (1,)])
def test_an_error_in_either_half_of_the_figures_is_raised(tmp_path, fail):
    with pytest.raises(ValueError, match=f"share {fail[0]} of 2 failed"):
        console._draw_halves(_draw_share, tmp_path, "figures", {"fail": fail})
    assert not any(path.name.endswith(f"{fail[0]}-of-2") for path in tmp_path.iterdir())


def _fail_once_the_fork_draws(folder, function, arguments):
    """A stand-in for ``draw_figures``: the fork's share notes its process and waits; this
    process's share fails once it is noted."""
    noted = Path(folder) / "fork.pid"
    if arguments["share"][0] == 1:
        noted.write_text(str(os.getpid()))
        time.sleep(20)
        (Path(folder) / "fork.done").touch()
        return []
    while not noted.is_file() or not noted.read_text():
        time.sleep(0.01)
    raise ValueError("this share failed")


@pytest.mark.skipif(not hasattr(os, "fork"), reason="figures drawn in two processes need fork")
def test_a_failed_share_here_ends_the_fork_at_once(tmp_path):
    with pytest.raises(ValueError, match="this share failed"):
        console._draw_halves(_fail_once_the_fork_draws, tmp_path, "figures", {})
    fork = int((tmp_path / "fork.pid").read_text())
    with pytest.raises(ProcessLookupError):  # killed and reaped, not left sleeping
        os.kill(fork, 0)
    assert not (tmp_path / "fork.done").exists()  # not waited for


@pytest.mark.skipif(not hasattr(os, "fork"), reason="figures drawn in two processes need fork")
def test_an_error_of_the_fork_that_needs_its_arguments_comes_back_whole(tmp_path):
    from bluerov_cli.errors import ConfigError

    def draw(folder, function, arguments):
        if arguments["share"][0] == 1:
            raise ConfigError("figures.toml", "a.b", "bad")
        return []

    with pytest.raises(ConfigError, match="figures.toml: a.b: bad") as raised:
        console._draw_halves(draw, tmp_path, "figures", {})
    assert (raised.value.path, raised.value.key) == ("figures.toml", "a.b")


@pytest.mark.skipif(not hasattr(os, "fork"), reason="figures drawn in two processes need fork")
def test_an_interrupt_ends_the_fork_instead_of_raising_into_the_command(tmp_path):
    """The fork draws with the system's handlers of Ctrl-C and SIGTERM (they end it: the
    command's would raise into the command's clean-up there), and neither process is left with
    them blocked (they wait only while the fork is made)."""
    import signal

    def draw(folder, function, arguments):
        return (signal.getsignal(signal.SIGINT) is signal.SIG_DFL,
                signal.getsignal(signal.SIGTERM) is signal.SIG_DFL,
                signal.pthread_sigmask(signal.SIG_BLOCK, []))

    here, fork = console._draw_halves(draw, tmp_path, "figures", {})
    assert fork[:2] == (True, True) and here[0] is False  # pytest's process keeps Python's
    assert not {signal.SIGINT, signal.SIGTERM} & (set(here[2]) | set(fork[2]))


def test_the_entry_point_leaves_its_objects_to_the_system_at_exit(monkeypatch):
    import gc

    from bluerov_cli import cli

    monkeypatch.setattr(cli, "app", lambda: None)
    monkeypatch.setattr(cli.signal, "signal", lambda *args: None)  # not this process's SIGTERM
    assert gc.get_freeze_count() == 0
    thresholds = gc.get_threshold()
    try:
        cli.main()
        assert gc.get_freeze_count() > 0  # the interpreter's last collection skips them
        assert gc.get_threshold() == cli.COLLECTOR_THRESHOLDS
    finally:
        gc.unfreeze()
        gc.set_threshold(*thresholds)


@pytest.mark.skipif(not hasattr(os, "fork"), reason="the figures' process needs fork")
def test_the_figures_process_leaves_the_collector_as_it_was(tmp_path):
    import gc

    with console.plot_worker() as submit:
        assert submit(_draw_share, tmp_path, "figures", {"fail": ()}).result()
        assert gc.get_freeze_count() > 0  # while the figures are drawn
    assert gc.get_freeze_count() == 0
