"""The Panda beside a pipe (experiments/panda_demo.py), on short runs.

The short runs keep the first swing of the elbow (its closest approach comes at ~0.26 s with the
multi-point controllers): the hand's compliance is the same under all three controllers, the elbow
comes closer to the pipe under active stiffness control than under either multi-point controller.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import multipoint_ctrl as mpc
from multipoint_ctrl.apps.demos.panda_demo import (
    PandaDemoConfig,
    clearance_scene,
    panda_demo,
    panda_setup,
    primitive_visual_urdf,
    run_panda_demo,
)


@pytest.fixture(scope="module")
def short_panda():
    return run_panda_demo(PandaDemoConfig(duration=0.4))


def test_setup_geometry_and_controllers():
    robot, q_c, pipe, hand, elbow, ctrls = panda_setup()
    assert robot.nq == 7 and list(ctrls) == list(PandaDemoConfig().controllers)
    scene = clearance_scene(robot, [pipe])
    c = scene.closest(q_c)
    assert c.link == "panda_link4" and c.distance == pytest.approx(0.025, abs=1e-6)
    # the fixed elbow point sits at the closest point, its row along the normal: the square case
    sol = ctrls["multi-point (fixed elbow)"].solve(q_c)
    assert sol.case == mpc.ConstraintCase.SQUARE and sol.cost < 1e-12
    J = ctrls["multi-point (fixed elbow)"].jacobian(q_c)
    C = J @ sol.C_joint @ J.T
    assert np.max(np.abs(C[6, :6])) < 1e-12  # a hand wrench does not move the elbow along the normal
    base = J @ ctrls["active stiffness"].solve(q_c).C_joint @ J.T
    assert abs(base[6, 5]) > 1e-3  # under active stiffness a hand torque about z does (~3 mm / N m)
    # the obstacle-driven controller finds the elbow point at rest
    ctrls["multi-point (obstacle-driven)"].solve(q_c)
    names = [p.name for p in ctrls["multi-point (obstacle-driven)"].point_sources[0].last_points]
    assert names == ["obstacles:panda_link4/pipe"]


def test_short_run_results(short_panda):
    rows = {r["controller"]: r for r in short_panda["runs"]}
    assert set(rows) == set(PandaDemoConfig().controllers)
    for r in rows.values():
        assert r["fallback_count"] == 0 and np.isfinite(r["min_clearance"])
        assert r["closest_link"] == "panda_link4"
    as_, fixed, obst = (rows[k]["min_clearance"] for k in PandaDemoConfig().controllers)
    assert as_ < fixed - 0.005 and as_ < obst - 0.005
    # same hand compliance: the hands move alike along the disturbance (y and the rotation about z),
    # within 10 %
    hand = np.array([rows[k]["peak_hand"] for k in rows])[:, [1, 5]]
    assert np.all(np.abs(hand - hand[0]) <= 0.1 * hand[0])
    json.dumps({k: v for k, v in short_panda.items() if k != "series"})  # plain, serialisable


def test_panda_demo_writes_figure_summary_and_animation(tmp_path):
    paths = panda_demo(tmp_path, PandaDemoConfig(duration=0.2, controllers=("active stiffness",)))
    summary = json.loads(paths["summary"].read_text())
    assert set(summary["min_clearance"]) == {"active stiffness"}
    assert paths["clearance"].stat().st_size > 10_000
    html = paths["animation"].read_text()
    assert 1e6 < len(html) < 6e6  # the inlined viewer and primitives, no meshes


def test_primitive_visual_urdf_draws_the_collision_shapes():
    root = ET.fromstring(primitive_visual_urdf())
    assert not root.findall(".//collision") and not root.findall(".//mesh")
    assert len(root.findall(".//visual/geometry/sphere")) > 10
    fingers = {j.get("name"): j.get("type") for j in root.findall("joint") if "finger" in j.get("name")}
    assert fingers and set(fingers.values()) == {"fixed"}


def test_panda_config_validation():
    with pytest.raises(mpc.InputError, match="controllers: expected names among"):
        panda_setup(PandaDemoConfig(controllers=("impedance",)))
    with pytest.raises(mpc.InputError, match="profile: expected 'step' or 'pulse', got 'ramp'"):
        run_panda_demo(PandaDemoConfig(profile="ramp", duration=0.1))
