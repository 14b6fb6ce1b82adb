"""The FR3 page's tutorial script (docs/tutorials/fr3_sim.sh) runs as the page shows it: franka-sim, then the node."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

from franka_sim_harness import REPO


def test_the_fr3_tutorial_holds_the_arm_for_its_duration(sim_python):
    env = {
        **os.environ,
        "FRANKA_SIM_VENV": str(sim_python.parents[1]),
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
    }
    out = subprocess.run(
        ["bash", str(REPO / "docs" / "tutorials" / "fr3_sim.sh")],
        capture_output=True,
        text=True,
        cwd=REPO,
        env=env,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    finished = re.search(r"motion finished \(duration\) after ([\d.]+) s of robot time, (\d+) ticks; counts (.*)$",
                         out.stdout, re.M)  # fmt: skip
    assert finished, out.stdout
    assert float(finished.group(1)) >= 2.0 and int(finished.group(2)) >= 2000  # 1 kHz for the 2 s asked
    assert "'fault_count': 0" in finished.group(3) and "'fallback_count': 0" in finished.group(3)
    held = [float(x) for x in re.findall(r"\|q - q_c\| ([\d.]+) rad", out.stdout)]
    assert held and max(held) < 1e-3, out.stdout  # it holds the pose it started in
