#!/usr/bin/env bash
# franka-sim, the simulated FR3 the tests in tests/franka run the node against, in a venv of its own
# (it pins numpy 1.26 and mujoco < 3.3, which the project's venv cannot share): created when missing.
# The venv: $FRANKA_SIM_VENV, default .franka-sim-venv at the repository's root (git-ignored).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${FRANKA_SIM_VENV:-.franka-sim-venv}"
# tests/franka/sim_driver.py embeds its server and reads its MuJoCo state: pinned to the version read
FRANKA_SIM="franka-sim==1.1.7"
if ! "$VENV/bin/python" -c "import franka_sim, mujoco" 2>/dev/null; then
    python3 -m venv "$VENV"
    "$VENV/bin/python" -m pip install --quiet --upgrade pip
    "$VENV/bin/python" -m pip install --quiet "$FRANKA_SIM"
fi
"$VENV/bin/python" -c "import importlib.metadata as m; print('franka-sim', m.version('franka-sim'), 'mujoco', m.version('mujoco'))"
