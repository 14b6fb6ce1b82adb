"""drake/models.py: Drake's iiwa and WSG found offline, and robots.load("iiwa14") against Drake's own parse.

Drake parses the bundled files through ``package://drake_models/...`` as a station's scenario names
them, without the project's URDF editing (``add_arm_plant``): an independent model of the same file.
Each test checks that ``drake_models`` resolves to the bundled folder: no download took place.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.multibody.parsing import PackageMap, Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import DiagramBuilder

import multipoint_ctrl as mpc
from multipoint_ctrl.drake.models import (
    BUNDLED_URLS,
    IIWA14_URL,
    WSG_URL,
    drake_models_dir,
    missing_from_bundle,
    use_bundled_drake_models,
)
from multipoint_ctrl.drake.plant import JointMap, add_arm_plant
from multipoint_ctrl.kinematics import robots

EPS = np.finfo(float).eps
IIWA_JOINTS = [f"iiwa_joint_{k}" for k in range(1, 8)]


@pytest.fixture(scope="module")
def iiwa() -> mpc.RobotModel:
    return robots.load("iiwa14")


@pytest.fixture(scope="module")
def drake_iiwa():
    """Drake's plant of IIWA14_URL (continuous, no geometry), base welded as a scenario welds it."""
    plant = MultibodyPlant(0.0)
    parser = Parser(plant)
    use_bundled_drake_models(parser)
    (instance,) = parser.AddModels(url=IIWA14_URL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base", instance))
    plant.Finalize()
    return plant


def test_without_the_bundle_drake_models_is_a_download(monkeypatch):
    """The reason for the bundle: Drake's default entry is remote only (refused once networking is off)."""
    monkeypatch.setenv("DRAKE_ALLOW_NETWORK", "none")
    with pytest.raises(RuntimeError, match="'drake_models' only provides network URLs"):
        PackageMap()


def test_the_bundle_resolves_every_file_with_its_meshes():
    """Each bundled model parses with its visual geometry registered (meshes found, no download)."""
    for url in BUNDLED_URLS:
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, 1e-3)
        parser = Parser(plant)
        use_bundled_drake_models(parser)
        (instance,) = parser.AddModels(url=url)
        assert plant.num_bodies() > 1
        assert parser.package_map().GetPath("drake_models") == str(drake_models_dir())
        assert plant.GetBodyIndices(instance)
    assert missing_from_bundle(BUNDLED_URLS) == []
    assert missing_from_bundle(["package://drake_models/iiwa_description/sdf/iiwa7_no_collision.sdf", WSG_URL]) == [
        "package://drake_models/iiwa_description/sdf/iiwa7_no_collision.sdf"
    ]
    assert missing_from_bundle(["package://drake/examples/acrobot/Acrobot.urdf"]) == []
    for licence in ("LICENSE.TXT", "iiwa_description/iiwa_stack.LICENSE.txt", "wsg_50_description/LICENSE"):
        assert "Redistribution and use" in (drake_models_dir() / licence).read_text()
    assert "iiwa_stack.LICENSE.txt" in (drake_models_dir() / "iiwa_description/LICENSE.TXT").read_text()


def test_use_bundled_drake_models_names_its_argument():
    with pytest.raises(mpc.InputError, match="parser: expected a pydrake Parser or PackageMap, got str"):
        use_bundled_drake_models("drake_models")


def test_iiwa14_has_drakes_names_and_limits(iiwa, drake_iiwa):
    assert robots.load("iiwa").name == "iiwa14"
    assert robots.urdf_path("iiwa") == robots.urdf_path("iiwa14") == drake_models_dir() / IIWA14_URL.split("/", 3)[3]
    assert iiwa.joint_names == IIWA_JOINTS
    assert {f"iiwa_link_{k}" for k in range(8)} <= set(iiwa.frame_names)
    for k, name in enumerate(IIWA_JOINTS):
        joint = drake_iiwa.GetJointByName(name)
        assert iiwa.q_lower[k] == joint.position_lower_limits()[0]
        assert iiwa.q_upper[k] == joint.position_upper_limits()[0]


def test_iiwa14_jacobians_and_gravity_match_drake(iiwa, drake_iiwa, rng):
    """Frame Jacobians (hand, and a point off the elbow link's origin), M(q) and g(q) at seeded configurations."""
    plant = drake_iiwa
    ctx = plant.CreateDefaultContext()
    robot = iiwa.copy()
    offset = np.array([0.03, -0.02, 0.05])
    probe = robot.add_point_frame("probe", "iiwa_link_4", offset)
    cols = [plant.GetJointByName(n).velocity_start() for n in IIWA_JOINTS]
    rows = [plant.GetJointByName(n).position_start() for n in IIWA_JOINTS]
    assert plant.num_positions() == 7
    for _ in range(3):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        x = np.zeros(7)
        x[rows] = q
        plant.SetPositions(ctx, x)
        robot.update(q)
        hand = robot.frame_id("iiwa_link_7")
        for frame, fid, p in (("iiwa_link_7", hand, np.zeros(3)), ("iiwa_link_4", probe, offset)):
            F = plant.GetFrameByName(frame)
            Jd = plant.CalcJacobianSpatialVelocity(
                ctx, JacobianWrtVariable.kV, F, p, plant.world_frame(), plant.world_frame()
            )[:, cols]
            J = robot.frame_jacobian(fid)
            scale = max(1.0, np.abs(Jd).max())
            np.testing.assert_allclose(J[:3], Jd[3:], rtol=0, atol=100 * EPS * scale)
            np.testing.assert_allclose(J[3:], Jd[:3], rtol=0, atol=100 * EPS * scale)
        # M(q) with the reflected rotor inertia Drake reads from the URDF's transmissions (Pinocchio's armature)
        M_drake = plant.CalcMassMatrix(ctx)[np.ix_(cols, cols)]
        np.testing.assert_allclose(robot.mass_matrix(q), M_drake, rtol=0, atol=1e3 * EPS * np.abs(M_drake).max())
        # Drake's generalized gravity force is -g(q) in Pinocchio's sign (the torque that holds the arm)
        g_drake = -plant.CalcGravityGeneralizedForces(ctx)[cols]
        np.testing.assert_allclose(robot.gravity(q), g_drake, rtol=0, atol=1e3 * EPS * max(1.0, np.abs(g_drake).max()))


def test_the_rotor_inertia_is_the_armature(iiwa):
    """160^2 x 1.321e-4 kg m^2 on joints 1-2: 3.38 kg m^2, larger than the links' own share at the wrist."""
    arm = np.asarray(iiwa.model.armature)
    assert arm[0] == pytest.approx(160.0**2 * 1.321e-4, rel=1e-12)
    assert (arm > 0).all()


def test_add_arm_plant_reads_the_bundled_meshes(iiwa):
    """The project's own path (robot.package_dirs) replaces Drake's remote drake_models too."""
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 1e-3)
    add_arm_plant(plant, iiwa, joint_damping="urdf")
    plant.Finalize()
    jm = JointMap.from_plant(plant, iiwa)
    assert jm.identity and plant.num_actuators() == 7
