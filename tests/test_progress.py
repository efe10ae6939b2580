"""Progress reports: the bar's rate and times (:class:`bluerov_cli.console.Pace`), and sweeps
that report within their chunks, in this process, from worker processes and from Dask
workers."""

import multiprocessing
import shutil
import threading

import pytest
from conftest import ROOT
from rich.progress import Progress

from bluerov_cli import config
from bluerov_cli import sweep as chunks
from bluerov_cli.console import Pace, _PaceColumn
from bluerov_cli.studies.sweep import SweepStudy


def test_no_rate_until_a_report_has_moved_on():
    pace = Pace()
    assert pace.rate() is None and pace.remaining(0.0) is None
    pace.report(0, 100, now=10.0)
    assert pace.rate() is None and pace.remaining(11.0) is None
    pace.report(0, 100, now=12.0)  # time passed, nothing done: still no rate, not "0/s"
    assert pace.rate() is None


def test_rate_and_time_left_count_from_the_first_report():
    pace = Pace()
    pace.report(50, 100, now=0.0)  # e.g. the chunks a resumed sweep had finished
    pace.report(60, 100, now=2.0)
    assert pace.rate() == 5.0  # (60 - 50) / 2, not 60 / 2
    assert pace.remaining(2.0) == 8.0  # 40 left at 5 per second
    assert pace.remaining(3.0) == 7.0  # counting down between reports
    assert pace.remaining(100.0) == 0.0


def render(pace: Pace, unit: str = "scenarios") -> str:
    with Progress(disable=True) as progress:
        task_id = progress.add_task("x", total=100, pace=pace)
        return _PaceColumn(unit).render(progress.tasks[task_id]).plain


def test_the_bar_says_elapsed_then_left_and_no_zero_rate():
    pace = Pace()
    pace.report(0, 100, now=0.0)
    text = render(pace)
    assert text.startswith("– scenarios/s · elapsed 0:00:00 · ")
    assert text.endswith("– left")
    assert "0 scenarios/s" not in text


def test_the_bar_shows_the_measured_rate():
    pace = Pace()
    pace.report(0, 10_000, now=0.0)
    pace.report(2_500, 10_000, now=2.0)
    text = render(pace)
    assert text.startswith("1,250 scenarios/s · elapsed ")
    assert text.endswith(" left") and "– left" not in text


@pytest.fixture(scope="module")
def items(tmp_path_factory):
    configs = tmp_path_factory.mktemp("progress") / "configs"
    shutil.copytree(ROOT / "configs", configs)
    path = configs / "small.toml"
    path.write_text('name = "small"\ncases = ["cases/1-30-0.1-fx-lv1.toml"]\nsamples = 3\n'
                    "duration_s = 4.0\n")
    return SweepStudy(config.load_sweep(path), configs / "unused").items()


def test_a_chunk_reports_its_scenarios_as_its_steps_go(items, tmp_path):
    reports = []
    ran = chunks.run_chunks(items, tmp_path / "work", batch_size=len(items),
                            progress=lambda done, total: reports.append((done, total)))
    assert ran.n_chunks == 1
    done = [d for d, _ in reports]
    assert {t for _, t in reports} == {len(items)}
    assert done[0] == 0 and done[-1] == len(items)
    assert any(0 < d < len(items) for d in done)  # within the one chunk
    assert done == sorted(done)  # never backwards


def test_a_chunk_in_a_worker_writes_its_progress_where_the_parent_reads_it(items):
    shared = multiprocessing.RawArray("d", 2)
    chunks._share_chunk_progress(shared)
    try:
        chunks._run_chunk_sharing_progress(1, items)
    finally:
        chunks._share_chunk_progress(None)
    assert list(shared) == [0.0, len(items)]


def chunks_seen_halfway(monkeypatch, seen):
    """Fake chunks of four scenarios (chunk ``i``'s items all ``i``) that report half their
    scenarios done, then wait until the parent has been told so: ``seen[i]`` (an event), set by
    the returned ``report`` when chunk ``i`` reports 2. Returns ``(store, report, stored,
    reported)``: the callbacks for the runner and what they collect."""
    def run_chunk(items, progress=None):
        chunk = items[0]
        progress(len(items) / 2)
        assert seen[chunk].wait(timeout=120), "the parent never saw the chunk's progress"
        return f"metrics {chunk}", None

    monkeypatch.setattr(chunks, "run_chunk", run_chunk)
    reported, stored = [], {}

    def report(i, done):
        reported.append((i, done))
        if done == 2.0:
            seen[i].set()

    return (lambda i, result: stored.update({i: result})), report, stored, reported


