#!/usr/bin/env bash
# The FR3 node without a robot: franka-sim, a MuJoCo FR3 behind Franka's real network protocol, on 127.0.0.1.
# Run: FRANKA_SIM_VENV=.franka-sim-venv bash docs/tutorials/fr3_sim.sh (about 10 s; make the venv first with
# bash .ci/franka_sim.sh). It starts the sim with the robot's checks on, runs the node for 2 s of robot time
# and stops the sim. On the robot: multipoint-ctrl franka --robot-ip <the robot's address> --points ...
set -euo pipefail
sim="${FRANKA_SIM_VENV:-.franka-sim-venv}/bin"
# franka-sim's model, offline: the repository's FR3 (without it, franka-sim tries to download one)
FR3_MJCF="$PWD/urdf/fr3/fr3.xml" "$sim/run-franka-sim-server" --no-gripper --enforce-comm-constraints \
    --enforce-motion-limits >/dev/null 2>&1 </dev/null &
server=$!
trap 'kill -TERM $server 2>/dev/null; wait $server 2>/dev/null || true' EXIT
"$sim/franka-sim-check" --timeout 20 >/dev/null   # ready: the model is loaded
multipoint-ctrl franka --robot-ip 127.0.0.1 --points examples/fr3_points.toml --duration 2
