"""Sweeps on Dask: a real LocalCluster and a real scheduler with two worker processes on 127.0.0.1."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from multipoint_ctrl.apps.cli import main
from multipoint_ctrl.apps.report import sweep as sweep_report
from multipoint_ctrl.apps.scenarios import (
    PAPER_FORCE,
    PAPER_LINK_THICKNESS,
    PAPER_OBSTACLE_CLEARANCE,
    PAPER_Q_C,
)
from multipoint_ctrl.apps.sweep.run import (
    SCHEMA_FIELDS,
    VOLATILE,
    finished_ids,
    read_records,
    run_scenario,
    run_sweep,
)
from multipoint_ctrl.apps.sweep.space import (
    ARMS_SPACE,
    STIFF_ARMS,
    Scenario,
    build,
    sample_scenario,
    sample_scenarios,
)
from multipoint_ctrl.kinematics import robots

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


# ---------------------------------------------------------------------------------- the scenario space
def test_scenarios_are_reproducible_from_their_seed_and_index():
    a = sample_scenarios("panda", 3, seed=5)
    assert a == sample_scenarios("panda", 3, seed=5)
    assert sample_scenario("panda", 5, 2) == a[2]  # scenario i does not depend on how many are drawn
    assert sample_scenarios("panda", 3, seed=6) != a
    for s in a:
        assert Scenario.from_json(s.to_json()) == s
        assert s.gravity_compensation and s.points[0].name == "end"


def test_paper_scenario_zero_is_the_papers_setup():
    s = sample_scenario("paper", 0, 0)
    assert s.q_c == tuple(PAPER_Q_C)
    assert np.allclose(s.force, PAPER_FORCE)
    assert s.profile == "pulse" and s.damping == 1.0 and [p.name for p in s.points] == ["end", "v1"]
    assert s.cond_J == pytest.approx(61, abs=1)  # DESIGN.md section 2


def test_paper_run_records_the_papers_claim_and_clearance():
    r = run_scenario(sample_scenario("paper", 0, 0, duration=1.0))
    assert r["status"] == "ok", r["error"]
    assert (r["mp_case"], r["mp_rank"], r["as_case"], r["as_rank"]) == ("square", 6, "under-constrained", 3)
    # boxes 50 mm from link 3's centreline, the link box 30 mm thick
    assert r["clearance_rest"] == pytest.approx(PAPER_OBSTACLE_CLEARANCE - PAPER_LINK_THICKNESS / 2, abs=1e-9)
    assert r["ratio_v1"] < 0.5  # the README's table: 12.2 mm against 47-48 mm at b = 1
    assert r["ratio_v1"] == pytest.approx(r["mp_peak_v1"] / r["as_peak_v1"])
    assert r["mp_min_clearance"] <= r["clearance_rest"] and not r["mp_collided"]


def test_spaces_draw_the_documented_arms():
    arms = sample_scenarios("arms", len(robots.ARMS), seed=1)
    assert [s.arm for s in arms] == list(ARMS_SPACE) == list(robots.ARMS)
    for s in arms:
        assert s.integrator == STIFF_ARMS.get(s.arm, "runge_kutta3")
    assert STIFF_ARMS == {"tiago_arm": "radau3"}
    assert all(sample_scenario("arms", 1, i).period is None for i in (9, 19, 29))  # TIAGo: continuous
    with pytest.raises(ValueError, match="space"):
        sample_scenario("moon", 0, 1)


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


# ---------------------------------------------------------------------------------- analysis and the command
def _record(i: int, ratio: float, mp_hit: bool = False, as_hit: bool = False, case: str = "square") -> dict:
    r = {k: None for k, _ in SCHEMA_FIELDS}
    r.update(
        id=f"x-{i}", space="paper", seed=0, index=i, arm="planar_6link", status="ok", mp_case=case, cond_J=50.0,
        force_magnitude=10.0, gap=0.06, disturbance_point="end", gains="desired", profile="pulse", ratio_v1=ratio,
        ratio_end=1.0, mp_collided=mp_hit, as_collided=as_hit, mp_finite=True, as_finite=True,
        mp_fallback_count=0, mp_saturation_count=0,
    )  # fmt: skip
    return r


def test_analysis_finds_every_scenario_worse_than_the_baseline():
    recs = [_record(i, 0.3) for i in range(8)]
    recs += [_record(8, 1.4), _record(9, 0.5, mp_hit=True), _record(10, 0.5, mp_hit=True, as_hit=True)]
    worse = sweep_report.worse_than_baseline(recs)
    assert [r["id"] for r, _ in worse] == ["x-8", "x-9"]
    a = sweep_report.analyse(recs)
    assert a["overall"]["share_ratio_below_1"] == pytest.approx(10 / 11)
    assert a["overall"]["mp_only_collided"] == 1 and a["worse_than_baseline"] == 2
    assert "91 %" in a["answer"]


def test_sweep_command_writes_table_figures_note_and_report(tmp_path):
    out = tmp_path / "s"
    argv = ["sweep", "--n", "3", "--space", "paper", "--out", str(out), "--workers", "1"]
    assert main([*argv, "--duration", str(DURATION), "--no-progress"]) == 0
    assert len(read_records(out / "sweep.parquet")) == 3
    for name in sweep_report.FILES.values():
        assert (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == 3 and summary["errors"] == 0
    assert summary["answer"] in (out / "report.html").read_text().replace("&#39;", "'")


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


def test_a_sweep_where_no_run_finished_still_writes_its_report(tmp_path):
    """Every run over its time limit: the figures, the table and the report say so; nothing raises
    (the scatter on log axes had no data to scale)."""
    records = [run_scenario(s, time_limit=1e-3) for s in sample_scenarios("paper", 2, seed=5, duration=DURATION)]
    assert {r["status"] for r in records} == {"timeout"}
    paths = sweep_report.write_outputs(tmp_path, records, command="test")
    for path in paths.values():
        assert path.stat().st_size > 0
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["answer"].startswith("No valid run among 2")


def test_sweep_command_takes_a_time_limit_per_run(tmp_path):
    out = tmp_path / "t"
    argv = ["sweep", "--n", "2", "--space", "paper", "--out", str(out), "--workers", "1", "--no-progress"]
    assert main([*argv, "--duration", str(DURATION), "--time-limit", "0.001"]) == 0
    assert {r["status"] for r in read_records(out / "sweep.parquet")} == {"timeout"}
    assert json.loads((out / "summary.json").read_text())["answer"].startswith("No valid run among 2")
    with pytest.raises(SystemExit, match="--time-limit expects a positive time"):
        main([*argv, "--time-limit", "-1"])


def test_tiago_sampled_at_1khz_diverges_and_the_controller_says_so():
    """Why the arms space runs TIAGo continuously: its wrist links weigh next to nothing (inertias
    ~1e-8 kg m^2), and at 1 kHz the linearised sampled loop's radius is in the hundreds: the loop
    diverges, and an error-controlled integrator crawls after it. The controller says so."""
    from multipoint_ctrl.errors import SampledLoopWarning
    from multipoint_ctrl.kinematics.control_law import ComplianceLaw

    sc = sample_scenario("arms", 1, 9)
    assert sc.arm == "tiago_arm"
    built = build(sc)
    with pytest.warns(SampledLoopWarning, match="diverges at its set-point at 1 ms") as caught:
        law = ComplianceLaw(built.multi_point, np.array(sc.q_c), damping=sc.damping, period=1e-3)
    assert law.sampled_radius > 100.0
    assert "stable below about" in str(caught[0].message)
