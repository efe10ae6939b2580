"""The command line's surface: ``--help`` of every command (choices, defaults, flags), shell
completion, errors named by their option, an unreachable Dask scheduler, the ``--resume`` line
of a sweep cut short, and the misses column of ``tune --evaluate``."""

import io
import re
import shlex
import socket
from enum import Enum

import pytest
import typer.main
from rich.console import Console
from test_sweep import small_sweep
from typer.testing import CliRunner

from bluerov_cli import AXES, console, shipped
from bluerov_cli import sweep as chunks
from bluerov_cli.cli import SHIPPED_OBJECTIVES, Axis, app
from bluerov_cli.linearize import LINEARISATIONS

runner = CliRunner()
WIDE = {"COLUMNS": "250", "TERMINAL_WIDTH": "250"}
"""A terminal wide enough that no option's row of ``--help`` wraps its first line."""


def invoke(*args, **kwargs):
    return runner.invoke(app, [str(a) for a in args], **kwargs)


OPTION_ROW = re.compile(r"^│ (?:\* *| {0,7})(--[\w-]+)")


def option_rows(help_text: str) -> dict[str, str]:
    """``{--long-name: its rows}`` of the options panels of a rendered ``--help``."""
    rows: dict[str, str] = {}
    current = None
    for line in help_text.splitlines():
        start = OPTION_ROW.match(line)  # a row's first line; help text starts further right
        if start:
            current = start.group(1)
            rows[current] = line
        elif line.startswith("╰"):
            current = None
        elif current is not None:
            rows[current] += "\n" + line
    return rows


COMMANDS = sorted(typer.main.get_command(app).commands)


def test_usage_errors_are_one_line():
    for args in (["sensitivity", "--axis", "heave"], ["tune", "--statistic", "p50"],
                 ["run", "--bogus"], ["sweep"]):
        result = invoke(*args)
        assert result.exit_code == 2, args
        assert len(result.output.strip().splitlines()) == 1, result.output
        assert result.output.startswith("error: "), result.output


def test_ctrl_c_of_any_command_exits_130_with_one_line(monkeypatch):
    from bluerov_cli import shipped as configs

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(configs, "copy_configs", interrupted)
    result = invoke("init", "somewhere")
    assert result.exit_code == 130
    assert result.output.strip() == "interrupted"


def test_the_commands_are_walked():
    assert {"run", "tune", "sensitivity", "sweep", "report", "export"} <= set(COMMANDS)


@pytest.mark.parametrize("name", COMMANDS)
def test_help_lists_every_options_choices_and_default(name):
    group = typer.main.get_command(app)
    command = group.commands[name]
    result = invoke(name, "--help", env=WIDE)
    assert result.exit_code == 0, result.output
    assert "<bool>" not in result.output  # flags take no value
    assert "<str>" not in result.output  # a free text says what it is (<ADDRESS>, <FILE>)
    rows = option_rows(result.output)
    for param in command.params:
        if param.param_type_name != "option" or param.hidden:
            continue
        long = max(param.opts, key=len)
        row = rows[long]
        if param.is_flag:
            continue
        for choice in param.type_descriptor.choices or ():
            shown = choice.value if isinstance(choice, Enum) else choice
            assert shown in row, (name, long, shown)
        if not param.required:
            assert "[default:" in row, (name, long, row)


def test_string_options_list_their_choices():
    tune = option_rows(invoke("tune", "--help", env=WIDE).output)
    for reading in LINEARISATIONS:
        assert reading in tune["--linearisation"]
    shipped_names = sorted(p.stem for p in (shipped.CONFIGS / "objectives").glob("*.toml"))
    assert sorted(SHIPPED_OBJECTIVES) == shipped_names
    for objective in shipped_names:
        assert objective in tune["--objective"]
    assert [a.value for a in Axis] == [*AXES, "all"]
    sensitivity = option_rows(invoke("sensitivity", "--help", env=WIDE).output)
    assert "all" in sensitivity["--linearisation"]


