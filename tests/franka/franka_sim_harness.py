"""franka-sim for the FR3 tests: where its venv and the model are, a server (the command line's or embedded).

franka-sim (a MuJoCo FR3 behind Franka's real network protocol) runs in a venv of its own: it pins
numpy 1.26 and mujoco < 3.3. It binds port 1337 on every interface, so one server runs at a time:
:func:`franka_sim` starts one, with the robot's checks on (communication constraints and motion
limits), and stops it (SIGTERM) after the test. The model is the repository's (``urdf/fr3/fr3.xml``,
through ``$FR3_MJCF``): nothing is fetched.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
MJCF = REPO / "urdf" / "fr3" / "fr3.xml"
SIM_VENV = Path(os.environ.get("FRANKA_SIM_VENV", REPO / ".franka-sim-venv"))
HERE = Path(__file__).resolve().parent
#: franka_description: fr3_link7 -> fr3_link8 0.107 m along z, fr3_hand on it, fr3_hand_tcp 0.1034 m further
P_L7_TCP = (0.0, 0.0, 0.107 + 0.1034)
#: The robot's torque-rate limit per 1 ms tick (libfranka's kMaxTorqueRate, 1000 N m/s)
TORQUE_STEP = 1.0


class FrankaSim:
    """One franka-sim server: the command line's, or the embedded one of sim_driver.py (pushes, a log)."""

    def __init__(self, python: Path, tmp: Path, *, embedded: bool, q0=None) -> None:
        self.log_path = tmp / "physics.npz"
        self.out = open(tmp / "franka-sim.log", "w")  # noqa: SIM115 (closed in stop)
        env = {**os.environ, "FR3_MJCF": str(MJCF), "PYTHONUNBUFFERED": "1"}
        if embedded:
            cmd = [
                str(python),
                str(HERE / "sim_driver.py"),
                "--log",
                str(self.log_path),
                "--point",
                *map(str, P_L7_TCP),
            ]
            if q0 is not None:
                cmd += ["--q0", *map(str, q0)]
            self.proc = subprocess.Popen(
                cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.out, text=True, env=env
            )
        else:
            server = python.parent / "run-franka-sim-server"
            cmd = [str(server), "--no-gripper", "--enforce-comm-constraints", "--enforce-motion-limits"]
            self.proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self.out, stderr=self.out, env=env)
        self.embedded = embedded
        check = subprocess.run(
            [str(python.parent / "franka-sim-check"), "--timeout", "20"], capture_output=True, text=True, timeout=30
        )
        if check.returncode != 0:
            self.stop()
            pytest.fail(f"franka-sim did not become ready: {check.stderr.strip()}\n{self.server_log()}")

    def request(self, **request: object) -> dict:
        """One command to the embedded server, its answer."""
        assert self.embedded and self.proc.stdin and self.proc.stdout
        self.proc.stdin.write(json.dumps(request) + "\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def push(self, force, after: float, duration: float) -> tuple[float, float]:
        """A force [N] (world axes) on the hand's TCP, ``after`` s of simulated time from now, for ``duration``."""
        answer = self.request(cmd="push", force=list(force), after=after, duration=duration)
        return answer["t_on"], answer["t_off"]

    def stop(self) -> dict[str, np.ndarray] | None:
        """Stop the server (SIGTERM); the embedded one's physics log."""
        if self.proc.poll() is None:
            if self.embedded and self.proc.stdin:
                self.proc.stdin.close()
            else:
                self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.out.close()
        if self.embedded and self.log_path.is_file():
            with np.load(self.log_path) as z:
                return {k: z[k] for k in z.files}
        return None

    def server_log(self) -> str:
        self.out.flush()
        return Path(self.out.name).read_text()[-3000:]


def node_command(*args: str) -> list[str]:
    """``multipoint-ctrl franka ARGS`` as this interpreter runs it."""
    return [sys.executable, "-m", "multipoint_ctrl.apps.cli", "franka", *args]
