#!/usr/bin/env python
"""Compliance under a held load: the load-aware controller (``ControllerConfig(load=...)``) against the paper's law.

The paper's six-link arm at ``q_c`` (default gains, ``damping=2``) carries a
held end-point force ``F`` along ``-y`` (0.5, 2, 5, 10, 20 N), applied by Drake's plant:

* ``"port"``: the controller's ``point_wrenches`` input is held at ``F`` while the arm carries
  ``F`` in one run and ``F + dF`` (``dF`` = 0.5 N) in another, both from ``q_c``. The points'
  motion between the two settled runs over ``dF`` is the tangent compliance at the loaded
  equilibrium (a secant over ``dF``); the virtual point's motion over the end-point's is the cross
  motion (asked: 0). Targets at 5 and 10 N: within 5 % of ``C*`` (0.01 m/N along y), cross
  motion at most 5 % of the end-point's.
* the paper's law (no correction), the same two runs.
* ``"estimated"`` (1 kHz, 1 J tank; the external torque is Drake's generalized force of the load
  through the momentum observer's low-pass, 100 /s): the arm under ``F`` alone. The estimate
  follows the load, so what it holds is the secant compliance (the end-point's motion over ``F``).

Each run is checked for settling (the points' motion over the last 10 s): the uncorrected arm
creeps for over a minute from 5 N on.

Then the Panda (ready pose, gravity compensated, the hand point 0.1 m beyond ``panda_hand`` with
the demo's compliance, 6 rows of 7 joints) under a held 20 N downward hand load, port at 20 N and
arm under 20.5 N, with and without the correction.

Usage::

    python benchmarks/bench_load.py           # about 3 minutes on 2 cores
    python benchmarks/bench_load.py --quick   # 5 and 10 N only, shorter runs
    python benchmarks/bench_load.py --replot  # the figure again from the saved results

Writes ``benchmarks/results/bench_load.json`` and the figure ``benchmarks/results/bench_load.png``
(compliance against load, with and without the correction; ``docs/load_compliance.png`` too).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig
from multipoint_ctrl.apps.scenarios import (
    PANDA_HAND_COMPLIANCE,
    PANDA_HAND_FRAME,
    PANDA_HAND_OFFSET,
    PANDA_Q_C,
    PAPER_Q_C,
    paper_points,
)
from multipoint_ctrl.drake import Disturbance, Step, simulate
from multipoint_ctrl.kinematics import robots

HERE = Path(__file__).resolve().parent
LOADS = (0.5, 2.0, 5.0, 10.0, 20.0)
DF = 0.5  # [N] the extra force over the port's
C_Y = 0.01  # [m/N] C* of the end-point along y
DAMPING = 2.0
DURATION = 150.0  # [s] per run
QUICK_DURATION = 90.0
# [m] the points' largest motion over the last DRIFT_WINDOW of a settled run: with the slowest mode's
# time constant (~17 s at damping 2) what is left to go is about twice that, 0.4 % of C* dF (5 mm).
# (The joint speeds are reported, not judged: the error-controlled integrator leaves ~1e-5 rad/s of
# noise in them once the points are still to 1e-8 m.)
SETTLED_DRIFT = 1e-5
DRIFT_WINDOW = 10.0  # [s]
TARGET = 0.05


def machine() -> dict:
    return {
        "platform": platform.platform(),
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "multipoint_ctrl": getattr(mpc, "__version__", None),
    }


def run(mp, q_c, point, force, cfg, duration, wrenches=None, sample_dt=1.0):
    """A settled run: the final displacements, whether it settled, and how it was judged."""
    d = Disturbance.at_point(mp, point, force)
    res = simulate(mp, q_c, duration, d, controller=cfg, point_wrenches=wrenches, sample_dt=sample_dt)
    back = int(round(DRIFT_WINDOW / sample_dt))
    speed = float(np.abs(res.v[-1]).max())
    drift = max(float(np.abs(d[-1][:3] - d[-1 - back][:3]).max()) for d in res.displacements.values())
    finite = bool(np.isfinite(res.tau).all())
    return {
        "final": {k: v.tolist() for k, v in res.final.items()},
        "speed_rad_s": speed,
        "drift_m": drift,
        "settled": drift < SETTLED_DRIFT,
        "finite": finite,
        "tank_limited_count": res.meta.get("tank_limited_count"),
    }


def paper_case(mp, newtons, corrected, duration):
    F = np.array([0.0, -newtons, 0.0])
    if corrected:
        cfg = ControllerConfig(load="port", damping=DAMPING)
        W = {"end": np.r_[F, 0.0, 0.0, 0.0]}
    else:
        cfg, W = ControllerConfig(damping=DAMPING), None
    at = run(mp, PAPER_Q_C, "end", F, cfg, duration, W)
    more = run(mp, PAPER_Q_C, "end", F + [0.0, -DF, 0.0], cfg, duration, W)
    d_end = (np.array(more["final"]["end"]) - np.array(at["final"]["end"])) / DF
    d_v1 = (np.array(more["final"]["v1"]) - np.array(at["final"]["v1"])) / DF
    c_yy = -float(d_end[1])
    cross = float(np.linalg.norm(d_v1[:2]) / np.linalg.norm(d_end[:2]))
    return {
        "load_N": newtons,
        "corrected": corrected,
        "tangent_compliance_y_m_per_N": c_yy,
        "error_vs_c_star": c_yy / C_Y - 1.0,
        "end_sideways_m_per_N": float(d_end[0]),
        "cross_motion_ratio": cross,
        "end_displacement_under_F_m": at["final"]["end"],
        "v1_displacement_under_F_m": at["final"]["v1"],
        "settled": at["settled"] and more["settled"],
        "runs": {"F": at, "F+dF": more},
    }


def estimated_case(mp, newtons, duration):
    F = np.array([0.0, -newtons, 0.0])
    cfg = ControllerConfig(load="estimated", damping=DAMPING, period=1e-3, energy_tank=1.0)
    t0 = time.perf_counter()
    r = run(mp, PAPER_Q_C, "end", F, cfg, duration)
    end, v1 = np.array(r["final"]["end"]), np.array(r["final"]["v1"])
    return {
        "load_N": newtons,
        "secant_compliance_y_m_per_N": float(-end[1] / newtons),
        "error_vs_c_star": float(-end[1] / newtons / C_Y - 1.0),
        "end_sideways_m": float(end[0]),
        "v1_motion_m": float(np.linalg.norm(v1[:2])),
        # buckling: the end-point far beyond C* F (the uncorrected arm folds by tens of centimetres)
        "buckled": bool(np.linalg.norm(end[:2]) > 2 * C_Y * newtons),
        "settled": r["settled"],
        "run": r,
        "seconds": round(time.perf_counter() - t0, 1),
    }


def estimated_comes_and_goes(mp, newtons, on_for, duration):
    """ "estimated" under a load held for ``on_for`` seconds and then taken away: no buckling, and back to rest."""
    d = Disturbance.at_point(mp, "end", [0.0, -newtons, 0.0], profile=Step(0.0, on_for))
    cfg = ControllerConfig(load="estimated", damping=DAMPING, period=1e-3, energy_tank=1.0)
    res = simulate(mp, PAPER_Q_C, duration, d, controller=cfg, sample_dt=0.5)
    end = res.displacements["end"]
    k_on = int(on_for / 0.5)
    return {
        "load_N": newtons,
        "on_for_s": on_for,
        "duration_s": duration,
        "end_y_before_release_m": float(end[k_on - 1][1]),
        "largest_end_motion_m": float(np.linalg.norm(end[:, :2], axis=1).max()),
        "final_end_m": end[-1].tolist(),
        "final_v1_m": res.displacements["v1"][-1].tolist(),
        "finite": bool(np.isfinite(res.tau).all()),
        "tank_limited_count": res.meta.get("tank_limited_count"),
    }


def panda_case(corrected, duration):
    robot = robots.load("panda")
    hand = mpc.CompliancePoint(
        "hand", PANDA_HAND_FRAME, offset=PANDA_HAND_OFFSET, axes="spatial", compliance=PANDA_HAND_COMPLIANCE
    )
    mp = mpc.MultiPointCompliance(robot, [hand])
    F = np.array([0.0, 0.0, -20.0])
    kw = dict(gravity_compensation=True, damping_ratio=1.0)
    if corrected:
        cfg = ControllerConfig(load="port", **kw)
        W = {"hand": np.r_[F, 0.0, 0.0, 0.0]}
    else:
        cfg, W = ControllerConfig(**kw), None
    at = run(mp, PANDA_Q_C, "hand", F, cfg, duration, W, sample_dt=0.5)
    more = run(mp, PANDA_Q_C, "hand", F + [0.0, 0.0, -DF], cfg, duration, W, sample_dt=0.5)
    d = (np.array(more["final"]["hand"]) - np.array(at["final"]["hand"])) / DF
    c_zz = -float(d[2])
    c_star = PANDA_HAND_COMPLIANCE[2]
    return {
        "load_N": 20.0,
        "corrected": corrected,
        "tangent_compliance_z_m_per_N": c_zz,
        "error_vs_c_star": c_zz / c_star - 1.0,
        "cross_motion_ratio": float(np.linalg.norm(d[:2]) / abs(d[2])),
        "rotation_per_N": d[3:].tolist(),
        "settled": at["settled"] and more["settled"],
        "runs": {"F": at, "F+dF": more},
    }


def figure(rows, est, path_list):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for corrected, style, label in ((False, "o--", "paper's law"), (True, "s-", 'load="port" (corrected)')):
        mine = [r for r in rows if r["corrected"] == corrected]
        x = [r["load_N"] for r in mine]
        y = [r["tangent_compliance_y_m_per_N"] for r in mine]
        c = [max(r["cross_motion_ratio"], 1e-6) for r in mine]
        a.plot(x, y, style, label=label)
        b.plot(x, c, style, label=label)
        loose = [k for k, r in enumerate(mine) if not r["settled"]]
        if loose:  # still creeping at the end of the run: a lower bound of where it goes
            a.plot([x[k] for k in loose], [y[k] for k in loose], "kx", ms=10)
            b.plot([x[k] for k in loose], [c[k] for k in loose], "kx", ms=10)
    if est:
        a.plot(
            [r["load_N"] for r in est],
            [r["secant_compliance_y_m_per_N"] for r in est],
            "^:",
            label='"estimated" (secant)',
        )
    a.axhline(C_Y, color="k", lw=0.8)
    a.fill_between([0, 21], C_Y * (1 - TARGET), C_Y * (1 + TARGET), color="0.9")
    a.set_xlabel("held end-point load along -y [N]")
    a.set_ylabel("end-point compliance along y [m/N]")
    a.set_yscale("log")
    a.set_title("compliance under a held load (C* = 0.01 m/N; x: not settled)")
    a.legend(fontsize=8)
    b.axhline(TARGET, color="k", lw=0.8)
    b.set_yscale("log")
    b.set_xlabel("held end-point load along -y [N]")
    b.set_ylabel("virtual point's motion / end-point's, under dF")
    b.set_title("cross motion (asked 0; target <= 5 %)")
    b.legend(fontsize=8)
    fig.tight_layout()
    for p in path_list:
        p.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(p, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="5 and 10 N only, shorter runs, no Panda")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "bench_load.json")
    parser.add_argument("--replot", action="store_true", help="draw the figure again from --out's results")
    args = parser.parse_args()
    figs = [args.out.with_suffix(".png"), HERE.parent / "docs" / "load_compliance.png"]
    if args.replot:
        saved = json.loads(args.out.read_text())
        figure(saved["paper_arm"], saved["estimated"], figs)
        return
    t0 = time.perf_counter()
    mp = mpc.MultiPointCompliance(robots.load("planar_6link"), paper_points())
    loads = (5.0, 10.0) if args.quick else LOADS
    duration = QUICK_DURATION if args.quick else DURATION
    rows = []
    for newtons in loads:
        for corrected in (False, True):
            r = paper_case(mp, newtons, corrected, duration)
            rows.append(r)
            print(
                f"{newtons:5.1f} N {'port' if corrected else 'none':>4}: C_yy {r['tangent_compliance_y_m_per_N']:.5f} "
                f"({100 * r['error_vs_c_star']:+.1f} %), cross {100 * r['cross_motion_ratio']:.2f} %, "
                f"settled {r['settled']}",
                flush=True,
            )
    est = []
    for newtons in loads:
        e = estimated_case(mp, newtons, duration)
        est.append(e)
        print(
            f"{newtons:5.1f} N estimated: secant {e['secant_compliance_y_m_per_N']:.5f} "
            f"({100 * e['error_vs_c_star']:+.2f} %), v1 {1e3 * e['v1_motion_m']:.2f} mm, buckled {e['buckled']}, "
            f"settled {e['settled']} ({e['seconds']} s)",
            flush=True,
        )
    changing = None
    if not args.quick:
        changing = estimated_comes_and_goes(mp, 10.0, 60.0, duration)
        print(
            f"estimated, 10 N for 60 s then none: end y {changing['end_y_before_release_m']:.4f} m before, "
            f"final end {np.round(changing['final_end_m'], 5).tolist()}, tank limited {changing['tank_limited_count']}",
            flush=True,
        )
    panda = []
    if not args.quick:
        for corrected in (False, True):
            p = panda_case(corrected, 20.0)
            panda.append(p)
            print(
                f"Panda 20 N {'port' if corrected else 'none'}: C_zz {p['tangent_compliance_z_m_per_N']:.6f} "
                f"({100 * p['error_vs_c_star']:+.2f} %), cross {100 * p['cross_motion_ratio']:.2f} %, "
                f"settled {p['settled']}",
                flush=True,
            )
    targets = {}
    for newtons in (5.0, 10.0):
        r = next((r for r in rows if r["corrected"] and r["load_N"] == newtons), None)
        if r is not None:
            targets[f"{newtons:g} N"] = {
                "compliance_within_5_percent": abs(r["error_vs_c_star"]) <= TARGET,
                "cross_motion_at_most_5_percent": r["cross_motion_ratio"] <= TARGET,
                "settled": r["settled"],
            }
    figure(rows, est, figs)
    result = {
        "benchmark": "bench_load",
        "command": "python benchmarks/bench_load.py" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "settings": {
            "paper_damping": DAMPING,
            "dF_N": DF,
            "duration_s": duration,
            "settled_drift_m": SETTLED_DRIFT,
            "drift_window_s": DRIFT_WINDOW,
            "estimated": "1 kHz, energy_tank 1 J, external torque: Drake's generalized force, 100 /s low-pass",
            "panda": "ready pose, gravity compensated, damping_ratio 1, hand point spatial, 20 N along -z",
        },
        "targets": targets,
        "paper_arm": rows,
        "estimated": est,
        "estimated_load_comes_and_goes": changing,
        "panda": panda,
        "figures": [str(p.relative_to(HERE.parent)) if p.is_relative_to(HERE.parent) else str(p) for p in figs],
        "machine": machine(),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(targets, indent=1))
    print(f"wrote {args.out} in {result['seconds']} s")


if __name__ == "__main__":
    main()
