#!/usr/bin/env python
"""Per-tick cost of the FR3 node: the compliance tick and the torque command, against libfranka's 1 ms budget.

The work :func:`multipoint_ctrl.franka.node.run_fr3` does between ``readOnce()`` and ``writeOnce()``
each tick: :class:`~multipoint_ctrl.franka.tick.FrankaTick` on the state's ``q``, ``dq`` and
``tau_J_d`` (the law with the FR3's defaults: gains at the desired configuration, the energy tank,
the effort limits, the 0.999 N m step against ``tau_J_d``) and the ``pylibfranka.Torques`` it
writes. ``examples/fr3_points.toml`` (hand 6 rows + elbow 1 row: 7 x 7, square).

- offline: states along a slow sinusoid about ``q_c`` (built before the timed region, as lists,
  as the binding hands them), with the garbage collector as it is and after ``gc.freeze()`` (what
  the node does); ``time.perf_counter_ns`` around each tick;
- ``--robot-ip HOST`` (a robot, or franka-sim started as docs/fr3.md says): the node's loop on the
  robot, timing the tick, the command and ``writeOnce`` (the UDP send) per tick.

Usage::

    python benchmarks/bench_franka.py                        # 100,000 ticks offline
    python benchmarks/bench_franka.py --robot-ip 127.0.0.1   # and 5,000 ticks on the robot

Writes ``benchmarks/out/bench_franka.json`` (git-ignored; ``--out`` elsewhere); ``--update-results``
writes the tracked ``benchmarks/results/bench_franka.json`` instead.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_solver as BS  # noqa: E402  (machine info, shared)
import pylibfranka as franka  # noqa: E402

from multipoint_ctrl.apps.nodes.points_file import load_points_file  # noqa: E402
from multipoint_ctrl.franka.tick import FrankaTick, fr3_config  # noqa: E402
from multipoint_ctrl.kinematics.robots import FR3_Q_READY  # noqa: E402

OUT = HERE / "out"
RESULTS = HERE / "results"
POINTS = HERE.parent / "examples" / "fr3_points.toml"
PERIOD = 1e-3  # [s], libfranka's tick: the budget
TARGET_P999 = 0.20  # p99.9 at most 20 % of the period


def stats(ns: np.ndarray) -> dict:
    us = ns / 1e3
    q = {k: float(np.percentile(us, p)) for k, p in (("p50", 50), ("p99", 99), ("p99.9", 99.9))}
    return {
        "us": {**q, "max": float(us.max()), "mean": float(us.mean())},
        "fraction_of_period": {k: v * 1e-6 / PERIOD for k, v in {**q, "max": float(us.max())}.items()},
        "over_budget": int((us > PERIOD * 1e6).sum()),
        "ticks": int(us.size),
    }


def offline(pf, gc_mode: str, n: int) -> dict:
    tick = FrankaTick(pf.compliance(), FR3_Q_READY, fr3_config(pf.controller))
    k = np.arange(1000)
    q = [(FR3_Q_READY + 0.05 * np.sin(2 * np.pi * (k[i] / 1000 + np.arange(7) / 7))).tolist() for i in k]
    dq = [(0.05 * 2 * np.pi * np.cos(2 * np.pi * (k[i] / 1000 + np.arange(7) / 7))).tolist() for i in k]
    out = np.empty(n, dtype=np.int64)
    applied = [0.0] * 7
    gc.collect()
    if gc_mode == "freeze":
        gc.freeze()
    clock = time.perf_counter_ns
    for i in range(n):
        j = i % 1000
        t0 = clock()
        tau = tick(q[j], dq[j], applied)
        command = franka.Torques(tau.tolist())
        out[i] = clock() - t0
        applied = command.tau_J
    if gc_mode == "freeze":
        gc.unfreeze()
    return {"where": "offline", "gc": gc_mode, **stats(out), "counts": tick.counts}


def on_robot(pf, robot_ip: str, n: int) -> dict:
    robot = franka.Robot(robot_ip, franka.RealtimeConfig.kIgnore)
    q_c = np.array(robot.read_once().q)
    tick = FrankaTick(pf.compliance(), q_c, fr3_config(pf.controller))
    compute = np.empty(n, dtype=np.int64)
    total = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    gc.collect()
    gc.freeze()
    ctrl = robot.start_torque_control()
    state_type = None
    for i in range(n):
        state, _ = ctrl.readOnce()
        t0 = clock()
        tau = tick(state.q, state.dq, state.tau_J_d)
        command = franka.Torques(tau.tolist())
        if i == n - 1:
            command.motion_finished = True
        t1 = clock()
        ctrl.writeOnce(command)
        t2 = clock()
        compute[i], total[i] = t1 - t0, t2 - t0
        state_type = type(state.q).__name__
    gc.unfreeze()
    return {
        "where": f"robot at {robot_ip}",
        "gc": "freeze",
        "state_arrays": state_type,
        "compute": stats(compute),
        "compute_and_write": stats(total),
        "counts": tick.counts,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=100_000, help="offline ticks per run (default 100,000)")
    ap.add_argument("--robot-ip", default=None, help="also run the node's loop on this robot (or franka-sim)")
    ap.add_argument("--robot-ticks", type=int, default=5000, help="ticks on the robot (default 5,000)")
    ap.add_argument("--out", type=Path, default=None, help="JSON result path (default benchmarks/out/, git-ignored)")
    ap.add_argument("--update-results", action="store_true", help="write the tracked benchmarks/results/ file")
    args = ap.parse_args(argv)
    out = args.out or (RESULTS if args.update_results else OUT) / "bench_franka.json"
    t_start = time.perf_counter()
    load_before = os.getloadavg()  # other processes on the machine make the tail: say how busy it was
    pf = load_points_file(POINTS)
    runs = []
    for gc_mode in ("on", "freeze"):
        r = offline(pf, gc_mode, args.ticks)
        u = r["us"]
        print(
            f"offline, gc {gc_mode:<6}: p50 {u['p50']:.0f} us, p99 {u['p99']:.0f} us, p99.9 {u['p99.9']:.0f} us, "
            f"max {u['max']:.0f} us of 1000; over budget {r['over_budget']}",
            flush=True,
        )
        runs.append(r)
    if args.robot_ip:
        r = on_robot(pf, args.robot_ip, args.robot_ticks)
        for part in ("compute", "compute_and_write"):
            u = r[part]["us"]
            print(
                f"{r['where']}, {part}: p50 {u['p50']:.0f} us, p99 {u['p99']:.0f} us, p99.9 {u['p99.9']:.0f} us, "
                f"max {u['max']:.0f} us; over budget {r[part]['over_budget']}",
                flush=True,
            )
        runs.append(r)
    shipped = next(r for r in runs if r["where"] == "offline" and r["gc"] == "freeze")
    result = {
        "benchmark": "bench_franka",
        "command": "python benchmarks/bench_franka.py" + (f" --robot-ip {args.robot_ip}" if args.robot_ip else ""),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": BS.machine_info(),
        "load_average_1_5_15_min": {"before": list(load_before), "after": list(os.getloadavg())},
        "settings": {
            "ticks_offline": args.ticks,
            "period_s": PERIOD,
            "points": str(POINTS.relative_to(HERE.parent)),
            "config": repr(fr3_config(pf.controller)),
            "timer": "time.perf_counter_ns around FrankaTick + pylibfranka.Torques (and writeOnce on a robot)",
            "pylibfranka": franka.__version__,
        },
        "runs": runs,
        "target": {
            "p99.9_fraction_at_most": TARGET_P999,
            "node_as_shipped": "offline, gc.freeze()",
            "p99.9_fraction": shipped["fraction_of_period"]["p99.9"],
            "met": shipped["fraction_of_period"]["p99.9"] <= TARGET_P999,
        },
        "elapsed_s": time.perf_counter() - t_start,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {out} ({result['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
