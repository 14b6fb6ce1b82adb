"""The FR3 node of ``multipoint-ctrl franka``: a points file's arm, points and options on libfranka's torque loop."""

from __future__ import annotations

from collections.abc import Callable

from ...errors import InputError
from .points_file import PointsFile

__all__ = ["run_franka_node"]


def run_franka_node(
    pf: PointsFile,
    robot_ip: str,
    *,
    duration: float | None = None,
    recover: bool = False,
    say: Callable[[str], None] = print,
) -> int:
    """Run the points file's controller on an FR3 (:func:`multipoint_ctrl.franka.node.run_fr3`).

    Returns:
        0 after Ctrl-C or ``duration``, 3 on a reflex or a communication error.

    Raises:
        InputError: a points file for another robot, options the FR3 cannot run.
    """
    if pf.robot != "fr3":
        raise InputError(f"{pf.path or 'points file'}: robot: expected 'fr3' for the FR3 node, got {pf.robot!r}")
    from ...franka.node import run_fr3
    from ...franka.tick import fr3_config

    config = fr3_config(pf.controller)
    return run_fr3(
        robot_ip,
        pf.compliance(),
        q_equilibrium=pf.q_equilibrium,
        config=config,
        duration=duration,
        recover=recover,
        say=say,
    )
