"""What a sweep says (apps/report/sweep.py): its statistics, the answer, the worse-than-baseline list, its outputs."""

from __future__ import annotations

import csv
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from multipoint_ctrl.apps.report import sweep as sweep_report
from multipoint_ctrl.apps.sweep.run import SCHEMA_FIELDS, run_scenario
from multipoint_ctrl.apps.sweep.space import sample_scenarios

DURATION = 0.4  # [s]: short runs; the pulse is over at 0.2 s


def _record(
    i: int, ratio: float | None, mp_hit: bool = False, as_hit: bool = False, case: str = "square", **columns
) -> dict:
    """A record of :data:`SCHEMA_FIELDS` with the columns the analysis reads; ``columns`` override them."""
    r = {k: None for k, _ in SCHEMA_FIELDS}
    r.update(
        id=f"x-{i}", space="paper", seed=0, index=i, arm="planar_6link", status="ok", mp_case=case, cond_J=50.0,
        force_magnitude=10.0, gap=0.06, disturbance_point="end", gains="desired", profile="pulse", ratio_v1=ratio,
        ratio_end=1.0, mp_collided=mp_hit, as_collided=as_hit, mp_finite=True, as_finite=True,
        mp_fallback_count=0, mp_saturation_count=0,
    )  # fmt: skip
    r.update(columns)
    return r


def test_analysis_finds_every_scenario_worse_than_the_baseline():
    recs = [_record(i, 0.3) for i in range(8)]
    recs += [_record(8, 1.4), _record(9, 0.5, mp_hit=True), _record(10, 0.5, mp_hit=True, as_hit=True)]
    worse = sweep_report.worse_than_baseline(recs)
    assert [r["id"] for r, _ in worse] == ["x-8", "x-9"]
    a = sweep_report.analyse(recs)
    assert a["overall"]["share_ratio_below_1"] == pytest.approx(10 / 11)
    assert a["overall"]["mp_only_collided"] == 1 and a["worse_than_baseline"] == 2
    assert "91 %" in a["answer"]


def test_a_sweep_where_no_run_finished_still_writes_its_report(tmp_path):
    """Every run over its time limit: the figures, the table and the report say so; nothing raises
    (the scatter on log axes had no data to scale)."""
    clock = itertools.count(0.0, 1.0).__next__  # 1 s a read: over the limit at its first check, on any machine
    scenarios = sample_scenarios("paper", 2, seed=5, duration=DURATION)
    records = [run_scenario(s, time_limit=1e-3, clock=clock) for s in scenarios]
    assert {r["status"] for r in records} == {"timeout"}
    paths = sweep_report.write_outputs(tmp_path, records, command="test")
    for path in paths.values():
        assert path.stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["answer"].startswith("No valid run among 2")


