#!/usr/bin/env bash
# The Panda over LCM without a robot: the node against a simulated drake-franka-driver on an in-process bus.
# Run: bash docs/tutorials/panda_lcm.sh (about 5 s). It holds the arm, pushes the hand with 10 N, stops the
# station's status and reports what the node did; on the robot, drop --simulated (see the page).
set -euo pipefail
multipoint-ctrl lcm panda --points examples/panda_points.toml --simulated --duration 1
