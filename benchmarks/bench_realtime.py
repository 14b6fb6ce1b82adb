#!/usr/bin/env python
"""Real-time benchmark of the LCM node: per-tick compute from status received to command published.

The node of ``multipoint-ctrl lcm panda`` (:func:`multipoint_ctrl.drake.lcm.lcm_controller_diagram`
with ``examples/panda_points.toml``: hand 6 rows + elbow 1 row, 7 x 7, square; run by
:class:`~multipoint_ctrl.drake.lcm.PandaLcmNode`) answers a stream of ``lcmt_panda_status``
messages on an in-process bus (``memq://``). A tick is ``PandaLcmNode.step``: the bus hands the
status to the subscriber, the gate's watch, the controller's sampled tick (the law, the rate limit,
its memory in the Context), ``PandaCommandSender`` and the gate's publish of the command. The
statuses follow a slow sinusoid around the equilibrium (encoded before the timed region; each
carries its own ``utime``). ``time.perf_counter_ns`` around each tick; 100,000 ticks per run.

Runs, each on a fresh node: the default gains (``"desired"``: ``K_j(q_c)`` at a fixed set-point)
and ``gains="measured"`` (Jacobian, SVD solve and ``K_j(q)`` every tick), each with the garbage
collector as it is, after ``gc.freeze()`` (the objects made during set-up moved out of the
collector's reach, as ``multipoint-ctrl lcm panda`` does) and with ``gc.disable()`` during the loop.
A ``gc.callbacks`` hook records every collection (generation, duration), so the tail can be put
down to it or not. The per-second status line the command prints is timed on its own (it runs after
a tick's command is out).

Usage::

    python benchmarks/bench_realtime.py            # 100,000 ticks per run
    python benchmarks/bench_realtime.py --quick    # 10,000

Writes ``benchmarks/out/bench_realtime.json`` (git-ignored; ``--out`` elsewhere);
``--update-results`` writes the tracked ``benchmarks/results/bench_realtime.json`` instead.
"""

from __future__ import annotations

import argparse
import gc
import io
import json
import struct
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_solver as BS  # noqa: E402  (machine info, shared)
from drake import lcmt_panda_status  # noqa: E402
from pydrake.lcm import DrakeLcm  # noqa: E402

from multipoint_ctrl.apps.nodes.lcm_panda import status_line  # noqa: E402
from multipoint_ctrl.apps.nodes.points_file import load_points_file  # noqa: E402
from multipoint_ctrl.drake.lcm import PandaLcmNode, lcm_controller_diagram, node_controller  # noqa: E402
from multipoint_ctrl.kinematics.robots import PANDA_Q_READY  # noqa: E402

OUT = HERE / "out"
RESULTS = HERE / "results"
POINTS = HERE.parent / "examples" / "panda_points.toml"
PERIOD = 1e-3  # [s], the budget of a tick
TARGET_P999 = 0.20  # p99.9 at most 20 % of the period
N_TEMPLATES = 1000  # distinct statuses, cycled


def status_templates(q_c: np.ndarray) -> list[bytearray]:
    """Encoded statuses along ``q_c + 0.02 sin(2 pi 0.5 t + phase_j)`` (their utime is rewritten per tick)."""
    out = []
    phase = np.arange(7) * 0.7
    for k in range(N_TEMPLATES):
        t = k * PERIOD
        msg = lcmt_panda_status()
        msg.num_joints = 7
        msg.joint_position = list(q_c + 0.02 * np.sin(np.pi * t + phase))
        msg.joint_velocity = list(0.02 * np.pi * np.cos(np.pi * t + phase))
        for name in (
            "joint_position_desired",
            "joint_velocity_desired",
            "joint_acceleration_desired",
            "joint_torque",
            "joint_torque_desired",
            "joint_torque_external",
        ):
            setattr(msg, name, [0.0] * 7)
        out.append(bytearray(msg.encode()))
    return out


class Collections:
    """Every garbage collection during a run: generation and duration [ns]."""

    def __init__(self) -> None:
        self.events: list[tuple[int, int]] = []
        self._t0 = 0

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter_ns()
        else:
            self.events.append((int(info["generation"]), time.perf_counter_ns() - self._t0))