def test_run_options_show_their_defaults():
    rows = option_rows(invoke("run", "--help", env=WIDE).output)
    for option in ("--samples", "--seed", "--dt", "--duration"):
        assert "[default: the case's]" in rows[option], option


def test_shell_completion_is_on():
    result = invoke("--help", env=WIDE)
    assert "--install-completion" in result.output and "--show-completion" in result.output
    assert "<bool>" not in result.output


@pytest.mark.parametrize("option, value, also", [
    ("--dt", -1, "must be positive"),
    ("--dt", 0.03, "record_interval_s"),
    ("--duration", 0.05, "two record intervals"),
])
def test_a_bad_option_is_named_exit_2_nothing_written(tmp_path, option, value, also):
    out = tmp_path / "res"
    result = invoke("run", shipped.DEFAULT_CASE, option, value, "--out", out, "-q")
    assert result.exit_code == 2, result.output
    assert f"{option}:" in result.output and also in result.output
    assert "simulation.dt_s" not in result.output and "simulation.duration_s" not in result.output
    assert list(tmp_path.iterdir()) == []


def test_a_bad_linearisation_is_refused_before_any_work(tmp_path):
    result = invoke("sensitivity", "--linearisation", "snapshot:soon", "--out", tmp_path / "s")
    assert result.exit_code == 2
    assert "--linearisation" in result.output
    assert list(tmp_path.iterdir()) == []


