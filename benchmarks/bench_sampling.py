#!/usr/bin/env python
"""Sampled-data control against continuous: how long a control period the arms tolerate.

The controller in sampled mode (``period=T``: the state sampled every T seconds, the torque held)
against the controller evaluated at every step of the same discrete plant (0.25 ms), on the
paper's six-link arm (the 20 N, 0.1 s pulse at the end-point, ``B_j = 1.0 I``,
``gains="desired"``) and on the Franka Panda (a 10 N hand push held for 0.25 s, gravity
compensated, ``B_j = 2.0 I``). For each period: the largest deviation of the points'
displacements from the reference run, relative to the reference's largest displacement: "close"
below 3 %, "stable" below 100 % (an unstable loop's displacements grow far beyond the
reference's, by orders of magnitude). A spring held over a tick acts like a negative damping of
about ``K T / 2``; the period at which that eats the damping is where the sampled loop stops
being stable.

Usage::

    python benchmarks/bench_sampling.py            # writes benchmarks/out/bench_sampling.json
    python benchmarks/bench_sampling.py --update-results   # the tracked benchmarks/results/ file
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import multipoint_ctrl as mpc
from multipoint_ctrl import ControllerConfig  # noqa: E402
from multipoint_ctrl.apps.paper.experiment import paper_controllers
from multipoint_ctrl.apps.scenarios import PAPER_FORCE, PAPER_Q_C
from multipoint_ctrl.drake import Disturbance, Pulse, Step, simulate
from multipoint_ctrl.kinematics import robots

HERE = Path(__file__).resolve().parent
PERIODS = (0.5e-3, 1e-3, 2e-3, 4e-3, 8e-3, 16e-3, 32e-3)  # [s]
CLOSE = 0.03  # "close to continuous": within 3 % of the continuous run's largest displacement


def arms() -> list[dict]:
    mp, _ = paper_controllers()
    hand = mpc.CompliancePoint("hand", "panda_hand", axes="spatial", compliance=[0.002] * 3 + [0.02] * 3)
    panda = mpc.MultiPointCompliance(robots.load("panda"), [hand], null_compliance=0.1)
    return [
        dict(
            label="paper six-link arm",
            mp=mp,
            q_c=np.array(PAPER_Q_C),
            disturbance=Disturbance("tip", force=PAPER_FORCE, profile=Pulse(0.1, 0.1)),
            config=ControllerConfig(damping=1.0),
            duration=2.0,
        ),
        dict(
            label="Franka Panda",
            mp=panda,
            q_c=robots.PANDA_Q_READY.copy(),
            disturbance=Disturbance("panda_hand", force=(10.0, 0.0, 0.0), profile=Step(0.05, 0.3)),
            config=ControllerConfig(damping=2.0, gravity_compensation=True),
            duration=1.5,
        ),
    ]


def deviation(run, ref) -> float:
    num = max(float(np.max(np.abs(run.displacements[k] - ref.displacements[k]))) for k in ref.displacements)
    den = max(float(np.max(np.abs(d))) for d in ref.displacements.values())
    return num / den


#: Every run uses the same discrete plant, stepped at 0.25 ms (finer than any period here): the
#: reference is the controller evaluated at every plant step, and an unstable run costs no more
#: than a stable one (a continuous plant would crawl through it).
PLANT_STEP = 2.5e-4


def sweep(arm: dict) -> dict:
    common = dict(sample_dt=1e-3, time_step=PLANT_STEP)
    config = arm["config"]
    ref = simulate(arm["mp"], arm["q_c"], arm["duration"], arm["disturbance"], controller=config, **common)
    rows = []
    for T in PERIODS:
        try:
            run = simulate(
                arm["mp"],
                arm["q_c"],
                arm["duration"],
                arm["disturbance"],
                controller=config.replace(period=T),
                **common,
            )
            dev = deviation(run, ref) if np.isfinite(run.q).all() else float("inf")
        except RuntimeError as exc:  # the plant gave up: unstable
            dev = float("inf")
            print(f"  {arm['label']}: T = {T * 1e3:g} ms: {type(exc).__name__}")
        rows.append({"period_s": T, "relative_deviation": dev, "stable": dev < 1.0, "close": dev < CLOSE})
    close = [r["period_s"] for r in rows if r["close"]]
    return {
        "label": arm["label"],
        "rows": rows,
        "longest_close_period_s": max(close) if close else None,
        "first_unstable_period_s": next((r["period_s"] for r in rows if not r["stable"]), None),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="JSON result path (default benchmarks/out/)")
    ap.add_argument("--update-results", action="store_true", help="write the tracked benchmarks/results/ file")
    args = ap.parse_args(argv)
    folder = HERE / ("results" if args.update_results else "out")
    out = args.out or folder / "bench_sampling.json"
    t0 = time.perf_counter()
    results = []
    for arm in arms():
        r = sweep(arm)
        results.append(r)
        print(f"\n{r['label']}: sampled (period T) against continuous", flush=True)
        print(f"  {'T [ms]':>7} {'deviation':>10} {'close':>6} {'stable':>7}")
        for row in r["rows"]:
            print(
                f"  {row['period_s'] * 1e3:7.1f} {row['relative_deviation'] * 100:9.2f}% "
                f"{row['close']!s:>6} {row['stable']!s:>7}"
            )
        lc, fu = r["longest_close_period_s"], r["first_unstable_period_s"]
        print(
            f"  longest period within {CLOSE * 100:g} %: {'none' if lc is None else f'{lc * 1e3:g} ms'}; "
            f"first unstable: {'none' if fu is None else f'{fu * 1e3:g} ms'}"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        json.dumps(
            {
                "benchmark": "bench_sampling",
                "command": "python benchmarks/bench_sampling.py",
                "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "close_threshold": CLOSE,
                "arms": results,
            },
            indent=2,
        )
    )
    print(f"\nwrote {out} ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
