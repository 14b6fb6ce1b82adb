"""An mkdocs hook: the docstrings' Sphinx roles (``:class:`X```, ``:func:`~a.b.c```) as links in the API reference.

mkdocstrings renders a role as the role's name followed by code (``:class:<code>X</code>``). After the
build, this hook collects the ids of every object the reference documents, and turns each role into a
link to the object it names: its full dotted path, or else the documented object whose path ends with
the name and shares the most of its path with the object whose docstring holds the role (the nearest
``id`` before it). A leading ``~`` shows the last part only, as Sphinx does. A name that documents
nothing (a private helper, another library's class) stays code, without the role's prefix.
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

ROLE = re.compile(r":(?:class|func|meth|data|attr|mod|exc|obj|const):<code>(~?)([\w.\s]+)</code>")  # a name may wrap
ID = re.compile(r'id="(multipoint_ctrl(?:\.\w+)*)"')


def _shared(a: str, b: str) -> int:
    n = 0
    for x, y in zip(a.split("."), b.split("."), strict=False):
        if x != y:
            break
        n += 1
    return n


def resolve(name: str, context: str, ids: dict[str, str]) -> str | None:
    """The documented id that ``name`` means, read in the docstring of ``context``; None where there is none."""
    if name in ids:
        return name
    candidates = [i for i in ids if i.endswith("." + name)]
    if not candidates:
        return None
    return max(candidates, key=lambda i: (_shared(i, context), -len(i)))


def on_post_build(config: Any, **kwargs: Any) -> None:
    """Link every role of the reference pages to what it names."""
    reference = Path(config["site_dir"]) / "reference"
    pages = sorted(reference.glob("*.html"))
    ids: dict[str, str] = {}  # id -> the page that holds it
    html = {p: p.read_text(encoding="utf-8") for p in pages}
    for page, text in html.items():
        for i in ID.findall(text):
            ids.setdefault(i, page.name)
    for page, text in html.items():
        anchors = [(m.start(), m.group(1)) for m in ID.finditer(text)]

        def link(m: re.Match[str], page: Path = page, anchors: list[tuple[int, str]] = anchors) -> str:
            tilde, name = m.group(1), "".join(m.group(2).split())
            context = next((i for pos, i in reversed(anchors) if pos < m.start()), "multipoint_ctrl")
            target = resolve(name, context, ids)
            shown = name.rsplit(".", 1)[-1] if tilde else name
            if target is None:
                return f"<code>{shown}</code>"
            href = ("" if ids[target] == page.name else os.path.basename(ids[target])) + "#" + target
            return f'<a class="autorefs" href="{href}"><code>{shown}</code></a>'

        new = ROLE.sub(link, text)
        if new != text:
            page.write_text(new, encoding="utf-8")
