#!/usr/bin/env python
"""Solver benchmark: the multi-point compliance solve against the floor of numpy.

Measured side by side in one run (absolute times on a shared 2-core machine are noise; the ratios
are the result):

* ``solve_joint_compliance`` (validation included) on the paper's 6 x 6 case (six-link arm at
  ``q_c``, end-point and a virtual point on link 3) and on the 18 x 7 over-constrained case of
  Fig. 2 (b), against
  (i) one ``numpy.linalg.svd`` of the same ``J`` (the floor of the general path),
  (ii) the literal transcription of eq. (7), (14)-(16) with ``np.linalg.pinv`` and explicit
  inverses (what a reader of the paper would write),
  (iii) a numerical minimisation of eq. (11) over symmetric ``C_jb`` with ``scipy.optimize``
  followed by eq. (16) (what the closed form saves);
  and a check that the three give the same ``C_joint``;
* ``core.solver.solve`` alone (on a prepared problem), ``MultiPointCompliance.solve(q)`` (Pinocchio
  kinematics included) and ``MultiPointCompliance.jacobian(q)`` (kinematics alone);
* a growth sweep on planar chains of m = 6 ... 60 joints (links 0.2 m, URDFs written to a temporary
  folder) with n = 1 ... 20 points (the end-point and n - 1 virtual points spread along the
  chain, planar rows: 3 n rows), with a log-log plot and fitted slopes.

Timing: ``time.perf_counter`` around loops of many calls; every function of a comparison runs once
per batch, in an order rotated from batch to batch, and the result is the median over batches (the
ratios are medians of the per-batch ratios). The environment (threads, GC) is left as it is; the
load average is recorded. Caution: OpenBLAS runs 45 x 45 ... 60 x 60 factorisations on two threads,
and while another process holds the second core a 60 x 60 SVD slows from ~0.45 ms to several ms;
the growth sweep therefore visits the grid in several passes and takes medians over all of them.

Every function is warmed up before it is calibrated and timed: the first calls of a large
factorisation pay for OpenBLAS's thread start-up and allocations (a first 60 x 60 SVD can take
tens of milliseconds, a warm one under 1 ms).

Usage::

    python benchmarks/bench_solver.py                    # full run
    python benchmarks/bench_solver.py --quick            # a short run, a few seconds
    python benchmarks/bench_solver.py --update-results   # also replace the tracked benchmarks/results/

Writes ``bench_solver.json`` and ``bench_solver_growth.png`` (``*_quick.*`` with ``--quick``) into
``--out`` (default ``benchmarks/out/``, git-ignored); the tracked files in ``benchmarks/results/``
change only with ``--update-results``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import scipy
import scipy.optimize

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.paper.cases import FIG2_Q, fig2_points
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, rot_z
from multipoint_ctrl.core.points import CompliancePoint
from multipoint_ctrl.core.solver import prepare, solve, solve_joint_compliance
from multipoint_ctrl.kinematics import robots
from multipoint_ctrl.kinematics.multipoint import MultiPointCompliance
from multipoint_ctrl.kinematics.robot_model import RobotModel

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
OUT = HERE / "out"
#: warm-up before calibration: at least this many calls and this long [s]
WARMUP_CALLS, WARMUP_S = 5, 0.05

#: The paper's experiment (Section 4, Table 1): six-link arm, q_c [rad], null-space compliance.
Q_C = PAPER_Q_C
NULL_COMPLIANCE = 0.1
PLANAR_COMPLIANCE = (0.05, 0.01, 0.01)
LINK_LENGTH = 0.2

#: Targets: ratio limits (measured / one numpy SVD of the same J) and the growth limit.
TARGET_SJC_RATIO = 2.5
TARGET_MP_RATIO = 2.0
TARGET_M60_N20_MS = 0.5


# ---------------------------------------------------------------------------------------------
# machine


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=HERE.parent, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def machine_info() -> dict:
    """Platform, CPU, versions, BLAS (numpy's build config, threadpoolctl if installed), git state."""
    info = {
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor() or None,
        "cpu_count": os.cpu_count(),
        "cpu_affinity": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "python": sys.version.split()[0],
        "python_implementation": platform.python_implementation(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "pinocchio": pin.__version__,
        "multipoint_ctrl": getattr(mpc, "__version__", None),
        # read only: the benchmark sets nothing
        "env": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")},
    }
    try:
        with open("/proc/cpuinfo") as f:
            names = [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
        info["cpu_model"] = names[0] if names else None
    except OSError:
        info["cpu_model"] = None
    try:
        cfg = np.show_config(mode="dicts")
        deps = cfg.get("Build Dependencies", {})
        info["numpy_blas"] = {
            k: {kk: deps[k].get(kk) for kk in ("name", "version", "openblas configuration")}
            for k in ("blas", "lapack")
            if k in deps
        }
        simd = cfg.get("SIMD Extensions", {})
        info["numpy_simd_found"] = simd.get("found")
    except Exception as exc:  # numpy < 1.25 has no mode="dicts"
        info["numpy_blas"] = f"unavailable: {exc}"
    try:
        import threadpoolctl

        info["threadpoolctl"] = [
            {
                k: d.get(k)
                for k in ("user_api", "internal_api", "version", "num_threads", "threading_layer", "architecture")
            }
            for d in threadpoolctl.threadpool_info()
        ]
    except ImportError:
        info["threadpoolctl"] = "not installed"
    info["git_head"] = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--", "multipoint_ctrl")
    info["core_uncommitted_changes"] = None if status is None else [s for s in status.splitlines() if s]
    return info


# ---------------------------------------------------------------------------------------------
# timing


def warm_up(f, calls: int = WARMUP_CALLS, seconds: float = WARMUP_S) -> None:
    """Call ``f`` at least ``calls`` times and for at least ``seconds``, untimed."""
    t0 = time.perf_counter()
    k = 0
    while k < calls or time.perf_counter() - t0 < seconds:
        f()
        k += 1


def _calibrate(f, batch_s: float) -> int:
    """Calls per batch so that one batch of ``f`` takes about ``batch_s`` (after a warm-up)."""
    warm_up(f)
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            f()
        dt = time.perf_counter() - t0
        if dt > 0.2 * batch_s or n >= 1 << 20:
            return max(1, int(round(n * batch_s / max(dt, 1e-9))))
        n *= 4


def run_batches(funcs: dict, reps: dict, batches: int, store: dict, offset: int = 0) -> None:
    """Append ``batches`` per-call times [s] of each function to ``store``, order rotated per batch."""
    names = list(funcs)
    for b in range(batches):
        r = (b + offset) % len(names)
        for k in names[r:] + names[:r]:
            f, n = funcs[k], reps[k]
            t0 = time.perf_counter()
            for _ in range(n):
                f()
            store.setdefault(k, []).append((time.perf_counter() - t0) / n)


def summarise(store: dict, ref: str, reps: dict) -> dict:
    """Medians [us], minima, interquartile spread and the median per-batch ratio to ``ref``."""
    t = {k: np.array(v) * 1e6 for k, v in store.items()}
    return {
        "median_us": {k: float(np.median(v)) for k, v in t.items()},
        "min_us": {k: float(np.min(v)) for k, v in t.items()},
        "iqr_over_median": {k: float(np.subtract(*np.percentile(v, [75, 25])) / np.median(v)) for k, v in t.items()},
        "ratio_to_" + ref: {k: float(np.median(t[k] / t[ref])) for k in t},
        "calls_per_batch": dict(reps),
        "batches": len(t[ref]),
    }


def compare(funcs: dict, *, ref: str, batches: int, batch_s: float) -> dict:
    """Time ``funcs`` side by side: median per-call time [us] and median per-batch ratio to ``ref``."""
    reps = {k: _calibrate(f, batch_s) for k, f in funcs.items()}
    store: dict = {}
    run_batches(funcs, reps, batches, store)
    return summarise(store, ref, reps)


# ---------------------------------------------------------------------------------------------
# references: the paper as written, and eq. (11) minimised numerically


def _rank(s: np.ndarray, rows: int, m: int) -> int:
    """numpy's matrix_rank rule, the solver's default: s > max(rows, m) eps s_max."""
    return int(np.sum(s > max(rows, m) * np.finfo(float).eps * s[0]))


def literal_eq14_16(J, C_des, W=None, null_compliance=NULL_COMPLIANCE):
    """Eq. (7), (14)-(16) transcribed as a reader of the paper would write them.

    ``J_a = U_p S_p``, ``J_b = V_p^T`` from an SVD (eq. 7); ``(W J_a)^# = ((W J_a)^T W J_a)^-1 (W J_a)^T``
    (eq. 15); ``C_jb`` by eq. (14); ``C_j = J_b^+ C_jb (J_b^T)^+ + [Z - J_b^+ J_b Z (J_b^+ J_b)^T]``
    (eq. 16) with ``np.linalg.pinv`` and ``Z = n I`` (whose bracket is ``n (I - P)``, the solver's
    ``null_compliance = n``); then ``K_j = C_j^-1``, ``C = J C_j J^T`` (eq. 5) and ``G`` (eq. 11).
    """
    rows, m = J.shape
    W = np.eye(rows) if W is None else np.asarray(W)
    U, s, Vt = np.linalg.svd(J)
    p = _rank(s, rows, m)
    J_a = U[:, :p] @ np.diag(s[:p])
    J_b = Vt[:p, :]
    WJa = W @ J_a
    WJa_sharp = np.linalg.inv(WJa.T @ WJa) @ WJa.T  # eq. (15)
    C_jb = WJa_sharp @ W @ C_des @ W.T @ WJa_sharp.T  # eq. (14)
    J_b_pinv = np.linalg.pinv(J_b)
    P = J_b_pinv @ J_b
    Z = null_compliance * np.eye(m)
    C_j = J_b_pinv @ C_jb @ np.linalg.pinv(J_b.T) + (Z - P @ Z @ P.T)  # eq. (16)
    K_j = np.linalg.inv(C_j)
    C = J @ C_j @ J.T
    G = np.linalg.norm(W @ (C_des - C) @ W.T)
    return C_j, K_j, C, G


def optimise_eq11(J, C_des, W=None, null_compliance=NULL_COMPLIANCE, *, info: dict | None = None):
    """Eq. (11) minimised over symmetric ``C_jb`` with ``scipy.optimize.minimize`` (BFGS, analytic
    gradient, ``J_a``, ``J_b`` from an SVD), then eq. (16) as in :func:`literal_eq14_16`.

    ``G^2 = ||D - A X A^T||_F^2`` with ``A = W J_a``, ``D = W C* W^T``; its gradient in ``X`` is
    ``-2 A^T (D - A X A^T) A``, an off-diagonal entry of the upper triangle counting twice. The cost is
    scaled by ``1 / ||D||^2`` and the solution by the scale of the closed form's ``C_jb``
    (``||D|| / s_p^2``), the kind of conditioning a careful reader would add.
    """
    rows, m = J.shape
    W = np.eye(rows) if W is None else np.asarray(W)
    U, s, Vt = np.linalg.svd(J)
    p = _rank(s, rows, m)
    A = W @ (U[:, :p] * s[:p])
    J_b = Vt[:p, :]
    D = W @ C_des @ W.T
    iu = np.triu_indices(p)
    d2 = float(np.sum(D * D))
    xs = math.sqrt(d2) / s[p - 1] ** 2  # variable scale

    def unpack(x):
        X = np.zeros((p, p))
        X[iu] = x * xs
        return X + np.triu(X, 1).T

    def fun(x):
        R = D - A @ unpack(x) @ A.T
        g = -2.0 * A.T @ R @ A
        grad = (2.0 * g - np.diag(np.diag(g)))[iu] * xs
        return float(np.sum(R * R)) / d2, grad / d2

    res = scipy.optimize.minimize(
        fun, np.zeros(iu[0].size), jac=True, method="BFGS", options={"gtol": 1e-13, "maxiter": 20000}
    )
    if info is not None:
        info.update(nit=int(res.nit), nfev=int(res.nfev), success=bool(res.success), message=str(res.message))
    C_jb = unpack(res.x)
    J_b_pinv = np.linalg.pinv(J_b)
    P = J_b_pinv @ J_b
    Z = null_compliance * np.eye(m)
    C_j = J_b_pinv @ C_jb @ np.linalg.pinv(J_b.T) + (Z - P @ Z @ P.T)
    return C_j, np.linalg.inv(C_j)


# ---------------------------------------------------------------------------------------------
# the cases


def paper_case() -> tuple[MultiPointCompliance, np.ndarray]:
    """The obstacle experiment: end-point "tip" and a virtual point mid link 3 in link 3's frame at q_c."""
    points = [
        CompliancePoint("end", "tip", axes="planar", compliance=PLANAR_COMPLIANCE),
        CompliancePoint(
            "v1",
            "link3",
            offset=(0.1, 0.0, 0.0),
            axes="planar",
            compliance=PLANAR_COMPLIANCE,
            task_frame=rot_z(float(Q_C[:3].sum())),
        ),
    ]
    return MultiPointCompliance(robots.load("planar_6link"), points, null_compliance=NULL_COMPLIANCE), Q_C


def fig2b_case(weight_end: float = 1.0) -> tuple[MultiPointCompliance, np.ndarray]:
    """Fig. 2 (b): the seven-link arm with five virtual points, 18 x 7, over-constrained."""
    points = fig2_points("b")
    if weight_end != 1.0:
        e = points[0]
        points[0] = CompliancePoint(e.name, e.frame, e.offset, e.rows, np.diagonal(e.compliance), weight_end)
    return MultiPointCompliance(robots.load("planar_7link"), points, null_compliance=NULL_COMPLIANCE), FIG2_Q


def _q_cycle(q: np.ndarray):
    """Alternate two configurations 1e-12 rad apart, so that every call runs the kinematics."""
    return itertools.cycle([q.copy(), q + 1e-12]).__next__


def bench_case(label: str, mp: MultiPointCompliance, q: np.ndarray, args) -> dict:
    J = mp.jacobian(q)
    C = np.array(mp.C_des)
    rows, m = J.shape
    sol = solve_joint_compliance(J, C, null_compliance=NULL_COMPLIANCE)

    # correctness: the core, the paper as written and the numerical optimum give the same C_joint
    Cj_lit, Kj_lit, C_lit, G_lit = literal_eq14_16(J, C)
    opt_info: dict = {}
    Cj_opt, Kj_opt = optimise_eq11(J, C, info=opt_info)
    sol_mp = mp.solve(q)
    scale_C = float(np.max(np.abs(sol.C_joint)))
    scale_K = float(np.max(np.abs(sol.K_joint)))
    check = {
        "max_abs_diff_C_joint": {
            "core_vs_literal": float(np.max(np.abs(sol.C_joint - Cj_lit))),
            "core_vs_optimise": float(np.max(np.abs(sol.C_joint - Cj_opt))),
            "literal_vs_optimise": float(np.max(np.abs(Cj_lit - Cj_opt))),
            "core_vs_MultiPointCompliance.solve": float(np.max(np.abs(sol.C_joint - sol_mp.C_joint))),
        },
        "max_abs_C_joint": scale_C,
        "max_abs_diff_K_joint": {
            "core_vs_literal": float(np.max(np.abs(sol.K_joint - Kj_lit))),
            "core_vs_optimise": float(np.max(np.abs(sol.K_joint - Kj_opt))),
        },
        "max_abs_K_joint": scale_K,
        "cost": {"core": sol.cost, "literal": float(G_lit)},
        "optimiser": opt_info,
    }

    # timing
    validated = prepare(J, C, None, null_compliance=NULL_COMPLIANCE)
    nq_mp, nq_jac = _q_cycle(q), _q_cycle(q)
    funcs = {
        "numpy svd": lambda: np.linalg.svd(J),
        "numpy svd (thin)": lambda: np.linalg.svd(J, full_matrices=False),
        "solve_joint_compliance": lambda: solve_joint_compliance(J, C, null_compliance=NULL_COMPLIANCE),
        "solve (prepared problem)": lambda: solve(*validated),
        "literal eq. 14-16 (pinv)": lambda: literal_eq14_16(J, C),
        "MultiPointCompliance.solve(q)": lambda: mp.solve(nq_mp()),
        "MultiPointCompliance.jacobian(q)": lambda: mp.jacobian(nq_jac()),
    }
    timing = compare(funcs, ref="numpy svd", batches=args.batches, batch_s=args.batch_s)
    # the optimiser is 3-4 orders slower: its own comparison, with the SVD as its reference
    t_opt = compare(
        {"numpy svd": funcs["numpy svd"], "scipy.optimize eq. 11": lambda: optimise_eq11(J, C)},
        ref="numpy svd",
        batches=max(3, args.batches // 2),
        batch_s=args.batch_s * 2,
    )
    for key in ("median_us", "min_us", "iqr_over_median", "ratio_to_numpy svd", "calls_per_batch"):
        timing[key]["scipy.optimize eq. 11"] = t_opt[key]["scipy.optimize eq. 11"]
    return {
        "label": label,
        "shape": [rows, m],
        "rank": sol.rank,
        "case": sol.case.value,
        "cond_J": float(np.linalg.cond(J)),
        "check": check,
        "timing": timing,
    }


def weighted_check() -> dict:
    """The three methods again on Fig. 2 (b) with the end-point weighted 10 (W matters there)."""
    mp, q = fig2b_case(weight_end=10.0)
    J, C, W = mp.jacobian(q), np.array(mp.C_des), mp.W
    sol = solve_joint_compliance(J, C, W, null_compliance=NULL_COMPLIANCE)
    Cj_lit = literal_eq14_16(J, C, W)[0]
    Cj_opt = optimise_eq11(J, C, W)[0]
    return {
        "core_vs_literal": float(np.max(np.abs(sol.C_joint - Cj_lit))),
        "core_vs_optimise": float(np.max(np.abs(sol.C_joint - Cj_opt))),
        "max_abs_C_joint": float(np.max(np.abs(sol.C_joint))),
        "cost_weighted": sol.cost,
    }


# ---------------------------------------------------------------------------------------------
# growth sweep


def chain_urdf(m: int) -> str:
    """A planar chain of ``m`` revolute joints about z, links of 0.2 m, the bundled URDFs' conventions."""
    L = LINK_LENGTH
    inertial = (
        f'<inertial><origin xyz="{L / 2} 0 0"/><mass value="1.57"/>'
        '<inertia ixx="1e-4" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
    )
    parts = [
        f'<?xml version="1.0"?>\n<robot name="planar_chain_{m}">',
        '<link name="base_link"><inertial><origin xyz="0 0 0"/><mass value="1.0"/>'
        '<inertia ixx="1e-3" ixy="0" ixz="0" iyy="1e-3" iyz="0" izz="1e-3"/></inertial></link>',
    ]
    for k in range(1, m + 1):
        parent = "base_link" if k == 1 else f"link{k - 1}"
        x = 0.0 if k == 1 else L
        parts.append(f'<link name="link{k}">{inertial}</link>')
        parts.append(
            f'<joint name="joint{k}" type="revolute"><parent link="{parent}"/><child link="link{k}"/>'
            f'<origin xyz="{x} 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-3.14159265" upper="3.14159265" effort="1000" velocity="100"/></joint>'
        )
    parts.append('<link name="tip"/>')
    parts.append(
        f'<joint name="tip_joint" type="fixed"><parent link="link{m}"/><child link="tip"/>'
        f'<origin xyz="{L} 0 0" rpy="0 0 0"/></joint>'
    )
    parts.append("</robot>\n")
    return "\n".join(parts)


def chain_points(m: int, n: int) -> list[CompliancePoint]:
    """The end-point and ``n - 1`` virtual points at arc lengths ``k L_total / n`` along the chain.

    A point at arc length ``s`` sits on link ``ceil(s / 0.2)`` at offset ``s - 0.2 (link - 1)``. With
    ``n <= m / 3`` every point has at least three joints of its own, so J has full row rank.
    """
    pts = [CompliancePoint("end", "tip", axes="planar", compliance=PLANAR_COMPLIANCE)]
    total = m * LINK_LENGTH
    for k in range(1, n):
        s = total * k / n
        link = min(m, max(1, math.ceil(s / LINK_LENGTH - 1e-9)))
        off = s - LINK_LENGTH * (link - 1)
        pts.append(
            CompliancePoint(f"v{k}", f"link{link}", offset=(off, 0.0, 0.0), axes="planar", compliance=PLANAR_COMPLIANCE)
        )
    return pts


def bench_growth(args) -> dict:
    """Solve time over the (m, n) grid. The grid is swept ``growth_passes`` times, a few batches per
    point and pass, and each point's median is over all its batches: a burst of load from another
    process (which hits OpenBLAS's threads hard at 60 x 60) then spoils one pass, not the point."""
    ms, ns = args.ms, args.ns
    shape = (len(ms), len(ns))
    res = {k: np.full(shape, np.nan) for k in ("solve_joint_compliance_us", "mp_solve_us", "svd_us")}
    spread = np.full(shape, np.nan)
    cases = [[None] * len(ns) for _ in ms]
    ranks = np.zeros(shape, dtype=int)
    conds = np.full(shape, np.nan)
    points = []
    with tempfile.TemporaryDirectory(prefix="bench_solver_") as tmp:
        for i, m in enumerate(ms):
            path = Path(tmp) / f"planar_chain_{m}.urdf"
            path.write_text(chain_urdf(m))
            robot = RobotModel.from_urdf(path)
            q = np.random.default_rng(1000 + m).uniform(-0.8, 0.8, m)  # a curled, generic configuration
            for j, n in enumerate(ns):
                mp = MultiPointCompliance(robot, chain_points(m, n), null_compliance=NULL_COMPLIANCE)
                J = mp.jacobian(q)
                C = np.array(mp.C_des)
                sol = solve_joint_compliance(J, C, null_compliance=NULL_COMPLIANCE)
                ranks[i, j], cases[i][j] = sol.rank, sol.case.value
                conds[i, j] = np.linalg.cond(J)
                nxt = _q_cycle(q)
                funcs = {
                    "svd": (lambda J=J: np.linalg.svd(J)),
                    "sjc": (lambda J=J, C=C: solve_joint_compliance(J, C, null_compliance=NULL_COMPLIANCE)),
                    "mp": (lambda mp=mp, nxt=nxt: mp.solve(nxt())),
                }
                reps = {k: _calibrate(f, args.growth_batch_s) for k, f in funcs.items()}
                points.append((i, j, funcs, reps, {}))
    for p in range(args.growth_passes):
        for _i, _j, funcs, reps, store in points:
            run_batches(funcs, reps, args.growth_batches, store, offset=p)
        print(f"  pass {p + 1}/{args.growth_passes} done", flush=True)
    for i, j, _funcs, reps, store in points:
        t = summarise(store, "svd", reps)
        res["svd_us"][i, j] = t["median_us"]["svd"]
        res["solve_joint_compliance_us"][i, j] = t["median_us"]["sjc"]
        res["mp_solve_us"][i, j] = t["median_us"]["mp"]
        spread[i, j] = t["iqr_over_median"]["sjc"]
    for i, m in enumerate(ms):
        print(
            f"  m = {m:>2}: "
            + "  ".join(f"n={n}: {res['solve_joint_compliance_us'][i, j]:7.1f}" for j, n in enumerate(ns))
            + "  [us]",
            flush=True,
        )

    def slope(x, y):
        x, y = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
        return float(np.polyfit(x, y, 1)[0]) if x.size >= 2 else float("nan")

    # slopes over the upper part of each range, where the factorisations (not Python) dominate
    m_hi = [k for k, m in enumerate(ms) if m >= 16] or list(range(len(ms)))
    n_hi = [k for k, n in enumerate(ns) if n >= 5] or list(range(len(ns)))
    slopes = {}
    for key in res:
        slopes[key] = {
            "d log t / d log m (m >= 16), per n": {
                str(n): slope([ms[k] for k in m_hi], res[key][m_hi, j]) for j, n in enumerate(ns)
            },
            "d log t / d log n (n >= 5), per m": {
                str(m): slope([ns[k] for k in n_hi], res[key][i, n_hi]) for i, m in enumerate(ms)
            },
        }
    # flop model of the SVD-based solve: t = t0 + c rows m min(rows, m), fitted on relative error
    X = np.array([[1.0, 3 * n * m * min(3 * n, m)] for m in ms for n in ns])
    y = res["solve_joint_compliance_us"].ravel()
    coef = np.linalg.lstsq(X / y[:, None], np.ones_like(y), rcond=None)[0]
    fit = X @ coef
    model = {
        "t0_us": float(coef[0]),
        "c_us_per_rows_m_min": float(coef[1]),
        "max_rel_residual": float(np.max(np.abs(fit - y) / y)),
        "median_rel_residual": float(np.median(np.abs(fit - y) / y)),
    }
    out = {
        "ms": list(ms),
        "ns": list(ns),
        "rows": [3 * n for n in ns],
        "flop_model_solve_joint_compliance": model,
        **{k: v.tolist() for k, v in res.items()},
        "rank": ranks.tolist(),
        "case": cases,
        "cond_J": conds.tolist(),
        "iqr_over_median_solve_joint_compliance": spread.tolist(),
        "slopes": slopes,
    }
    if 60 in ms and 20 in ns:
        i, j = ms.index(60), ns.index(20)
        out["m60_n20"] = {
            "solve_joint_compliance_ms": res["solve_joint_compliance_us"][i, j] / 1e3,
            "mp_solve_ms": res["mp_solve_us"][i, j] / 1e3,
            "svd_ms": res["svd_us"][i, j] / 1e3,
            "case": cases[i][j],
            "rank": int(ranks[i, j]),
        }
    return out


def plot_growth(g: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ms, ns = np.array(g["ms"]), np.array(g["ns"])
    sjc, mps, svd = (np.array(g[k]) for k in ("solve_joint_compliance_us", "mp_solve_us", "svd_us"))
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    cmap = plt.get_cmap("viridis")
    for j, n in enumerate(ns):
        c = cmap(j / max(1, len(ns) - 1))
        axes[0].loglog(ms, sjc[:, j], "o-", color=c, label=f"n = {n} ({3 * n} rows)")
        axes[0].loglog(ms, svd[:, j], ":", color=c)
    for i, m in enumerate(ms):
        c = cmap(i / max(1, len(ms) - 1))
        axes[1].loglog(ns, sjc[i, :], "o-", color=c, label=f"m = {m}")
        axes[1].loglog(ns, svd[i, :], ":", color=c)
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    for ax, xl, title, ticks in (
        (axes[0], "joints m", "solve time vs joints", ms),
        (axes[1], "points n", "solve time vs points", ns),
    ):
        ax.set_xticks(ticks)
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.axhline(TARGET_M60_N20_MS * 1e3, color="r", lw=0.8, ls="--")
        ax.set_xlabel(xl)
        ax.set_ylabel("time per solve [us]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    fig.suptitle(
        "solve_joint_compliance (solid, validation included) and one numpy SVD of J (dotted); "
        f"red: {TARGET_M60_N20_MS} ms target",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------
# report


def _status(ok: bool) -> str:
    return "PASS" if ok else "FAIL"


def print_case(c: dict) -> None:
    t = c["timing"]
    r = t["ratio_to_numpy svd"]
    print(f"\n{c['label']}: J {c['shape'][0]} x {c['shape'][1]}, rank {c['rank']}, {c['case']}, cond {c['cond_J']:.3g}")
    print(f"  {'function':<36} {'median [us]':>12} {'x numpy svd':>12}")
    for k in t["median_us"]:
        print(f"  {k:<36} {t['median_us'][k]:12.1f} {r[k]:12.2f}")
    ch = c["check"]
    d = ch["max_abs_diff_C_joint"]
    print(
        f"  same C_joint (max |C_joint| = {ch['max_abs_C_joint']:.3g}): core vs literal {d['core_vs_literal']:.2e}, "
        f"core vs optimise {d['core_vs_optimise']:.2e}, literal vs optimise {d['literal_vs_optimise']:.2e}, "
        f"core vs MultiPointCompliance.solve {d['core_vs_MultiPointCompliance.solve']:.2e}"
    )
    dk = ch["max_abs_diff_K_joint"]
    o = ch["optimiser"]
    print(
        f"  same K_joint (max |K_joint| = {ch['max_abs_K_joint']:.3g}): core vs literal {dk['core_vs_literal']:.2e}, "
        f"core vs optimise {dk['core_vs_optimise']:.2e}; BFGS {o.get('nit')} iterations, {o.get('nfev')} evaluations"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="a short run (fewer batches, a smaller sweep)")
    ap.add_argument("--out", type=Path, default=OUT, help="output folder (default: benchmarks/out, git-ignored)")
    ap.add_argument(
        "--update-results", action="store_true", help="also copy the results into the tracked benchmarks/results/"
    )
    ap.add_argument("--no-growth", action="store_true", help="skip the growth sweep")
    args = ap.parse_args(argv)
    suffix = "_quick" if args.quick else ""
    out_dir = args.out
    args.out = out_dir / f"bench_solver{suffix}.json"
    args.plot = out_dir / f"bench_solver_growth{suffix}.png"
    if args.quick:
        args.batches, args.batch_s = 5, 0.01
        args.ms, args.ns = [6, 15, 30, 60], [1, 5, 20]
        args.growth_passes, args.growth_batches, args.growth_batch_s = 1, 3, 0.004
    else:
        args.batches, args.batch_s = 15, 0.04
        args.ms, args.ns = [6, 8, 12, 16, 24, 32, 45, 60], [1, 2, 3, 5, 10, 15, 20]
        args.growth_passes, args.growth_batches, args.growth_batch_s = 3, 3, 0.01

    t_start = time.perf_counter()
    info = machine_info()
    info["loadavg_start"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    print(
        f"bench_solver: {info['platform']}, {info['cpu_count']} cpus ({info.get('cpu_model')}), "
        f"python {info['python']}, numpy {info['numpy']}, scipy {info['scipy']}, pinocchio {info['pinocchio']}, "
        f"load average {info['loadavg_start'][0]:.2f}"
        if info["loadavg_start"]
        else ""
    )
    blas = info.get("numpy_blas")
    if isinstance(blas, dict) and "blas" in blas:
        print(
            f"  BLAS: {blas['blas'].get('name')} {blas['blas'].get('version')}; threadpoolctl: "
            f"{info['threadpoolctl'] if isinstance(info['threadpoolctl'], str) else 'see JSON'}"
        )
    if info["loadavg_start"] and info["loadavg_start"][0] > 1.0:
        print(
            f"  note: 1-min load average {info['loadavg_start'][0]:.2f} before the run: "
            "other (or just finished) processes; timings of the larger sizes (OpenBLAS threads) will be inflated"
        )
    if info.get("core_uncommitted_changes"):
        print(f"  note: multipoint_ctrl/ has uncommitted changes: {info['core_uncommitted_changes']}")

    cases = []
    for label, (mp, q) in (
        ("paper 6 x 6 (six-link arm at q_c)", paper_case()),
        ("Fig. 2 (b) 18 x 7 (seven-link arm at FIG2_Q)", fig2b_case()),
    ):
        c = bench_case(label, mp, q, args)
        cases.append(c)
        print_case(c)
    wcheck = weighted_check()
    print(
        f"\nFig. 2 (b) with W = 10 on the end-point: core vs literal {wcheck['core_vs_literal']:.2e}, "
        f"core vs optimise {wcheck['core_vs_optimise']:.2e} (max |C_joint| = {wcheck['max_abs_C_joint']:.3g})"
    )

    growth = None
    if not args.no_growth:
        print(f"\ngrowth sweep: m in {args.ms}, n in {args.ns} (solve_joint_compliance, validation included)")
        growth = bench_growth(args)
        plot_growth(growth, args.plot)
        sl = growth["slopes"]["solve_joint_compliance_us"]
        print(
            "  slope d log t / d log m (m >= 16): "
            + ", ".join(f"n={n}: {v:.2f}" for n, v in sl["d log t / d log m (m >= 16), per n"].items())
        )
        print(
            "  slope d log t / d log n (n >= 5):  "
            + ", ".join(f"m={m}: {v:.2f}" for m, v in sl["d log t / d log n (n >= 5), per m"].items())
        )
        sl = growth["slopes"]["svd_us"]
        print(
            "  (numpy svd: d log t / d log m per n: "
            + ", ".join(f"{v:.2f}" for v in sl["d log t / d log m (m >= 16), per n"].values())
            + ")"
        )
        if "m60_n20" in growth:
            g = growth["m60_n20"]
            print(
                f"  m = 60, n = 20 ({g['case']}, rank {g['rank']}): "
                f"solve_joint_compliance {g['solve_joint_compliance_ms']:.3f} ms, "
                f"MultiPointCompliance.solve {g['mp_solve_ms']:.3f} ms, numpy svd {g['svd_ms']:.3f} ms"
            )
        fm = growth["flop_model_solve_joint_compliance"]
        print(
            f"  flop model t = t0 + c rows m min(rows, m): t0 = {fm['t0_us']:.1f} us, "
            f"c = {fm['c_us_per_rows_m_min'] * 1e3:.3g} ns, "
            f"relative residual median {fm['median_rel_residual']:.2f}, max {fm['max_rel_residual']:.2f}"
        )
        print(f"  plot: {args.plot}")

    targets = []
    for c, short in zip(cases, ("6x6", "18x7"), strict=True):
        r = c["timing"]["ratio_to_numpy svd"]["solve_joint_compliance"]
        targets.append(
            {
                "target": f"solve_joint_compliance {short} <= {TARGET_SJC_RATIO} x numpy svd",
                "value": r,
                "limit": TARGET_SJC_RATIO,
                "pass": bool(r <= TARGET_SJC_RATIO),
            }
        )
    r = cases[0]["timing"]["ratio_to_numpy svd"]["MultiPointCompliance.solve(q)"]
    targets.append(
        {
            "target": f"MultiPointCompliance.solve(q) 6x6 <= {TARGET_MP_RATIO} x numpy svd",
            "value": r,
            "limit": TARGET_MP_RATIO,
            "pass": bool(r <= TARGET_MP_RATIO),
        }
    )
    if growth and "m60_n20" in growth:
        v = growth["m60_n20"]["solve_joint_compliance_ms"]
        targets.append(
            {
                "target": f"m = 60, 20 points: solve_joint_compliance < {TARGET_M60_N20_MS} ms",
                "value": v,
                "limit": TARGET_M60_N20_MS,
                "pass": bool(v < TARGET_M60_N20_MS),
            }
        )
        v = growth["m60_n20"]["mp_solve_ms"]
        targets.append(
            {
                "target": f"m = 60, 20 points: MultiPointCompliance.solve < {TARGET_M60_N20_MS} ms",
                "value": v,
                "limit": TARGET_M60_N20_MS,
                "pass": bool(v < TARGET_M60_N20_MS),
            }
        )
    print("\ntargets")
    for t in targets:
        unit = " ms" if "ms" in t["target"] else " x"
        print(f"  {_status(t['pass'])}  {t['target']:<62} measured {t['value']:.3g}{unit}")

    elapsed = time.perf_counter() - t_start
    info["loadavg_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    result = {
        "benchmark": "bench_solver",
        "command": "python benchmarks/bench_solver.py" + (" --quick" if args.quick else ""),
        "quick": args.quick,
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": info,
        "settings": {
            "batches": args.batches,
            "batch_s": args.batch_s,
            "growth_passes": args.growth_passes,
            "growth_batches": args.growth_batches,
            "growth_batch_s": args.growth_batch_s,
            "null_compliance": NULL_COMPLIANCE,
            "timer": "time.perf_counter; median over batches, functions interleaved per batch",
        },
        "cases": cases,
        "weighted_check_fig2b": wcheck,
        "growth": growth,
        "targets": targets,
        "elapsed_s": elapsed,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    if info["loadavg_end"]:
        print(
            f"\nload average at the end {info['loadavg_end'][0]:.2f} "
            "(times on a loaded 2-core machine vary; ratios less so)"
        )
    print(f"wrote {args.out} ({elapsed:.0f} s)")
    if args.update_results:
        RESULTS.mkdir(exist_ok=True)
        for path in (args.out, args.plot):
            if path.is_file():
                shutil.copy2(path, RESULTS / path.name)
                print(f"updated {RESULTS / path.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
