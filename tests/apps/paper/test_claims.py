"""The paper's claims next to the measurements (apps/paper/claims.py).

Each claim's verdict is tested on both sides of its threshold with a summary built here, and the
records of the session's ``reproduce --quick`` run are checked against the numbers recomputed from
its runs.
"""

from __future__ import annotations

import json

import pytest

from multipoint_ctrl.apps.paper.claims import CONFIRMED, NOT_CONFIRMED, PARTLY, paper_claims

IDS = ["virtual-point-stays", "end-point-alike", "virtual-compliance", "all-cases", "avoids-collision"]
FIG2_CASES = ("under-constrained", "over-constrained", "singular")


def _summary(
    *,
    ratios=(0.25, 0.22),
    pulse_peak_x=(0.25, 0.75),
    statics_mp=1e-9,
    statics_err=(0.008, 0.0005),
    error_a=3e-15,
    cases=FIG2_CASES,
    pulse_clearance=(0.02, -0.017),
    step_clearance=-0.065,
) -> dict:
    """A summary as ``reproduce`` writes it, with the numbers the claims read given.

    ``pulse_peak_x``: peak x_e (multi-point, active stiffness) under the pulse [m];
    ``pulse_clearance``: their minimum clearances [m]; ``statics_err``: the compliance errors
    (multi-point, active stiffness) [1].
    """

    def run(profile, controller, peak_x, clearance):
        return {"profile": profile, "controller": controller, "damping": 1.0, "peak_end": [peak_x, 0.04, 0.07],
                "min_clearance": clearance}  # fmt: skip

    return {
        "runs": [
            run("pulse", "multi-point", pulse_peak_x[0], pulse_clearance[0]),
            run("pulse", "active stiffness", pulse_peak_x[1], pulse_clearance[1]),
            run("step", "multi-point", 0.7, step_clearance),
            run("step", "active stiffness", 1.0, step_clearance),
        ],
        "ratios": [{"ratio": r, "peak_y_v1_mp": 0.05 * r, "peak_y_v1_as": 0.05} for r in ratios],
        "statics": {
            "multi-point, F along x": {
                "compliance_error_rel": statics_err[0],
                "virtual_over_end": statics_mp,
                "virtual_prediction_error": statics_mp,
            },
            "active stiffness, F along x": {
                "compliance_error_rel": statics_err[1],
                "virtual_over_end": 0.5,
                "virtual_prediction_error": 0.013,
            },
        },  # fmt: skip
        "fig2": [
            {"label": label, "rank": rank, "case": case, "cost": cost, "error_max": err}
            for label, rank, case, cost, err in zip(
                "abc", (6, 7, 4), cases, (1e-14, 0.121, 0.051), (error_a, 0.049, 0.025), strict=True
            )
        ],
    }


def _claim(summary: dict, claim_id: str) -> dict:
    return {c["id"]: c for c in paper_claims(summary)}[claim_id]


def test_every_claim_in_the_reports_order_with_its_fields():
    claims = paper_claims(_summary())
    assert [c["id"] for c in claims] == IDS
    for c in claims:
        assert set(c) == {"id", "claim", "source", "measured", "values", "verdict", "note"}
        assert c["verdict"] in (CONFIRMED, PARTLY, NOT_CONFIRMED) and c["claim"] and c["source"]
    json.dumps(claims)  # plain records, for summary.json


@pytest.mark.parametrize(
    ("ratios", "verdict"),
    [((0.25, 0.49), CONFIRMED), ((0.25, 0.5), NOT_CONFIRMED), ((0.25, -0.6), NOT_CONFIRMED)],
)
def test_the_virtual_point_stays_where_every_ratio_is_below_one_half(ratios, verdict):
    c = _claim(_summary(ratios=ratios), "virtual-point-stays")
    assert c["verdict"] == verdict
    assert c["values"] == {"ratio_min": 0.25, "ratio_max": abs(ratios[1]), "n_settings": 2}


def test_the_virtual_points_measurement_spans_the_settings_in_mm():
    c = _claim(_summary(ratios=(0.25, 0.49)), "virtual-point-stays")
    # multi-point: 0.05 m times each ratio; active stiffness: 0.05 m in both, one number
    assert c["measured"].startswith(
        "peak |y_v1| towards the obstacles: multi-point 12.5-24.5 mm, active stiffness 50.0 mm;"
    )
    assert "ratio 0.25-0.49 over all 2 settings" in c["measured"]


