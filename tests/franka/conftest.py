"""Fixtures of the FR3 tests: franka-sim's venv (made by .ci/franka_sim.sh when missing), a server per test."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from franka_sim_harness import REPO, SIM_VENV, FrankaSim


@pytest.fixture(scope="session")
def sim_python() -> Path:
    """franka-sim's venv Python, the venv made first where it is missing."""
    out = subprocess.run(
        ["bash", str(REPO / ".ci" / "franka_sim.sh")],
        capture_output=True,
        text=True,
        env={**os.environ, "FRANKA_SIM_VENV": str(SIM_VENV)},
        timeout=600,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    return SIM_VENV / "bin" / "python"


@pytest.fixture
def franka_sim(sim_python, tmp_path):
    """``start(embedded=False)``: a franka-sim server on 127.0.0.1:1337, stopped after the test."""
    servers: list[FrankaSim] = []

    def start(*, embedded: bool = False, q0=None) -> FrankaSim:
        sim = FrankaSim(sim_python, tmp_path, embedded=embedded, q0=q0)
        servers.append(sim)
        return sim

    yield start
    for sim in servers:
        sim.stop()
