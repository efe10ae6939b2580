"""Never lose a user's file: --force and --resume touch only what bluerov wrote, a killed
replacement leaves the old or the new results whole, no child outlives the command, and bad
input is refused before any work (issue 18)."""

import functools
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import tomllib
from pathlib import Path

import pytest
import tomli_w
from conftest import ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from bluerov_cli import plots, results
from bluerov_cli.cli import app
from bluerov_cli.errors import ConfigError
from bluerov_cli.studies import run as run_study
from bluerov_cli.studies import sweep as sweep_study

assert plots  # imported here once: the figures' processes forked from this one have it
runner = CliRunner()
BASE = ROOT / "configs" / "cases" / "1-30-0.1-fx-lv1.toml"
SWEEP = """
name = "tiny"
cases = ["{case}"]
samples = 2
seed = 3
timeseries = "first-sample"
duration_s = 2.0
"""


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


def run_short(out, *extra):
    return invoke("run", BASE, "--out", out, "--duration", 5, "--quiet", *extra)


@pytest.fixture
def sweep_file(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(SWEEP.format(case=BASE.as_posix()))
    return path


def whole(folder: Path) -> dict[str, str]:
    """The folder's files and checksums, asserted to be exactly those its marker lists."""
    written = results.written_files(folder)
    assert written is not None, f"{folder}: no marker"
    assert results.folder_checksums(folder) == written, f"{folder}: not whole"
    return written


def tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


# --force and --resume: only bluerov's own files ------------------------------------------

def test_force_refuses_a_results_folder_with_a_file_added_and_keeps_it(tmp_path):
    out = tmp_path / "res"
    assert run_short(out).exit_code == 0
    (out / "notes.txt").write_text("n\n")
    (out / "plots" / "mine").mkdir()
    forced = run_short(out, "--force")
    assert forced.exit_code == 2
    assert "notes.txt" in forced.output and "plots/mine/" in forced.output
    assert len(forced.output.strip().splitlines()) == 1
    assert (out / "notes.txt").read_text() == "n\n"
    assert (out / "plots" / "mine").is_dir()


def test_force_refuses_a_results_file_changed_since_written(tmp_path):
    out = tmp_path / "res"
    assert run_short(out).exit_code == 0
    (out / "metrics.csv").write_text("my edits\n")
    forced = run_short(out, "--force")
    assert forced.exit_code == 2 and "metrics.csv" in forced.output
    assert (out / "metrics.csv").read_text() == "my edits\n"


def test_force_refuses_any_folder_with_a_manifest_it_did_not_make(tmp_path):
    folder = tmp_path / "f"
    (folder / "src").mkdir(parents=True)
    (folder / "manifest.toml").write_text("x=1\n")
    (folder / "src" / "main.c").write_text("c\n")
    forced = run_short(folder, "--force")
    assert forced.exit_code == 2
    assert "not a bluerov results folder" in forced.output and "src/" in forced.output
    assert (folder / "src" / "main.c").read_text() == "c\n"


@pytest.mark.parametrize("outside", ["../thesis.txt", "ABSOLUTE"])
def test_force_never_deletes_a_file_a_marker_names_outside_its_folder(tmp_path, outside):
    """A marker edited, or copied from elsewhere, to list a path outside its folder is not
    bluerov's: the folder is refused and the file named stays."""
    out, thesis = tmp_path / "res", tmp_path / "thesis.txt"
    assert run_short(out).exit_code == 0
    thesis.write_text("my thesis\n")
    name = str(thesis) if outside == "ABSOLUTE" else outside
    with (out / results.MARKER).open("a") as marker:
        marker.write(f'\n[[files]]\npath = "{name}"\nsha256 = "{"0" * 64}"\n')
    forced = run_short(out, "--force")
    assert forced.exit_code == 2
    assert f"its {results.MARKER} is not one bluerov wrote" in forced.output
    assert thesis.read_text() == "my thesis\n"
    assert results.written_files(out) is None


@pytest.mark.parametrize("name", ["./x.csv", "a/../x.csv", "a\\x.csv", "", "a//x.csv", "/x.csv"])
def test_a_marker_naming_a_path_bluerov_never_writes_is_not_trusted(tmp_path, name):
    (tmp_path / results.MARKER).write_text(tomli_w.dumps(
        {"files": [{"path": "metrics.csv", "sha256": "0" * 64}, {"path": name, "sha256": "0"}]}))
    assert results.written_files(tmp_path) is None
    (tmp_path / results.MARKER).write_text(tomli_w.dumps(
        {"files": [{"path": "plots/x.png", "sha256": "0" * 64}]}))
    assert results.written_files(tmp_path) == {"plots/x.png": "0" * 64}


def test_removing_written_files_never_follows_a_link_out_of_the_folder(tmp_path):
    """remove_written deletes a listed file only where it lies inside the folder, not through
    a folder that links elsewhere (the marker's path itself is inside)."""
    elsewhere, folder = tmp_path / "elsewhere", tmp_path / "res"
    elsewhere.mkdir()
    (elsewhere / "data.csv").write_text("keep\n")
    folder.mkdir()
    (folder / "link").symlink_to(elsewhere)
    (folder / "own.csv").write_text("own\n")
    entries = [{"path": name, "sha256": "0" * 64} for name in ("link/data.csv", "own.csv")]
    (folder / results.MARKER).write_text(tomli_w.dumps({"files": entries}))
    results.remove_written(folder)
    assert (elsewhere / "data.csv").read_text() == "keep\n"
    assert not (folder / "own.csv").exists()


def test_force_refuses_a_folder_without_a_marker_reading_nothing_in_it(tmp_path, monkeypatch):
    """No file of a folder without the marker is read (it may be a disk image, or /): the
    refusal lists what it holds at its top."""
    folder = tmp_path / "big"
    (folder / "deep").mkdir(parents=True)
    (folder / "disk.img").write_bytes(b"x" * 1000)
    (folder / "deep" / "more.img").write_bytes(b"y")

    def no_reading(path):
        raise AssertionError(f"{path} read")

    monkeypatch.setattr(results, "_sha256", no_reading)
    forced = run_short(folder, "--force")
    assert forced.exit_code == 2, forced.output
    assert "no .bluerov-results" in forced.output
    assert "deep/" in forced.output and "disk.img" in forced.output
    assert "more.img" not in forced.output


def test_out_that_is_a_file_is_named_so_with_or_without_force(tmp_path):
    mine = tmp_path / "f"
    mine.write_text("mine\n")
    for extra in ((), ("--force",)):
        refused = run_short(mine, *extra)
        assert refused.exit_code == 2 and "exists and is not a folder" in refused.output
    assert mine.read_text() == "mine\n"


def test_a_link_to_nowhere_on_the_way_to_out_is_refused_before_any_work(tmp_path):
    (tmp_path / "results").symlink_to(tmp_path / "nowhere")
    refused = run_short(tmp_path / "results" / "run")
    assert refused.exit_code == 2
    assert "cannot be written" in refused.output and "not a folder" in refused.output
    assert not (tmp_path / "nowhere").exists()


def test_force_replaces_its_own_results_and_leaves_user_folders_beside(tmp_path):
    out = tmp_path / "res"
    aside = tmp_path / ".res.old"  # a user's folder with the name an older bluerov used
    aside.mkdir()
    (aside / "keep").write_text("k")
    assert run_short(out).exit_code == 0
    before = whole(out)
    assert run_short(out, "--force", "--seed", 4).exit_code == 0
    after = whole(out)
    assert after["metrics.csv"] != before["metrics.csv"]
    assert (aside / "keep").read_text() == "k"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".res.old", "res"]


