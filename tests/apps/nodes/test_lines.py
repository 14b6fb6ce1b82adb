"""The simulated nodes' line of each second (apps/nodes/lines.py)."""

from __future__ import annotations

import numpy as np

from multipoint_ctrl.apps.nodes.lines import SecondLines


def test_one_line_each_simulated_second_with_the_commands_of_that_second():
    said: list[str] = []
    lines = SecondLines(lambda q: f"q0 {q[0]:.1f}", said.append)
    for k in range(1, 2501):  # 2.5 s of 1 ms ticks, a command at every tick but the first 100
        t = k * 1e-3
        lines(t, np.array([t]), max(0, k - 100))
    assert said == ["t   1.0 s | commands  900/s | q0 1.0", "t   2.0 s | commands 1000/s | q0 2.0"]
    assert lines.t == 2.5
