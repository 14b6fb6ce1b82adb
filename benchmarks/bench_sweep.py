#!/usr/bin/env python
"""Sweep benchmark: runs per minute on 1 and 2 Dask workers, Dask's per-run overhead, memory, MonteCarloSimulation.

On ``N`` paper-arm scenarios (``sample_scenarios("paper", N, seed=1)``, 3 s simulated each, two
closed loops per run: multi-point control and its baseline):

* ``bare``: ``run_scenario`` one after the other in a process of its own without Dask (a spawned
  ``multiprocessing`` process, warmed up first; timed in that process);
* ``dask_1`` and ``dask_2``: ``run_sweep`` on a ``LocalCluster`` of 1 and 2 worker processes
  (started and warmed up before the clock starts; the start-up is reported on its own). The
  speedup is ``dask_1`` time / ``dask_2`` time; Dask's per-run overhead is ``dask_1`` time /
  ``bare`` time - 1 (the same runs, one process each). ``bare`` and ``dask_1`` take turns on
  ``--chunks`` slices of the scenarios (the 1-worker cluster stays up), so that a change in the
  machine's load falls on both; each slice's pair is reported too;
* memory: the resident set of the bare process before and after its runs, and of each worker
  after its sweep (psutil, through ``client.run``);
* ``montecarlo``: pydrake's ``MonteCarloSimulation`` on the multi-point closed loops of the same
  scenarios (``make_simulator`` builds scenario k's diagram), against the same closed loops on 2
  Dask workers. pydrake 1.51 binds no ``parallelism`` argument, so it runs one simulation at a time.

Usage::

    python benchmarks/bench_sweep.py            # N = 200 (about 4 minutes on 2 cores)
    python benchmarks/bench_sweep.py --quick    # N = 40

Writes ``bench_sweep.json`` into ``--out`` (default ``benchmarks/out/``, git-ignored); the tracked
``benchmarks/results/`` changes only with ``--update-results``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from pathlib import Path

import numpy as np

from multipoint_ctrl import ControllerConfig  # noqa: E402

HERE = Path(__file__).resolve().parent


def mp_closed_loop(sc):
    """The multi-point closed loop of a scenario as a Simulator, at ``q_c`` (no logging)."""
    from pydrake.systems.analysis import Simulator

    from multipoint_ctrl.apps.sweep.space import PULSE_DURATION, T_ON, build
    from multipoint_ctrl.drake import Disturbance, Pulse, Step
    from multipoint_ctrl.drake.simulation import build_diagram

    b = build(sc)
    p = b.multi_point.point(sc.disturbance_point)
    prof = Pulse(T_ON, PULSE_DURATION) if sc.profile == "pulse" else Step(T_ON, None)
    arm = build_diagram(
        b.multi_point,
        np.array(sc.q_c),
        disturbance=Disturbance(p.frame, p.offset, force=sc.force, profile=prof),
        controller=ControllerConfig(
            damping=sc.damping, gains=sc.gains, period=sc.period, gravity_compensation=sc.gravity_compensation
        ),
    )
    # q_c as the plant's default: MonteCarloSimulation resets each context with SetRandomContext
    q = np.zeros(arm.plant.num_positions())
    q[arm.joint_map.q_index] = sc.q_c
    arm.plant.SetDefaultPositions(q)
    sim = Simulator(arm.diagram)
    arm.set_state(sim.get_mutable_context(), np.array(sc.q_c))
    return sim, arm


def mp_final_error(sc) -> float:
    """One multi-point closed loop of ``sc`` run to its end: ``|q - q_c|`` at the end [rad]."""
    sim, arm = mp_closed_loop(sc)
    sim.AdvanceTo(sc.duration)
    q = arm.plant.GetPositions(arm.plant.GetMyContextFromRoot(sim.get_context()))
    return float(np.linalg.norm(np.asarray(q)[arm.joint_map.q_index] - np.array(sc.q_c)))


def local_client(n):
    from dask.distributed import Client

    from multipoint_ctrl.apps.sweep.run import local_cluster, pin_workers, run_scenario
    from multipoint_ctrl.apps.sweep.space import sample_scenario

    t0 = time.perf_counter()
    cluster = local_cluster(n)  # run_sweep's own: quiet workers, each on a core of its own
    client = Client(cluster)
    pin_workers(client)
    warm = sample_scenario("paper", 99, 1, duration=0.2)  # imports pydrake and loads the arm on every worker
    client.gather(
        [client.submit(run_scenario, warm, pure=False, workers=[w]) for w in client.scheduler_info()["workers"]]
    )
    return client, cluster, time.perf_counter() - t0


def worker_memory(client) -> list[float]:
    import psutil

    return sorted(v / 2**20 for v in client.run(lambda: psutil.Process().memory_info().rss).values())


def rss_MiB() -> float:
    import psutil

    return psutil.Process().memory_info().rss / 2**20


def bare_warm_up() -> None:
    """The bare process's start: pydrake imported and the arm loaded, as on a warmed-up worker."""
    from multipoint_ctrl.apps.sweep.run import run_scenario
    from multipoint_ctrl.apps.sweep.space import sample_scenario

    run_scenario(sample_scenario("paper", 99, 1, duration=0.2))


