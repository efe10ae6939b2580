"""The Markdown being assembled: sections, quotes, tables, figures (PNG copies without their
text chunks, so the same inputs give the same bytes) and findings."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from bluerov_cli import plots
from bluerov_cli.drawing import quiet_drawing
from bluerov_cli.report.findings import Finding
from bluerov_cli.report.inputs import PRODUCERS
from bluerov_cli.report.paper import PAPER


def _cell(text) -> str:
    """A Markdown table cell: ``|`` escaped, on one line."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(header, rows) -> str:
    """A Markdown table."""
    lines = ["| " + " | ".join(_cell(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _quote(text) -> str:
    """A quote of the paper, as a Markdown block quote in italics."""
    return f"> *“{text}”*"


def _anchor(title: str) -> str:
    """GitHub's heading anchor of ``title``."""
    keep = [c for c in title.lower() if c.isalnum() or c in " -_"]
    return "".join(keep).replace(" ", "-")


@dataclass(frozen=True)
class Figure:
    """A figure of the report: copied from a results folder or drawn here."""

    name: str
    source: Path | None = None
    draw: object = None

    def write(self, path: Path) -> None:
        if self.source is not None:
            path.write_bytes(_strip_png_text(self.source.read_bytes()))
        else:
            plots.save(self.draw(), path)


DRAWN_FIGURE_COST = 100.0
"""What a figure drawn here costs against one copied from a results folder, for sharing them
between processes (:func:`write_figures`)."""


def write_figures(folder: Path, figures, arguments: dict) -> list:
    """Write the share ``arguments["share"]`` ``(k, n)`` (all by default) of ``figures`` into
    ``folder``, split so that ``n`` processes write them at once (the drawn ones spread
    evenly, :func:`bluerov_cli.plots.parts.shares`); returns the paths written."""
    from bluerov_cli.plots.parts import shares

    k, n = arguments.get("share", (0, 1))
    costs = [1.0 if figure.source is not None else DRAWN_FIGURE_COST for figure in figures]
    paths = []
    with quiet_drawing():
        for index in shares(costs, n)[k]:
            paths.append(folder / figures[index].name)
            figures[index].write(paths[-1])
    return paths


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PNG_TEXT_CHUNKS = {b"tEXt", b"zTXt", b"iTXt", b"tIME"}


def _strip_png_text(data: bytes) -> bytes:
    """A PNG without its text and time chunks (software names, dates): same pixels, stable bytes.

    Files that are not PNG come back unchanged.
    """
    if not data.startswith(PNG_SIGNATURE):
        return data
    out, pos = [PNG_SIGNATURE], len(PNG_SIGNATURE)
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        end = pos + 12 + length
        if kind not in PNG_TEXT_CHUNKS:
            out.append(data[pos:end])
        pos = end
        if kind == b"IEND":
            break
    return b"".join(out)


class Document:
    """Markdown being assembled: sections, figures to write, findings."""

    def __init__(self):
        self.parts: list[str] = []
        self.figures: list[Figure] = []
        self.findings: list[Finding] = []
        self.sections: list[str] = []

    def section(self, title: str) -> None:
        self.sections.append(title)
        self.parts.append(f"## {title}")

    def sub(self, title: str) -> None:
        self.parts.append(f"### {title}")

    def add(self, text: str) -> None:
        self.parts.append(text)

    def quote(self, key: str) -> None:
        self.parts.append(_quote(PAPER[key]))

    def table(self, header, rows) -> None:
        self.parts.append(_table(header, rows))

    def figure(self, name: str, caption: str, *, source: Path | None = None, draw=None) -> None:
        """Link a figure; ``source`` is copied, ``draw()`` returns a matplotlib figure."""
        if source is not None and not source.is_file():
            self.add(f"*({caption}: `{source.parent.name}/{source.name}` is missing from "
                     "its results folder.)*")
            return
        names = {f.name for f in self.figures}
        stem, k = name[:-4], 2
        while name in names:
            name, k = f"{stem}-{k}.png", k + 1
        self.figures.append(Figure(name, source, draw))
        self.parts.append(f"![{caption}](figures/{name})\n\n*{caption}*")

    def missing(self, what: str, command: str) -> None:
        self.add(f"**Not available:** no {what} folder was given. It is made by\n\n"
                 f"```sh\n{PRODUCERS[command]}\n```\n\nand read by `bluerov report` "
                 f"like any other results folder.")

    def find(self, topic: str, verdict: str, text: str, *, claim: str = "", ours: str = "",
             paper: str = "", quote: str = "", evidence=(), kind: str | None = None) -> None:
        """Record a :class:`Finding` of the current section and state it there.

        ``kind`` is ``verification`` for that verdict and ``claim`` otherwise unless given
        (``read-back`` for a configuration checked against the paper's tables); ``quote`` is a
        key of :data:`~bluerov_cli.report.paper.PAPER`.
        """
        kind = kind or ("verification" if verdict == "verification" else "claim")
        anchor = "#" + _anchor(self.sections[-1]) if self.sections else ""
        self.findings.append(Finding(topic, verdict, text, claim=claim or topic, ours=ours,
                                     paper=paper, quote=PAPER.get(quote, ""),
                                     evidence=tuple(evidence), anchor=anchor, kind=kind))
        self.parts.append(f"**Finding ({verdict}).** {text}")

    def markdown(self) -> str:
        return "\n\n".join(self.parts).rstrip() + "\n"
