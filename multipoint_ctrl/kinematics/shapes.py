"""Obstacle specs: frozen, validated boxes, spheres and cylinders with a pose ``X_WO`` in the world.

Each spec gives its Coal collision geometry (:meth:`Obstacle.coal_geometry`); the same specs go
into :class:`~multipoint_ctrl.kinematics.obstacles.ObstacleScene` (Coal, through Pinocchio) and into
Drake's SceneGraph (``multipoint_ctrl.drake.obstacles.register_obstacles``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TypeAlias

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..core import validate as V
from ..core.points import check_rotation
from ..errors import InputError, ShapeError

__all__ = ["PoseLike", "Obstacle", "Box", "Sphere", "Cylinder", "parse_pose", "check_obstacles", "positive_length"]

#: A pose: a 4 x 4 homogeneous matrix, a pair ``(R_WO, p_WO)``, a position ``p_WO`` or a ``pinocchio.SE3``.
PoseLike: TypeAlias = Any

_ORIGIN = (0.0, 0.0, 0.0)


def _readonly(a: ArrayLike) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.setflags(write=False)
    return out


def _nearest_rotation(R: np.ndarray) -> np.ndarray:
    """The rotation closest to an (almost) rotation matrix ``R`` (SVD).

    Every consumer (Pinocchio, Drake's strict ``RotationMatrix``) then gets the same exactly
    orthonormal matrix.
    """
    U, _, Vt = np.linalg.svd(R)
    out: np.ndarray = U @ Vt
    return out


def parse_pose(X_WO: PoseLike, name: str = "X_WO") -> np.ndarray:
    """A pose as a 4 x 4 homogeneous matrix.

    ``X_WO`` may be a 4 x 4 homogeneous matrix, a pair ``(R_WO, p_WO)`` (3 x 3 rotation, position
    [m]), a position ``p_WO`` alone (identity rotation), or a ``pinocchio.SE3``. The rotation must
    be proper (``R^T R = I`` within 1e-6, ``det R = +1``); it is then projected onto the nearest
    exact rotation.

    Args:
        X_WO: the pose, in one of the forms above.
        name: the argument's name in error messages.

    Returns:
        The 4 x 4 homogeneous matrix (a new array).

    Raises:
        InputError: not a pose (e.g. a rotation that is not proper, a last row not [0, 0, 0, 1]).
        ShapeError: an array of another shape.
    """
    if isinstance(X_WO, pin.SE3):
        X_WO = X_WO.homogeneous
    if isinstance(X_WO, tuple | list) and len(X_WO) == 2:
        R = check_rotation(X_WO[0], f"{name}[0] (R_WO)")
        p = V.vector(X_WO[1], f"{name}[1] (p_WO)", 3)
    else:
        X = V.as_float_array(X_WO, name)
        if X.shape == (3,):
            R, p = np.eye(3), V.vector(X, name, 3)
        elif X.shape == (4, 4):
            V.check_finite(X, name)
            if np.max(np.abs(X[3] - [0.0, 0.0, 0.0, 1.0])) > 1e-12:
                raise InputError(
                    f"{name}: expected a homogeneous matrix with last row [0, 0, 0, 1], got {X[3].tolist()}"
                )
            R = check_rotation(X[:3, :3], f"{name} rotation block")
            p = X[:3, 3]
        else:
            raise ShapeError(name, "(4, 4) (homogeneous), (3,) (position) or a pair (R_WO (3, 3), p_WO (3,))", X.shape)
    out = np.eye(4)
    out[:3, :3] = _nearest_rotation(R)
    out[:3, 3] = p
    return out


def _name(value: object, argument: str = "name") -> str:
    if not isinstance(value, str) or not value:
        raise InputError(f"{argument}: expected a non-empty string, got {value!r}")
    return value


def _pose_repr(X: np.ndarray) -> str:
    p = ", ".join(f"{v:.4g}" for v in X[:3, 3])
    if np.array_equal(X[:3, :3], np.eye(3)):
        return f"p_WO=({p})"
    return f"p_WO=({p}), R_WO={np.round(X[:3, :3], 4).tolist()}"


def positive_length(value: object, argument: str) -> float:
    """``value`` as a positive finite length.

    Args:
        value: the length [m].
        argument: the argument's name in the error message.

    Returns:
        The length as a float [m].

    Raises:
        InputError: not a positive finite number (the message names ``argument`` and the unit).
    """
    try:
        return V.positive_scalar(value, argument)
    except InputError as exc:
        raise InputError(f"{exc} [m]") from None


class Obstacle:
    """Base of the obstacle specs: a named shape with a fixed pose ``X_WO`` in the world.

    Subclasses are frozen dataclasses; ``X_WO`` is stored as a read-only 4 x 4 homogeneous matrix.
    """

    name: str
    X_WO: np.ndarray

    @property
    def R_WO(self) -> np.ndarray:
        """Rotation of the obstacle frame O in the world (3 x 3)."""
        return self.X_WO[:3, :3]

    @property
    def p_WO(self) -> np.ndarray:
        """Position of the obstacle frame's origin in the world [m]."""
        return self.X_WO[:3, 3]

    @property
    def pose(self) -> pin.SE3:
        """``X_WO`` as a ``pinocchio.SE3``."""
        return pin.SE3(np.array(self.R_WO), np.array(self.p_WO))

    def coal_geometry(self) -> coal.CollisionGeometry:  # pragma: no cover - overridden
        """The shape as Coal collision geometry, in the obstacle's frame O."""
        raise NotImplementedError

    def _set(self, name: str, X_WO: PoseLike) -> None:
        object.__setattr__(self, "name", _name(name))
        object.__setattr__(self, "X_WO", _readonly(parse_pose(X_WO, "X_WO")))


@dataclass(frozen=True, eq=False, init=False)
class Box(Obstacle):
    """A box centred at the origin of its frame O.

    Args:
        name: unique name of the obstacle.
        size: full side lengths ``(sx, sy, sz)`` along the axes of O [m], all positive.
        X_WO: pose of O in the world: 4 x 4 homogeneous matrix, ``(R_WO, p_WO)`` or ``p_WO``.
    """

    name: str
    size: np.ndarray
    X_WO: np.ndarray

    def __init__(self, name: str, size: ArrayLike, X_WO: PoseLike = _ORIGIN) -> None:
        self._set(name, X_WO)
        s = V.vector(size, "size", 3)
        if np.any(s <= 0):
            raise InputError(f"size: expected three positive side lengths (sx, sy, sz) [m], got {s.tolist()}")
        object.__setattr__(self, "size", _readonly(s))

    def coal_geometry(self) -> coal.Box:
        """The box as a ``coal.Box``."""
        return coal.Box(*map(float, self.size))

    def __repr__(self) -> str:
        return f"Box({self.name!r}, size={tuple(float(v) for v in self.size)}, {_pose_repr(self.X_WO)})"


@dataclass(frozen=True, eq=False, init=False)
class Sphere(Obstacle):
    """A sphere centred at the origin of its frame O.

    Args:
        name: unique name of the obstacle.
        radius: radius [m], positive.
        X_WO: pose of O in the world: 4 x 4 homogeneous matrix, ``(R_WO, p_WO)`` or ``p_WO``.
    """

    name: str
    radius: float
    X_WO: np.ndarray

    def __init__(self, name: str, radius: float, X_WO: PoseLike = _ORIGIN) -> None:
        self._set(name, X_WO)
        object.__setattr__(self, "radius", positive_length(radius, "radius"))

    def coal_geometry(self) -> coal.Sphere:
        """The sphere as a ``coal.Sphere``."""
        return coal.Sphere(self.radius)

    def __repr__(self) -> str:
        return f"Sphere({self.name!r}, radius={self.radius:.4g}, {_pose_repr(self.X_WO)})"


@dataclass(frozen=True, eq=False, init=False)
class Cylinder(Obstacle):
    """A cylinder centred at the origin of its frame O, its axis along O's z axis.

    Args:
        name: unique name of the obstacle.
        radius: radius [m], positive.
        length: full length along z [m], positive.
        X_WO: pose of O in the world: 4 x 4 homogeneous matrix, ``(R_WO, p_WO)`` or ``p_WO``.
    """

    name: str
    radius: float
    length: float
    X_WO: np.ndarray

    def __init__(self, name: str, radius: float, length: float, X_WO: PoseLike = _ORIGIN) -> None:
        self._set(name, X_WO)
        object.__setattr__(self, "radius", positive_length(radius, "radius"))
        object.__setattr__(self, "length", positive_length(length, "length"))

    def coal_geometry(self) -> coal.Cylinder:
        """The cylinder as a ``coal.Cylinder``."""
        return coal.Cylinder(self.radius, self.length)

    def __repr__(self) -> str:
        return f"Cylinder({self.name!r}, radius={self.radius:.4g}, length={self.length:.4g}, {_pose_repr(self.X_WO)})"


def check_obstacles(obstacles: Obstacle | Sequence[Obstacle], name: str = "obstacles") -> tuple[Obstacle, ...]:
    """``obstacles`` as a tuple of specs with distinct names.

    Args:
        obstacles: one spec or a sequence of them.
        name: the argument's name in error messages.

    Returns:
        The specs, in the order given.

    Raises:
        InputError: not a spec or a sequence of specs.
        DuplicateNameError: two specs of the same name.
    """
    if isinstance(obstacles, Obstacle):
        obstacles = (obstacles,)
    if isinstance(obstacles, str) or not isinstance(obstacles, Sequence | tuple | list):
        raise InputError(f"{name}: expected a sequence of Box, Sphere or Cylinder, got {type(obstacles).__name__}")
    out = tuple(obstacles)
    for i, o in enumerate(out):
        if not isinstance(o, Obstacle):
            raise InputError(f"{name}[{i}]: expected a Box, Sphere or Cylinder, got {type(o).__name__}")
    V.distinct_names((o.name for o in out), name, "obstacle names")
    return out
