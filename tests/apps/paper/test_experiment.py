"""The paper's obstacle experiment (apps/paper/experiment.py): the linear predictions of both controllers, the
statics check (read from the session's ``reproduce --quick`` run)."""

import json

import numpy as np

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


def test_statics_match_the_desired_compliance(quick_reproduce):
    """Small held force, settled: C*_e within 3 %, virtual point still (multi-point) or as predicted."""
    statics = json.loads(quick_reproduce["paths"]["summary"].read_text())["statics"]
    for key, s in statics.items():
        assert s["compliance_error_rel"] < 0.03, key
        if key.startswith("multi-point"):
            assert s["virtual_over_end"] < 0.03, key
        else:
            assert s["virtual_over_end"] > 0.1, key  # the baseline's virtual point does move ...
            assert s["virtual_prediction_error"] < 0.03, key  # ... by (J C_j J^T)[3:, :3] F
