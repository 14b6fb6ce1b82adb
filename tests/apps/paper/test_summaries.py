"""The paper experiment's results as text (apps/paper/summaries.py): cells, the table of runs, the ratio,
statics and claims lines, from rows whose numbers are given here."""

from __future__ import annotations

import json
import re

from multipoint_ctrl.apps.paper.summaries import (
    RUN_COLUMNS,
    claims_text,
    ratio_text,
    run_cells,
    statics_text,
    summary_table,
)


def _run(profile="pulse", controller="multi-point", damping=1.0, null=None, clearance=None, hit=None) -> dict:
    r = {
        "profile": profile,
        "controller": controller,
        "damping": damping,
        "null_compliance": null,
        "peak_end": [0.02944, 0.0384, 0.07],
        "peak_virtual": [0.00666, 0.01224, 0.04],
        "final_virtual": [0.0007, -0.00038, 0.0],
    }
    if clearance is not None:
        r["min_clearance"] = clearance
    if hit is not None:
        r["time_in_collision"] = hit
    return r


def test_a_runs_cells_are_in_mm_with_the_controllers_null_compliance():
    cells = run_cells(_run(controller="active stiffness", damping=0.5, null=0.02, clearance=-0.01703, hit=0.98))
    assert cells == ["pulse", "0.5", "active stiffness (0.02)", "29.4", "38.4", "6.7", "12.2", "-0.4", "-17.0", "0.98"]
    assert len(cells) == len(RUN_COLUMNS)


def test_a_run_without_clearance_leaves_those_cells_empty():
    cells = run_cells(_run())
    assert cells[2] == "multi-point"  # no null compliance: none shown
    assert cells[-2:] == ["", ""]


def test_the_table_of_runs_aligns_every_column():
    rows = [
        _run(clearance=0.0216, hit=0.0),
        _run(controller="active stiffness", null=0.1, clearance=-0.017, hit=0.98),
        _run(profile="step", damping=2.0, clearance=-0.065, hit=6.64),
    ]
    lines = summary_table(rows).split("\n")
    cells = [run_cells(r) for r in rows]
    widths = [max(len(h), *(len(c[k]) for c in cells)) for k, h in enumerate(RUN_COLUMNS)]
    starts = [sum(widths[:k]) + 2 * k for k in range(len(widths))]  # two spaces between columns
    header, rule, body, key = lines[0], lines[1], lines[2:-1], lines[-1]
    assert rule == "-" * len(header) and len(header) == starts[-1] + widths[-1]
    for line, row in zip([header, *body], [list(RUN_COLUMNS), *cells], strict=True):
        for k, (start, w) in enumerate(zip(starts, widths, strict=True)):
            field = line[start : start + w] if k < len(widths) - 1 else line[start:]
            # text columns (profile, damping, controller) to the left, numbers to the right
            assert field == (row[k].ljust(w) if k < 3 else row[k].rjust(w)), (k, field)
    assert key.startswith("peak: the largest |displacement| during the run")
    assert not summary_table(rows).endswith("\n")


def test_the_key_calls_peaks_what_they_are(quick_reproduce):
    runs = json.loads(quick_reproduce["paths"]["summary"].read_text())["runs"]
    assert all(min(r["peak_end"] + r["peak_virtual"]) >= 0.0 for r in runs)  # magnitudes, as SimulationResult.peak
    assert "signed" not in summary_table(runs).split("\n")[-1]


def test_the_ratio_lines_give_both_peaks_in_mm_and_their_ratio():
    ratios = [
        {"profile": "pulse", "damping": 1.0, "null_compliance_as": 0.1, "peak_y_v1_mp": 0.01224,
         "peak_y_v1_as": 0.04823, "ratio": 0.25378},
        {"profile": "step", "damping": 0.5, "null_compliance_as": 0.02, "peak_y_v1_mp": -0.1211,
         "peak_y_v1_as": 0.539, "ratio": -0.22468},
    ]  # fmt: skip
    title, *lines = ratio_text(ratios).split("\n")
    assert title.startswith("peak |y_v1| multi-point / active stiffness")
    pattern = re.compile(
        r"  (\w+) +B_j = (\S+) I N m s/rad, baseline null compliance (\S+) rad/\(N m\): +(\S+) mm / +(\S+) mm = (\S+)"
    )
    got = [pattern.fullmatch(line).groups() for line in lines]
    assert got == [("pulse", "1", "0.1", "12.2", "48.2", "0.254"), ("step", "0.5", "0.02", "121.1", "539.0", "0.225")]


def test_the_statics_lines_give_compliance_error_and_the_virtual_points_motion():
    statics = {
        "active stiffness, F along x": {"measured_compliance": 0.050024, "desired_compliance": 0.05,
                                        "compliance_error_rel": 0.00048, "virtual_over_end": 0.5063,
                                        "virtual_prediction_error": 0.0134},
    }  # fmt: skip
    title, line = statics_text(statics).split("\n")
    assert title.startswith("statics")
    assert line.split("compliance", 1)[0].strip() == "active stiffness, F along x"
    assert "compliance 0.05002 m/N (desired 0.05000 m/N, error 0.05 %)" in line
    assert line.endswith("|d_v1| / |d_end| = 5.06e-01, |d_v1 - (J C_j J^T)_10 F| / |d_end| = 1.3e-02")


def test_the_claims_paragraphs_carry_the_verdict_and_a_note_only_where_there_is_one():
    claims = [
        {"claim": "A.", "source": "s1", "measured": "m1", "verdict": "confirmed", "note": ""},
        {"claim": "B.", "source": "s2", "measured": "m2", "verdict": "partly", "note": "why"},
    ]
    assert claims_text(claims).split("\n") == [
        "the paper's claims next to what was measured:",
        "  [confirmed] A. (s1)",
        "      measured: m1",
        "  [partly] B. (s2)",
        "      measured: m2",
        "      why",
    ]
