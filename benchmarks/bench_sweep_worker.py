#!/usr/bin/env python
"""Inside one Dask worker: what its event loop costs a run, and what pinning it to a core buys.

On one worker of ``sweep.local_cluster(1)`` (quiet, not pinned), blocks of the same ``--runs``
paper-arm scenarios run as tasks, in paired turns (the order alternates inside each pair):

* ``callbacks``: the worker's periodic callbacks (memory monitor, heartbeat, ticks, ...) running
  as Dask runs them, against all of them stopped for the block;
* ``pinning``: the worker's process free to move between cores, against pinned to one core
  (``sweep.pin_workers``'s mask, set on every thread of the process).

Each pair gives a ratio (callbacks on / off; free / pinned); the medians over ``--pairs`` pairs
are the figures. It also reports how much CPU the worker's event-loop thread and its task thread
used over one block (psutil, per thread).

Usage::

    python benchmarks/bench_sweep_worker.py            # 6 runs a block, 10 pairs (about 2 minutes)
    python benchmarks/bench_sweep_worker.py --quick    # 3 runs a block, 4 pairs

Writes ``bench_sweep_worker.json`` into ``--out`` (default ``benchmarks/out/``, git-ignored);
``--update-results`` also writes the tracked ``benchmarks/results/`` copy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def block(scenarios) -> float:
    """Run the scenarios one after the other (a task on the worker): the wall time [s]."""
    from multipoint_ctrl.apps.sweep.run import run_scenario

    t0 = time.perf_counter()
    for s in scenarios:
        run_scenario(s)
    return time.perf_counter() - t0


def callbacks(dask_worker, on: bool) -> list[str]:
    """Start or stop every periodic callback of the worker; the names of those running after."""
    for pc in dask_worker.periodic_callbacks.values():
        pc.start() if on else pc.stop()
    return sorted(k for k, pc in dask_worker.periodic_callbacks.items() if pc.is_running())


def affinity(cores: list[int]) -> list[int]:
    """Set the CPU mask of every thread of this process."""
    for tid in os.listdir("/proc/self/task"):
        os.sched_setaffinity(int(tid), set(cores))
    return sorted(os.sched_getaffinity(0))


def thread_cpu() -> dict[str, float]:
    """CPU time [s] of each thread of this process, by thread name."""
    import threading

    import psutil

    names = {t.native_id: t.name for t in threading.enumerate()}
    return {names.get(t.id, str(t.id)): t.user_time + t.system_time for t in psutil.Process().threads()}


def paired(client, scenarios, pairs: int, setup) -> dict:
    """``pairs`` turns of (variant A, variant B), order alternating; ``setup(client, variant)``."""
    times: dict[str, list[float]] = {"a": [], "b": []}
    for k in range(pairs):
        for v in ("a", "b") if k % 2 == 0 else ("b", "a"):
            setup(client, v)
            times[v].append(client.submit(block, scenarios, pure=False).result())
    ratios = [a / b for a, b in zip(times["a"], times["b"], strict=True)]
    return {"a_s": times["a"], "b_s": times["b"], "ratios": ratios, "median_ratio": statistics.median(ratios)}


def run(runs: int, pairs: int) -> dict:
    from dask.distributed import Client

    from multipoint_ctrl.apps.sweep.run import local_cluster
    from multipoint_ctrl.apps.sweep.space import sample_scenarios

    scenarios = sample_scenarios("paper", runs, seed=1)
    out: dict = {"runs_per_block": runs, "pairs": pairs}
    with local_cluster(1) as cluster, Client(cluster) as client:
        client.wait_for_workers(1)
        client.submit(block, scenarios[:1], pure=False).result()  # warm-up: imports, the arm's model
        every = list(range(os.cpu_count() or 1))
        before = client.run(thread_cpu)
        t = client.submit(block, scenarios, pure=False).result()
        after = client.run(thread_cpu)
        (w,) = after
        out["thread_cpu_s_over_one_block"] = {k: v - before[w].get(k, 0.0) for k, v in after[w].items()}
        out["block_s"] = t
        out["callbacks_on_over_off"] = paired(client, scenarios, pairs, lambda c, v: c.run(callbacks, on=(v == "a")))
        client.run(callbacks, on=True)
        out["free_over_pinned"] = paired(
            client, scenarios, pairs, lambda c, v: c.run(affinity, every if v == "a" else [every[-1]])
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 runs a block, 4 pairs")
    ap.add_argument("--out", type=Path, default=HERE / "out", help="output folder (default: benchmarks/out)")
    ap.add_argument("--update-results", action="store_true", help="also write the tracked benchmarks/results/")
    args = ap.parse_args(argv)
    if not hasattr(os, "sched_setaffinity"):
        print("bench_sweep_worker: needs Linux's sched_setaffinity")
        return 1
    runs, pairs = (3, 4) if args.quick else (6, 10)
    t0 = time.perf_counter()
    r = run(runs, pairs)
    r.update(
        wall_time_s=time.perf_counter() - t0,
        python=platform.python_version(),
        cores=os.cpu_count(),
        machine=f"{platform.system()} {platform.machine()} ({platform.processor() or platform.platform()})",
    )
    text = json.dumps(r, indent=1)
    for folder in [args.out] + ([HERE / "results"] if args.update_results else []):
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "bench_sweep_worker.json").write_text(text)
    print(f"one worker, blocks of {runs} paper-arm runs, {pairs} paired turns each")
    cpu = r["thread_cpu_s_over_one_block"]
    print(f"  CPU over one {r['block_s']:.1f} s block: " + ", ".join(f"{k} {v:.2f} s" for k, v in cpu.items()))
    c, p = r["callbacks_on_over_off"], r["free_over_pinned"]
    print(f"  periodic callbacks on / off: median {c['median_ratio']:.3f} (pairs {[round(x, 3) for x in c['ratios']]})")
    print(f"  free / pinned to one core:   median {p['median_ratio']:.3f} (pairs {[round(x, 3) for x in p['ratios']]})")
    print(f"wrote {args.out / 'bench_sweep_worker.json'} ({r['wall_time_s']:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
