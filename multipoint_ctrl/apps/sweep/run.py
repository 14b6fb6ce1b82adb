"""Sweeps on Dask: run scenarios on a ``dask.distributed`` cluster and stream their records to Parquet.

:func:`run_scenario` is one run: ``simulate`` of multi-point control and of its active-stiffness
baseline on the same :class:`~multipoint_ctrl.apps.sweep.space.Scenario`, and the record of
what came out (peak and settled displacement of every point, Coal clearances, the ratios, the
solver's case and rank, the controller's fallbacks and saturations). A run that raises gives a
record with its error; it never raises.

:func:`run_sweep` sends the scenarios to a ``dask.distributed.Client``: a ``LocalCluster`` of
worker processes (``client=None``), an existing cluster by its address (``"tcp://host:8786"``:
``dask scheduler`` / ``dask worker``, dask-jobqueue, Kubernetes) or a Client. Records are written
to a Parquet dataset folder as they finish, a part file at a time; a sweep that is run again on
the same folder skips the scenario ids already recorded.
"""

from __future__ import annotations

import itertools
import os
import socket
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...control.config import ControllerConfig
from ...errors import InputError
from .space import PULSE_DURATION, T_ON, Scenario, build

__all__ = [
    "POINTS",
    "COUNTS",
    "VOLATILE",
    "SCHEMA_FIELDS",
    "run_scenario",
    "run_sweep",
    "local_cluster",
    "pin_workers",
    "QUIET_WORKERS",
    "SweepResult",
    "read_records",
    "finished_ids",
    "DATASET",
]

#: the Parquet dataset folder of a sweep, inside its ``--out`` folder
DATASET = "sweep.parquet"
#: the point columns of a record: the end-point and up to two virtual points
POINTS = ("end", "v1", "v2")
#: the controller's status counts kept per controller (``SimulationResult.meta``)
COUNTS = ("fault_count", "fallback_count", "saturation_count", "rate_saturation_count", "tank_limited_count")
#: columns that say where and how fast a run went, not what it gave
VOLATILE = ("wall_time", "worker")
#: at most this many configurations of a run are checked for clearance (evenly spread, last included)
CLEARANCE_SAMPLES = 200


def _schema_fields() -> list[tuple[str, str]]:
    f = [
        ("id", "string"), ("space", "string"), ("seed", "int64"), ("index", "int64"), ("arm", "string"),
        ("m", "int64"), ("n_points", "int64"), ("rows", "int64"), ("cond_J", "float64"), ("gap", "float64"),
        ("disturbance_point", "string"), ("force_magnitude", "float64"), ("profile", "string"),
        ("damping", "float64"), ("gains", "string"), ("period", "float64"), ("duration", "float64"),
        ("status", "string"), ("error", "string"), ("mp_case", "string"), ("mp_rank", "int64"),
        ("as_case", "string"), ("as_rank", "int64"), ("clearance_rest", "float64"),
        ("ratio_v1", "float64"), ("ratio_end", "float64"), ("ratio_v1_settled", "float64"),
    ]  # fmt: skip
    for c in ("mp", "as"):
        for p in POINTS:
            f += [(f"{c}_peak_{p}", "float64"), (f"{c}_settled_{p}", "float64")]
        f += [(f"{c}_min_clearance", "float64"), (f"{c}_collided", "bool"), (f"{c}_max_abs_tau", "float64")]
        f += [(f"{c}_finite", "bool")] + [(f"{c}_{k}", "int64") for k in COUNTS]
    return [*f, ("wall_time", "float64"), ("worker", "string"), ("scenario", "string")]


#: ``(column, Arrow type)`` of every record, in order
SCHEMA_FIELDS: list[tuple[str, str]] = _schema_fields()


def _schema() -> Any:
    import pyarrow as pa

    return pa.schema([(n, getattr(pa, "bool_" if t == "bool" else t)()) for n, t in SCHEMA_FIELDS])


