"""Plane geometry for the figures (apps/report/planar.py), against positions worked out by hand.

The six- and seven-link arms have 0.2 m links with x along the link and joints about z, so joint
``k``'s origin is ``sum_{i<k} 0.2 (cos theta_i, sin theta_i)`` with ``theta_i = q_1 + ... + q_i``.
Lengths here are at most 1.4 m and each position is a few products of rotations, so Pinocchio's
rounding is ~1e-15 m: 1e-12 m is the tolerance, far below any geometric error (a wrong link: 0.2 m).
"""

from __future__ import annotations

import numpy as np
import pytest

from multipoint_ctrl.apps.report.planar import chain_positions, obstacle_polygons
from multipoint_ctrl.kinematics.obstacles import Box

LINK = 0.2  # [m]
ATOL = 1e-12  # [m]


def by_hand(q: np.ndarray) -> np.ndarray:
    """The joints' origins and the tip of a planar arm of 0.2 m links, (len(q) + 1, 2)."""
    theta = np.cumsum(q)
    steps = LINK * np.column_stack((np.cos(theta), np.sin(theta)))
    return np.vstack((np.zeros(2), np.cumsum(steps, axis=0)))


def test_the_straight_arm_lies_along_x(planar6):
    (chain,) = chain_positions(planar6, [np.zeros(6)])
    np.testing.assert_allclose(chain, [[LINK * k, 0.0] for k in range(7)], atol=ATOL)


def test_an_elbow_up_then_right(planar6):
    """Joint 1 at +90 deg, joint 2 at -90 deg: up one link, then along x."""
    (chain,) = chain_positions(planar6, [np.array([np.pi / 2, -np.pi / 2, 0.0, 0.0, 0.0, 0.0])])
    expected = [[0.0, 0.0], [0.0, 0.2], [0.2, 0.2], [0.4, 0.2], [0.6, 0.2], [0.8, 0.2], [1.0, 0.2]]
    np.testing.assert_allclose(chain, expected, atol=ATOL)


@pytest.mark.parametrize("arm", ["planar6", "planar7"])
def test_a_trajectory_gives_every_joint_and_the_tip_in_order(arm, request, random_q):
    robot = request.getfixturevalue(arm)
    qs = np.array(random_q(robot, 5))
    chain = chain_positions(robot, qs)
    m = robot.nq
    assert chain.shape == (5, m + 1, 2)
    for q, got in zip(qs, chain, strict=True):
        np.testing.assert_allclose(got, by_hand(q), atol=ATOL)


def test_a_box_outline_is_its_corners_counter_clockwise():
    size, centre, angle = (0.1, 0.04, 0.3), np.array([0.5, 0.3, 0.0]), np.deg2rad(30.0)
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    (poly,) = obstacle_polygons([Box("b", size=size, X_WO=(R, centre))])
    local = [(-0.05, -0.02), (0.05, -0.02), (0.05, 0.02), (-0.05, 0.02)]  # (x, y) in the box's frame
    expected = [(0.5 + c * x - s * y, 0.3 + s * x + c * y) for x, y in local]
    np.testing.assert_allclose(poly, expected, atol=ATOL)
    x, y = poly[:, 0], poly[:, 1]
    signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)  # shoelace: > 0 counter-clockwise
    assert signed_area == pytest.approx(0.1 * 0.04, rel=1e-12)


def test_one_outline_per_box_in_their_order():
    boxes = [Box(f"b{k}", size=(0.1, 0.1, 0.1), X_WO=np.array([k, -k, 0.0])) for k in range(3)]
    polys = obstacle_polygons(boxes)
    assert [p.shape for p in polys] == [(4, 2)] * 3
    np.testing.assert_allclose([p.mean(axis=0) for p in polys], [[k, -k] for k in range(3)], atol=ATOL)
