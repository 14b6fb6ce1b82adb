"""The README is true: its Python blocks run, and its Fig. 2 table and quoted figures match a fresh run.

Tolerances: the Fig. 2 costs and errors of (b) and (c) to 1e-3 relative (they print 4 digits);
round-off values (case (a), the snippet's fit) only below 1e-13; closed-loop figures to the digits
quoted (0.1 mm, 1 % of a ratio), from ``reproduce --quick`` (B_j = I, baseline null 0.1).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from multipoint_ctrl.apps.paper import fig2_cases

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
ROUND_OFF = 1e-13


def section(title: str) -> str:
    start = README.index(title)
    end = README.find("\n## ", start + 1)
    return README[start : end if end > 0 else None]


def test_python_blocks_run_and_print_what_their_comments_say(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", README, re.S)
    assert len(blocks) >= 2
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


def test_fig2_table_matches_a_fresh_run():
    rows = re.findall(
        r"^\((\w)\)\s+([\d, ]+?)\s+(\d+)x(\d+)\s+(\d+)\s+(\S+)\s+(\S+)\s+(\S+)$", section("## Fig. 2"), re.M
    )
    cases = {c.label: c for c in fig2_cases()}
    assert [r[0] for r in rows] == ["a", "b", "c"]
    for label, links, n_rows, m, rank, case, cost, err in rows:
        c = cases[label]
        assert tuple(int(x) for x in links.split(",")) == c.virtual_links
        assert (int(n_rows), int(m), int(rank), case) == (c.rows, c.joints, c.rank, c.case)
        if label == "a":  # round-off
            assert float(cost) < ROUND_OFF and c.cost < ROUND_OFF
            assert float(err) < ROUND_OFF and c.error_max < ROUND_OFF
        else:
            assert c.cost == pytest.approx(float(cost), rel=1e-3)
            assert c.error_max == pytest.approx(float(err), rel=1e-3)


@pytest.fixture(scope="module")
def quick_summary(quick_reproduce):
    return json.loads((quick_reproduce["out"] / "summary.json").read_text())


def mm(text: str) -> float:
    return float(text.replace("−", "-").replace("+", ""))


def test_obstacle_table_rows_at_unit_damping_match_a_fresh_run(quick_summary):
    runs = {(r["profile"], r["controller"]): r for r in quick_summary["runs"]}
    table = section("## The paper's obstacle experiment")
    for profile, label in (("pulse", "pulse 0.1 s"), ("step", "step (held)")):
        row = re.search(
            rf"^\| {re.escape(label)} \| 1 I \| ([\d.]+) mm \| [\d.]+ / ([\d.]+) / [\d.]+ mm \|(.*)$", table, re.M
        )
        assert row, label
        mp, as_ = runs[(profile, "multi-point")], runs[(profile, "active stiffness")]
        assert abs(mp["peak_virtual_y"]) * 1e3 == pytest.approx(float(row.group(1)), abs=0.1)
        assert abs(as_["peak_virtual_y"]) * 1e3 == pytest.approx(float(row.group(2)), rel=0.01)  # printed to 3 digits
        if profile == "pulse":
            clear = re.findall(r"([+−-][\d.]+) mm", row.group(3))
            assert mp["min_clearance"] * 1e3 == pytest.approx(mm(clear[0]), abs=0.1)
            assert as_["min_clearance"] * 1e3 == pytest.approx(mm(clear[1]), abs=0.1)
        else:
            assert "−65 mm" in row.group(3)
            assert mp["min_clearance"] == pytest.approx(quick_summary["clearance_floor"], abs=1e-4)
            assert as_["min_clearance"] == pytest.approx(quick_summary["clearance_floor"], abs=1e-4)


def test_statics_table_matches_a_fresh_run(quick_summary):
    table = section("## The paper's obstacle experiment")
    for key, s in quick_summary["statics"].items():
        row = re.search(rf"^\| {re.escape(key)} \| ([\d.]+) / ", table, re.M)
        assert row, key
        assert s["measured_compliance"] == pytest.approx(float(row.group(1)), abs=1e-5)  # 5 digits quoted
