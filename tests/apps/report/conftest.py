"""What the report tests read back from a written page: its tables, figures and text, parsed without a browser."""

from __future__ import annotations

from dataclasses import dataclass, field
from html.parser import HTMLParser
from pathlib import Path

import pytest


@dataclass
class ParsedPage:
    """A report page as data.

    Attributes:
        tables: ``{table id: rows}``, each row the text of its cells (the header row first).
        row_attrs: ``{table id: [attributes of each <tr>]}``.
        figures: ``{figure id: the src of its image}``.
        text: the text of the whole page, whitespace collapsed.
    """

    tables: dict[str, list[list[str]]] = field(default_factory=dict)
    row_attrs: dict[str, list[dict[str, str]]] = field(default_factory=dict)
    figures: dict[str, str] = field(default_factory=dict)
    text: str = ""

    def column(self, table: str, header: str) -> list[str]:
        """The cells of one column of a table, below its header."""
        head, *rows = self.tables[table]
        k = head.index(header)
        return [row[k] for row in rows]


class _Parser(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.page = ParsedPage()
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._figure: str | None = None
        self._text: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = {k: v or "" for k, v in attrs}
        if tag == "table":
            self._table = a.get("id", "")
            self.page.tables[self._table] = []
            self.page.row_attrs[self._table] = []
        elif tag == "tr" and self._table is not None:
            self.page.tables[self._table].append([])
            self.page.row_attrs[self._table].append(a)
        elif tag in ("td", "th") and self._table is not None:
            self._cell = []
        elif tag == "figure":
            self._figure = a.get("id", "")
        elif tag == "img" and self._figure is not None:
            self.page.figures[self._figure] = a.get("src", "")

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._table is not None:
            self.page.tables[self._table][-1].append(" ".join("".join(self._cell).split()))
            self._cell = None
        elif tag == "table":
            self._table = None
        elif tag == "figure":
            self._figure = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)
        self._text.append(data)

    def close(self) -> None:
        super().close()
        self.page.text = " ".join("".join(self._text).split())


def parse_page(path: Path) -> ParsedPage:
    parser = _Parser()
    parser.feed(Path(path).read_text(encoding="utf-8"))
    parser.close()
    return parser.page


@pytest.fixture(scope="session")
def read_page():
    """``read_page(path)``: the :class:`ParsedPage` of a written report page."""
    return parse_page
