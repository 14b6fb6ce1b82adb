"""``multipoint-ctrl iiwa``: the iiwa LCM node on drake-iiwa-driver, or against a simulated driver in-process.

:func:`run_simulated` runs :class:`~multipoint_ctrl.drake.lcm_iiwa.IiwaLcmNode` against the
simulated driver of :mod:`multipoint_ctrl.drake.lcm_iiwa_station` on ``memq://``; :func:`run_iiwa_node`
runs it on the robot's bus.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ...errors import InputError
from .lines import SecondLines
from .points_file import PointsFile

__all__ = ["run_simulated", "run_iiwa_node"]


def run_simulated(
    pf: PointsFile,
    *,
    control_mode: str = "torque_only",
    duration: float = 2.0,
    push: Sequence[float] = (0.0, 4.0, -3.0),
    say: Callable[[str], None] = print,
) -> dict[str, Any]:
    """The node against the simulated driver on ``memq://``: hold, then the push ``push`` [N] on the first point."""
    from ...drake.lcm import make_lcm
    from ...drake.lcm_iiwa import IiwaLcmNode, iiwa_controller_diagram
    from ...drake.lcm_iiwa_station import push_on, run_with_driver, simulated_iiwa_driver
    from ...kinematics.robots import ARMS

    if not math.isfinite(duration) or duration < 0.5:
        raise InputError(f"duration: expected at least 0.5 s for --simulated, got {duration!r}")
    mp = pf.compliance()
    q_c = np.array(ARMS["iiwa14"].q_home) if pf.q_equilibrium is None else pf.q_equilibrium
    first = pf.points[0]
    lcm = make_lcm("memq://")

    driver = simulated_iiwa_driver(lcm, control_mode=control_mode, push=push_on(first.frame, first.offset, push))
    diagram = iiwa_controller_diagram(mp, q_c, lcm, control_mode=control_mode, controller=pf.controller_config())
    node = IiwaLcmNode(diagram, lcm, period=driver.period)
    say(f"in-process bus memq://: {control_mode}, status every {driver.period * 1e3:g} ms, {duration:g} s simulated")
    lines = SecondLines(lambda q: f"joints {float(np.abs(q - q_c).max()):.4f} rad from q_c", say)
    t0 = time.perf_counter()
    try:
        run = run_with_driver(node, driver, duration, on_tick=lines)
    except KeyboardInterrupt:
        say(
            f"Ctrl-C at t = {lines.t:.3f} s simulated ({time.perf_counter() - t0:.1f} s wall time): "
            f"{node.commands} commands answered {node.statuses} statuses"
        )
        raise
    out = {
        "statuses": run["statuses"],
        "commands": run["commands"],
        "max_joint_motion_rad": float(np.abs(run["q"] - q_c).max()),
        "wall_s": time.perf_counter() - t0,
    }
    say(
        f"{out['commands']} commands for {out['statuses']} statuses; "
        f"joints moved up to {out['max_joint_motion_rad']:.4f} rad"
    )
    return out


def run_iiwa_node(
    pf: PointsFile,
    *,
    control_mode: str = "torque_only",
    lcm_url: str | None = None,
    duration: float | None = None,
    say: Callable[[str], None] = print,
) -> int:
    """Run the node on the robot's bus until Ctrl-C or ``duration`` [s]; 3 when status stopped arriving."""
    from ...drake.lcm import make_lcm
    from ...drake.lcm_iiwa import CONTROL_MODES, IiwaLcmNode, iiwa_controller_diagram

    mp = pf.compliance()
    if pf.q_equilibrium is None:
        raise InputError("q_equilibrium: expected the equilibrium in the points file for the iiwa node, got none")
    lcm = make_lcm(lcm_url)
    node = IiwaLcmNode(
        iiwa_controller_diagram(
            mp, pf.q_equilibrium, lcm, control_mode=control_mode, controller=pf.controller_config()
        ),
        lcm,
        period=CONTROL_MODES[control_mode][1],
    )
    say(f"LCM {lcm.get_lcm_url() or 'default URL'}: IIWA_STATUS -> IIWA_COMMAND, {control_mode}")
    t0 = time.monotonic()
    try:
        while duration is None or time.monotonic() - t0 < duration:
            lcm.HandleSubscriptions(1)
            node.step()
            if node.status_lost:
                say(f"status stopped arriving: stopped commanding after {node.commands} commands")
                return 3
    except KeyboardInterrupt:
        say("Ctrl-C: stopped commanding")
    say(f"{node.commands} commands answered {node.statuses} statuses")
    return 0
