"""Compliance under a held load, from the statics: the paper's law against the load-aware law on the paper arm.

The paper's six-link arm at ``q_c`` holds an end-point load ``F`` along ``-y``. For each law the
static equilibrium under ``F`` and the arm's tangent stiffness there give the end-point's
compliance along ``y`` (``C* = 0.01`` m/N) and the virtual point's motion under a small extra
force, with no simulation:

* the paper's law, ``tau = -K_paper(q_c) (q - q_c)``: its equilibrium ``K (q - q_c) = J(q)^T F``
  followed from ``q_c`` by pseudo-arclength continuation in ``F``
  (:func:`~multipoint_ctrl.kinematics.load.held_setpoint_branch`), tangent stiffness ``K + K_g(q)``;
* Chen and Kao's correction with the set-point kept at ``q_c``: the load where its branch folds
  (:func:`~multipoint_ctrl.kinematics.load.corrected_setpoint_branch`);
* the load-aware law (``load="port"``): ``q*`` and ``K`` of
  :func:`~multipoint_ctrl.kinematics.load.loaded_gains`, tangent stiffness ``K + K_g(q*)``.

Next to them, where ``benchmarks/results/bench_load.json`` is found (a source checkout), the
closed-loop measurements of ``benchmarks/bench_load.py``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ...kinematics import robots
from ...kinematics.load import (
    corrected_setpoint_branch,
    fold_of,
    geometric_stiffness,
    held_setpoint_branch,
    loaded_gains,
    tangent_compliance,
)
from ...kinematics.multipoint import MultiPointCompliance
from ..scenarios import PAPER_Q_C, paper_points

__all__ = ["held_load_statics", "along_y", "BENCH_RESULTS", "LOADS", "C_STAR_Y", "BRANCH_STEP"]

#: the closed-loop results of ``benchmarks/bench_load.py`` in a source checkout
BENCH_RESULTS = Path(__file__).resolve().parents[3] / "benchmarks" / "results" / "bench_load.json"

#: the held loads of the load-aware law's curve [N]
LOADS = tuple(float(x) for x in np.round(np.arange(0.5, 20.01, 0.5), 2))

#: the end-point's asked compliance along y [m/N]
C_STAR_Y = 0.01

#: the continuation's arclength step in ``[q (rad), F (N)]``: against half the step, the paper's law's
#: largest compliance moves by 1e-5 of itself and the fold's load by 3e-5 N
BRANCH_STEP = 0.1

#: the unit load: 1 N along -y at the end-point
_UNIT = {"end": np.array([0.0, -1.0, 0.0, 0.0, 0.0, 0.0])}


def along_y(mp: MultiPointCompliance, q: np.ndarray, K_t: np.ndarray) -> tuple[float, float]:
    """The end-point's compliance along y [m/N], and the virtual point's motion over the end-point's under ``dF``.

    ``K_t`` is the arm's tangent stiffness at ``q`` [N m/rad].
    """
    C = tangent_compliance(mp, q, K_t)
    end, v1 = C["end/end"][:, 1], C["v1/end"][:, 1]
    return float(end[1]), float(np.linalg.norm(v1[:2]) / np.linalg.norm(end[:2]))


def _bench_rows(path: Path) -> list[dict[str, Any]] | None:
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    keys = ("load_N", "corrected", "tangent_compliance_y_m_per_N", "cross_motion_ratio", "settled")
    return [{**{k: r[k] for k in keys}, "dF_N": data["settings"]["dF_N"]} for r in data["paper_arm"]]


def held_load_statics(*, bench: Path | None = BENCH_RESULTS, load_max: float = 20.0) -> dict[str, Any]:
    """The curves of compliance against held load, as ``summary.json`` records them.

    Args:
        bench: ``bench_load.json`` to set beside the statics (skipped where the file is missing), or None.
        load_max: the largest load [N].

    Returns:
        ``{"c_star_y", "paper_law": {"load_N", "compliance_y", "cross_motion", "fold_N"},
        "corrected_at_q_c": {"fold_N"}, "load_aware": {"load_N", "compliance_y", "cross_motion",
        "clipped"}, "closed_loop": bench rows or None}`` (each row with ``statics_compliance_y``, the
        statics at the middle of its secant, ``F + dF/2``); compliances in m/N, ``cross_motion`` the
        virtual point's motion over the end-point's (asked 0), ``fold_N`` None where the branch does not fold.
    """
    mp = MultiPointCompliance(robots.load("planar_6link"), paper_points())
    K = mp.stiffness(PAPER_Q_C)[0]
    paper = held_setpoint_branch(mp, PAPER_Q_C, K, _UNIT, ds=BRANCH_STEP, load_max=load_max, max_steps=2000)
    keep = paper.load <= load_max
    curve = [
        along_y(mp, q, K + lam * geometric_stiffness(mp, q, _UNIT)) for q, lam in zip(paper.q, paper.load, strict=True)
    ]
    paper_fold = fold_of(paper)
    corrected = corrected_setpoint_branch(mp, PAPER_Q_C, _UNIT, ds=BRANCH_STEP, load_max=load_max, fall=0.2)
    corrected_fold = fold_of(corrected)
    aware: dict[str, list[Any]] = {"load_N": [], "compliance_y": [], "cross_motion": [], "clipped": []}
    start = None
    for F in (x for x in LOADS if x <= load_max):
        W = {"end": F * _UNIT["end"]}
        L = loaded_gains(mp, PAPER_Q_C, W, start=start)
        start = (L.q_star, W)
        c, cross = along_y(mp, L.q_star, L.K + geometric_stiffness(mp, L.q_star, W))
        for k, v in zip(aware, (F, c, cross, L.clipped), strict=True):
            aware[k].append(v)
    rows = _bench_rows(bench) if bench is not None else None
    # the statics at the middle of each run's secant, F + dF/2, interpolated (neither curve folds)
    for r in rows or []:
        x, y = (
            (aware["load_N"], aware["compliance_y"]) if r["corrected"] else (paper.load[keep], np.array(curve)[keep, 0])
        )
        r["statics_compliance_y"] = float(np.interp(r["load_N"] + 0.5 * r["dF_N"], x, y))
    return {
        "c_star_y": C_STAR_Y,
        "paper_law": {
            "load_N": paper.load[keep].tolist(),
            "compliance_y": [c for (c, _), k in zip(curve, keep, strict=True) if k],
            "cross_motion": [x for (_, x), k in zip(curve, keep, strict=True) if k],
            "fold_N": None if paper_fold is None else paper_fold[0],
        },
        "corrected_at_q_c": {"fold_N": None if corrected_fold is None else corrected_fold[0]},
        "load_aware": aware,
        "closed_loop": rows,
    }