@pytest.mark.skipif("fork" not in multiprocessing.get_all_start_methods(), reason="fork")
def test_the_pool_reports_chunks_still_running(monkeypatch):
    """Each fake chunk reports half its scenarios, then waits until the parent has been told
    so (no timing involved: it would wait forever otherwise, and fail at the timeout)."""
    context = multiprocessing.get_context("fork")
    store, report, stored, reported = chunks_seen_halfway(
        monkeypatch, {i: context.Event() for i in range(2)})
    chunks._run_pool(2, {0: [0] * 4, 1: [1] * 4}, store, report)
    assert stored == {0: ("metrics 0", None), 1: ("metrics 1", None)}
    assert {(0, 2.0), (1, 2.0)} <= set(reported)


def test_the_nonlinear_selection_reports_within_its_chunks(items):
    from bluerov_cli.selection import run_experiment

    reports = []
    scenarios = [item.scenario for item in items]
    run_experiment(scenarios, batch_size=len(scenarios),
                   progress=lambda done, total: reports.append((done, total)))
    done = [d for d, _ in reports]
    assert any(0 < d < len(scenarios) for d in done)
    assert done == sorted(done) and done[-1] == len(scenarios)


def test_dask_reports_chunks_still_running(monkeypatch):
    """As on the local pool: each fake chunk, on an in-process Dask worker, reports half its
    scenarios as a worker event, then waits until the parent has been told so (it would wait
    forever otherwise, and fail at the timeout: no timing involved)."""
    distributed = pytest.importorskip("dask.distributed")
    store, report, stored, reported = chunks_seen_halfway(
        monkeypatch, {i: threading.Event() for i in range(2)})
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        chunks._run_dask(client, {0: [0] * 4, 1: [1] * 4}, store, report)
    assert stored == {0: ("metrics 0", None), 1: ("metrics 1", None)}
    assert {(0, 2.0), (1, 2.0)} <= set(reported)
    assert all(done <= 4 for _, done in reported)


def test_a_dask_sweep_reports_within_its_chunk(items, tmp_path):
    """The real chunk on a Dask worker process sends its events through a scheduler: the
    reports never go backwards, end at every scenario, and the values are those without Dask
    (how far into the chunk the first event is seen depends on timing: the fake chunks above
    show that it is)."""
    distributed = pytest.importorskip("dask.distributed")
    reports = []
    local = chunks.run_chunks(items, tmp_path / "local", batch_size=len(items))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        ran = chunks.run_chunks(items, tmp_path / "dask", batch_size=len(items), client=client,
                                progress=lambda done, total: reports.append(done))
    assert ran.metrics_csv == local.metrics_csv
    assert reports[0] == 0 and reports[-1] == len(items)
    assert reports == sorted(reports)


@pytest.mark.parametrize("width", [80, 100, 160])
def test_the_bar_stays_on_one_line_with_its_bar_and_whole_times(width):
    """rich would wrap the times onto a second line at 80 columns, or take the whole bar away:
    the bar narrows, then the description is cut, and the times stay whole."""
    from rich.console import Console

    from bluerov_cli.console import BAR_WIDTHS, progress_columns

    description = "envelope: 4368 scenarios"
    pace = Pace()
    pace.report(0, 4368, now=0.0)
    pace.report(4368, 4368, now=1.0)
    with Progress(*progress_columns(description, "scenarios", width), disable=True) as progress:
        task = progress.add_task(description, total=4368, completed=4368, pace=pace)
        progress.tasks[task].start_time = progress.get_time() - 13.0
        screen = Console(width=width, record=True, color_system=None)
        screen.print(progress.make_tasks_table(progress.tasks))
    lines = screen.export_text().rstrip("\n").splitlines()
    assert len(lines) == 1, lines
    line = lines[0]
    assert len(line) <= width
    assert line.count("━") >= BAR_WIDTHS[0]  # the whole bar, done
    assert "100% 4,368 scenarios/s · elapsed 0:00:13 · 0:00:00 left" in line
    assert (description in line) == (width >= 100)
