"""The docs site: a strict build, offline assets, the experiment's tables against a fresh run, and the
tables of measured figures as the benchmarks' JSON gives them.

Tolerances of the experiment's tables: the Fig. 2 costs and errors of (b) and (c) to 1e-3 relative (they
print 4 digits); round-off values (case (a)) only below 1e-13; closed-loop figures to the digits quoted
(0.1 mm, 1 % of a ratio), from ``reproduce --quick`` (B_j = I, baseline null 0.1).
"""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from multipoint_ctrl.apps.paper import fig2_cases

ROOT = Path(__file__).resolve().parents[2]
EXPERIMENT = (ROOT / "docs" / "experiment.md").read_text()
RESULTS = ROOT / "benchmarks" / "results"
ROUND_OFF = 1e-13


def python_blocks(text: str) -> list[str]:
    """The Python code blocks a page writes out (not the scripts it includes with pymdownx.snippets)."""
    return [b for b in re.findall(r"```python\n(.*?)```", text, re.S) if not b.startswith("--8<--")]


def section(title: str) -> str:
    start = EXPERIMENT.index(title)
    end = EXPERIMENT.find("\n## ", start + 1)
    return EXPERIMENT[start : end if end > 0 else None]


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
    table = section("## The obstacle experiment")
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
    table = section("## The obstacle experiment")
    for key, s in quick_summary["statics"].items():
        row = re.search(rf"^\| {re.escape(key)} \| ([\d.]+) / ", table, re.M)
        assert row, key
        assert s["measured_compliance"] == pytest.approx(float(row.group(1)), abs=1e-5)  # 5 digits quoted


def test_the_home_page_shows_the_readmes_example():
    (readme,) = python_blocks((ROOT / "README.md").read_text())
    (home,) = python_blocks((ROOT / "docs" / "index.md").read_text())
    assert home == readme  # tests/test_readme.py runs it


@pytest.mark.parametrize("page", ["method.md", "beyond.md", "station.md", "tutorials/own-arm.md", "load.md"])
def test_a_pages_python_blocks_run(page, monkeypatch):
    """Each page's blocks run in turn, from the repository, on the names of the README's example (the arm,
    its points, ``mp``), as a reader who has run that example would run them."""
    monkeypatch.chdir(ROOT)
    (example,) = python_blocks((ROOT / "README.md").read_text())
    namespace: dict = {}
    exec(compile(example.split("\npush = ")[0], "README.md", "exec"), namespace)  # the solve, not the closed loop
    blocks = python_blocks((ROOT / "docs" / page).read_text())
    assert blocks, page
    for block in blocks:
        exec(compile(block, page, "exec"), namespace)
    if page == "method.md":
        assert namespace["sol"].case.value == "under-constrained" and namespace["sol"].rank == 2
    if page == "station.md":
        assert namespace["ctrl"] is not None and namespace["simulated"] is not None
    if page == "load.md":  # told 10 N, carrying 10.5 N: C* 10.5 N along -y (C* = 0.01 m/N), the virtual point still
        end, v1 = namespace["res"].final["end"], namespace["res"].final["v1"]
        assert end[1] == pytest.approx(-0.105, rel=0.01)
        assert np.linalg.norm(v1) < 0.01 * np.linalg.norm(end)


