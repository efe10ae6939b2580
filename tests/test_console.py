"""Terminal tables (bluerov_cli.console.Table): units in headers, numbers whole at 80 columns."""

import re

import pandas as pd
from rich.console import Console

from bluerov_cli.console import Table


def render(table, width=80) -> str:
    console = Console(width=width, record=True, color_system=None)
    console.print(table)
    return console.export_text()


def test_numbers_keep_their_width_and_headers_wrap_instead():
    """Seven right-justified columns of 6-character numbers do not fit 80 columns with their
    long headers: the headers fold, every number stays on one line, whole."""
    table = Table(title="gains [N/m]")
    table.add_column("axis")
    headers = [f"metric number {k} [rad/s]" for k in range(7)]
    for header in headers:
        table.add_column(header, justify="right")
    values = [f"{1234.5 + k:.1f}" for k in range(7)]
    table.add_row("surge", *values)
    text = render(table)
    assert "gains [N/m]" in text and "[rad/s]" in text  # brackets are text, not markup
    row = next(line for line in text.splitlines() if "surge" in line)
    assert all(value in row for value in values)
    assert max(len(line) for line in text.splitlines()) <= 80


def test_the_run_table_keeps_every_header_word_whole_at_80_columns(monkeypatch):
    """``bluerov run``'s table of every metric at 80 columns: no header word is cut in two
    ("settli / ng"), every number is whole, and each axis says its unit."""
    from bluerov_cli import console as terminal
    from bluerov_cli.metric_registry import RUN_COLUMNS

    rows = [{"axis": axis, "unit": unit, **{column: 1234.5678 for column in RUN_COLUMNS}}
            for axis, unit in (("surge", "m"), ("sway", "m"), ("yaw", "deg"))]
    screen = Console(width=80, record=True, color_system=None)
    monkeypatch.setattr(terminal, "out", screen)
    terminal.print_metrics(pd.DataFrame(rows), title="base case: median over 1 sample(s)")
    text = screen.export_text()
    header = text.split("┡")[0]
    words = set(re.findall(r"[^\s┃┏┓━┳]+", header))
    for heading in ["axis [unit]", *RUN_COLUMNS.values()]:
        for word in heading.split():
            assert word in words, f"{word!r} of {heading!r} is cut: {header}"
    body = text.split("┡")[1]
    cells = re.findall(r"[^\s│└┘─┴]+", body)
    assert cells.count("[m]") == 2 and cells.count("[deg]") == 1  # as text, not markup
    assert cells.count("1235") == 3 * len(RUN_COLUMNS)
    assert max(len(line) for line in text.splitlines()) <= 80


def test_cells_stay_whole_and_unescaped_when_only_the_headers_can_fold():
    """``bluerov compare``'s table at 80 columns: its long input names cannot all keep their
    words beside the numbers, so the headers fold while every cell stays whole on one line; a
    unit in a cell is text (``IAE [m s]``, not ``IAE \\[m s]``)."""
    table = Table(title="paper-rapid − paper-balanced: mean of 4 paired samples ± 95 % interval")
    for header in ("axis", "metric", "paper-balanced-long-name", "paper-rapid-long-name",
                   "difference", "verdict"):
        table.add_column(header, justify="left" if header in ("axis", "metric") else "right")
    rows = [("surge", "IAE [m s]", "103", "27.8", "-74.9 ± 12", "better"),
            ("sway", "RMS final window [m]", "0.0364", "0.0123", "-0.0241 ± 0.016",
             "not resolved")]
    for row in rows:
        table.add_row(*row)
    text = render(table)
    assert max(len(line) for line in text.splitlines()) <= 80
    body = text.split("┡")[1]
    for row in rows:
        for cell in row[2:]:
            assert cell in body, (cell, text)
    assert "IAE [m s]" in body and "\\[" not in text
