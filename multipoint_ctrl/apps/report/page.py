"""One self-contained HTML page per run: setup, claims next to measurements, tables, figures, animation, versions.

A :class:`Report` holds what a page shows; :func:`render_report` writes it with the Jinja2 template
``templates/report.html.j2``. Figures are inlined as base64 PNG and the Meshcat animation as the
``srcdoc`` of an iframe, so the page opens offline, from anywhere, without its folder.
"""

from __future__ import annotations

import base64
import datetime
import os
import platform
import shlex
import sys
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from ...errors import InputError

__all__ = ["Table", "Figure", "Section", "Report", "render_report", "versions", "command_line", "DISTRIBUTIONS"]

#: the distributions whose versions a page records
DISTRIBUTIONS = ("multipoint_ctrl", "numpy", "scipy", "matplotlib", "pin", "coal", "drake", "jinja2")


@dataclass
class Table:
    """A table of a page: every header carries its unit in brackets where it has one.

    Attributes:
        id: the table's HTML id (``table-<id>``).
        caption: what the table shows.
        headers: the column headers.
        rows: the cells, as text.
        note: what the columns mean, below the table.
    """

    id: str
    caption: str
    headers: list[str]
    rows: list[list[str]]
    note: str = ""


@dataclass
class Figure:
    """A PNG figure of a page, inlined.

    Attributes:
        id: the figure's HTML id (``figure-<id>``).
        path: the PNG file.
        caption: what the figure shows and how to read it.
    """

    id: str
    path: Path
    caption: str


@dataclass
class Section:
    """A section of a page: a heading, a paragraph and a figure.

    Attributes:
        id: the section's HTML id (``section-<id>``; its figure's is ``figure-<id>``).
        title: the heading.
        text: the paragraph under it.
        figure: the section's figure, or None.
    """

    id: str
    title: str
    text: str
    figure: Figure | None = None


@dataclass
class Report:
    """What one page shows.

    Attributes:
        title: the page's title.
        summary: one paragraph: what was run and what came out.
        command: the command that made the run.
        setup: ``(item, as the paper or the demo states it)`` pairs.
        claims: records with "id", "claim", "source", "measured", "verdict", "note" (see
            :mod:`multipoint_ctrl.apps.paper.claims`).
        tables: the tables, in order.
        sections: sections of their own after the figures, in order.
        figures: the figures, in order.
        animation: the Meshcat page to embed, or None.
        animation_caption: what the animation shows.
        notes: further remarks (readings of the paper, limits of the run).
        files: the run's files, relative to the page's folder.
        versions: ``{distribution: version}`` and the platform (default :func:`versions`).
        created: when the page was made (ISO 8601; default now).
    """

    title: str
    summary: str
    command: str
    setup: list[tuple[str, str]] = field(default_factory=list)
    claims: list[dict[str, Any]] = field(default_factory=list)
    tables: list[Table] = field(default_factory=list)
    sections: list[Section] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    animation: Path | None = None
    animation_caption: str = ""
    notes: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    versions: dict[str, str] = field(default_factory=lambda: versions())
    created: str = field(default_factory=lambda: datetime.datetime.now().astimezone().isoformat(timespec="seconds"))


def versions() -> dict[str, str]:
    """The versions of Python, of :data:`DISTRIBUTIONS` and of the platform.

    Returns:
        ``{name: version}``; a distribution that is not installed reads "not installed".
    """
    out = {"python": platform.python_version()}
    for name in DISTRIBUTIONS:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    out["platform"] = f"{platform.system()} {platform.machine()} ({platform.platform()}), {os.cpu_count()} cores"
    return out


def command_line(argv: list[str] | None = None) -> str:
    """The command as typed, for the page: ``multipoint-ctrl ...`` or the Python interpreter's.

    Args:
        argv: the arguments (default ``sys.argv``).

    Returns:
        A shell-quoted command line.
    """
    args = list(sys.argv if argv is None else argv)
    if args and Path(args[0]).name in ("multipoint-ctrl", "cli.py"):
        return shlex.join(["multipoint-ctrl", *args[1:]])
    return shlex.join([Path(sys.executable).name, *args]) if args else Path(sys.executable).name


def _png_data_uri(path: Path) -> str:
    data = Path(path).read_bytes()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise InputError(f"figures: expected PNG files, got {str(path)!r}")
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def render_report(report: Report, path: str | Path) -> Path:
    """Write ``report`` as one self-contained HTML page.

    Args:
        report: what the page shows.
        path: the HTML file to write (its folder is created).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        InputError: a figure that is not a PNG file.
    """
    import jinja2

    env = jinja2.Environment(
        loader=jinja2.PackageLoader("multipoint_ctrl.apps.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    figures = [{"id": f.id, "caption": f.caption, "src": _png_data_uri(f.path)} for f in report.figures]
    sections = [
        {
            "id": s.id,
            "title": s.title,
            "text": s.text,
            "figure": None if s.figure is None else {"caption": s.figure.caption, "src": _png_data_uri(s.figure.path)},
        }
        for s in report.sections
    ]
    animation = Path(report.animation).read_text() if report.animation is not None else None
    html = env.get_template("report.html.j2").render(
        report=report, figures=figures, sections=sections, animation=animation
    )
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(html, encoding="utf-8")
    return out