class _Tables(HTMLParser):
    """Every table of an HTML page as rows of cell text, and every asset URL the page loads."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: list[list[list[str]]] = []
        self.assets: list[str] = []
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr" and self.tables:
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self._cell = []
        if tag in ("script", "img", "iframe", "source") and a.get("src"):
            self.assets.append(a["src"])
        if tag == "link" and a.get("href") and a.get("rel") in ("stylesheet", "preload", "icon", "manifest"):
            self.assets.append(a["href"])

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1][-1].append(" ".join("".join(self._cell).split()))
            self._cell = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def parse(path: Path) -> _Tables:
    parser = _Tables()
    parser.feed(path.read_text(encoding="utf-8"))
    return parser


def table_with(page: _Tables, first_cell: str) -> dict[str, list[str]]:
    """``{first cell: other cells}`` of the table that has a row starting with ``first_cell``."""
    for table in page.tables:
        rows = {row[0]: row[1:] for row in table if row}
        if first_cell in rows:
            return rows
    raise AssertionError(f"no table with a row {first_cell!r}")


def value(cell: str) -> float:
    return float(re.search(r"[-+]?[\d.]+", cell.replace("−", "-")).group())


def test_every_page_builds_and_loads_nothing_from_the_network(site):
    pages = sorted(site.rglob("*.html"))
    assert len(pages) >= 20, pages
    for page in pages:
        for url in parse(page).assets:
            assert not re.match(r"(https?:)?//", url), (page.name, url)
    css = "".join(p.read_text() for p in site.rglob("*.css"))
    assert "fonts.googleapis" not in css and "fonts.gstatic" not in css


def test_the_api_reference_is_rendered_from_the_docstrings(site):
    html = (site / "reference" / "control.html").read_text()
    assert 'id="multipoint_ctrl.control.config.ControllerConfig"' in html
    assert "damping_ratio" in html  # a field documented in its docstring


def test_the_docstrings_sphinx_roles_are_links_not_text(site):
    """``:class:`~multipoint_ctrl.control.tick.ComplianceLaw``` shows as a link to that class, not as ``:class:``."""
    for page in sorted((site / "reference").glob("*.html")):
        assert not re.search(r":(class|func|meth|data|attr|mod|exc|obj):<code>", page.read_text()), page.name
    html = (site / "reference" / "control.html").read_text()
    assert (
        '<a class="autorefs" href="#multipoint_ctrl.control.tick.ComplianceLaw"><code>ComplianceLaw</code></a>' in html
    )
    assert 'href="index.html#multipoint_ctrl.errors.UnknownOptionError"' in html  # on another page of the reference


def test_every_results_table_names_a_command_that_exists(site):
    rendered = "".join(p.read_text() for p in site.rglob("*.html"))
    sources = re.findall(
        r"Rendered from <code>benchmarks/results/([\w.]+)</code>, written by <code>([^<]+)</code>", rendered
    )
    assert {s for s, _ in sources} >= {
        "bench_solver.json", "bench_controller.json", "bench_sampling.json", "bench_realtime.json",
        "bench_franka.json", "bench_sweep.json", "bench_continuity.json", "bench_load.json", "contact_scene.json",
        "bench_contact.json",
    }  # fmt: skip
    for source, command in sources:
        assert (RESULTS / source).is_file(), source
        words = shlex.split(command)
        script = next((w for w in words if w.endswith(".py")), None)
        if script is not None:
            assert (ROOT / script).is_file(), command
        else:  # the CLI's: its subcommand exists (its --help exits 0)
            assert words[0] == "multipoint-ctrl", command
            subcommand = [w for w in words[1:] if not w.startswith("-")][:2]
            cli = [sys.executable, "-m", "multipoint_ctrl.apps.cli", *subcommand, "--help"]
            out = subprocess.run(cli, capture_output=True, text=True)
            assert out.returncode == 0, (command, out.stderr[-2000:])


def load(name: str) -> dict:
    return json.loads((RESULTS / name).read_text())


def test_results_solver_table_is_the_json(site):
    rows = table_with(parse(site / "results.html"), "solve_joint_compliance, validation included")
    d = load("bench_solver.json")
    for label, key in (
        ("solve_joint_compliance, validation included", "solve_joint_compliance"),
        ("MultiPointCompliance.solve(q), kinematics included", "MultiPointCompliance.solve(q)"),
        ("scipy.optimize (BFGS) of eq. (11)", "scipy.optimize eq. 11"),
    ):
        cells = [value(c) for c in rows[label]]
        assert cells == [pytest.approx(c["timing"]["ratio_to_numpy svd"][key], abs=0.005) for c in d["cases"]]


def test_results_controller_table_is_the_json(site):
    rows = table_with(parse(site / "results.html"), 'gains="fixed"')
    d = load("bench_controller.json")
    six = d["output"][0]
    first = rows['actuation output, gains="desired" at a fixed set-point (the default)']
    assert value(first[0]) == pytest.approx(
        six["net_ratio_to_JointStiffnessController"]["multi-point (desired)"], abs=0.005
    )
    bare = [c for c in rows[next(k for k in rows if k.startswith("bare"))] if c]
    assert value(bare[0]) == pytest.approx(d["bare_closed_loop"]["speed_ratio_of_pairs"], abs=0.005)


def test_results_sampling_table_is_the_json(site):
    d = load("bench_sampling.json")
    for page in ("results.html", "tutorials/real-loop.html"):
        rows = table_with(parse(site / page), d["arms"][0]["label"])
        for arm in d["arms"]:
            for cell, r in zip(rows[arm["label"]], arm["rows"], strict=True):
                if r["stable"]:
                    assert value(cell) == pytest.approx(100 * r["relative_deviation"], abs=0.05)
                else:
                    assert cell == "unstable"


def test_results_realtime_table_is_the_json(site):
    d = load("bench_realtime.json")
    for page in ("results.html", "tutorials/panda-lcm.html"):
        table = next(t for t in parse(site / page).tables if t and t[0][:2] == ["gains", "garbage collector"])
        assert len(table) == 1 + len(d["runs"])
        for row, run in zip(table[1:], d["runs"], strict=True):
            assert row[1] == run["gc"] and run["gains"] in row[0]
            assert value(row[4]) == pytest.approx(100 * run["fraction_of_period"]["p99.9"], abs=0.05)
            assert int(row[6]) == run["over_budget"]


def test_results_sweep_table_is_the_json(site):
    rows = table_with(parse(site / "results.html"), "Dask, 1 worker process")
    d = load("bench_sweep.json")
    assert value(rows["speedup, 2 workers over 1"][0]) == pytest.approx(d["speedup_2_over_1"], abs=0.005)
    assert value(rows["Dask, 2 worker processes"][0]) == pytest.approx(d["dask_2"]["runs_per_min"], abs=0.05)
    overhead = rows["Dask's overhead per run, 1 worker against one process"][0]
    assert value(overhead) == pytest.approx(100 * d["dask_overhead_per_run"], abs=0.05)


def test_load_tables_are_the_json(site):
    page = parse(site / "load.html")
    d = load("bench_load.json")
    rows = table_with(page, "5 N")
    port = {r["load_N"]: r for r in d["paper_arm"] if r["corrected"]}
    paper = {r["load_N"]: r for r in d["paper_arm"] if not r["corrected"]}
    assert len(rows) - 1 == len(port) == len(paper)  # the header row, then one row per load
    for f, r in port.items():
        cells = rows[f"{f:g} N"]
        assert value(cells[0]) == pytest.approx(paper[f]["tangent_compliance_y_m_per_N"], abs=5e-5)
        assert value(cells[4]) == pytest.approx(r["tangent_compliance_y_m_per_N"], abs=5e-6)
        assert value(cells[5]) == pytest.approx(100 * r["cross_motion_ratio"], abs=0.05)
    hand = table_with(page, "paper's law, 20 N")
    for r in d["panda"]:
        label = ('load="port"' if r["corrected"] else "paper's law") + f", {r['load_N']:g} N"
        assert value(hand[label][0]) == pytest.approx(r["tangent_compliance_z_m_per_N"], abs=5e-7)


def test_contact_table_is_the_json(site):
    rows = table_with(parse(site / "contact.html"), "localization error, median [mm]")
    d = load("contact_scene.json")
    for k, arm in enumerate(d["settings"]["arms"]):
        s = d["arms"][arm]["summary"]
        assert value(rows["localization error, median [mm]"][k]) == pytest.approx(1000 * s["error_median_m"], abs=0.05)
        assert value(rows["localization error, p90 [mm]"][k]) == pytest.approx(1000 * s["error_p90_m"], abs=0.05)
        detected = rows["detection delay (a contact said) from 1 N, trials / median / p90 / max [ms]"][k]
        assert value(detected) == s["detected"]
        delay = rows["localization delay (located) from 1 N, median / p90 / max [ms]"][k]
        assert value(delay) == pytest.approx(s["delay_median_ms"], abs=0.5)
        damped = rows["normal force within 15 %, with the force the law's damping takes while the arm still moves"][k]
        assert value(damped) == s["force_with_damping_within_15pct"]
        realised = rows["normal compliance the gains realise at the point / the asked, min - max"][k]
        assert value(realised) == pytest.approx(s["realised_normal_compliance_min"], abs=5e-4)


def test_contact_statuses_table_is_the_json(site):
    rows = table_with(parse(site / "contact.html"), "5")
    d = load("contact_scene.json")
    for k, arm in enumerate(d["settings"]["arms"]):
        for link, counts in d["arms"][arm]["summary"]["statuses_by_link"].items():
            cell = rows[link[-1]][k]
            for status, n in counts.items():
                assert f"{status} {n}" in cell, (arm, link, cell)
            if not counts:
                assert "no trial kept" in cell


def test_contact_cost_table_is_the_json(site):
    table = next(t for t in parse(site / "contact.html").tables if t and t[0][:2] == ["arm", "garbage collector"])
    d = load("bench_contact.json")
    runs = [(arm, gc, g) for arm, r in d["arms"].items() for gc, g in r["gc"].items()]
    assert len(table) == 1 + len(runs)
    for row, (arm, gc, g) in zip(table[1:], runs, strict=True):
        assert row[0].startswith(arm) and row[1] == gc
        assert value(row[3]) == pytest.approx(g["tick_wall"]["p99_us"], abs=0.5)


def test_contact_unlocated_table_is_the_json(site):
    table = next(t for t in parse(site / "contact.html").tables if t and t[0][0] == "search_interval")
    d = load("bench_contact.json")["unlocated"]
    runs = list(d["by_search_interval"].items())
    assert len(table) == 1 + len(runs)
    for row, (interval, r) in zip(table[1:], runs, strict=True):
        assert row[0] == interval and int(row[4]) == r["full_searches"]
        assert value(row[1]) == pytest.approx(r["tick_wall"]["p50_us"], abs=0.5)
        assert value(row[3]) == pytest.approx(r["tick_wall"]["mean_us"], abs=0.5)
