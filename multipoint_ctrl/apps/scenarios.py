"""The scenario constants of every experiment: the paper's scene (Fig. 3-5), Fig. 2 and the Panda demo.

The one home of ``q_c`` and its companions (DESIGN.md section 2). Arrays are read-only: copy one
before changing it.

- The paper's obstacle experiment on the six-link arm: :data:`PAPER_Q_C`, :data:`PAPER_FORCE`, the
  compliances of the end-point and of the virtual end-point "v1" at the middle of link 3,
  :func:`link3_rotation`, :func:`paper_points` and the two boxes of :func:`paper_obstacles`.
- Fig. 2 on the seven-link arm: :data:`FIG2_Q`, :data:`FIG2_COMPLIANCE`, :data:`FIG2_LAYOUTS`.
- The obstacle-scene comparison's disturbances: :data:`OBSTACLE_SCENE_PULSE_FORCE`,
  :data:`OBSTACLE_SCENE_STEP_FORCE`.
- The Panda beside a pipe: the hand point, the elbow link, the pipe's placement, the disturbance
  and the compliances (``PANDA_*``).
- :func:`rot_z`: the rotation about the world z axis, the task frames of the planar arms.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..core import validate as V
from ..core.points import CompliancePoint
from ..errors import InputError
from ..kinematics import robots
from ..kinematics.obstacles import Box, positive_length

__all__ = [
    "rot_z",
    "PAPER_Q_C",
    "PAPER_FORCE",
    "PAPER_COMPLIANCE",
    "PAPER_COMPLIANCE_END",
    "PAPER_COMPLIANCE_V1",
    "PAPER_END_FRAME",
    "PAPER_V1_FRAME",
    "PAPER_V1_OFFSET",
    "PAPER_OBSTACLE_CLEARANCE",
    "PAPER_OBSTACLE_SIZE",
    "PAPER_LINK_THICKNESS",
    "link3_rotation",
    "paper_points",
    "paper_obstacles",
    "FIG2_Q",
    "FIG2_COMPLIANCE",
    "FIG2_LAYOUTS",
    "FIG2_NULL_COMPLIANCE",
    "OBSTACLE_SCENE_PULSE_FORCE",
    "OBSTACLE_SCENE_STEP_FORCE",
    "PANDA_Q_C",
    "PANDA_HAND_FRAME",
    "PANDA_HAND_OFFSET",
    "PANDA_ELBOW_LINK",
    "PANDA_FORCE",
    "PANDA_TORQUE",
    "PANDA_HAND_COMPLIANCE",
    "PANDA_ELBOW_COMPLIANCE",
    "PANDA_CLEARANCE",
    "PANDA_PIPE_RADIUS",
    "PANDA_PIPE_LENGTH",
    "PANDA_PIPE_PROBE_Y",
    "PANDA_PIPE_Z",
]


def _readonly(values: ArrayLike) -> np.ndarray:
    a = np.array(values, dtype=float)
    a.setflags(write=False)
    return a


def rot_z(angle: float) -> np.ndarray:
    """The rotation by ``angle`` [rad] about the world z axis (3 x 3).

    Args:
        angle: the rotation angle [rad], counter-clockwise seen from +z.

    Returns:
        ``[[c, -s, 0], [s, c, 0], [0, 0, 1]]`` with ``c = cos(angle)``, ``s = sin(angle)``.
    """
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# ---------------------------------------------------------------------------------- the paper (Fig. 3-5)
#: The paper's configuration and equilibrium ``q_c`` of the six-link arm [rad] (DESIGN.md section 2).
PAPER_Q_C = _readonly([1.2, -0.8, 1.4, -0.6, -1.2, -1.0])
#: The disturbance at the end-point, in its task coordinates (x, y, moment) [N, N, N m].
PAPER_FORCE = _readonly([-20.0, -20.0, 0.0])
#: Desired compliance of each point of the paper, x / y / rotation [m/N, m/N, rad/(N m)].
PAPER_COMPLIANCE = (0.05, 0.01, 0.01)
#: ``C*_e``: the end-point's compliance, world axes [m/N, m/N, rad/(N m)].
PAPER_COMPLIANCE_END = PAPER_COMPLIANCE
#: ``C*_v1``: the virtual end-point's compliance, along / across link 3 and rotation.
PAPER_COMPLIANCE_V1 = PAPER_COMPLIANCE
#: The frame of the actual end-point (the end of link 6).
PAPER_END_FRAME = "tip"
#: The frame of the virtual end-point "v1", and its offset in that frame [m] (the middle of link 3).
PAPER_V1_FRAME = "link3"
PAPER_V1_OFFSET = (0.1, 0.0, 0.0)
#: The boxes of :func:`paper_obstacles`: link centreline to near face [m], and their size [m].
PAPER_OBSTACLE_CLEARANCE = 0.05
PAPER_OBSTACLE_SIZE = (0.1, 0.1, 0.1)
#: The thickness of the six-link arm's collision boxes (urdf/planar_6link.urdf) [m].
PAPER_LINK_THICKNESS = 0.03


def link3_rotation(q: ArrayLike) -> np.ndarray:
    """``R_WT`` of the virtual point: x along link 3, y perpendicular to it (planar arm).

    Args:
        q: a configuration of the six-link arm [rad]; only its first three joints matter.

    Returns:
        ``rot_z(q1 + q2 + q3)`` (3 x 3).
    """
    return rot_z(float(np.sum(np.asarray(q)[:3])))


def paper_points(q_c: ArrayLike = PAPER_Q_C) -> tuple[CompliancePoint, CompliancePoint]:
    """The actual end-point "end" and the virtual end-point "v1" of Fig. 3.

    Args:
        q_c: the configuration at which v1's task frame is link 3's orientation [rad].

    Returns:
        ``(end, v1)``: planar rows, ``C*_e`` in world axes and ``C*_v1`` in link 3's frame at ``q_c``.
    """
    end = CompliancePoint("end", PAPER_END_FRAME, axes="planar", compliance=np.array(PAPER_COMPLIANCE_END))
    v1 = CompliancePoint(
        "v1",
        PAPER_V1_FRAME,
        offset=np.array(PAPER_V1_OFFSET),
        axes="planar",
        compliance=np.array(PAPER_COMPLIANCE_V1),
        task_frame=link3_rotation(q_c),
    )
    return end, v1


def paper_obstacles(
    *,
    clearance: float = PAPER_OBSTACLE_CLEARANCE,
    size: ArrayLike = PAPER_OBSTACLE_SIZE,
    q: ArrayLike | None = None,
) -> tuple[Box, Box]:
    """The paper's planar scene: two boxes around the middle of link 3 of the six-link arm.

    At ``q`` link 3 runs from joint 3 at angle ``q1 + q2 + q3`` in the plane; its midpoint M is the
    point (0.1, 0, 0) of frame "link3". One box is placed on each side of the link along its
    perpendicular, with ``clearance`` from the link's centreline to the near face of each box; the
    boxes are aligned with link 3, centred on M's perpendicular and at z = 0.

    Args:
        clearance: link 3's centreline to the near face of each box [m], positive.
        size: the boxes' side lengths (along the link, across it, along z) [m], all positive.
        q: the configuration the boxes are placed at [rad] (default :data:`PAPER_Q_C`).

    Returns:
        ``(Box("obstacle_left"), Box("obstacle_right"))``: left is on the +y side of frame "link3"
        (counter-clockwise of the link's direction), right on the -y side. The link box (0.03 m
        thick) is then ``clearance - 0.015`` m from each at ``q_c``.

    Raises:
        InputError: a clearance or size that is not positive, or a ``q`` of the wrong size.
    """
    clearance = positive_length(clearance, "clearance")
    s = V.vector(size, "size", 3)
    if np.any(s <= 0):
        raise InputError(f"size: expected three positive side lengths [m], got {s.tolist()}")
    robot = robots.load("planar_6link")
    q = PAPER_Q_C if q is None else robot.check_q(q)
    robot.update(q)
    R_WL, p_WL = robot.frame_pose(robot.frame_id(PAPER_V1_FRAME))
    p_WM = p_WL + R_WL @ np.asarray(PAPER_V1_OFFSET)
    y_W = R_WL[:, 1]
    offset = clearance + s[1] / 2
    return (
        Box("obstacle_left", size=s, X_WO=(R_WL, p_WM + offset * y_W)),
        Box("obstacle_right", size=s, X_WO=(R_WL, p_WM - offset * y_W)),
    )


# ---------------------------------------------------------------------------------- Fig. 2
#: The documented configuration of the seven-link arm for Fig. 2 [rad]: a gently curled arm, away
#: from the straight (singular) configuration.
FIG2_Q = _readonly([0.6, 0.4, 0.3, 0.5, -0.4, 0.6, 0.3])
#: ``C*_i`` of every point of Fig. 2, x / y / rotation in world axes [m/N, m/N, rad/(N m)].
FIG2_COMPLIANCE = (0.05, 0.01, 0.01)
#: The links that carry a virtual point (at their middle) in each case of Fig. 2.
FIG2_LAYOUTS: dict[str, tuple[int, ...]] = {
    "a": (4,),
    "b": (2, 3, 4, 5, 6),
    "c": (6,),
}
#: The null-space compliance of the Fig. 2 solutions [rad/(N m)].
FIG2_NULL_COMPLIANCE = 0.1


# ---------------------------------------------------------------------------------- the obstacle scene
#: The paper's disturbance as the obstacle scene applies it, in world axes at the end-point [N].
OBSTACLE_SCENE_PULSE_FORCE: Sequence[float] = (-20.0, -20.0, 0.0)
#: The held disturbance of the obstacle scene [N]: 20 N held would drive every controller through
#: the boxes (the end-point compliance alone asks for ~1 m).
OBSTACLE_SCENE_STEP_FORCE: Sequence[float] = (-5.0, -5.0, 0.0)


# ---------------------------------------------------------------------------------- the Panda demo
#: The Panda's equilibrium: its ready pose [rad].
PANDA_Q_C = _readonly(robots.PANDA_Q_READY)
#: The hand point: 0.1 m beyond the ``panda_hand`` frame along its z axis, between the fingers [m].
PANDA_HAND_FRAME = "panda_hand"
PANDA_HAND_OFFSET = (0.0, 0.0, 0.1)
#: The link whose point closest to the pipe becomes the fixed virtual end-point (the elbow).
PANDA_ELBOW_LINK = "panda_link4"
#: The disturbance at the hand point, world axes: force [N] and torque [N m].
PANDA_FORCE = (0.0, 10.0, 0.0)
PANDA_TORQUE = (0.0, 0.0, 10.0)
#: The hand's compliance in its own axes: translation [m/N] then rotation [rad/(N m)].
PANDA_HAND_COMPLIANCE = (0.002, 0.002, 0.002, 0.05, 0.05, 0.05)
#: The elbow's compliance along the separating normal [m/N].
PANDA_ELBOW_COMPLIANCE = 0.001
#: The elbow's collision geometry to the pipe at rest [m].
PANDA_CLEARANCE = 0.025
#: The pipe: a vertical cylinder, radius and length [m].
PANDA_PIPE_RADIUS = 0.04
PANDA_PIPE_LENGTH = 1.0
#: Where the pipe is placed to measure the elbow's distance before it is moved to
#: :data:`PANDA_CLEARANCE`: world y of its axis [m] (x is that of the elbow link's origin), and the
#: world z of its centre [m].
PANDA_PIPE_PROBE_Y = -0.5
PANDA_PIPE_Z = 0.5
