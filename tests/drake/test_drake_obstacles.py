"""Obstacles in Drake (drake/obstacles.py): the specs' shapes and poses one to one, their roles,
colour and friction on the plant's world body, and the errors that name the argument."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from pydrake.geometry import Box as DrakeBox
from pydrake.geometry import Cylinder as DrakeCylinder
from pydrake.geometry import Sphere as DrakeSphere
from pydrake.math import RigidTransform

from multipoint_ctrl.drake.obstacles import DEFAULT_OBSTACLE_COLOR, drake_pose, drake_shape, register_obstacles
from multipoint_ctrl.errors import InputError
from multipoint_ctrl.kinematics.obstacles import Box, Cylinder, Sphere


def rotation(seed: int) -> np.ndarray:
    """A generic rotation (seeded; exp of a random rotation vector)."""
    return pin.exp3(np.random.default_rng(seed).uniform(-np.pi, np.pi, 3))


def generic_obstacles() -> list:
    """Boxes, spheres and a cylinder, generically oriented (as in tests/kinematics/test_obstacles.py)."""
    return [
        Box("tilted_box", size=(0.08, 0.05, 0.12), X_WO=(rotation(1), (0.25, 0.30, 0.01))),
        Box("slab", size=(0.30, 0.04, 0.20), X_WO=(rotation(2), (0.45, 0.15, -0.02))),
        Sphere("ball", 0.05, X_WO=(0.30, 0.32, 0.02)),
        Sphere("ball_high", 0.04, X_WO=(0.05, 0.45, 0.05)),
        Cylinder("pipe", 0.03, 0.40, X_WO=(rotation(3), (0.0, 0.45, 0.0))),
    ]


def test_drake_shape_one_to_one():
    box = drake_shape(Box("b", (0.1, 0.2, 0.3)))
    assert isinstance(box, DrakeBox) and (box.width(), box.depth(), box.height()) == (0.1, 0.2, 0.3)  # full sides
    sph = drake_shape(Sphere("s", 0.25))
    assert isinstance(sph, DrakeSphere) and sph.radius() == 0.25
    cyl = drake_shape(Cylinder("c", 0.1, 0.4))
    assert isinstance(cyl, DrakeCylinder) and (cyl.radius(), cyl.length()) == (0.1, 0.4)
    with pytest.raises(InputError, match="obstacle: expected a Box, Sphere or Cylinder, got str"):
        drake_shape("box")


def test_drake_pose_is_the_specs_pose():
    o = Cylinder("c", 0.1, 0.4, X_WO=(rotation(4), (0.1, -0.2, 0.3)))
    X = drake_pose(o)
    assert isinstance(X, RigidTransform)
    # the spec's rotation is exactly orthonormal (projected when it was made), so Drake's strict
    # RotationMatrix takes it as it is: the stored numbers, copied
    np.testing.assert_array_equal(X.GetAsMatrix4(), o.X_WO)
    # the cylinder's axis is O's z in both libraries: its end caps are at p_WO +- L/2 z_O
    np.testing.assert_allclose(X.multiply([0.0, 0.0, 0.2]), o.p_WO + 0.2 * o.R_WO[:, 2], rtol=0, atol=1e-15)


def test_friction_and_default_colour():
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
    ids = register_obstacles(plant, None, [Sphere("s", 0.1)], friction=(0.8, 0.5))
    plant.Finalize()
    inspector = sg.model_inspector()
    mu = inspector.GetProximityProperties(ids["s"]["collision"]).GetProperty("material", "coulomb_friction")
    assert (mu.static_friction(), mu.dynamic_friction()) == (0.8, 0.5)
    rgba = inspector.GetIllustrationProperties(ids["s"]["visual"]).GetProperty("phong", "diffuse")
    np.testing.assert_array_equal(rgba.rgba, DEFAULT_OBSTACLE_COLOR)  # an RGBA given: stored as it is
    assert inspector.GetName(ids["s"]["collision"]).endswith("s")


# ---------------------------------------------------------------------- Drake registration


class TestRegisterObstacles:
    @pytest.fixture
    def plant_and_sg(self):
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        builder = DiagramBuilder()
        plant, sg = AddMultibodyPlantSceneGraph(builder, 0.0)
        return builder, plant, sg

    def test_shapes_poses_and_roles(self, plant_and_sg):
        from pydrake.geometry import Role

        from multipoint_ctrl.drake.obstacles import register_obstacles

        builder, plant, sg = plant_and_sg
        obstacles = generic_obstacles()
        ids = register_obstacles(plant, sg, obstacles, color=(0.1, 0.2, 0.3))
        plant.Finalize()
        inspector = sg.model_inspector()
        for o in obstacles:
            assert set(ids[o.name]) == {"collision", "visual"}
            gc, gv = ids[o.name]["collision"], ids[o.name]["visual"]
            assert inspector.GetProximityProperties(gc) is not None
            assert inspector.GetIllustrationProperties(gc) is None
            assert inspector.GetIllustrationProperties(gv) is not None
            assert inspector.GetProximityProperties(gv) is None
            np.testing.assert_allclose(inspector.GetPoseInFrame(gc).GetAsMatrix4(), o.X_WO, atol=1e-15)
            assert inspector.GetFrameId(gc) == plant.GetBodyFrameIdOrThrow(plant.world_body().index())
            shape = inspector.GetShape(gc)
            if isinstance(o, Box):
                np.testing.assert_array_equal([shape.width(), shape.depth(), shape.height()], o.size)
            elif isinstance(o, Sphere):
                assert shape.radius() == o.radius
            else:
                assert (shape.radius(), shape.length()) == (o.radius, o.length)
            rgba = inspector.GetIllustrationProperties(gv).GetProperty("phong", "diffuse")
            np.testing.assert_allclose(rgba.rgba, [0.1, 0.2, 0.3, 1.0])
        assert inspector.NumGeometriesWithRole(Role.kProximity) == len(obstacles)

    def test_one_role(self, plant_and_sg):
        from multipoint_ctrl.drake.obstacles import register_obstacles

        _, plant, sg = plant_and_sg
        ids = register_obstacles(plant, None, [Sphere("s", 0.1)], visual=False)
        assert set(ids["s"]) == {"collision"}
        ids = register_obstacles(plant, None, Sphere("t", 0.1), collision=False)
        assert set(ids["t"]) == {"visual"}

    def test_registers_plant_with_scene_graph(self):
        from pydrake.geometry import SceneGraph
        from pydrake.multibody.plant import MultibodyPlant

        from multipoint_ctrl.drake.obstacles import register_obstacles

        plant, sg = MultibodyPlant(0.0), SceneGraph()
        with pytest.raises(InputError, match="scene_graph: expected a SceneGraph, since the plant is not registered"):
            register_obstacles(plant, None, [Sphere("s", 0.1)])
        register_obstacles(plant, sg, [Sphere("s", 0.1)])
        assert plant.geometry_source_is_registered()

    @pytest.mark.parametrize(
        "kwargs, match",
        [
            (dict(obstacles=[1]), r"obstacles\[0\]: expected a Box, Sphere or Cylinder, got int"),
            (dict(obstacles=[Sphere("s", 1), Sphere("s", 2)]), "obstacles: expected distinct obstacle names"),
            (dict(collision=False, visual=False), "collision, visual: expected at least one role"),
            (dict(collision=1), "collision, visual: expected booleans, got 1, True"),
            (dict(color=(1, 0)), r"color: expected RGB or RGBA values in \[0, 1\], got shape \(2,\)"),
            (dict(color=(1, 0, 2)), r"color: expected RGB or RGBA values in \[0, 1\], got \[1.0, 0.0, 2.0\]"),
            (dict(color=(1, 0, np.nan)), "color: expected finite values"),
            (
                dict(friction=(0.5, 1.0)),
                r"friction: expected \(static, dynamic\) coefficients with static >= dynamic >= 0",
            ),
            (dict(friction=(1.0,)), r"friction: expected shape \(2,\)"),
            (dict(scene_graph="sg"), "scene_graph: expected a pydrake SceneGraph or None, got str"),
        ],
    )
    def test_validation(self, plant_and_sg, kwargs, match):
        from multipoint_ctrl.drake.obstacles import register_obstacles

        _, plant, _ = plant_and_sg
        args = dict(scene_graph=None, obstacles=[Sphere("s", 0.1)])
        args.update(kwargs)
        with pytest.raises(InputError, match=match):
            register_obstacles(plant, **args)

    def test_plant_validation(self, plant_and_sg):
        from multipoint_ctrl.drake.obstacles import register_obstacles

        _, plant, sg = plant_and_sg
        with pytest.raises(InputError, match="plant: expected a pydrake MultibodyPlant"):
            register_obstacles("plant", sg, [])
        plant.Finalize()
        with pytest.raises(InputError, match="plant: expected a MultibodyPlant that is not finalized yet"):
            register_obstacles(plant, None, [Sphere("s", 0.1)])