def bare_runs(scs) -> tuple[float, list[dict], float]:
    """``run_scenario`` on each scenario in turn: (elapsed [s], records, resident set after [MiB])."""
    from multipoint_ctrl.apps.sweep.run import run_scenario

    t0 = time.perf_counter()
    recs = [run_scenario(s) for s in scs]
    return time.perf_counter() - t0, recs, rss_MiB()


def run(n: int, chunks: int = 4) -> dict:
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import MonteCarloSimulation

    from multipoint_ctrl.apps.sweep.run import run_sweep
    from multipoint_ctrl.apps.sweep.space import sample_scenarios

    scs = sample_scenarios("paper", n, seed=1)
    out: dict = {"n": n, "space": "paper", "seed": 1, "duration_s": scs[0].duration}

    import multiprocessing

    pool = multiprocessing.get_context("spawn").Pool(1, initializer=bare_warm_up)
    rss0 = pool.apply(rss_MiB)
    client, cluster, start = local_client(1)
    bare: list[dict] = []
    dask_1: list[dict] = []
    out["bare_s"], out["chunks"] = 0.0, []
    elapsed_1 = 0.0
    for k in range(chunks):  # bare and dask_1 take turns on the same slices
        part = scs[k * n // chunks : (k + 1) * n // chunks]
        b, recs, rss1 = pool.apply(bare_runs, (part,))
        bare += recs
        res = run_sweep(part, client, progress=False)
        dask_1 += res.records
        out["bare_s"] += b
        elapsed_1 += res.elapsed
        out["chunks"].append({"runs": len(part), "bare_s": b, "dask_1_s": res.elapsed, "overhead": res.elapsed / b - 1})
    out["bare_runs_per_min"] = 60 * n / out["bare_s"]
    out["bare_rss_MiB"] = [rss0, rss1]
    pool.close()
    pool.join()
    same = {r["id"]: r for r in dask_1}
    out["dask_1"] = {
        "startup_s": start,
        "elapsed_s": elapsed_1,
        "runs_per_min": 60 * n / elapsed_1,
        "in_worker_s": float(sum(r["wall_time"] for r in dask_1)),
        "failed": sum(r["status"] != "ok" for r in dask_1),
        "worker_rss_MiB": worker_memory(client),
        "records_equal_bare": all(
            all(same[b["id"]][k] == b[k] or b[k] != b[k] for k in b if k not in ("wall_time", "worker")) for b in bare
        ),
    }
    client.close()
    cluster.close()

    client, cluster, start = local_client(2)
    res = run_sweep(scs, client, progress=False)
    out["dask_2"] = {
        "startup_s": start,
        "elapsed_s": res.elapsed,
        "runs_per_min": 60 * n / res.elapsed,
        "in_worker_s": float(sum(r["wall_time"] for r in res.records)),
        "failed": res.failed,
        "worker_rss_MiB": worker_memory(client),
    }
    t0 = time.perf_counter()
    finals = client.gather([client.submit(mp_final_error, s, pure=False) for s in scs])
    out["montecarlo_dask_2_s"] = time.perf_counter() - t0
    client.close()
    cluster.close()
    out["speedup_2_over_1"] = out["dask_1"]["elapsed_s"] / out["dask_2"]["elapsed_s"]
    out["dask_overhead_per_run"] = out["dask_1"]["elapsed_s"] / out["bare_s"] - 1
    out["dask_overhead_per_run_ms"] = 1e3 * (out["dask_1"]["elapsed_s"] - out["bare_s"]) / n

    # pydrake's MonteCarloSimulation: make_simulator builds the k-th scenario's closed loop
    k = iter(range(n))
    arms = {}

    def make_simulator(generator):
        i = next(k)
        sim, arm = mp_closed_loop(scs[i])
        arms[id(arm.diagram)] = (i, arm)
        return sim

    def output(system, context):
        i, arm = arms[id(system)]
        q = arm.plant.GetPositions(arm.plant.GetMyContextFromRoot(context))
        return float(np.linalg.norm(np.asarray(q)[arm.joint_map.q_index] - np.array(scs[i].q_c)))

    try:
        MonteCarloSimulation(make_simulator, output, 0.01, 1, RandomGenerator(0), parallelism=True)
        out["montecarlo_parallelism_bound"] = True
    except TypeError:
        out["montecarlo_parallelism_bound"] = False
    k = iter(range(n))
    arms.clear()
    t0 = time.perf_counter()
    results = MonteCarloSimulation(make_simulator, output, scs[0].duration, n, RandomGenerator(0))
    out["montecarlo_s"] = time.perf_counter() - t0
    mc = np.array([r.output for r in results])
    out["montecarlo_equals_dask"] = bool(np.allclose(mc, finals, rtol=1e-9, atol=1e-12))
    out["montecarlo_runs_per_min"] = 60 * n / out["montecarlo_s"]
    out["montecarlo_dask_2_runs_per_min"] = 60 * n / out["montecarlo_dask_2_s"]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="40 scenarios instead of 200")
    ap.add_argument("--n", type=int, default=None, help="the number of scenarios (default 200, --quick 40)")
    ap.add_argument("--chunks", type=int, default=4, help="slices that bare and dask_1 take turns on (default 4)")
    ap.add_argument("--out", type=Path, default=HERE / "out", help="output folder (default: benchmarks/out)")
    ap.add_argument(
        "--update-results", action="store_true", help="also copy the results into the tracked benchmarks/results/"
    )
    args = ap.parse_args(argv)
    n = args.n or (40 if args.quick else 200)
    t0 = time.perf_counter()
    r = run(n, args.chunks)
    r.update(
        wall_time_s=time.perf_counter() - t0,
        python=platform.python_version(),
        cores=os.cpu_count(),
        machine=f"{platform.system()} {platform.machine()} ({platform.processor() or platform.platform()})",
    )
    path = args.out / "bench_sweep.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(r, indent=1))
    d1, d2 = r["dask_1"], r["dask_2"]
    print(f"{n} paper-arm runs ({r['duration_s']:g} s simulated, two closed loops each)")
    print(f"  bare run_scenario, one process:  {r['bare_runs_per_min']:7.1f} runs/min")
    print(f"  Dask, 1 worker:                  {d1['runs_per_min']:7.1f} runs/min (start-up {d1['startup_s']:.1f} s)")
    print(f"  Dask, 2 workers:                 {d2['runs_per_min']:7.1f} runs/min (start-up {d2['startup_s']:.1f} s)")
    print(f"  speedup 2 / 1 workers:           {r['speedup_2_over_1']:.2f}x (target >= 1.7x)")
    print(
        f"  Dask overhead per run:           {100 * r['dask_overhead_per_run']:+.1f} % "
        f"({r['dask_overhead_per_run_ms']:+.1f} ms; target < 10 %); records equal: {d1['records_equal_bare']}"
    )
    print("  per slice (bare, dask_1):        " + ", ".join(f"{100 * c['overhead']:+.1f} %" for c in r["chunks"]))
    b0, b1 = r["bare_rss_MiB"]
    print(f"  bare process's memory [MiB]:     {b0:.0f} before its runs, {b1:.0f} after")
    print(f"  worker memory [MiB]:             1 worker {d1['worker_rss_MiB']}, 2 workers {d2['worker_rss_MiB']}")
    print(
        f"  MonteCarloSimulation (multi-point loops only): {r['montecarlo_runs_per_min']:.1f} loops/min, "
        f"Dask 2 workers {r['montecarlo_dask_2_runs_per_min']:.1f} loops/min; same outputs: "
        f"{r['montecarlo_equals_dask']}; parallelism bound in pydrake: {r['montecarlo_parallelism_bound']}"
    )
    print(f"wrote {path} ({r['wall_time_s']:.0f} s)")
    if args.update_results:
        results_dir = HERE / "results"
        results_dir.mkdir(exist_ok=True)
        shutil.copy2(path, results_dir / path.name)
        print(f"updated {results_dir / path.name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