@pytest.mark.parametrize(("as_peak_x", "verdict"), [(0.375, CONFIRMED), (0.376, PARTLY)])
def test_the_end_point_is_alike_until_the_baselines_pulse_peak_is_above_one_and_a_half_times(as_peak_x, verdict):
    c = _claim(_summary(pulse_peak_x=(0.25, as_peak_x)), "end-point-alike")  # 0.375 / 0.25 = 1.5 exactly
    assert c["verdict"] == verdict
    assert c["values"]["pulse_peak_x_ratio_max"] == pytest.approx(as_peak_x / 0.25, rel=1e-15)
    assert c["values"]["statics_error_max_percent"] == pytest.approx(0.8, rel=1e-12)  # the larger of both errors


@pytest.mark.parametrize(("mp_over_end", "verdict"), [(0.99e-3, CONFIRMED), (1e-3, NOT_CONFIRMED)])
def test_the_virtual_compliance_is_controlled_where_the_virtual_point_moves_below_a_thousandth(mp_over_end, verdict):
    c = _claim(_summary(statics_mp=mp_over_end), "virtual-compliance")
    assert c["verdict"] == verdict
    assert c["values"] == {"mp_virtual_over_end_max": mp_over_end, "as_virtual_over_end_min": 0.5}


@pytest.mark.parametrize(
    ("error_a", "cases", "verdict"),
    [
        (3e-15, FIG2_CASES, CONFIRMED),
        (1e-12, FIG2_CASES, NOT_CONFIRMED),  # (a) is solved exactly, to round-off
        (3e-15, ("under-constrained", "singular", "over-constrained"), NOT_CONFIRMED),
    ],
)
def test_all_cases_need_the_three_cases_and_an_exact_under_constrained_solution(error_a, cases, verdict):
    c = _claim(_summary(error_a=error_a, cases=cases), "all-cases")
    assert c["verdict"] == verdict
    assert c["values"]["a"] == {"rank": 6, "case": cases[0], "cost": 1e-14}


@pytest.mark.parametrize(
    ("pulse_clearance", "verdict"),
    [((0.001, -0.001), PARTLY), ((0.0, -0.01), NOT_CONFIRMED), ((0.01, 0.0), NOT_CONFIRMED)],
)
def test_collision_is_avoided_where_under_the_pulse_only_the_baseline_collides(pulse_clearance, verdict):
    c = _claim(_summary(pulse_clearance=pulse_clearance), "avoids-collision")
    assert c["verdict"] == verdict  # "partly" at best: under the held step both arms go through the boxes
    assert c["values"] == {
        "pulse_mp_min_clearance_mm": pytest.approx(pulse_clearance[0] * 1e3, rel=1e-12),
        "pulse_as_max_clearance_mm": pytest.approx(pulse_clearance[1] * 1e3, rel=1e-12),
        "step_min_clearance_mm": pytest.approx(-65.0, rel=1e-12),
    }


def test_the_quick_runs_claims_hold_the_numbers_of_its_runs(quick_reproduce):
    """The records of ``reproduce --quick`` against the runs' numbers, recomputed here from the runs.

    The verdicts are far from their thresholds on this set-up (ratio ~0.25 of 0.5, pulse x ratio
    ~3.5 of 1.5, virtual-point motion ~1e-9 of 1e-3, clearances tens of mm either side of 0), so
    they hold on any machine.
    """
    summary = json.loads(quick_reproduce["paths"]["summary"].read_text())
    claims = {c["id"]: c for c in paper_claims(summary)}
    runs = summary["runs"]

    def run(profile, controller):
        (r,) = [x for x in runs if x["profile"] == profile and x["controller"] == controller]  # quick: one each
        return r

    ratios = [run(p, "multi-point")["peak_virtual"][1] / run(p, "active stiffness")["peak_virtual"][1]
              for p in ("pulse", "step")]  # fmt: skip
    v = claims["virtual-point-stays"]["values"]
    assert (v["ratio_min"], v["ratio_max"]) == (
        pytest.approx(min(ratios), rel=1e-12),
        pytest.approx(max(ratios), rel=1e-12),
    )
    x_ratio = run("pulse", "active stiffness")["peak_end"][0] / run("pulse", "multi-point")["peak_end"][0]
    assert claims["end-point-alike"]["values"]["pulse_peak_x_ratio_max"] == pytest.approx(x_ratio, rel=1e-12)
    c = claims["avoids-collision"]["values"]
    assert c["pulse_mp_min_clearance_mm"] == pytest.approx(
        run("pulse", "multi-point")["min_clearance"] * 1e3, rel=1e-12
    )
    assert c["pulse_as_max_clearance_mm"] == pytest.approx(
        run("pulse", "active stiffness")["min_clearance"] * 1e3, rel=1e-12
    )
    assert [claims[i]["verdict"] for i in IDS] == [CONFIRMED, PARTLY, CONFIRMED, CONFIRMED, PARTLY]
