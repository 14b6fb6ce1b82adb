"""One run and sweeps on Dask (apps/sweep/run.py): the record of a run, a real LocalCluster and a real
scheduler with two worker processes on 127.0.0.1, the Parquet folder, the workers' settings."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from multipoint_ctrl.apps.scenarios import PAPER_LINK_THICKNESS, PAPER_OBSTACLE_CLEARANCE
from multipoint_ctrl.apps.sweep.run import (
    SCHEMA_FIELDS,
    VOLATILE,
    finished_ids,
    read_records,
    run_scenario,
    run_sweep,
)
from multipoint_ctrl.apps.sweep.space import Scenario, sample_scenario, sample_scenarios

DURATION = 0.4  # [s]: short runs; the pulse is over at 0.2 s


def _same(a: dict, b: dict) -> list[str]:
    """The columns where two records differ (NaN equals NaN), volatile columns aside."""
    out = []
    for k, _ in SCHEMA_FIELDS:
        if k in VOLATILE:
            continue
        x, y = a[k], b[k]
        if not (x == y or (isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y))):
            out.append(k)
    return out


@pytest.fixture(scope="module")
def scenarios() -> list[Scenario]:
    return sample_scenarios("paper", 4, seed=3, duration=DURATION)


@pytest.fixture(scope="module")
def one_by_one(scenarios: list[Scenario]) -> dict[str, dict]:
    return {s.id: run_scenario(s) for s in scenarios}


@pytest.fixture(scope="module")
def client():
    from distributed import Client, LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0", host="127.0.0.1"
    ) as cluster, Client(cluster, timeout=60) as c:  # fmt: skip
        c.wait_for_workers(2, timeout=60)
        yield c


def test_paper_run_records_the_papers_claim_and_clearance():
    r = run_scenario(sample_scenario("paper", 0, 0, duration=1.0))
    assert r["status"] == "ok", r["error"]
    assert (r["mp_case"], r["mp_rank"], r["as_case"], r["as_rank"]) == ("square", 6, "under-constrained", 3)
    # boxes 50 mm from link 3's centreline, the link box 30 mm thick
    assert r["clearance_rest"] == pytest.approx(PAPER_OBSTACLE_CLEARANCE - PAPER_LINK_THICKNESS / 2, abs=1e-9)
    assert r["ratio_v1"] < 0.5  # the README's table: 12.2 mm against 47-48 mm at b = 1
    assert r["ratio_v1"] == pytest.approx(r["mp_peak_v1"] / r["as_peak_v1"])
    assert r["mp_min_clearance"] <= r["clearance_rest"] and not r["mp_collided"]


def test_tiago_runs_on_its_implicit_integrator_in_reasonable_time():
    tiago = sample_scenario("arms", 1, 9, duration=DURATION)
    assert tiago.arm == "tiago_arm"
    r = run_scenario(tiago, time_limit=30.0)  # 0.4 s with RK3: minutes; with Radau3: about 0.2 s
    assert r["status"] == "ok", r["error"]
    assert r["mp_finite"] and r["as_finite"] and 0.0 < r["ratio_v1"] < 2.0


class TickingClock:
    """A wall clock that moves ``step`` seconds each time it is read: a time limit then ends a run after
    the same number of integrator steps on any machine."""

    def __init__(self, step: float):
        self.step, self.now, self.reads = step, 0.0, 0

    def __call__(self) -> float:
        self.reads += 1
        self.now += self.step
        return self.now


def test_a_run_over_its_time_limit_is_recorded_as_a_timeout():
    sc = sample_scenario("paper", 0, 0, duration=20.0)
    clock = TickingClock(0.01)
    r = run_scenario(sc, time_limit=0.2, clock=clock)  # about 20 reads of the clock: a few integrator steps
    assert r["status"] == "timeout", r["error"]
    assert r["wall_time"] == pytest.approx(clock.now - 0.01) and r["wall_time"] >= 0.2
    assert 20 <= clock.reads < 40
    assert r["error"].startswith("WallTimeExceeded: time_limit: expected the run to end within 0.2 s of wall-clock")
    assert "with the 'mp' loop at" in r["error"]
    assert r["mp_peak_end"] is None and Scenario.from_json(r["scenario"]) == sc
    assert run_scenario(sc, time_limit=0.0)["error"].startswith("InputError: time_limit: expected a positive")


# ---------------------------------------------------------------------------------- on Dask
def test_local_cluster_gives_the_records_of_one_by_one(client, scenarios, one_by_one, tmp_path):
    res = run_sweep(scenarios, client, out=tmp_path / "t", progress=False)
    assert res.failed == 0 and res.workers == 2 and not res.skipped
    recs = read_records(tmp_path / "t")
    assert [r["id"] for r in recs] == [s.id for s in scenarios]
    for r in recs:
        assert r["status"] == "ok", r["error"]
        assert _same(r, one_by_one[r["id"]]) == []
    assert {r["worker"] for r in recs}.isdisjoint({one_by_one[s.id]["worker"] for s in scenarios})


def test_interrupted_sweep_resumes_skipping_finished_ids(client, scenarios, one_by_one, tmp_path):
    out = tmp_path / "t"
    seen = []

    def stop_after_two(rec: dict) -> None:
        seen.append(rec["id"])
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_sweep(scenarios, client, out=out, progress=False, flush_every=100, on_record=stop_after_two)
    done = finished_ids(out)
    assert done == set(seen)  # what arrived before the stop was written on the way out
    res = run_sweep(scenarios, client, out=out, progress=False)
    assert res.skipped == done
    assert {r["id"] for r in res.records} == {s.id for s in scenarios} - done
    recs = read_records(out)
    assert len(recs) == len(scenarios)
    assert all(_same(r, one_by_one[r["id"]]) == [] for r in recs)


def test_a_scenario_that_raises_is_recorded_and_the_sweep_goes_on(client, scenarios, one_by_one, tmp_path):
    good = scenarios[0]
    bad_point = dataclasses.replace(good.points[1], frame="no_such_link")
    bad = dataclasses.replace(good, id="bad-0", points=(good.points[0], bad_point))
    res = run_sweep([bad, good], client, out=tmp_path / "t", progress=False)
    assert res.failed == 1
    by_id = {r["id"]: r for r in read_records(tmp_path / "t")}
    assert by_id["bad-0"]["status"] == "error"
    assert "no_such_link" in by_id["bad-0"]["error"]
    assert Scenario.from_json(by_id["bad-0"]["scenario"]) == bad  # the scenario travels with its error
    assert _same(by_id[good.id], one_by_one[good.id]) == []


def test_a_run_over_the_sweeps_time_limit_is_a_timeout_and_the_sweep_goes_on(client, scenarios, tmp_path):
    # 2000 s simulated: minutes of wall-clock time on any machine, so the 1 s limit always stops it
    slow = dataclasses.replace(scenarios[1], id="slow-0", duration=2000.0)
    res = run_sweep([slow, scenarios[0]], client, out=tmp_path / "t", progress=False, time_limit=1.0)
    assert res.failed == 1
    by_id = {r["id"]: r for r in read_records(tmp_path / "t")}
    assert by_id["slow-0"]["status"] == "timeout" and "WallTimeExceeded" in by_id["slow-0"]["error"]
    assert by_id["slow-0"]["wall_time"] >= 1.0  # the limit, not an earlier stop
    assert by_id[scenarios[0].id]["status"] == "ok"
    with pytest.raises(ValueError, match="time_limit"):
        run_sweep(scenarios, client, progress=False, time_limit=-1.0)


def test_duplicate_ids_are_refused(client, scenarios):
    with pytest.raises(ValueError, match="distinct ids"):
        run_sweep([scenarios[0], scenarios[0]], client, progress=False)


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(cmd, stdout=log.open("w"), stderr=subprocess.STDOUT, start_new_session=True)


def test_scheduler_and_two_worker_processes_started_on_localhost(scenarios, one_by_one, tmp_path):
    from distributed import Client

    dask = str(Path(sys.executable).with_name("dask"))  # the dask CLI of this venv
    sched_file = tmp_path / "scheduler.json"
    procs = [
        _start(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--scheduler-file", str(sched_file), "--idle-timeout", "120"],
            tmp_path / "scheduler.log",
        )
    ]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert sched_file.exists(), (tmp_path / "scheduler.log").read_text()
        for k in range(2):
            procs.append(
                _start(
                    [dask, "worker", "--scheduler-file", str(sched_file),
                     "--host", "127.0.0.1", "--nthreads", "1", "--nworkers", "1", "--no-dashboard",
                     "--death-timeout", "30", "--lifetime", "300", "--name", f"w{k}"],
                    tmp_path / f"worker{k}.log",
                )
            )  # fmt: skip
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=90)
            pids = set(c.run(os.getpid).values())
        res = run_sweep(scenarios, address, out=tmp_path / "t", progress=False)
        assert res.workers == 2 and res.failed == 0
        recs = read_records(tmp_path / "t")
        assert len(recs) == len(scenarios)
        assert {int(r["worker"].rsplit(":", 1)[1]) for r in recs} <= pids
        assert all(_same(r, one_by_one[r["id"]]) == [] for r in recs)
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


def test_run_sweeps_own_cluster_has_quiet_workers():
    """The profiler and the fast admin tick are off in the workers run_sweep starts (they cost runs
    about 15 % of their time in the interpreter lock)."""
    import dask
    from distributed import Client

    from multipoint_ctrl.apps.sweep.run import QUIET_WORKERS, local_cluster

    with local_cluster(1) as cluster, Client(cluster, timeout=60) as c:
        c.wait_for_workers(1, timeout=60)
        got = c.run(lambda: {k: dask.config.get(k) for k in QUIET_WORKERS})
    assert list(got.values()) == [QUIET_WORKERS]


@pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="pinning needs Linux's sched_setaffinity")
def test_run_sweeps_workers_get_a_core_of_their_own_where_one_stays_free():
    """A free worker is moved between cores at its event loop's wake-ups and its run comes back to a
    cold cache (a 1-worker sweep ran 13 % slower than a bare loop here; pinned, 4 %). A worker of
    run_sweep's cluster gets one core, and the thread that runs its tasks, made later, inherits it;
    with as many workers as cores (no core left for the client), the OS places them."""
    from distributed import Client

    from multipoint_ctrl.apps.sweep.run import local_cluster, pin_workers

    def task_cores() -> list[int]:
        return sorted(os.sched_getaffinity(0))  # the calling thread's: the task thread's

    n = os.cpu_count() or 1
    with local_cluster(1) as cluster, Client(cluster, timeout=60) as c:
        c.wait_for_workers(1, timeout=60)
        pinned = pin_workers(c, spare=0)  # one worker, pinned even on a 1-core machine
        (w,) = pinned
        assert pinned[w] == [n - 1]
        assert c.submit(task_cores, pure=False).result(timeout=60) == [n - 1]
        assert pin_workers(c, spare=n) == {}  # no core would be left: nothing pinned