def _blank(sc: Scenario) -> dict[str, Any]:
    rec: dict[str, Any] = {n: None for n, _ in SCHEMA_FIELDS}
    rows = sum(len(p.compliance) for p in sc.points)
    rec.update(
        id=sc.id, space=sc.space, seed=sc.seed, index=sc.index, arm=sc.arm, m=len(sc.q_c),
        n_points=len(sc.points), rows=rows, cond_J=sc.cond_J, gap=sc.gap,
        disturbance_point=sc.disturbance_point, force_magnitude=sc.force_magnitude, profile=sc.profile,
        damping=sc.damping, gains=sc.gains, period=sc.period, duration=sc.duration, scenario=sc.to_json(),
    )  # fmt: skip
    return rec


def error_record(sc: Scenario, exc: BaseException, wall_time: float | None = None) -> dict[str, Any]:
    """The record of a run that raised: the scenario's columns, status "error" and the error.

    Args:
        sc: the scenario.
        exc: what it raised.
        wall_time: how long it ran [s], where known.
    """
    rec = _blank(sc)
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__, limit=-4))
    rec.update(status="error", error=f"{type(exc).__name__}: {exc}\n{tb}".strip(), wall_time=wall_time)
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return rec


def _ratio(a: float | None, b: float | None) -> float | None:
    if a is None or b is None:
        return None
    return float(a / b) if b > 0 else float("nan")


def _measure(sc: Scenario, time_limit: float | None, now: Callable[[], float]) -> dict[str, Any]:
    from ...drake import Disturbance, Pulse, Step, simulate
    from ...drake.simulation import WallTimeExceeded

    t0 = now()
    deadline = None if time_limit is None else t0 + time_limit

    def over(c: str, simulated: float) -> WallTimeExceeded:
        return WallTimeExceeded(
            f"time_limit: expected the run to end within {time_limit:g} s of wall-clock time, got "
            f"{now() - t0:.3g} s with the {c!r} loop at {simulated:.4g} of {sc.duration:g} s simulated",
            simulated,
            sc.duration,
        )

    built = build(sc)
    mp, baseline, scene = built.multi_point, built.baseline, built.scene
    q_c = np.array(sc.q_c)
    out: dict[str, Any] = {}
    for c, ctrl in (("mp", mp), ("as", baseline)):
        sol = ctrl.solve(q_c)
        out[f"{c}_case"], out[f"{c}_rank"] = str(sol.case), int(sol.rank)
    moving = set(built.moving_links)

    def clearance(q: np.ndarray) -> float:
        return min((p.distance for p in scene.closest_points(q) if p.link in moving), default=float("inf"))

    out["clearance_rest"] = clearance(q_c)
    point = mp.point(sc.disturbance_point)
    profile = Pulse(T_ON, PULSE_DURATION) if sc.profile == "pulse" else Step(T_ON, None)
    disturbance = Disturbance(point.frame, point.offset, force=sc.force, profile=profile)
    for c, ctrl in (("mp", mp), ("as", baseline)):
        left = None if deadline is None else deadline - now()
        if left is not None and left <= 0.0:
            raise over(c, 0.0)
        try:
            res = simulate(
                ctrl,
                q_c,
                sc.duration,
                disturbance=disturbance,
                observe=mp,
                controller=ControllerConfig(
                    gains=sc.gains, damping=sc.damping, period=sc.period, gravity_compensation=sc.gravity_compensation
                ),
                integrator=sc.integrator,
                wall_time_limit=left,
                clock=now,
            )
        except WallTimeExceeded as exc:
            raise over(c, exc.simulated) from None
        for name, d in res.displacements.items():
            trans = [i for i, r in enumerate(res.row_names[name]) if r in ("x", "y", "z")]
            norms = np.linalg.norm(d[:, trans], axis=1)
            out[f"{c}_peak_{name}"], out[f"{c}_settled_{name}"] = float(np.max(norms)), float(norms[-1])
        finite = bool(np.all(np.isfinite(res.q)))
        idx = np.unique(np.linspace(0, len(res) - 1, min(len(res), CLEARANCE_SAMPLES)).astype(int))
        out[f"{c}_min_clearance"] = min(clearance(res.q[i]) for i in idx) if finite else None
        out[f"{c}_collided"] = bool(finite and out[f"{c}_min_clearance"] < 0.0 <= out["clearance_rest"])
        out[f"{c}_max_abs_tau"] = float(np.max(np.abs(res.tau)))
        out[f"{c}_finite"] = finite
        for k in COUNTS:
            out[f"{c}_{k}"] = int(res.meta.get(k, 0))
    out["ratio_v1"] = _ratio(out.get("mp_peak_v1"), out.get("as_peak_v1"))
    out["ratio_end"] = _ratio(out.get("mp_peak_end"), out.get("as_peak_end"))
    out["ratio_v1_settled"] = _ratio(out.get("mp_settled_v1"), out.get("as_settled_v1"))
    return out