Z95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def _wilson_by_hand(k: int, n: int) -> list[float]:
    """Wilson's score interval (1927), written out: (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)."""
    p = k / n
    centre = (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / (1 + Z95**2 / n)
    return [centre - half, centre + half]


def _stats_by_hand(rows: list[dict]) -> dict:
    ratio = [r["ratio_v1"] for r in rows]
    return {
        "n": len(rows),
        "median_ratio_v1": float(np.median(ratio)),
        "share_ratio_below_1": sum(x < 1 for x in ratio) / len(ratio),
        "ci_ratio_below_1": _wilson_by_hand(sum(x < 1 for x in ratio), len(ratio)),
        "share_ratio_below_0.5": sum(x < 0.5 for x in ratio) / len(ratio),
        "median_ratio_end": float(np.median([r["ratio_end"] for r in rows])),
        "mp_collided": sum(r["mp_collided"] for r in rows),
        "as_collided": sum(r["as_collided"] for r in rows),
        "mp_only_collided": sum(r["mp_collided"] and not r["as_collided"] for r in rows),
        "mp_fallbacks": sum(r["mp_fallback_count"] > 0 for r in rows),
        "mp_saturations": sum(r["mp_saturation_count"] > 0 for r in rows),
    }


@pytest.mark.parametrize(
    ("name", "value", "label"),
    [
        ("cond(J)", 29.9, "< 30"), ("cond(J)", 30.0, "30-100"), ("cond(J)", 100.0, "100-1000"),
        ("cond(J)", 1000.0, ">= 1000 (near singular)"), ("cond(J)", 1e300, ">= 1000 (near singular)"),
        ("cond(J)", math.inf, "singular"), ("force [N]", 4.99, "< 5"), ("force [N]", 5.0, "5-15"),
        ("force [N]", 15.0, ">= 15"), ("gap [mm]", 0.0499, "< 50"), ("gap [mm]", 0.05, "50-90"),
        ("gap [mm]", 0.09, ">= 90"),
    ],
)  # fmt: skip
def test_each_value_falls_in_one_bin_the_lower_edge_inclusive(name, value, label):
    _, bins = sweep_report.BINS[name]
    assert [lab for lab, test in bins if test(value)] == [label]


def _assert_stats(got: dict, rows: list[dict]) -> None:
    """The statistics of ``rows`` as counted by hand; the interval to a few ulps (two ways of computing it)."""
    want = _stats_by_hand(rows)
    assert got["ci_ratio_below_1"] == pytest.approx(want.pop("ci_ratio_below_1"), rel=1e-12)
    assert {k: v for k, v in got.items() if k != "ci_ratio_below_1"} == pytest.approx(want, rel=1e-15)


def test_the_statistics_by_group_against_a_count_by_hand():
    recs = [
        _record(0, 0.2, case="square", cond_J=20.0, ratio_end=0.9, mp_fallback_count=2),
        _record(1, 0.6, case="square", cond_J=20.0, ratio_end=1.1, mp_hit=True),
        _record(2, 1.3, case="over-constrained", cond_J=math.inf, ratio_end=1.2, mp_hit=True, as_hit=True),
        _record(3, 0.4, case="over-constrained", cond_J=500.0, ratio_end=0.7, mp_saturation_count=1, gains="fixed"),
        _record(4, 0.45, case="singular", cond_J=math.inf, ratio_end=1.0, force_magnitude=20.0, gap=0.1),
        # not valid: an error, a diverged run, a run without a ratio
        _record(5, None, status="error"),
        _record(6, 0.1, mp_finite=False),
        _record(7, None),
    ]
    a = sweep_report.analyse(recs)
    ok = recs[:5]
    assert (a["runs"], a["valid"], a["errors"], a["diverged"]) == (8, 5, 1, 1)
    _assert_stats(a["overall"], ok)
    cases = a["groups"]["case"]
    _assert_stats(cases["square"], ok[:2])
    _assert_stats(cases["over-constrained"], ok[2:4])
    assert cases["under-constrained"]["n"] == 0 and cases["under-constrained"]["median_ratio_v1"] is None
    cond = {k: s["n"] for k, s in a["groups"]["cond(J)"].items()}
    assert cond == {"< 30": 2, "30-100": 0, "100-1000": 1, ">= 1000 (near singular)": 0, "singular": 2}
    assert {k: s["n"] for k, s in a["groups"]["gains"].items()} == {"desired": 4, "fixed": 1}
    assert {k: s["n"] for k, s in a["groups"]["gap [mm]"].items()} == {"< 50": 0, "50-90": 4, ">= 90": 1}
    _assert_stats(a["groups"]["force [N]"][">= 15"], ok[4:])
    json.dumps(a)  # plain data, for summary.json


def test_the_answer_names_the_groups_where_the_claim_holds_and_where_it_fails():
    """Holds: below 1 in at least 90 % of a group; fails: in fewer than 75 %; groups under MIN_GROUP_RUNS are not
    named, and the answer says how many were left out and why."""
    n = sweep_report.MIN_GROUP_RUNS

    def group(case, size, below, start):
        return [_record(start + k, 0.5 if k < below else 1.5, case=case) for k in range(size)]

    recs = group("square", 50, 45, 0) + group("under-constrained", 48, 36, 100)  # 90 %: holds; 75 %: neither
    recs += group("over-constrained", 50, 35, 200) + group("singular", n - 1, 0, 300)  # 70 %: fails; too few
    total, below = len(recs), 45 + 36 + 35
    answer = sweep_report.analyse(recs)["answer"]
    holds = answer.split("The paper's claim holds (ratio below 1 in at least 90 % of the runs) for ")[1].split(". ")[0]
    fails = answer.split("It does not hold reliably (below 1 in fewer than 75 %) for ")[1].split(". ")[0]
    assert holds == "case square (90 % of 50)"
    # and every other group holds all the runs, 116 below 1 (62 %): it fails, in the answer's order of groups
    everyone = ["cond(J) 30-100", "force [N] 5-15", "gap [mm] 50-90", "disturbance_point end", "gains desired"]
    share = f"{100 * below / total:.0f} %"
    assert fails == "; ".join(["case over-constrained (70 % of 50)", *(f"{g} ({share} of {total})" for g in everyone)])
    assert "under-constrained" not in answer and "singular (" not in answer
    lo, hi = _wilson_by_hand(below, total)
    assert f"in {share} of the runs (95 % interval {100 * lo:.0f}-{100 * hi:.0f} %), with a median peak" in answer
    assert f"1 groups with fewer runs are not judged (a group is judged with at least {n} valid runs" in answer
    assert f"Over {total} valid runs (of {total}; 0 errors, 0 diverged)" in answer


def test_the_fewest_runs_a_group_needs_makes_the_widest_interval_at_most_15_points_either_side():
    n = sweep_report.MIN_GROUP_RUNS

    def widest(m):
        return max(hi - lo for lo, hi in (_wilson_by_hand(k, m) for k in range(m + 1))) / 2

    assert widest(n) <= sweep_report.CI_HALF_WIDTH < widest(n - 1)
    assert n == 39
    for k, m in ((0, 1), (3, 12), (12, 12), (20, 39)):
        assert sweep_report.share_interval(k, m) == pytest.approx(_wilson_by_hand(k, m), rel=1e-12, abs=1e-15)


def test_a_small_sweep_says_it_is_too_small_to_conclude_per_group():
    recs = [_record(i, 0.3 + 0.05 * i, cond_J=20.0 + 10 * i, force_magnitude=2.0 * i) for i in range(12)]
    answer = sweep_report.analyse(recs)["answer"]
    assert "The sample is too small to conclude per group: a group is judged with at least 39 valid runs" in answer
    assert "the largest group here has 12 (run more scenarios with --n)" in answer
    assert "The paper's claim holds" not in answer and "does not hold reliably" not in answer


def test_a_small_sweep_draws_no_empty_chart_no_header_only_table_and_counts_in_whole_runs(
    tmp_path, read_page, monkeypatch
):
    """12 runs, none worse than the baseline: no failure chart (it would be empty), no table of worse scenarios
    (headers only), whole numbers on every count axis; a failure chart of an earlier run is removed."""
    import matplotlib.figure

    ticks: dict[str, list[float]] = {}
    savefig = matplotlib.figure.Figure.savefig

    def spy(fig, path, *args, **kwargs):
        ticks.update({f"{Path(path).name}:{ax.get_ylabel()}": list(ax.get_yticks()) for ax in fig.axes})
        return savefig(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    (tmp_path / sweep_report.FILES["fig_failures"]).write_bytes(b"from an earlier run")
    recs = [_record(i, 0.3 + 0.05 * i, cond_J=20.0 + 10 * i) for i in range(12)]
    paths = sweep_report.write_outputs(tmp_path, recs, command="multipoint-ctrl sweep --n 12", space="paper")
    assert "fig_failures" not in paths and not (tmp_path / sweep_report.FILES["fig_failures"]).exists()
    assert {"fig_ratio", "fig_against", "summary", "worse", "report"} <= set(paths)
    page = read_page(paths["report"])
    assert "figure-failures" not in page.figures and set(page.figures) == {"figure-ratio", "figure-against"}
    assert "table-worse" not in page.tables
    assert all(len(rows) > 1 for rows in page.tables.values())  # every table has rows below its header
    assert "No figure of failure cases: none among the 12 runs that finished" in page.text
    assert "worse_than_baseline.csv: none among these 12 runs" in page.text
    assert page.column("table-by-case", "judged") == ["no: fewer than 39 runs"]
    runs = ticks["ratio_distribution.png:runs"]
    assert runs and all(float(t).is_integer() for t in runs), runs  # counts of runs: whole numbers


def test_a_failure_chart_counts_in_whole_runs(tmp_path, monkeypatch):
    import matplotlib.figure

    ticks: dict[str, list[float]] = {}
    savefig = matplotlib.figure.Figure.savefig

    def spy(fig, path, *args, **kwargs):
        ticks[Path(path).name] = [list(ax.get_yticks()) for ax in fig.axes]
        return savefig(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    recs = [_record(0, 1.5), _record(1, 0.5, mp_hit=True), _record(2, 0.4)]
    paths = sweep_report.write_outputs(tmp_path, recs, command="c")
    assert "fig_failures" in paths
    (bars,) = ticks[sweep_report.FILES["fig_failures"]]
    assert bars and all(float(t).is_integer() for t in bars), bars


def test_worse_than_baseline_gives_every_reason_the_largest_ratio_first():
    recs = [
        _record(0, 0.3),
        _record(1, 1.25),
        _record(2, 2.5, mp_hit=True),
        _record(3, None, mp_finite=False),
        _record(4, 0.4, mp_hit=True, as_hit=True),  # both collided: not worse
        _record(5, 9.0, status="timeout"),  # not a result
        _record(6, 0.2, mp_finite=False, as_finite=False),  # both diverged: not worse
    ]
    assert [(r["id"], why) for r, why in sweep_report.worse_than_baseline(recs)] == [
        ("x-2", "virtual point moved 2.50x the baseline's; collided, the baseline did not"),
        ("x-1", "virtual point moved 1.25x the baseline's"),
        ("x-3", "multi-point run diverged"),
    ]


def test_write_outputs_writes_the_list_the_summary_and_the_tables_of_its_records(tmp_path, read_page):
    recs = [_record(i, 0.3 + 0.01 * i, cond_J=20.0 + i) for i in range(6)]
    recs += [_record(6, 1.5, arm="panda", mp_case="under-constrained", cond_J=250.0, gap=0.1234, force_magnitude=12.34)]
    paths = sweep_report.write_outputs(tmp_path, recs, command="multipoint-ctrl sweep --n 7", elapsed=12.3, space="mix")
    assert {k: p.name for k, p in paths.items()} == sweep_report.FILES
    for key in ("fig_ratio", "fig_against", "fig_failures"):
        assert paths[key].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and paths[key].stat().st_size > 1000
    summary = json.loads(paths["summary"].read_text())
    assert summary == {**sweep_report.analyse(recs), "elapsed_s": 12.3, "space": "mix"}
    with paths["worse"].open(newline="") as fh:
        head, *rows = list(csv.reader(fh))
    assert head[0] == "id" and head[-1] == "why"
    assert [row[0] for row in rows] == ["x-6"] and rows[0][-1] == "virtual point moved 1.50x the baseline's"
    assert dict(zip(head, rows[0], strict=True))["gap"] == "0.1234"
    page = read_page(paths["report"])
    by_case = {row[0]: row for row in page.tables["table-by-case"][1:]}
    assert set(by_case) == {"square", "under-constrained"}  # groups without runs are left out
    assert by_case["square"][:5] == [
        "square",
        "6",
        f"{np.median([0.3 + 0.01 * i for i in range(6)]):.3f}",
        "100 %",
        "100 %",
    ]
    assert by_case["under-constrained"][:4] == ["under-constrained", "1", "1.500", "0 %"]
    assert [row[0] for row in page.tables["table-by-arm"][1:]] == ["panda", "planar_6link"]  # two arms: a table
    assert page.tables["table-worse"][1:] == [
        ["x-6", "panda", "under-constrained", "250", "12.3", "123", "1.50", "virtual point moved 1.50x the baseline's"]
    ]
    setup = dict(page.tables["table-setup"][1:])
    assert setup["scenario space"] == "mix"
    assert setup["runs"] == "7 (7 valid, 0 errors, 0 diverged); the runs took 12 s"
    assert summary["answer"] in page.text


def test_one_arm_gives_no_table_by_arm(tmp_path, read_page):
    paths = sweep_report.write_outputs(tmp_path, [_record(i, 0.5) for i in range(3)], command="c")
    page = read_page(paths["report"])
    assert "table-by-arm" not in page.tables and "table-by-case" in page.tables
    assert "table-worse" not in page.tables  # no scenario is worse: no table of headers alone
