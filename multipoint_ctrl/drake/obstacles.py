"""Obstacles in Drake: register the specs of ``multipoint_ctrl.kinematics.obstacles`` on a MultibodyPlant.

The same :class:`Box`, :class:`Sphere` and :class:`Cylinder` that Pinocchio/Coal see in an
``ObstacleScene`` become anchored geometry on the plant's world
body: collision geometry (for SceneGraph's distance and contact queries) and visual geometry (for
Meshcat). Shapes map one to one (full box sides, cylinder axis along the obstacle frame's z).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from pydrake.geometry import Box as DrakeBox
from pydrake.geometry import Cylinder as DrakeCylinder
from pydrake.geometry import GeometryId, SceneGraph, Shape
from pydrake.geometry import Sphere as DrakeSphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant

from ..core import validate as V
from ..errors import InputError
from ..kinematics.obstacles import Box, Cylinder, Obstacle, Sphere, check_obstacles

__all__ = ["register_obstacles", "drake_shape", "drake_pose", "DEFAULT_OBSTACLE_COLOR"]

#: Default RGBA of obstacle visual geometry: a translucent grey.
DEFAULT_OBSTACLE_COLOR = (0.55, 0.55, 0.6, 0.6)


def drake_shape(obstacle: Obstacle) -> Shape:
    """The ``pydrake.geometry`` shape of an obstacle spec.

    Args:
        obstacle: a Box, Sphere or Cylinder.

    Returns:
        The Drake shape of the same size.

    Raises:
        InputError: another type.
    """
    if isinstance(obstacle, Box):
        return DrakeBox(*map(float, obstacle.size))
    if isinstance(obstacle, Sphere):
        return DrakeSphere(obstacle.radius)
    if isinstance(obstacle, Cylinder):
        return DrakeCylinder(obstacle.radius, obstacle.length)
    raise InputError(f"obstacle: expected a Box, Sphere or Cylinder, got {type(obstacle).__name__}")


def drake_pose(obstacle: Obstacle) -> RigidTransform:
    """``X_WO`` of an obstacle spec as a ``RigidTransform`` (its rotation is exactly orthonormal).

    Args:
        obstacle: the spec.

    Returns:
        Its pose in world.
    """
    p_WO: Any = np.array(obstacle.p_WO, dtype=float)  # Any: pydrake's stubs match no numpy array
    return RigidTransform(RotationMatrix(np.array(obstacle.R_WO)), p_WO)


def _color(color: ArrayLike) -> np.ndarray:
    c = V.as_float_array(color, "color")
    if c.ndim != 1 or c.shape[0] not in (3, 4):
        raise InputError(f"color: expected RGB or RGBA values in [0, 1], got shape {c.shape}")
    V.check_finite(c, "color")
    if np.any(c < 0) or np.any(c > 1):
        raise InputError(f"color: expected RGB or RGBA values in [0, 1], got {c.tolist()}")
    return np.append(c, 1.0) if c.shape[0] == 3 else c


def _friction(friction: ArrayLike) -> CoulombFriction:
    f = V.vector(friction, "friction", 2)
    if np.any(f < 0) or f[1] > f[0]:
        raise InputError(
            f"friction: expected (static, dynamic) coefficients with static >= dynamic >= 0, got {f.tolist()}"
        )
    return CoulombFriction(float(f[0]), float(f[1]))


def register_obstacles(
    plant: MultibodyPlant,
    scene_graph: SceneGraph | None,
    obstacles: Sequence[Obstacle],
    *,
    collision: bool = True,
    visual: bool = True,
    color: ArrayLike = DEFAULT_OBSTACLE_COLOR,
    friction: ArrayLike = (1.0, 1.0),
) -> dict[str, dict[str, GeometryId]]:
    """Register obstacles as anchored geometry on the plant's world body, before ``Finalize``.

    Args:
        plant: a ``MultibodyPlant`` (double), not finalized.
        scene_graph: the ``SceneGraph`` to register the plant with if it is not yet a geometry
            source (e.g. a plant made without ``AddMultibodyPlantSceneGraph``), or ``None`` if it
            already is one.
        obstacles: specs from ``multipoint_ctrl.obstacles`` (distinct names); a single spec is
            accepted.
        collision: register collision geometry (proximity role), named as the obstacle.
        visual: register visual geometry (illustration and perception roles), named as the
            obstacle, with ``color``.
        color: RGB or RGBA in [0, 1] of the visual geometry.
        friction: ``(static, dynamic)`` Coulomb friction coefficients of the collision geometry.

    Returns:
        ``{obstacle name: {"collision": GeometryId, "visual": GeometryId}}`` (the roles registered).

    Raises:
        InputError: an argument is not what is expected, or the plant is finalized.
    """
    if not isinstance(plant, MultibodyPlant):
        raise InputError(f"plant: expected a pydrake MultibodyPlant (double), got {type(plant).__name__}")
    if plant.is_finalized():
        raise InputError(
            "plant: expected a MultibodyPlant that is not finalized yet (register obstacles "
            "before plant.Finalize()), got a finalized plant"
        )
    obstacles = check_obstacles(obstacles)
    if not isinstance(collision, bool) or not isinstance(visual, bool):
        raise InputError(f"collision, visual: expected booleans, got {collision!r}, {visual!r}")
    if not (collision or visual):
        raise InputError("collision, visual: expected at least one role to register, got both False")
    rgba: Any = _color(color)  # Any: pydrake's stubs match no numpy array
    mu = _friction(friction)
    if not plant.geometry_source_is_registered():
        if scene_graph is None:
            raise InputError(
                "scene_graph: expected a SceneGraph, since the plant is not registered as a geometry source, got None"
            )
        if not isinstance(scene_graph, SceneGraph):
            raise InputError(f"scene_graph: expected a pydrake SceneGraph or None, got {type(scene_graph).__name__}")
        plant.RegisterAsSourceForSceneGraph(scene_graph)
    elif scene_graph is not None and not isinstance(scene_graph, SceneGraph):
        raise InputError(f"scene_graph: expected a pydrake SceneGraph or None, got {type(scene_graph).__name__}")

    world = plant.world_body()
    ids: dict[str, dict[str, GeometryId]] = {}
    for o in obstacles:
        X_WO, shape = drake_pose(o), drake_shape(o)
        entry: dict[str, GeometryId] = {}
        if collision:
            entry["collision"] = plant.RegisterCollisionGeometry(world, X_WO, shape, o.name, mu)
        if visual:
            entry["visual"] = plant.RegisterVisualGeometry(world, X_WO, shape, o.name, rgba)
        ids[o.name] = entry
    return ids
