"""The paper's obstacle experiment: setup, linear predictions, statics and the main job (quick)."""

import json

import numpy as np
import pytest

from multipoint_ctrl.apps.paper import experiment as paper


def test_linear_predictions_zero_for_multipoint_nonzero_for_baseline():
    pred = paper.linear_predictions()
    C_e = np.diag([0.05, 0.01, 0.01])
    for label in pred:  # both controllers give the end-point C*_e
        np.testing.assert_allclose(pred[label]["end"], C_e @ paper.PAPER_FORCE, atol=1e-12)
    assert np.max(np.abs(pred["multi-point"]["v1"])) < 1e-12
    assert np.linalg.norm(pred["active stiffness"]["v1"][:2]) > 0.1  # metres, for 20 N
    # the baseline's cross-compliance does not depend on its null-space compliance
    other = paper.linear_predictions(null_compliance_as=2.0)
    np.testing.assert_allclose(other["active stiffness"]["v1"], pred["active stiffness"]["v1"], rtol=1e-9)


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


def test_statics_match_the_desired_compliance(reproduced):
    """Small held force, settled: C*_e within 3 %, virtual point still (multi-point) or as predicted."""
    statics = json.loads(reproduced[1]["summary"].read_text())["statics"]
    for key, s in statics.items():
        assert s["compliance_error_rel"] < 0.03, key
        if key.startswith("multi-point"):
            assert s["virtual_over_end"] < 0.03, key
        else:
            assert s["virtual_over_end"] > 0.1, key  # the baseline's virtual point does move ...
            assert s["virtual_prediction_error"] < 0.03, key  # ... by (J C_j J^T)[3:, :3] F