def run_scenario(
    sc: Scenario, time_limit: float | None = None, *, clock: Callable[[], float] | None = None
) -> dict[str, Any]:
    """Run one scenario: multi-point control and its baseline, and their record (never raises).

    Args:
        sc: the scenario.
        time_limit: the run's wall-clock limit [s], both closed loops together; None: no limit.
        clock: the wall clock [s] of ``time_limit`` and of the record's ``wall_time``; default
            ``time.perf_counter``.

    Returns:
        A dict with every column of :data:`SCHEMA_FIELDS`: status "ok"; "timeout" for a run
        stopped at ``time_limit`` (its error says how far it got); or "error" with the error's
        type, message and the last frames of its traceback.
    """
    now = time.perf_counter if clock is None else clock
    t0 = now()
    try:
        if time_limit is not None and not time_limit > 0.0:
            raise InputError(f"time_limit: expected a positive time [s] or None, got {time_limit!r}")
        measured = _measure(sc, time_limit, now)
    except Exception as exc:  # a run that raises is a record, not the end of the sweep
        from ...drake.simulation import WallTimeExceeded

        rec = error_record(sc, exc, now() - t0)
        rec["status"] = "timeout" if isinstance(exc, WallTimeExceeded) else "error"
        return rec
    rec = _blank(sc)
    rec.update(measured, status="ok", wall_time=now() - t0)
    rec["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return rec


# ---------------------------------------------------------------------------------- Parquet
def _part_files(folder: Path) -> list[Path]:
    return sorted(folder.glob("part-*.parquet")) if folder.is_dir() else []


def read_records(folder: str | Path) -> list[dict[str, Any]]:
    """Every record of a sweep, one per scenario id, sorted by (space, seed, index).

    Args:
        folder: the sweep's ``--out`` folder (which holds :data:`DATASET`), or the dataset folder
            written by :func:`run_sweep` itself.

    Returns:
        The records as dicts. Where an id was recorded twice (two sweeps writing to one folder),
        the last part file wins.

    Raises:
        InputError: the folder does not exist, or holds no record (no ``part-*.parquet`` file,
            neither in it nor in its :data:`DATASET`).
    """
    import pyarrow.parquet as pq

    path = Path(folder)
    if not path.is_dir():
        what = "a file" if path.exists() else "nothing there"
        raise InputError(
            f"folder: expected a sweep's folder (its --out, or its {DATASET}/), got {str(path)!r} ({what})"
        )
    parts = _part_files(path) or _part_files(path / DATASET)
    if not parts:
        raise InputError(
            f"folder: expected a sweep's folder holding records (part-*.parquet in it or in its {DATASET}/), "
            f"got {str(path)!r}, which holds none"
        )
    by_id: dict[str, dict[str, Any]] = {}
    for f in parts:
        for r in pq.read_table(f, schema=_schema()).to_pylist():
            by_id[r["id"]] = r
    return sorted(by_id.values(), key=lambda r: (r["space"], r["seed"], r["index"]))


def finished_ids(folder: str | Path) -> set[str]:
    """The scenario ids already recorded in a sweep's Parquet folder."""
    import pyarrow.parquet as pq

    ids: set[str] = set()
    for f in _part_files(Path(folder)):
        ids.update(pq.read_table(f, columns=["id"]).column("id").to_pylist())
    return ids


def _write_part(folder: Path, records: list[dict[str, Any]]) -> Path:
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder.mkdir(parents=True, exist_ok=True)
    n = len(_part_files(folder))
    while (path := folder / f"part-{n:05d}.parquet").exists():
        n += 1
    tmp = folder / f".{path.name}.{os.getpid()}.tmp"
    pq.write_table(pa.Table.from_pylist(records, schema=_schema()), tmp)
    os.replace(tmp, path)  # a part file appears whole or not at all
    return path


# ---------------------------------------------------------------------------------- the runner
@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes:
        records: the records of the runs of this call, in the order they finished.
        skipped: the ids found already recorded in ``out`` and not run again.
        failed: how many of this call's runs are "error" or "timeout" records.
        elapsed: wall time from the first submission to the last record [s].
        out: the Parquet folder, or None.
        workers: the number of Dask workers at the start.
    """

    records: list[dict[str, Any]]
    skipped: set[str]
    failed: int
    elapsed: float
    out: Path | None
    workers: int


#: Dask settings for the workers of a sweep. A run is pure Python driving Drake, so the worker's
#: own event loop competes with it for the interpreter lock: the statistical profiler (a stack
#: sample every 10 ms), the 20 ms admin tick and the 0.5 s system monitor cost about 15 % of
#: every run. These settings quiet them (measured over 200 paper-arm runs: Dask's overhead per run
#: from +18 % to +13 %); a cluster of your own takes them as environment variables, e.g.
#: ``DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False``.
QUIET_WORKERS: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
}


def local_cluster(workers: int | None = None) -> Any:
    """A ``LocalCluster`` of ``workers`` processes (default one per core), one thread each, quiet."""
    import dask
    from dask.distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    with dask.config.set(QUIET_WORKERS):
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")


def pin_workers(client: Any, spare: int = 1) -> dict[str, list[int]]:
    """Pin each worker process of a ``LocalCluster``'s ``client`` to a core of its own, ``spare`` left free.

    A worker's event loop wakes up several times a second (memory monitor, heartbeat); left free,
    the OS moves the run's thread between cores at those wake-ups and it comes back to a cold
    cache. With fewer than ``spare`` cores left over (as many workers as cores, say), placement is
    left to the OS: the client, the scheduler and the nannies need a core at times. Linux only.

    Returns:
        Each pinned worker's cores; empty where nothing was pinned.
    """
    workers = sorted(client.scheduler_info()["workers"])
    n = os.cpu_count() or 1
    if not hasattr(os, "sched_setaffinity") or len(workers) > n - spare:
        return {}
    return {w: client.run(_pin_process, n - 1 - k, workers=[w])[w] for k, w in enumerate(workers)}


def _pin_process(core: int) -> list[int]:
    for tid in os.listdir("/proc/self/task"):  # every thread now; later ones inherit the mask
        os.sched_setaffinity(int(tid), {core})
    return sorted(os.sched_getaffinity(0))


def _client(client: Any, workers: int | None) -> tuple[Any, Callable[[], None]]:
    from dask.distributed import Client

    if client is None:
        cluster = local_cluster(workers)
        c = Client(cluster)
        pin_workers(c)

        def close() -> None:
            c.close()
            cluster.close()

        return c, close
    if isinstance(client, str):
        c = Client(client, timeout=30)
        return c, c.close
    if isinstance(client, Client):
        return client, lambda: None
    raise InputError(f"client: expected None, a scheduler address or a dask.distributed.Client, got {client!r}")


def run_sweep(
    scenarios: Iterable[Scenario],
    client: Any = None,
    *,
    out: str | Path | None = None,
    workers: int | None = None,
    progress: bool = True,
    flush_every: int = 25,
    flush_seconds: float = 10.0,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    time_limit: float | None = None,
) -> SweepResult:
    """Run scenarios on Dask, streaming their records to a Parquet folder as they finish.

    Args:
        scenarios: the scenarios (distinct ids).
        client: None (a ``LocalCluster`` of ``workers`` processes, one thread each, closed at the
            end), a scheduler address such as ``"tcp://host:8786"``, or a ``dask.distributed.Client``
            (left open).
        out: the Parquet dataset folder (created); ids already recorded there are skipped.
        workers: the LocalCluster's worker processes (default: one per core); ignored with a client.
        progress: show a progress bar (done, failed, ETA) on stderr.
        flush_every: write a part file after this many new records ...
        flush_seconds: ... or after this long [s], whichever comes first.
        on_record: called in this process with each record as it arrives.
        time_limit: each run's wall-clock limit [s] (see :func:`run_scenario`): a run over it is
            recorded with status "timeout" and the sweep goes on; None (default): no limit.

    Returns:
        The records of this call and what was skipped.

    Raises:
        InputError: duplicate scenario ids, a time limit that is not positive, or a client that is
            none of the above.

    Records not yet written when the sweep stops (Ctrl-C, an error in ``on_record``) are written
    before it returns or raises; the runs still in flight are cancelled.
    """
    from dask.distributed import as_completed
    from tqdm import tqdm

    todo_all: Sequence[Scenario] = list(scenarios)
    ids = [s.id for s in todo_all]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})[:5]
        raise InputError(f"scenarios: expected distinct ids, got duplicates {dup}")
    if time_limit is not None and not time_limit > 0.0:
        raise InputError(f"time_limit: expected a positive time [s] or None, got {time_limit!r}")
    folder = None if out is None else Path(out)
    done_before = finished_ids(folder) if folder is not None else set()
    todo = [s for s in todo_all if s.id not in done_before]
    skipped = {s.id for s in todo_all if s.id in done_before}
    records: list[dict[str, Any]] = []
    buffer: list[dict[str, Any]] = []
    failed = 0
    c, close = _client(client, workers)
    n_workers = len(c.scheduler_info(n_workers=-1)["workers"]) if hasattr(c, "scheduler_info") else 0
    bar = tqdm(
        total=len(todo_all), initial=len(skipped), unit="run", desc="sweep", disable=not progress, file=sys.stderr
    )
    last_flush = time.monotonic()
    t0 = time.perf_counter()
    pending = iter(todo)
    by_key: dict[str, Scenario] = {}

    def submit(sc: Scenario) -> Any:
        fut = c.submit(run_scenario, sc, time_limit, key=f"multipoint-sweep-{sc.id}", pure=False)
        by_key[fut.key] = sc
        return fut

    window = max(8, 4 * max(n_workers, 1))
    first = [submit(sc) for sc in itertools.islice(pending, window)]
    ac = as_completed(first)
    try:
        for fut in ac:
            sc = by_key.pop(fut.key)
            if fut.status == "finished":
                rec = fut.result()
            else:  # the task itself failed (a worker died, a pickling error): recorded all the same
                rec = error_record(sc, fut.exception())
            fut.release()
            nxt = next(pending, None)
            if nxt is not None:
                ac.add(submit(nxt))
            records.append(rec)
            buffer.append(rec)
            failed += rec["status"] != "ok"
            bar.set_postfix(done=len(records) + len(skipped), failed=failed, refresh=False)
            bar.update(1)
            if on_record is not None:
                on_record(rec)
            if folder is not None and (len(buffer) >= flush_every or time.monotonic() - last_flush >= flush_seconds):
                _write_part(folder, buffer)
                buffer, last_flush = [], time.monotonic()
    finally:
        elapsed = time.perf_counter() - t0
        if folder is not None and buffer:
            _write_part(folder, buffer)
        bar.close()
        for key in list(by_key):
            c.cancel([key]) if hasattr(c, "cancel") else None
        close()
    return SweepResult(records, skipped, failed, elapsed, folder, n_workers)