def run(mp, pf, gains: str | None, gc_mode: str, n_ticks: int, templates: list[bytearray]) -> dict:
    lcm = DrakeLcm("memq://")
    config = pf.controller_config(node_controller())
    if gains is not None:
        config = config.replace(gains=gains)
    node = PandaLcmNode(lcm_controller_diagram(mp, PANDA_Q_READY, lcm, controller=config), lcm)
    pack = struct.Struct(">q").pack_into
    dt = np.empty(n_ticks, dtype=np.int64)
    for k in range(200):  # warm-up: caches, first solves
        data = templates[k % N_TEMPLATES]
        pack(data, 8, 1_000 * (k + 1))
        lcm.Publish("PANDA_STATUS", bytes(data))
        node.step(now=k * PERIOD)
    collections = Collections()
    gc.collect()
    if gc_mode == "freeze":
        gc.freeze()
    elif gc_mode == "disable":
        gc.disable()
    gc.callbacks.append(collections)
    clock = time.perf_counter_ns
    try:
        for k in range(n_ticks):
            j = k + 200
            data = templates[j % N_TEMPLATES]
            pack(data, 8, 1_000 * (j + 1))
            lcm.Publish("PANDA_STATUS", bytes(data))
            t0 = clock()
            node.step(now=j * PERIOD)
            dt[k] = clock() - t0
    finally:
        gc.callbacks.remove(collections)
        gc.enable()
        gc.unfreeze()
    link = node.link_status()
    assert link["command_count"] == n_ticks + 200, link  # every status was answered
    frac = dt / (PERIOD * 1e9)
    gen = {g: [d for gg, d in collections.events if gg == g] for g in (0, 1, 2)}
    return {
        "gains": gains or "desired",
        "gc": gc_mode,
        "ticks": n_ticks,
        "median_us": float(np.median(dt) / 1e3),
        "p99_us": float(np.percentile(dt, 99) / 1e3),
        "p999_us": float(np.percentile(dt, 99.9) / 1e3),
        "max_us": float(dt.max() / 1e3),
        "fraction_of_period": {
            "median": float(np.median(frac)),
            "p99": float(np.percentile(frac, 99)),
            "p99.9": float(np.percentile(frac, 99.9)),
            "max": float(frac.max()),
        },
        "over_budget": int(np.count_nonzero(frac > 1.0)),
        "over_20_percent": int(np.count_nonzero(frac > 0.2)),
        "collections": {
            f"gen{g}": {"count": len(v), "max_us": float(max(v) / 1e3) if v else 0.0} for g, v in gen.items()
        },
        "rate_saturation_count": node.status()["rate_saturation_count"],
    }


def time_status_line(mp, pf, reps: int = 2000) -> float:
    """The per-second line of ``multipoint-ctrl lcm panda`` (evaluations and formatting) [us]."""
    lcm = DrakeLcm("memq://")
    node = PandaLcmNode(
        lcm_controller_diagram(mp, PANDA_Q_READY, lcm, controller=pf.controller_config(node_controller())), lcm
    )
    sink = io.StringIO()
    t0 = time.perf_counter()
    for _ in range(reps):
        print(status_line(1.0, node.link_status(), node.status(), node.torque(), (1000.0, 1000.0)), file=sink)
    return (time.perf_counter() - t0) / reps * 1e6


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="10,000 ticks per run")
    ap.add_argument("--ticks", type=int, default=None, help="ticks per run (default 100,000)")
    ap.add_argument("--out", type=Path, default=None, help="JSON result path (default benchmarks/out/, git-ignored)")
    ap.add_argument("--update-results", action="store_true", help="write the tracked benchmarks/results/ file")
    args = ap.parse_args(argv)
    n_ticks = args.ticks or (10_000 if args.quick else 100_000)
    folder = RESULTS if args.update_results else OUT
    out = args.out or folder / f"bench_realtime{'_quick' if args.quick else ''}.json"
    t_start = time.perf_counter()
    info = BS.machine_info()
    pf = load_points_file(POINTS)
    mp = pf.compliance()
    templates = status_templates(PANDA_Q_READY)
    runs = []
    for gains in (None, "measured"):
        for gc_mode in ("on", "freeze", "disable"):
            r = run(mp, pf, gains, gc_mode, n_ticks, templates)
            f, gen2 = r["fraction_of_period"], r["collections"]["gen2"]
            print(
                f"gains {r['gains']:<8} gc {gc_mode:<7}: median {f['median']:.3f}, p99 {f['p99']:.3f}, "
                f"p99.9 {f['p99.9']:.3f}, max {f['max']:.3f} of 1 ms; over budget {r['over_budget']}; "
                f"gen2 collections {gen2['count']} (max {gen2['max_us']:.0f} us)",
                flush=True,
            )
            runs.append(r)
    line_us = time_status_line(mp, pf)
    print(f"per-second status line: {line_us:.0f} us (after the tick's command is out)")
    default = next(r for r in runs if r["gains"] == "desired" and r["gc"] == "freeze")
    result = {
        "benchmark": "bench_realtime",
        "command": "python benchmarks/bench_realtime.py" + (" --quick" if args.quick else ""),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "machine": info,
        "settings": {
            "ticks_per_run": n_ticks,
            "period_s": PERIOD,
            "points": str(POINTS.relative_to(HERE.parent)),
            "timer": "time.perf_counter_ns around PandaLcmNode.step (bus dispatch, watch, tick, publish)",
        },
        "runs": runs,
        "status_line_us": line_us,
        "target": {
            "p99.9_fraction_at_most": TARGET_P999,
            "node_as_shipped": "gains desired, gc.freeze()",
            "p99.9_fraction": default["fraction_of_period"]["p99.9"],
            "met": default["fraction_of_period"]["p99.9"] <= TARGET_P999,
        },
        "elapsed_s": time.perf_counter() - t_start,
    }
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1, default=float) + "\n")
    print(f"wrote {out} ({result['elapsed_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
