#!/usr/bin/env bash
# A sweep on a Dask cluster: a scheduler and a worker started as on a cluster's machines (here both on
# 127.0.0.1), then the sweep pointed at the scheduler. Run: bash docs/tutorials/sweep_cluster.sh OUT (about 20 s).
set -euo pipefail
out="${1:?usage: sweep_cluster.sh OUT}"
mkdir -p "$out"
# on one machine: the scheduler (port 0: a free port, written to the scheduler file)
dask scheduler --host 127.0.0.1 --port 0 --no-dashboard --scheduler-file "$out/scheduler.json" >"$out/scheduler.log" 2>&1 &
scheduler=$!
# on each worker machine: one thread per process, the profiler and the admin tick quiet
DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False DASK_DISTRIBUTED__ADMIN__TICK__INTERVAL=1s \
    dask worker --scheduler-file "$out/scheduler.json" --nthreads 1 --nworkers 1 --no-dashboard >"$out/worker.log" 2>&1 &
worker=$!
trap 'kill $worker $scheduler 2>/dev/null; wait 2>/dev/null || true' EXIT
for _ in $(seq 100); do [ -s "$out/scheduler.json" ] && break; sleep 0.1; done
address=$(python -c "import json, sys; print(json.load(open(sys.argv[1]))['address'])" "$out/scheduler.json")
echo "scheduler at $address"
# anywhere the package is installed: the sweep, sent to the scheduler
multipoint-ctrl sweep --n 4 --space paper --scheduler "$address" --out "$out/sweep"
