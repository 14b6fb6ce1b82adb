#!/usr/bin/env python
"""Continuity benchmark: how much the joint stiffness ``K_j`` jumps per step through a singularity.

Along a trajectory through a singular configuration, the exact paper solution against the
continuous one.

Trajectories (``t`` in [0, 1], singular at ``t = 1/2``):

* ``straighten``: the six-link planar arm with the end-point alone (3 rows, 6 joints,
  under-constrained), ``q(t) = (2t - 1) q_dir``: the arm passes through the straight configuration,
  where the end-point's x row vanishes (rank 3 -> 2);
* ``paper_q56``: the paper's multi-point problem (end-point + v1 on link 3, 6 x 6, square) at
  ``q_c`` with ``q5 = q6 = 0.6 (2t - 1)``: links 4-6 line up at ``t = 1/2`` (rank 6 -> 5).

For each grid of ``N`` samples (``N`` odd, so that ``t = 1/2`` is a sample) the largest per-step
change ``max_k ||K(t_{k+1}) - K(t_k)||_F`` is recorded for

* ``exact``: the paper's solution (default rank tolerance);
* ``exact_offset``: the same on the grid shifted by half a step (no sample at the singular point);
* ``exact_tol1e-2``: the paper's solution with ``rank_tol = 1e-2`` (a practical threshold);
* ``continuous``: ``ContinuousSolver(DEFAULT_BAND)``.

A continuous ``K`` gives a largest step change that shrinks like the step; a jump does not shrink.
Also recorded: ``||K||_F`` range, the smallest singular value of ``J`` and the stiffness along the
vanishing direction ``v^T K v`` along the finest grid, and whether the continuous solution equals
the exact one (to 1e-9 relative) wherever ``s_min >= band[1]``.

Usage::

    python benchmarks/bench_continuity.py
    python benchmarks/bench_continuity.py --quick    # two grids

Writes ``bench_continuity.json`` and ``bench_continuity.png`` into ``--out`` (default
``benchmarks/out/``, git-ignored); the tracked files in ``benchmarks/results/`` change only with
``--update-results``.
"""

from __future__ import annotations

import argparse
import json
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from multipoint_ctrl import MultiPointCompliance, robots
from multipoint_ctrl.apps.scenarios import PAPER_Q_C, paper_points
from multipoint_ctrl.core.continuous import DEFAULT_BAND, ContinuousSolver

HERE = Path(__file__).resolve().parent
Q_DIR = np.array([0.3, 0.5, -0.4, 0.6, -0.3, 0.4])  # straighten: q(t) = (2t - 1) Q_DIR


def trajectories():
    robot = robots.load("planar_6link")
    end, v1 = paper_points()

    def straighten(t):
        return (2.0 * t - 1.0) * Q_DIR

    def paper_q56(t):
        q = PAPER_Q_C.copy()
        q[4] = q[5] = 0.6 * (2.0 * t - 1.0)
        return q

    return {
        "straighten": (robot, [end], straighten, "six-link arm, end-point alone (3 x 6), straight at t = 1/2"),
        "paper_q56": (robot, [end, v1], paper_q56, "paper's end-point + v1 (6 x 6), q5 = q6 = 0 at t = 1/2"),
    }


def variants(robot, points):
    return {
        "exact": MultiPointCompliance(robot, points),
        "exact_tol1e-2": MultiPointCompliance(robot, points, rank_tol=1e-2),
        "continuous": MultiPointCompliance(robot, points, solver=ContinuousSolver(DEFAULT_BAND)),
    }


def gains_along(mp, path, ts):
    Ks, smin, sols = [], [], []
    for t in ts:
        sol = mp.solve(path(t))
        Ks.append(sol.K_joint)
        smin.append(sol.singular_values[-1])
        sols.append(sol)
    return np.array(Ks), np.array(smin)


def max_step(Ks) -> float:
    return float(np.max(np.linalg.norm(np.diff(Ks, axis=0), axis=(1, 2))))


