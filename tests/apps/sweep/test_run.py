"""One run and sweeps on Dask (apps/sweep/run.py): the record of a run, a real LocalCluster and a real
scheduler with two worker processes on 127.0.0.1, the Parquet folder, the workers' settings."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from multipoint_ctrl.apps.scenarios import PAPER_LINK_THICKNESS, PAPER_OBSTACLE_CLEARANCE
from multipoint_ctrl.apps.sweep.run import (
    DATASET,
    SCHEMA_FIELDS,
    VOLATILE,
    error_record,
    finished_ids,
    read_records,
    run_scenario,
    run_sweep,
)
from multipoint_ctrl.apps.sweep.space import ARMS_SPACE, Scenario, sample_scenario, sample_scenarios
from multipoint_ctrl.errors import InputError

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
    assert r["ratio_v1"] < 0.5  # the experiment page's table: 12.2 mm against 47-48 mm at b = 1
    assert r["ratio_v1"] == pytest.approx(r["mp_peak_v1"] / r["as_peak_v1"])
    assert r["mp_min_clearance"] <= r["clearance_rest"] and not r["mp_collided"]


def test_tiago_runs_on_its_implicit_integrator_in_reasonable_time():
    tiago = sample_scenario("arms", 1, ARMS_SPACE.index("tiago_arm"), duration=DURATION)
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


def test_a_record_holds_every_column_and_what_the_runs_gave(scenarios, one_by_one):
    """The records of the scenarios run here: every column of SCHEMA_FIELDS, the scenario's own columns, the
    ratios of the peaks they hold, this process as the worker."""
    names = [n for n, _ in SCHEMA_FIELDS]
    for sc in scenarios:
        r = one_by_one[sc.id]
        assert list(r) == names and r["status"] == "ok" and r["error"] is None, r["error"]
        assert (r["id"], r["arm"], r["m"], r["n_points"]) == (sc.id, sc.arm, len(sc.q_c), len(sc.points))
        assert r["rows"] == sum(len(p.compliance) for p in sc.points)
        assert (r["gap"], r["damping"], r["profile"], r["duration"]) == (sc.gap, sc.damping, sc.profile, DURATION)
        assert Scenario.from_json(r["scenario"]) == sc
        for ratio, num, den in (("ratio_v1", "mp_peak_v1", "as_peak_v1"), ("ratio_end", "mp_peak_end", "as_peak_end"),
                                ("ratio_v1_settled", "mp_settled_v1", "as_settled_v1")):  # fmt: skip
            assert r[ratio] == pytest.approx(r[num] / r[den], rel=1e-15), ratio
        assert r["mp_finite"] and r["as_finite"] and 0.0 < r["mp_max_abs_tau"]
        assert r["mp_collided"] == (r["mp_min_clearance"] < 0.0 <= r["clearance_rest"])
        assert r["worker"] == f"{socket.gethostname()}:{os.getpid()}"
        if len(sc.points) < 3:
            assert r["mp_peak_v2"] is None and r["mp_settled_v2"] is None  # no such point: no number


def test_a_run_that_raises_is_an_error_record_and_does_not_raise():
    sc = sample_scenario("paper", 0, 0, duration=DURATION)
    bad = dataclasses.replace(sc, id="bad-1", points=(sc.points[0], dataclasses.replace(sc.points[1], frame="nope")))
    clock = TickingClock(0.5)
    r = run_scenario(bad, clock=clock)
    assert list(r) == [n for n, _ in SCHEMA_FIELDS]
    assert r["status"] == "error"
    assert r["error"].startswith("FrameNotFound: points['v1'].frame: expected one of the model's frames, got 'nope'")
    assert "\nTraceback (most recent call last):\n" in r["error"]  # and the last frames of its traceback
    assert r["error"].count('\n  File "') <= 4
    assert r["wall_time"] == pytest.approx(clock.now - 0.5)  # first read to last, on the injected clock
    assert r["mp_case"] is None and r["ratio_v1"] is None and r["id"] == "bad-1"
    assert Scenario.from_json(r["scenario"]) == bad


def test_records_are_read_one_per_id_the_last_part_winning_in_scenario_order(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([(n, getattr(pa, "bool_" if t == "bool" else t)()) for n, t in SCHEMA_FIELDS])
    first = [sample_scenario("paper", 7, i, duration=DURATION) for i in (2, 0, 1)]
    arms = sample_scenario("arms", 7, 0, duration=DURATION)
    parts = [
        [error_record(sc, RuntimeError("first")) for sc in first],
        [error_record(first[0], RuntimeError("again")), error_record(arms, RuntimeError("arms"))],
    ]
    assert finished_ids(tmp_path / "none") == set()
    for k, recs in enumerate(parts):
        pq.write_table(pa.Table.from_pylist(recs, schema=schema), tmp_path / f"part-{k:05d}.parquet")
    (tmp_path / ".part-00002.parquet.123.tmp").write_bytes(b"half a file")  # a writer stopped mid-way
    recs = read_records(tmp_path)
    assert [r["id"] for r in recs] == [arms.id] + [f"paper-s7-00000{i}" for i in (0, 1, 2)]  # (space, seed, index)
    by_id = {r["id"]: r for r in recs}
    assert by_id[first[0].id]["error"].startswith("RuntimeError: again")  # recorded twice: the last part's
    assert by_id[first[1].id]["error"].startswith("RuntimeError: first")
    assert finished_ids(tmp_path) == {arms.id, *(s.id for s in first)}
    assert Scenario.from_json(by_id[arms.id]["scenario"]) == arms


def test_a_client_of_no_known_kind_is_refused(scenarios):
    with pytest.raises(InputError, match="client: expected None, a scheduler address or a dask.distributed.Client"):
        run_sweep(scenarios[:1], 42, progress=False)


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


def test_read_records_takes_the_sweeps_out_folder(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([(n, getattr(pa, "bool_" if t == "bool" else t)()) for n, t in SCHEMA_FIELDS])
    recs = [error_record(sample_scenario("paper", 3, i, duration=DURATION), RuntimeError("x")) for i in (1, 0)]
    (tmp_path / DATASET).mkdir()
    pq.write_table(pa.Table.from_pylist(recs, schema=schema), tmp_path / DATASET / "part-00000.parquet")
    assert [r["id"] for r in read_records(tmp_path)] == ["paper-s3-000000", "paper-s3-000001"]
    assert read_records(tmp_path) == read_records(tmp_path / DATASET)


@pytest.mark.parametrize("where", ["missing", "empty", "a file", "other files"])
def test_read_records_of_a_folder_without_records_is_a_clear_error(tmp_path, where):
    folder = tmp_path / "out"
    if where == "empty":
        folder.mkdir()
    elif where == "a file":
        folder.write_text("")
    elif where == "other files":
        (folder / DATASET).mkdir(parents=True)
        (folder / "report.html").write_text("")
        (folder / DATASET / ".part-00000.parquet.1.tmp").write_bytes(b"half a file")
    with pytest.raises(InputError, match=r"^folder: expected a sweep's folder") as exc:
        read_records(folder)
    assert repr(str(folder)) in str(exc.value)
    assert ("holds none" in str(exc.value)) == (where in ("empty", "other files"))
