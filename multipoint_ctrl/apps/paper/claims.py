"""The paper's claims next to what ``reproduce`` measured: one plain record per claim, for the summary and the report.

Each record: ``id``, ``claim`` (the paper's words), ``source`` (where the paper says it),
``measured`` (the measurement in words, with units), ``values`` (the numbers behind it) and
``verdict`` ("confirmed", "partly" or "not confirmed"), with ``note`` saying why where it is not
plainly confirmed. The records are computed from the summary alone, so the report and
``summary.json`` cannot disagree.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["paper_claims", "CONFIRMED", "PARTLY", "NOT_CONFIRMED"]

CONFIRMED, PARTLY, NOT_CONFIRMED = "confirmed", "partly", "not confirmed"


def _span(values: Sequence[float], fmt: str = ".2f") -> str:
    lo, hi = min(values), max(values)
    return f"{lo:{fmt}}" if f"{lo:{fmt}}" == f"{hi:{fmt}}" else f"{lo:{fmt}}-{hi:{fmt}}"


def _virtual_point(summary: Mapping[str, Any]) -> dict[str, Any]:
    ratios = [abs(r["ratio"]) for r in summary["ratios"]]
    mp = [abs(r["peak_y_v1_mp"]) * 1e3 for r in summary["ratios"]]
    as_ = [abs(r["peak_y_v1_as"]) * 1e3 for r in summary["ratios"]]
    return {
        "id": "virtual-point-stays",
        "claim": "With multi-point control the virtual end-point displacements are very small (Fig. 4); under active "
        "stiffness control large virtual end-point displacements occur in the direction of the obstacle (Fig. 5).",
        "source": "section 4, Fig. 4 and Fig. 5",
        "measured": f"peak |y_v1| towards the obstacles: multi-point {_span(mp, '.1f')} mm, active stiffness "
        f"{_span(as_, '.1f')} mm; ratio {_span(ratios)} over all {len(ratios)} settings "
        "of profile, damping and baseline",
        "values": {"ratio_min": min(ratios), "ratio_max": max(ratios), "n_settings": len(ratios)},
        "verdict": CONFIRMED if max(ratios) < 0.5 else NOT_CONFIRMED,
        "note": "",
    }


def _end_point(summary: Mapping[str, Any]) -> dict[str, Any]:
    statics = summary["statics"] or {}
    errs = [100 * s["compliance_error_rel"] for s in statics.values()]
    runs = summary["runs"]
    pulse_ratio = []
    for r in runs:
        if r["profile"] == "pulse" and r["controller"] == "active stiffness":
            mp = next(
                x
                for x in runs
                if x["profile"] == "pulse" and x["controller"] == "multi-point" and x["damping"] == r["damping"]
            )
            pulse_ratio.append(abs(r["peak_end"][0]) / abs(mp["peak_end"][0]))
    return {
        "id": "end-point-alike",
        "claim": "The response of the actual end-point is almost the same between Fig. 4 and Fig. 5.",
        "source": "section 4",
        "measured": f"statics: end-point compliance within {max(errs):.2f} % of C*_e for both controllers; "
        f"under the pulse, peak x_e of active stiffness / multi-point = {_span(pulse_ratio, '.1f')}",
        "values": {
            "statics_error_max_percent": max(errs),
            "pulse_peak_x_ratio_min": min(pulse_ratio),
            "pulse_peak_x_ratio_max": max(pulse_ratio),
        },
        "verdict": PARTLY if max(pulse_ratio) > 1.5 else CONFIRMED,
        "note": "Alike in statics, where both give C*_e exactly; dynamically the same B_j damps the two controllers' "
        "modes differently.",
    }


def _statics(summary: Mapping[str, Any]) -> dict[str, Any]:
    statics = summary["statics"] or {}
    mp = [s["virtual_over_end"] for k, s in statics.items() if k.startswith("multi-point")]
    as_ = [s["virtual_over_end"] for k, s in statics.items() if k.startswith("active stiffness")]
    miss = [s["virtual_prediction_error"] for k, s in statics.items() if k.startswith("active stiffness")]
    return {
        "id": "virtual-compliance",
        "claim": "The joint compliance derived here is able to control the virtual end-point compliance.",
        "source": "abstract, eq. (16)",
        "measured": f"0.1 N held at the end-point, settled: |d_v1| / |d_end| = {max(mp):.0e} (multi-point), "
        f"{_span(as_)} (active stiffness, within {100 * max(miss):.1f} % of (J C_j J^T)_10 F)",
        "values": {"mp_virtual_over_end_max": max(mp), "as_virtual_over_end_min": min(as_)},
        "verdict": CONFIRMED if max(mp) < 1e-3 else NOT_CONFIRMED,
        "note": "",
    }


def _cases(summary: Mapping[str, Any]) -> dict[str, Any]:
    rows = {c["label"]: c for c in summary["fig2"]}
    expected = {"a": "under-constrained", "b": "over-constrained", "c": "singular"}
    ok = all(rows[k]["case"] == v for k, v in expected.items()) and rows["a"]["error_max"] < 1e-12
    return {
        "id": "all-cases",
        "claim": "The method can be applied to all kinematic conditions of the manipulator, including the redundant, "
        "over-constrained and singular cases (Fig. 2).",
        "source": "conclusion, Fig. 2",
        "measured": f"(a) rank {rows['a']['rank']}, {rows['a']['case']}, max |J C_j J^T - C*| = "
        f"{rows['a']['error_max']:.0e}; (b) rank {rows['b']['rank']}, {rows['b']['case']}, cost "
        f"{rows['b']['cost']:.3f}; (c) rank {rows['c']['rank']}, {rows['c']['case']}, cost {rows['c']['cost']:.3f}",
        "values": {k: {"rank": c["rank"], "case": c["case"], "cost": c["cost"]} for k, c in rows.items()},
        "verdict": CONFIRMED if ok else NOT_CONFIRMED,
        "note": "(b) and (c) are least-squares fits; their costs equal scipy's optimum of eq. (11) in the tests.",
    }


def _collision(summary: Mapping[str, Any]) -> dict[str, Any]:
    runs = summary["runs"]
    pulse_mp = [r["min_clearance"] * 1e3 for r in runs if r["profile"] == "pulse" and r["controller"] == "multi-point"]
    pulse_as = [
        r["min_clearance"] * 1e3 for r in runs if r["profile"] == "pulse" and r["controller"] == "active stiffness"
    ]
    step = [r["min_clearance"] * 1e3 for r in runs if r["profile"] == "step"]
    pulse_ok = min(pulse_mp) > 0 and max(pulse_as) < 0
    return {
        "id": "avoids-collision",
        "claim": "Controlling the virtual end-point compliance avoids a collision with the obstacles caused by "
        "disturbance forces.",
        "source": "introduction, section 4",
        "measured": f"minimum clearance, 0.1 s pulse: multi-point {_span(pulse_mp, '.1f')} mm, active stiffness "
        f"{_span(pulse_as, '.1f')} mm; held step: {_span(step, '.1f')} mm for both (through the boxes)",
        "values": {
            "pulse_mp_min_clearance_mm": min(pulse_mp),
            "pulse_as_max_clearance_mm": max(pulse_as),
            "step_min_clearance_mm": min(step),
        },
        "verdict": PARTLY if pulse_ok else NOT_CONFIRMED,
        "note": "Confirmed for the pulse; 20 N held is far outside the linear range (C*_e f is 1 m), and both arms "
        "pass through the boxes (no contact is simulated).",
    }


def paper_claims(summary: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The paper's claims, each next to what the run measured.

    Args:
        summary: ``reproduce``'s summary: "runs" (with "min_clearance"), "ratios", "statics", "fig2".

    Returns:
        One record per claim (see the module docstring), in the order the report shows them.
    """
    return [_virtual_point(summary), _end_point(summary), _statics(summary), _cases(summary), _collision(summary)]