def run(grids):
    out = {}
    for name, (robot, points, path, label) in trajectories().items():
        mps = variants(robot, points)
        rec = {"label": label, "grids": list(grids), "dt": [1.0 / (N - 1) for N in grids], "max_step": {}}
        for key in ("exact", "exact_offset", "exact_tol1e-2", "continuous"):
            rec["max_step"][key] = []
        for N in grids:
            ts = np.linspace(0.0, 1.0, N)
            h = ts[1] - ts[0]
            for key in ("exact", "exact_tol1e-2", "continuous"):
                rec["max_step"][key].append(max_step(gains_along(mps[key], path, ts)[0]))
            rec["max_step"]["exact_offset"].append(max_step(gains_along(mps["exact"], path, ts[:-1] + h / 2)[0]))
        # profiles along the finest grid
        ts = np.linspace(0.0, 1.0, grids[-1])
        prof = {}
        Ke, s = gains_along(mps["exact"], path, ts)
        Kc, _ = gains_along(mps["continuous"], path, ts)
        # the vanishing direction: the limit, as t -> 1/2, of the right singular vector of the smallest
        # of the min(rows, m) singular values (at t = 1/2 itself it is not unique)
        J_near = mps["exact"].jacobian(path(0.5 + 1e-7))
        v = np.linalg.svd(J_near, full_matrices=False)[2][-1]
        prof["t"] = ts.tolist()
        prof["s_min"] = s.tolist()
        prof["vKv_exact"] = np.einsum("i,kij,j->k", v, Ke, v).tolist()
        prof["vKv_continuous"] = np.einsum("i,kij,j->k", v, Kc, v).tolist()
        prof["K_norm_exact"] = np.linalg.norm(Ke, axis=(1, 2)).tolist()
        prof["K_norm_continuous"] = np.linalg.norm(Kc, axis=(1, 2)).tolist()
        away = s >= DEFAULT_BAND[1]
        rel = np.linalg.norm(Ke[away] - Kc[away], axis=(1, 2)) / np.linalg.norm(Ke[away], axis=(1, 2))
        rec["equal_away_from_singularity"] = {
            "samples": int(away.sum()),
            "max_rel_diff": float(rel.max()),
            "equal_to_1e-9": bool(rel.max() < 1e-9),
        }
        rec["K_norm_range"] = {
            "exact": [float(np.min(prof["K_norm_exact"])), float(np.max(prof["K_norm_exact"]))],
            "continuous": [float(np.min(prof["K_norm_continuous"])), float(np.max(prof["K_norm_continuous"]))],
        }
        rec["null_stiffness"] = 1.0 / float(mps["exact"].null_compliance)
        rec["profile"] = prof
        out[name] = rec
    return out


def plot(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(results)
    fig, axes = plt.subplots(2, len(names), figsize=(6 * len(names), 8), squeeze=False)
    styles = {
        "exact": ("tab:red", "o-"),
        "exact_offset": ("tab:orange", "s--"),
        "exact_tol1e-2": ("tab:purple", "^-"),
        "continuous": ("tab:blue", "o-"),
    }
    for c, name in enumerate(names):
        r = results[name]
        ax = axes[0, c]
        for key, vals in r["max_step"].items():
            color, st = styles[key]
            ax.loglog(r["dt"], vals, st, color=color, label=key)
        ax.set_xlabel("step in t")
        ax.set_ylabel("max per-step ||dK||_F [N m/rad]")
        ax.set_title(r["label"], fontsize=9)
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        ax = axes[1, c]
        p = r["profile"]
        ax.plot(p["t"], p["vKv_exact"], color="tab:red", label="v^T K v, exact")
        ax.plot(p["t"], p["vKv_continuous"], color="tab:blue", label="v^T K v, continuous")
        ax.axhline(r["null_stiffness"], color="k", ls=":", lw=0.8, label="null-space stiffness 1/n")
        ax.set_xlabel("t")
        ax.set_ylabel("stiffness along the vanishing direction [N m/rad]")
        ax2 = ax.twinx()
        ax2.semilogy(p["t"], p["s_min"], color="0.5", lw=0.8)
        ax2.axhspan(*DEFAULT_BAND, color="tab:blue", alpha=0.08)
        ax2.set_ylabel("s_min(J) (grey; band shaded)")
        ax.legend(fontsize=8, loc="upper left")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, default=HERE / "out", help="output folder (default: benchmarks/out)")
    ap.add_argument(
        "--update-results", action="store_true", help="also copy the results into the tracked benchmarks/results/"
    )
    args = ap.parse_args(argv)
    out_dir = args.out
    args.out, args.plot = out_dir / "bench_continuity.json", out_dir / "bench_continuity.png"
    grids = (101, 401) if args.quick else (51, 101, 201, 401, 801, 1601)
    t0 = time.perf_counter()
    results = run(grids)
    wall = time.perf_counter() - t0
    summary = {
        "band": list(DEFAULT_BAND),
        "grids": list(grids),
        "wall_time_s": wall,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "trajectories": results,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(summary, indent=1))
    plot(results, args.plot)
    for name, r in results.items():
        print(f"{name}: {r['label']}")
        print(f"  {'N':>6} " + " ".join(f"{k:>14}" for k in r["max_step"]))
        for i, N in enumerate(r["grids"]):
            print(f"  {N:>6} " + " ".join(f"{r['max_step'][k][i]:>14.4g}" for k in r["max_step"]))
        print(f"  continuous == exact where s_min >= {DEFAULT_BAND[1]}: {r['equal_away_from_singularity']}")
    print(f"wrote {args.out} and {args.plot} ({wall:.1f} s)")
    if args.update_results:
        results_dir = HERE / "results"
        results_dir.mkdir(exist_ok=True)
        for path in (args.out, args.plot):
            shutil.copy2(path, results_dir / path.name)
            print(f"updated {results_dir / path.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
