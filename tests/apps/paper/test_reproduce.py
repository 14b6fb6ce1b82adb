"""``multipoint-ctrl reproduce`` (apps/paper/reproduce.py): every file of the session's ``--quick`` run and the paper's
claim in its runs."""

import json

import pytest


@pytest.fixture(scope="module")
def reproduced(quick_reproduce):
    """``(out, paths, progress lines)`` of the session's ``reproduce --quick`` run."""
    return quick_reproduce["out"], quick_reproduce["paths"], quick_reproduce["stdout"].splitlines()


def test_reproduce_writes_everything(reproduced):
    out, paths, messages = reproduced
    for key in ("fig2", "fig_pulse", "fig_step", "sweep", "summary", "summary_txt", "animation"):
        assert paths[key].is_file() and paths[key].stat().st_size > 0, key
    assert paths["fig_pulse"].read_bytes()[:4] == b"\x89PNG"
    html = paths["animation"].read_text()
    assert "<html" in html.lower() and "meshcat" in html.lower()
    assert any("[4/4]" in m for m in messages)  # progress was reported per run
    summary = json.loads(paths["summary"].read_text())
    assert len(summary["runs"]) == 4 and len(summary["ratios"]) == 2
    assert {c["case"] for c in summary["fig2"]} == {"under-constrained", "over-constrained", "singular"}


def test_multipoint_keeps_virtual_point_closer_than_baseline(reproduced):
    """The paper's claim (Fig. 4 vs Fig. 5), in every run of the quick sweep."""
    summary = json.loads(reproduced[1]["summary"].read_text())
    for r in summary["ratios"]:
        assert abs(r["peak_y_v1_mp"]) < abs(r["peak_y_v1_as"]), r
    runs = {(r["profile"], r["controller"]): r for r in summary["runs"]}
    # with the pulse, only the baseline's arm reaches the obstacles (clearance 35 mm at rest)
    assert runs[("pulse", "multi-point")]["min_clearance"] > 0.0
    assert runs[("pulse", "active stiffness")]["min_clearance"] < runs[("pulse", "multi-point")]["min_clearance"]
    assert summary["clearance_at_rest"] == pytest.approx(0.035, abs=1e-6)
