"""The report pages of the runs (apps/report/pages.py): their setup, tables, figures and files hold the values
of the summaries they are given.

The paper's page is made from the session's ``reproduce --quick`` summary, written into a folder of
its own (the run's folder is left as it is); the demos' pages from summaries written here.
"""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
from matplotlib.image import imsave

from multipoint_ctrl.apps.report.page import Report, render_report
from multipoint_ctrl.apps.report.pages import (
    REPORT,
    held_load_section,
    obstacle_scene_report,
    panda_report,
    paper_report,
)


def _png(path):
    """A small real PNG at ``path``."""
    imsave(path, np.linspace(0.0, 1.0, 12).reshape(3, 4))
    return path


def _src(path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


# ---------------------------------------------------------------------------------- reproduce
@pytest.fixture(scope="module")
def paper_page(quick_reproduce, tmp_path_factory, read_page):
    """``(summary, paths, parsed page)`` of paper_report over the quick run's summary, in a folder of its own."""
    summary = json.loads(quick_reproduce["paths"]["summary"].read_text())
    out = tmp_path_factory.mktemp("paper_page")
    (out / "runs").mkdir()
    paths = {k: _png(out / f"{k}.png") for k in ("fig_pulse", "fig_step", "sweep", "held_load")}
    paths["summary"] = out / "summary.json"
    page = paper_report(out, summary, paths, "multipoint-ctrl reproduce --quick --out x")
    assert page == out / REPORT
    return summary, paths, read_page(page)


def test_the_paper_page_states_the_setup_with_the_runs_settings(paper_page):
    summary, _, page = paper_page
    setup = dict(page.tables["table-setup"][1:])
    assert setup["configuration q_c [rad]"] == "[1.2, -0.8, 1.4, -0.6, -1.2, -1]"
    assert "f = [-20, -20, 0] N at the end-point" in setup["disturbance"]
    assert "a 0.1 s pulse from t = 0.1 s and a step held from t = 0.1 s" in setup["disturbance"]
    assert "b I with b in {1} N m s/rad" in setup["joint damping B_j"]  # the quick run: one damping
    assert "null-space compliance in {0.1} rad/(N m)" in setup["baseline"]
    assert f"{summary['clearance_at_rest'] * 1e3:.0f} mm from its faces" in setup["obstacles"]
    assert "two 0.1 m boxes beside link 3, 35 mm from its faces at rest" in setup["obstacles"]
    assert "gains = 'measured'" in setup["simulation"] and "runs of 12 s (pulse) and 10 s (step)" in setup["simulation"]


def test_the_paper_pages_fig2_table_holds_each_case(paper_page):
    summary, _, page = paper_page
    head, *rows = page.tables["table-fig2"]
    assert head[0] == "case" and len(rows) == 3
    for row, c in zip(rows, summary["fig2"], strict=True):
        assert row[0] == f"({c['label']})" and row[2] == f"{c['rows']} x {c['joints']}" and row[3] == str(c["rank"])
        assert row[4] == c["case"]
        assert float(row[5]) == pytest.approx(c["cost"], rel=5e-4)  # 4 significant digits
        assert float(row[6]) == pytest.approx(c["error_max"], rel=5e-4)
    assert [r[1] for r in rows] == ["4", "2, 3, 4, 5, 6", "6"]  # the virtual points' links (Fig. 2)


def test_the_paper_pages_runs_table_holds_every_run_in_mm(paper_page):
    summary, _, page = paper_page
    runs = summary["runs"]
    assert len(page.tables["table-runs"]) == 1 + len(runs)
    assert page.column("table-runs", "profile") == [r["profile"] for r in runs]
    for header, value in (
        ("peak x_e [mm]", lambda r: r["peak_end"][0]),
        ("peak y_v1 [mm]", lambda r: r["peak_virtual"][1]),
        ("final y_v1 [mm]", lambda r: r["final_virtual"][1]),
        ("min clearance [mm]", lambda r: r["min_clearance"]),
    ):
        shown = [float(x) for x in page.column("table-runs", header)]
        assert shown == pytest.approx([1e3 * value(r) for r in runs], abs=0.05 + 1e-9), header  # 0.1 mm shown
    hit = [float(x) for x in page.column("table-runs", "in collision [s]")]
    assert hit == pytest.approx([r["time_in_collision"] for r in runs], abs=0.005 + 1e-9)
    assert f"it cannot go below {summary['clearance_floor'] * 1e3:.0f} mm" in page.text


def test_the_runs_note_calls_peaks_what_they_are(paper_page):
    summary, _, page = paper_page
    assert all(min(r["peak_end"] + r["peak_virtual"]) >= 0.0 for r in summary["runs"])  # magnitudes
    assert "the largest |displacement| during the run, signed" not in page.text


def test_the_paper_pages_statics_table_holds_each_force(paper_page):
    summary, _, page = paper_page
    head, *rows = page.tables["table-statics"]
    assert [r[0] for r in rows] == list(summary["statics"])
    for row, s in zip(rows, summary["statics"].values(), strict=True):
        assert float(row[1]) == pytest.approx(s["measured_compliance"], abs=5e-6)  # 5 decimals [m/N]
        assert float(row[2]) == pytest.approx(s["desired_compliance"], abs=5e-6)
        assert float(row[3]) == pytest.approx(100 * s["compliance_error_rel"], abs=5e-3)  # 2 decimals [%]
        assert float(row[4]) == pytest.approx(s["virtual_over_end"], rel=0.05)  # 2 significant digits
    assert "error [%]" in head


def test_the_paper_pages_claims_are_the_summarys(paper_page):
    summary, _, page = paper_page
    claims = summary["claims"]
    assert [a["data-claim-id"] for a in page.row_attrs["table-claims"][1:]] == [c["id"] for c in claims]
    for row, c in zip(page.tables["table-claims"][1:], claims, strict=True):
        assert row[:3] == [c["claim"], c["source"], c["measured"]]
        assert row[3].startswith(c["verdict"]) and row[3].endswith(c["note"])


def test_the_paper_pages_figures_and_files(paper_page):
    _, paths, page = paper_page
    assert page.figures == {
        "figure-pulse": _src(paths["fig_pulse"]),
        "figure-step": _src(paths["fig_step"]),
        "figure-sweep": _src(paths["sweep"]),
        "figure-held-load": _src(paths["held_load"]),
    }
    for name in (
        "fig_pulse.png",
        "fig_step.png",
        "sweep.png",
        "held_load.png",
        "summary.json",
        REPORT,
        "run_complete.json",
        "runs/*.npz",
    ):
        assert name in page.text
    assert "Drag to turn the view" not in page.text  # no animation given: none shown


def test_the_paper_page_has_the_held_load_section_from_the_summary(paper_page):
    summary, _, page = paper_page
    held = summary["held_load"]
    assert "Compliance under a held load" in page.text
    fold = held["corrected_at_q_c"]["fold_N"]
    assert f"fold at {fold:.2f} N" in page.text
    peak = max(held["paper_law"]["compliance_y"])
    assert f"softens to {peak:.3f} m/N" in page.text
    if held["closed_loop"]:  # a source checkout: the closed-loop runs are set beside the statics
        assert "Where the runs settled, the statics and the closed loop agree to within" in page.text


def test_the_held_load_section_without_closed_loop_runs(tmp_path, read_page):
    held = {
        "c_star_y": 0.01,
        "paper_law": {"load_N": [0.0, 5.0], "compliance_y": [0.01, 0.2], "cross_motion": [0.0, 0.5], "fold_N": None},
        "corrected_at_q_c": {"fold_N": None},
        "load_aware": {"load_N": [0.5, 5.0], "compliance_y": [0.01, 0.0101], "cross_motion": [0, 0], "clipped": [0, 0]},
        "closed_loop": None,
    }
    section = held_load_section(held, _png(tmp_path / "h.png"))
    page = read_page(render_report(Report("t", "s", "c", sections=[section]), tmp_path / REPORT))
    assert set(page.figures) == {"figure-held-load"}
    assert "20 times C*" in page.text and "1.0e-02 (relative)" in page.text
    assert "does not fold along -y" in section.text and "branch fold" not in section.text
    assert "Drake" not in page.text  # no closed-loop runs: none mentioned
    held["paper_law"]["fold_N"] = 4.0
    held["corrected_at_q_c"]["fold_N"] = 6.45
    text = held_load_section(held, tmp_path / "h.png").text
    assert "its branch folds at 4.00 N" in text and "has its branch fold at 6.45 N" in text


def test_every_header_with_a_quantity_has_its_unit(paper_page):
    """(The same check as the browser's, on the page as written: it runs where Chromium is missing.)"""
    page = paper_page[2]
    headers = [h for t in ("table-runs", "table-statics", "table-fig2") for h in page.tables[t][0]]
    quantities = [h for h in headers if any(w in h for w in ("peak", "clearance", "compliance", "cost", "B_j", "|"))]
    assert quantities and all("[" in h and h.endswith("]") for h in quantities), quantities


# ---------------------------------------------------------------------------------- the demos
def test_the_obstacle_scene_page_holds_its_runs(tmp_path, read_page):
    summary = {
        "config": {"pulse_force": [0.0, -20.0, 0.0], "pulse_duration": 0.2, "pulse_start": 0.1,
                   "step_force": [0.0, -8.0, 0.0], "step_start": 0.3, "activation_distance": 0.06,
                   "full_distance": 0.02, "damping": 1.5, "null_compliance": 0.1, "time_step": 0.001, "duration": 2.0},
        "clearance_at_rest": 0.0351,
        "runs": [
            {"profile": "pulse", "controller": "active stiffness", "min_clearance": -0.01234, "t_min_clearance": 0.456,
             "final_clearance": 0.0349, "peak_end": [0.1016, 0.02, 0.0], "peak_virtual": [0.01, 0.0481, 0.0],
             "max_dK": None, "max_dK_refined_share": None},
            {"profile": "pulse", "controller": "obstacle-driven, planar rows", "min_clearance": 0.0188,
             "t_min_clearance": 0.31, "final_clearance": 0.035, "peak_end": [0.0904, 0.0, 0.0],
             "peak_virtual": [0.0, -0.0052, 0.0], "max_dK": 12.3456, "max_dK_refined_share": 0.0214},
        ],
    }  # fmt: skip
    paths = {"clearance_pulse": _png(tmp_path / "clearance_pulse.png"), "response_pulse": _png(tmp_path / "r.png")}
    paths["summary"] = tmp_path / "summary.json"
    page = read_page(obstacle_scene_report(tmp_path, summary, paths, "multipoint-ctrl demo obstacle-scene"))
    assert page.tables["table-runs"][1:] == [
        ["pulse", "active stiffness", "-12.3", "0.46", "34.9", "101.6", "48.1", "", ""],
        ["pulse", "obstacle-driven, planar rows", "18.8", "0.31", "35.0", "90.4", "-5.2", "12.35", "0.021"],
    ]
    setup = dict(page.tables["table-setup"][1:])
    assert "35 mm from the links at rest" in setup["obstacles"]
    assert setup["disturbances"] == "[0, -20, 0] N for 0.2 s from t = 0.1 s; [0, -8, 0] N held from t = 0.3 s"
    assert setup["obstacle-driven points"].startswith("active below 60 mm, full effect at 20 mm")
    assert setup["damping, null-space compliance"] == "B_j = 1.5 I N m s/rad, 0.1 rad/(N m), every controller"
    assert setup["simulation"] == "Drake, discrete plant at 1 ms, no contact, 2 s"
    assert page.figures == {"figure-clearance_pulse": _src(paths["clearance_pulse"]),
                            "figure-response_pulse": _src(paths["response_pulse"])}  # fmt: skip
    assert "Minimum link-obstacle clearance against time, every controller (pulse)." in page.text
    assert (
        "Stick figures with the boxes, end-point and v1 displacements, one column per controller (pulse)." in page.text
    )


@pytest.mark.parametrize(
    ("profile", "what"), [("step", "held from t = 0.5 s"), ("pulse", "a 0.2 s pulse from t = 0.5 s")]
)
def test_the_panda_page_holds_its_runs(profile, what, tmp_path, read_page):
    summary = {
        "config": {"profile": profile, "pulse_duration": 0.2, "pipe_radius": 0.04, "force": [0.0, 10.0, 0.0],
                   "torque": [0.0, 0.0, 1.0], "t_on": 0.5, "hand_compliance": [0.002, 0.002, 0.002, 0.05, 0.05, 0.05],
                   "elbow_compliance": 0.001, "damping": 5.0, "null_compliance": 0.2, "time_step": 0.002,
                   "duration": 3.0},
        "q_c": [0.0, -0.785398, 0.0, -2.356194, 0.0, 1.570796, 0.785398],
        "clearance_at_rest": 0.0502,
        "runs": [
            {"controller": "active stiffness", "min_clearance": -0.0031, "t_min_clearance": 1.234,
             "closest_link": "panda_link4", "final_hand": [0.003, 0.004, 0.0, 0.0, 0.03, 0.04], "fallback_count": 0},
            {"controller": "multi-point, obstacle-driven", "min_clearance": 0.0213, "t_min_clearance": 0.9,
             "closest_link": "panda_link5", "final_hand": [0.0, 0.0, -0.012, 0.2, 0.0, 0.0], "fallback_count": 3},
        ],
    }  # fmt: skip
    paths = {"clearance": _png(tmp_path / "clearance.png")}
    page = read_page(panda_report(tmp_path, summary, paths, "multipoint-ctrl demo panda"))
    # hand moved: |(3, 4, 0)| mm = 5 mm; turned: |(0, 0.03, 0.04)| rad = 0.05 rad
    assert page.tables["table-runs"][1:] == [
        ["active stiffness", "-3.1", "1.23", "panda_link4", "5.0", "0.050", "0"],
        ["multi-point, obstacle-driven", "21.3", "0.90", "panda_link5", "12.0", "0.200", "3"],
    ]
    setup = dict(page.tables["table-setup"][1:])
    assert setup["configuration q_c [rad]"] == "[0, -0.785, 0, -2.36, 0, 1.57, 0.785]"
    assert setup["pipe"] == "a vertical cylinder, radius 40 mm, 50 mm from the elbow at rest"
    assert setup["hand disturbance"] == f"force [0, 10, 0] N and torque [0, 0, 1] N m, world axes, {what}"
    assert setup["simulation"] == "Drake, discrete plant at 2 ms, no contact, 3 s"
    assert page.figures == {"figure-clearance": _src(paths["clearance"])}
    assert "clearance.png" in page.text and "run_complete.json" in page.text and "runs/*.npz" not in page.text
