"""The README is true and a front page: its Python block runs and prints what its comments say, it keeps the
quick start's two commands, and its links into the docs site exist. (The tables that moved to the docs site
are checked in tests/docs/test_docs_pages.py.)

Tolerances: round-off values (the snippet's fit) only below 1e-13; the quoted peak to its two digits.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
ROUND_OFF = 1e-13


def test_python_blocks_run_and_print_what_their_comments_say(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert len(blocks) >= 1
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # "In Python": the names later blocks build on
    for block in blocks[1:]:
        exec(compile(block, "README.md", "exec"), dict(namespace))
    sol, J, mp = namespace["sol"], namespace["J"], namespace["mp"]
    assert sol.case.value == "square" and sol.cost < ROUND_OFF
    assert np.abs(J @ sol.C_joint @ J.T - mp.C_des).max() < ROUND_OFF
    quoted = re.search(r'print\(res\.peak\["v1"\]\).*~\[([\d.]+) ([\d.]+) ([\d.]+)\]', README)
    assert quoted, "the snippet's comment quotes the peak"
    peak = np.abs(namespace["res"].peak["v1"])
    expected = np.array([float(x) for x in quoted.groups()])
    np.testing.assert_allclose(peak, expected, rtol=0.05)  # the comment rounds to two digits


def test_readme_is_a_front_page():
    """At most 250 lines; the quick start's two commands; links into the docs site that exist."""
    assert len(README.splitlines()) <= 250
    assert (
        "```bash\npython3 -m venv .venv && . .venv/bin/activate && "
        'pip install -e ".[test]" && multipoint-ctrl reproduce --out out\npython -m pytest -q\n```' in README
    )
    links = re.findall(r"\]\(((?:docs/)?[\w/.-]+\.md)(?:#[\w-]+)?\)", README)
    assert len(links) >= 10, links
    for link in links:
        assert (ROOT / link).is_file(), link