def free_port() -> int:
    """A TCP port of this machine that nothing listens on (bound, then released)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def configs(tmp_path):
    import shutil

    from conftest import ROOT

    shutil.copytree(ROOT / "configs", tmp_path / "configs")
    return tmp_path / "configs"


def test_an_unreachable_scheduler_exits_2_and_leaves_nothing(configs, tmp_path):
    pytest.importorskip("dask.distributed")
    sweep = small_sweep(configs)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    out = tmp_path / "res"
    result = invoke("sweep", sweep, "--out", out, "--scheduler", f"tcp://127.0.0.1:{free_port()}",
                    "--scheduler-timeout", 1, "-q")
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0], result.output
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


@pytest.mark.parametrize("reply", [None, b"HTTP/1.1 400 Bad Request\r\n\r\n"],
                         ids=["silent", "not-dask"])
def test_a_listener_that_is_no_scheduler_exits_2_and_leaves_nothing(configs, tmp_path, reply):
    """Something listens on the port but is no Dask scheduler: one that accepts and says
    nothing (Client's timeout covers only the connection), or one that answers junk. Either
    way: exit 2, one line naming --scheduler, nothing written."""
    import socket
    import threading

    pytest.importorskip("dask.distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    accepted = []

    def serve():
        while True:
            try:
                connection, _ = server.accept()
            except OSError:
                return
            accepted.append(connection)
            if reply is not None:
                connection.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    sweep = small_sweep(configs)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    try:
        result = invoke("sweep", sweep, "--out", tmp_path / "res", "--scheduler",
                        f"tcp://127.0.0.1:{server.getsockname()[1]}", "--scheduler-timeout", 1,
                        "-q")
    finally:
        server.close()
        for connection in accepted:
            connection.close()
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0], result.output
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before


def test_a_scheduler_that_is_no_address_exits_2(configs, tmp_path):
    pytest.importorskip("dask.distributed")
    result = invoke("sweep", small_sweep(configs), "--out", tmp_path / "res", "--scheduler",
                    "nowhere", "-q")
    assert result.exit_code == 2 and "--scheduler" in result.output
    assert not (tmp_path / "res.partial").exists()


def failing_on_chunk(monkeypatch, n: int, error: BaseException):
    """Make the sweep's ``n``-th chunk (from 1) raise ``error``, the ones before it run."""
    calls = []
    real = chunks.run_chunk

    def run_chunk(items, progress=None):
        calls.append(len(items))
        if len(calls) == n:
            raise error
        return real(items, progress=progress)

    monkeypatch.setattr(chunks, "run_chunk", run_chunk)


def test_ctrl_c_names_the_resume_command(configs, tmp_path, monkeypatch):
    sweep = small_sweep(configs)
    out = tmp_path / "res"
    failing_on_chunk(monkeypatch, 3, KeyboardInterrupt())
    result = invoke("sweep", sweep, "--out", out, "--batch-size", 4, "-q")
    assert result.exit_code == 130
    lines = result.output.strip().splitlines()
    assert len(lines) == 1, result.output
    assert "2 finished chunks are kept in" in lines[0]
    command = lines[0].split("continue with: ")[1]
    assert shlex.split(command) == ["bluerov", "sweep", str(sweep), "--out", str(out),
                                    "--batch-size", "4", "--resume", "--quiet"]
    monkeypatch.undo()
    resumed = invoke(*shlex.split(command)[1:-1])
    assert resumed.exit_code == 0, resumed.output
    assert "2 chunks resumed" in resumed.output


def test_resuming_with_other_chunks_names_the_batch_size_to_use(configs, tmp_path,
                                                               monkeypatch):
    """The same sweep resumed with another --batch-size: a usage error (exit 2) that says which
    batch size the finished chunks have; the finished chunks are kept."""
    sweep = small_sweep(configs)
    out = tmp_path / "res"
    failing_on_chunk(monkeypatch, 3, KeyboardInterrupt())
    assert invoke("sweep", sweep, "--out", out, "--batch-size", 4, "-q").exit_code == 130
    monkeypatch.undo()
    result = invoke("sweep", sweep, "--out", out, "--batch-size", 6, "--resume", "-q")
    assert result.exit_code == 2, result.output
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and "--batch-size" in lines[0] and "--batch-size 4" in lines[0]
    assert len(list((tmp_path / "res.partial" / "chunks").glob("metrics-*.csv"))) == 2


def test_a_sweep_failing_after_finished_chunks_says_how_to_resume(configs, tmp_path,
                                                                  monkeypatch):
    sweep = small_sweep(configs)
    out = tmp_path / "res"
    failing_on_chunk(monkeypatch, 2, RuntimeError("worker lost"))
    result = invoke("sweep", sweep, "--out", out, "--batch-size", 6, "--force")
    assert result.exit_code == 1
    assert "error: worker lost" in result.output
    assert "1 of 4 chunks are finished and kept in" in result.output
    assert f"continue with: bluerov sweep {sweep} --out {out} --batch-size 6 --resume " \
           "--force" in result.output
    assert (tmp_path / "res.partial" / "chunks" / "metrics-000000.csv").is_file()


def test_a_sweep_failing_before_any_chunk_does_not_offer_to_resume(configs, tmp_path,
                                                                   monkeypatch):
    failing_on_chunk(monkeypatch, 1, RuntimeError("worker lost"))
    result = invoke("sweep", small_sweep(configs), "--out", tmp_path / "res", "-q")
    assert result.exit_code != 0
    assert "continue with" not in result.output


def test_still_water_readings_are_not_misses(tmp_path, monkeypatch):
    from bluerov_cli.studies.tune import TuneResult

    folder = tmp_path / "ev"
    result = invoke("tune", "--evaluate", shipped.CONFIGS / "gains" / "paper-balanced.toml",
                    "--out", folder, "--no-verify", "-q")
    assert result.exit_code == 0, result.output
    text = io.StringIO()
    monkeypatch.setattr(console, "out", Console(file=text, width=250))
    console.print_evaluation(TuneResult.load(folder))
    still = [line for line in text.getvalue().splitlines() if "still water" in line]
    assert len(still) == 3
    for line in still:
        misses = line.split("│")[-2]  # the last cell
        assert misses.strip() == "", line
        assert "rad/s" in line  # the reading is shown, beside the model


def test_objective_completion_offers_the_shipped_objectives():
    import click
    import typer

    command = typer.main.get_command(app).commands["tune"]
    option = next(p for p in command.params if p.name == "objective")
    complete = [c.value for c in option.shell_complete(click.Context(command), "")]
    assert complete == list(SHIPPED_OBJECTIVES)
    assert [c.value for c in option.shell_complete(click.Context(command), "ra")] == ["rapid"]
