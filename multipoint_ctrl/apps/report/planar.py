"""Plane geometry of the planar arms for the figures: the arm's stick figure and the boxes' outlines."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from ...kinematics.robot_model import RobotModel
from ...kinematics.shapes import Box

__all__ = ["chain_positions", "obstacle_polygons"]


def chain_positions(robot: RobotModel, qs: ArrayLike) -> np.ndarray:
    """The plane positions of the joints and the tip of a planar arm along a trajectory.

    Args:
        robot: a planar arm (frames ``link1..linkN`` and ``tip``); its state is updated.
        qs: configurations (N, m) [rad].

    Returns:
        ``(N, k, 2)`` positions [m]: the link frames' origins in their order, then the tip.
    """
    names = [n for n in robot.frame_names if n.startswith("link")] + ["tip"]
    ids = [robot.frame_id(n) for n in names]
    q_all = np.asarray(qs)
    out = np.empty((len(q_all), len(ids), 2))
    for i, q in enumerate(q_all):
        robot.update(q)
        for j, fid in enumerate(ids):
            out[i, j] = robot.frame_pose(fid)[1][:2]
    return out


def obstacle_polygons(obstacles: Iterable[Box]) -> list[np.ndarray]:
    """The boxes' outlines in the plane z = 0.

    Args:
        obstacles: boxes whose z axis is the world z axis.

    Returns:
        One ``(4, 2)`` array of corners per box [m], counter-clockwise in the box's frame.
    """
    polys = []
    for ob in obstacles:
        sx, sy = ob.size[0] / 2, ob.size[1] / 2
        corners = np.array([[-sx, -sy, 0], [sx, -sy, 0], [sx, sy, 0], [-sx, sy, 0]])
        polys.append((corners @ ob.R_WO.T + ob.p_WO)[:, :2])
    return polys