def test_resume_and_force_never_delete_a_user_folder_named_like_the_work_folder(
        tmp_path, sweep_file):
    out = tmp_path / "sw"
    user = tmp_path / "sw.partial"
    user.mkdir()
    (user / "data.csv").write_text("d")
    for option in ("--resume", "--force", None):
        result = invoke("sweep", sweep_file, "--out", out, "--quiet", *([option] if option else []))
        assert result.exit_code == 2, result.output
        assert "not the work folder of a bluerov sweep" in result.output
        assert "--force" not in result.output and "--resume" not in result.output
        assert (user / "data.csv").read_text() == "d"
    assert not out.exists()


def test_symbolic_link_as_out_is_refused_before_any_work(tmp_path, sweep_file):
    target = tmp_path / "real"
    link = tmp_path / "link"
    link.symlink_to(target)  # dangling
    assert run_short(link).exit_code == 2
    target.mkdir()
    result = invoke("sweep", sweep_file, "--out", link, "--force", "--quiet")
    assert result.exit_code == 2 and "symbolic link" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real", "tiny.toml"]
    assert not any(target.iterdir())


def test_out_that_cannot_be_written_exits_2_before_the_simulation(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setattr(run_study, "simulate", None)  # any simulation would fail loudly
    result = run_short(blocker / "res")
    assert result.exit_code == 2 and "cannot be written" in result.output


# Replacement killed at every file operation --------------------------------------------

def fast_figures(folder, function, arguments):
    """Stands in for the figures (drawn by matplotlib, seconds): one small file, written as
    plots/ always is, so the replacement still moves a subfolder."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "figure.png").write_bytes(function.encode())


def killed_after(k: int, argv: list) -> int:
    """Run the command in a forked copy of this process that ends (``os._exit``, as kill -9
    would) after its k-th file operation; its exit status (results.FAULT_EXIT_CODE: killed)."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 70
        try:
            os.environ[results.FAULT_ENV] = str(k)
            results._file_ops = 0
            done = runner.invoke(app, [str(a) for a in argv])
            code = done.exit_code
            if code:
                sys.stderr.write(done.output)
        finally:
            os._exit(code)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


@pytest.mark.parametrize(("command", "exchange"), [("run", True), ("sweep", True),
                                                   ("run", False)],
                         ids=["run", "sweep", "run-two-renames"])
def test_force_killed_after_every_file_operation_keeps_old_or_new_whole(
        tmp_path, sweep_file, monkeypatch, command, exchange):
    monkeypatch.setattr(run_study, "draw_figures", fast_figures)
    monkeypatch.setattr(sweep_study, "draw_figures", fast_figures)
    if not exchange:
        monkeypatch.setattr(results, "_exchange", lambda a, b: False)
    out = tmp_path / "res"
    user = {tmp_path / ".res.old" / "keep": "k", tmp_path / "res.partial.txt": "p",
            tmp_path / ".res.x.partial" / "mine": "m"}  # named like ours, not ours
    for path, text in user.items():
        path.parent.mkdir(exist_ok=True)
        path.write_text(text)
    if command == "run":
        argv = ["run", BASE, "--out", out, "--duration", 5, "--quiet", "--force"]
        old_seed, new_seed = ["--seed", 1], ["--seed", 2]
    else:
        argv = ["sweep", sweep_file, "--out", out, "--quiet", "--force"]
        old_seed = new_seed = []
    assert invoke(*argv, *old_seed).exit_code == 0
    old = whole(out)
    pristine = tmp_path / "pristine"
    shutil.copytree(out, pristine, symlinks=True)
    outcomes = []
    for k in range(1, 200):
        status = killed_after(k, argv + new_seed)
        assert status in (0, results.FAULT_EXIT_CODE), status
        if not exchange and not out.exists():  # killed between the two renames:
            results.clean_stale(out)  # the next run puts the old results back first
            assert whole(out) == old
        now = whole(out)  # whole under the final name, whatever k
        assert now.keys() == old.keys()
        outcomes.append("old" if now == old else "new")
        for path, text in user.items():
            assert path.read_text() == text
        if status == 0:
            break
        # the next run cleans what the killed one left, then replaces the results
        if outcomes[-1] == "new":
            shutil.rmtree(out)
            shutil.copytree(pristine, out, symlinks=True)
        results.clean_stale(out)
        left = sorted(p.name for p in tmp_path.iterdir())
        assert left == sorted({".res.old", ".res.x.partial", "pristine", "res",
                               "res.partial.txt", "tiny.toml"} | ({"res.partial"}
                              if command == "sweep" and (tmp_path / "res.partial").exists()
                              else set())), (k, left)
        assert whole(out) == old
    assert outcomes[-1] == "new" and "old" in outcomes and k > 10
    assert not (tmp_path / "res.partial").exists()


# No child outlives the command ----------------------------------------------------------

def children(pid: int) -> list[int]:
    """Live processes whose parent is ``pid`` (Linux /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def start_with_children(argv: list, n_children: int) -> tuple[subprocess.Popen, list[int]]:
    process = subprocess.Popen([sys.executable, "-m", "bluerov_cli", *map(str, argv)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120  # a deadline for liveness, not a speed check
    while len(children(process.pid)) < n_children and time.monotonic() < deadline:
        assert process.poll() is None, process.stderr.read().decode()
        time.sleep(0.02)
    found = children(process.pid)
    assert len(found) >= n_children, found
    return process, found


def assert_all_end(pids: list[int]) -> None:
    deadline = time.monotonic() + 2.0
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert not [p for p in pids if alive(p)]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_plot_process_ends_with_the_run(tmp_path, sig):
    out = tmp_path / "res"
    process, pids = start_with_children(
        ["run", BASE, "--out", out, "--duration", 600, "--samples", 40, "-q"], 1)
    process.send_signal(sig)
    process.wait(timeout=60)
    assert process.returncode == (-9 if sig == signal.SIGKILL else 143)
    assert_all_end(pids)
    if sig == signal.SIGTERM:
        assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing staged is left


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal: Linux")
def test_sweep_workers_end_with_the_sweep_on_kill_9(tmp_path):
    sweep = tmp_path / "long.toml"
    sweep.write_text(SWEEP.format(case=BASE.as_posix()).replace("duration_s = 2.0",
                                                                "duration_s = 600.0"))
    process, pids = start_with_children(
        ["sweep", sweep, "--out", tmp_path / "sw", "--workers", 2, "--batch-size", 1, "-q"], 2)
    process.kill()
    process.wait(timeout=60)
    assert_all_end(pids)


def test_staging_is_removed_when_sigterm_arrives_while_writing(tmp_path):
    from bluerov_cli.errors import Terminated

    final = tmp_path / "res"
    with pytest.raises(Terminated), results.staged_folder(final) as staging:
        (staging / "metrics.csv").write_text("half")
        raise Terminated(signal.SIGTERM)
    assert list(tmp_path.iterdir()) == []


def test_a_swallowed_sigterm_still_stops_the_commit(tmp_path, monkeypatch):
    # SIGTERM's exception raised inside code that discards it (a finaliser, a catch-all): the
    # run goes on, but its results are not committed.
    from bluerov_cli import errors

    monkeypatch.setattr(errors, "_termination_signals", [])
    final = tmp_path / "res"
    with pytest.raises(errors.Terminated), results.staged_folder(final) as staging:
        (staging / "metrics.csv").write_text("whole")
        try:
            raise errors.terminate(signal.SIGTERM)
        except errors.Terminated:
            pass  # swallowed
    assert list(tmp_path.iterdir()) == []


# Bad input: exit 2, one line, nothing written ------------------------------------------

SHIPPED = {"case": "cases/1-30-0.1-fx-lv1.toml", "gains": "gains/paper-balanced.toml",
           "objective": "objectives/balanced.toml", "sweep": "sweeps/envelope.toml"}
FREE_FORM = ("description", "provenance")
"""Free text and free-form tables: anything goes there."""
WRONG_KIND = st.one_of(st.just({"bogus": 1}), st.just([{"x": 1}]),
                       st.just([[1, "a"], {"b": 2}]))


def leaves(doc, prefix=()):
    for key, value in doc.items():
        if isinstance(value, dict):
            yield from leaves(value, prefix + (key,))
        yield prefix + (key,), value


@st.composite
def malformed(draw, kind):
    """A shipped file of ``kind`` broken one way: a value of the wrong kind, a number out of
    range, an unknown key, a required key gone, nesting or sizes past any limit."""
    doc = tomllib.loads((ROOT / "configs" / SHIPPED[kind]).read_text())
    paths = sorted((p for p in leaves(doc) if p[0][0] not in FREE_FORM), key=repr)
    path, value = draw(st.sampled_from(paths))
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    how = draw(st.sampled_from(["kind", "range", "unknown", "missing", "nesting", "size"]))
    suffix = ""
    if how == "kind":
        wrong = draw(WRONG_KIND) if not isinstance(value, dict) else draw(
            st.sampled_from([3, "text", [1, 2]]))
        parent[path[-1]] = wrong
    elif how == "range" and isinstance(value, int | float) and not isinstance(value, bool):
        parent[path[-1]] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    elif how == "unknown" or how == "range":
        parent[draw(st.sampled_from(["colour", "sped_mps", "x" * 300]))] = draw(
            st.sampled_from([1, "a", [1.5]]))
    elif how == "missing":
        del doc[draw(st.sampled_from(required_keys(kind)))]
    elif how == "nesting":
        depth = draw(st.integers(1_000, 200_000))
        suffix = f"\ndeep = {'[' * depth}{']' * depth}\n"
    else:
        n = draw(st.integers(10**9, 10**15))
        target = {"case": ("simulation", "samples"), "sweep": ("samples",),
                  "objective": ("grid", "bandwidth_rad_s"), "gains": ("surge", "n")}[kind]
        holder = doc
        for key in target[:-1]:
            holder = holder[key]
        holder[target[-1]] = ([0.3, 3.0, n] if kind == "objective"
                              else -n if kind == "gains" else n)
    return tomli_w.dumps(doc) + suffix


@functools.cache
def required_keys(kind: str) -> list[str]:
    """The top-level keys of the shipped file of ``kind`` whose absence the loader refuses
    (found by trying: the others have defaults)."""
    from bluerov_cli import config

    root = Path(tempfile.mkdtemp())
    shutil.copytree(ROOT / "configs", root / "configs")
    shipped = root / "configs" / SHIPPED[kind]
    doc = tomllib.loads(shipped.read_text())
    required = []
    for key in doc:
        trial = shipped.with_name("trial.toml")
        trial.write_text(tomli_w.dumps({k: v for k, v in doc.items() if k != key}))
        try:
            getattr(config, f"load_{kind}")(trial)
        except ConfigError:
            required.append(key)
    shutil.rmtree(root)
    assert required, kind
    return sorted(required)


@pytest.fixture(scope="module")
def playground(tmp_path_factory):
    """A copy of configs/ to write broken files into (their relative paths still resolve)."""
    root = tmp_path_factory.mktemp("bad")
    shutil.copytree(ROOT / "configs", root / "configs")
    return root


TRIED = {"count": 0}


def command_for(kind, path, out):
    return {"case": ["run", path], "gains": ["run", BASE, "--gains", path],
            "objective": ["tune", "--objective", path, "--no-verify"],
            "sweep": ["sweep", path]}[kind] + ["--out", out]


@pytest.mark.parametrize("kind", list(SHIPPED))
@settings(max_examples=25, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture,
                                 HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_malformed_files_exit_2_with_one_line_and_write_nothing(playground, kind, data):
    text = data.draw(malformed(kind))
    folder = playground / "configs" / Path(SHIPPED[kind]).parent
    path = folder / f"bad-{kind}.toml"
    path.write_text(text)
    before = sorted(p.name for p in playground.rglob("*"))
    out = playground / f"out-{TRIED['count']}"
    result = invoke(*command_for(kind, path, out))
    TRIED["count"] += 1
    assert result.exit_code == 2, (text[:400], result.output)
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    assert "Traceback" not in result.output
    assert sorted(p.name for p in playground.rglob("*")) == before
    assert not out.exists()


def test_absurd_gains_mark_their_grid_point_and_the_sweep_finishes(tmp_path):
    huge = tmp_path / "huge.toml"
    huge.write_text((ROOT / "configs" / "gains" / "paper-balanced.toml").read_text()
                    .replace("kd = 21.157", "kd = 1e308").replace('"paper-balanced"', '"huge"'))
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP.format(case=BASE.as_posix()).replace("samples = 2", "samples = 1")
                     + f'[grid]\ngains = ["{huge.as_posix()}", '
                     f'"{(ROOT / "configs" / "gains" / "paper-balanced.toml").as_posix()}"]\n')
    result = invoke("sweep", sweep, "--out", tmp_path / "out", "--quiet")
    assert result.exit_code == 1  # some scenarios diverged
    assert "Traceback" not in result.output and "RuntimeWarning" not in result.output
    import pandas as pd

    metrics = pd.read_csv(tmp_path / "out" / "metrics.csv")
    by_gains = metrics.groupby("gains")["status"].agg(set).to_dict()
    assert by_gains["paper-balanced"] == {"ok"}
    assert by_gains["huge"] <= {"diverged"} or all(s.startswith("not analysable")
                                                   for s in by_gains["huge"])
    assert metrics[metrics.gains == "huge"]["linear_phase_margin_deg"].isna().all()


def test_absurd_gains_in_tune_evaluate_are_one_line(tmp_path):
    huge = tmp_path / "huge.toml"
    huge.write_text((ROOT / "configs" / "gains" / "paper-balanced.toml").read_text()
                    .replace("kd = 21.157", "kd = 1e308"))
    result = invoke("tune", "--evaluate", huge, "--out", tmp_path / "ev", "--quiet")
    assert result.exit_code == 2  # bad input, refused before any work, naming file and axis
    assert result.output.replace("\n", "") == (
        f"error: {huge}: surge: the controller's transfer function has non-finite "
        "coefficients (a gain too large to analyse)")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["huge.toml"]


def test_two_cases_of_one_name_are_refused_naming_both_files(tmp_path):
    twin = tmp_path / "twin.toml"
    twin.write_text(BASE.read_text().replace('"../', f'"{BASE.parent.parent.as_posix()}/'))
    sweep = tmp_path / "s.toml"
    sweep.write_text(SWEEP.format(case=BASE.as_posix()).replace(
        f'cases = ["{BASE.as_posix()}"]', f'cases = ["{BASE.as_posix()}", "{twin.as_posix()}"]'))
    result = invoke("sweep", sweep, "--out", tmp_path / "out")
    assert result.exit_code == 2
    assert str(twin) in result.output and str(BASE) in result.output.replace("\n", "")


def test_bracketed_paths_are_shown_as_typed(tmp_path):
    result = invoke("run", tmp_path / "[red]x.toml")
    assert result.exit_code == 2 and "[red]x.toml" in result.output


def test_byte_order_mark_is_named(tmp_path):
    case = tmp_path / "bom.toml"
    case.write_bytes(b"\xef\xbb\xbf" + BASE.read_bytes())
    result = invoke("validate", case)
    assert result.exit_code == 2 and "byte-order mark" in result.output


def test_size_limits_are_checked_before_any_work(tmp_path, sweep_file):
    result = run_short(tmp_path / "r", "--samples", 10**6)
    assert result.exit_code == 2 and "--no-limits" in result.output
    grid = sweep_file.read_text() + "[grid]\ncv = [" + ", ".join(
        f"{k / 10_000:g}" for k in range(1000)) + "]\n"  # 1,000 points (each once)
    sweep_file.write_text(grid.replace("samples = 2", "samples = 100000"))
    result = invoke("sweep", sweep_file, "--out", tmp_path / "s")
    assert result.exit_code == 2 and "--no-limits" in result.output
    assert len(result.output.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tiny.toml"]


def test_a_step_of_almost_nothing_is_refused_in_one_short_line(tmp_path):
    result = run_short(tmp_path / "r", "--dt", 1e-300)
    assert result.exit_code == 2, result.output
    assert "1 scenarios × 5e+300 steps = 5e+300 (limit 1e+10)" in result.output.replace(
        "\n", "")
    assert len(result.output) < 200 and not (tmp_path / "r").exists()


def test_workers_are_capped_at_the_chunks_and_the_cpus(monkeypatch):
    from bluerov_cli import sweep

    class Asked(Exception):
        pass

    asked = []

    def pool(n, **options):
        asked.append(n)
        raise Asked

    monkeypatch.setattr(sweep, "forked_pool", pool)
    with pytest.raises(Asked):
        sweep._run_pool(1000, {0: [], 1: [], 2: []}, None)
    assert asked == [min(3, sweep.available_cpus())]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="RLIMIT_FSIZE")
def test_file_too_large_names_the_file_and_keeps_old_results(tmp_path):
    import resource

    out = tmp_path / "res"
    assert run_short(out).exit_code == 0
    old = whole(out)

    def small_files():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    status, output = in_fork(["run", BASE, "--out", out, "--duration", 5, "-q", "--force"],
                             small_files)
    assert status == 1
    assert "timeseries.csv" in output and "File too large" in output
    assert len(output.strip().splitlines()) == 1
    assert whole(out) == old
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def in_fork(argv: list, prepare) -> tuple[int, str]:
    """Run the command in a forked copy of this process after ``prepare()``; its exit status
    and output."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        code = 70
        try:
            os.close(read)
            prepare()
            done = runner.invoke(app, [str(a) for a in argv])
            code = done.exit_code
            os.write(write, done.output.encode())
        finally:
            os._exit(code)
    os.close(write)
    with os.fdopen(read) as pipe:
        output = pipe.read()
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status), output
