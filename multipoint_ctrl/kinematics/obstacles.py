"""Obstacles next to the arm and the closest points of its links to them (Pinocchio and Coal only).

The geometric ground of obstacle-driven virtual end-points: the paper defines a virtual end-point
as the point of the arm closest to an obstacle. This module gives

- obstacle specs, frozen validated dataclasses: :class:`Box`, :class:`Sphere`, :class:`Cylinder`,
  each with a name and a pose ``X_WO`` in the world;
- :class:`ObstacleScene`: a Pinocchio ``GeometryModel`` of the arm's collision shapes (from its URDF)
  plus the obstacles, attached to the universe, with one collision pair per (link geometry,
  obstacle); :meth:`ObstacleScene.closest_points` runs forward kinematics once per ``q`` and Coal's
  signed distance (``pin.computeDistances``) for every pair, and reports for each (link, obstacle)
  the signed distance, the closest point on the link (in the world and in the link's frame, where a
  :class:`~multipoint_ctrl.CompliancePoint` can be placed) and on the obstacle, and the separating
  normal;
- :func:`normal_task_frame`: the task rotation ``R_WT`` whose **y axis** is that normal.

The paper's scene (two boxes around link 3) is :func:`multipoint_ctrl.experiments.scenarios.paper_obstacles`.

The same obstacles go into Drake's SceneGraph through
``multipoint_ctrl.drake.obstacles.register_obstacles``; nothing here imports pydrake.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from ..core import validate as V
from ..core.points import check_rotation
from ..errors import DuplicateNameError, FrameNotFound, InputError, ShapeError
from .robot_model import RobotModel

__all__ = [
    "Obstacle",
    "Box",
    "Sphere",
    "Cylinder",
    "ClosestPoint",
    "ObstacleScene",
    "normal_task_frame",
    "parse_pose",
    "check_obstacles",
    "positive_length",
    "MESH_MODES",
    "GJK_TOLERANCE",
    "EPA_TOLERANCE",
]

#: How :class:`ObstacleScene` treats mesh collision geometry: "convex" replaces each mesh by its
#: convex hull (what Drake's distance queries use for meshes; GJK/EPA, signed), "mesh" keeps the
#: triangle surface (Coal's BVH; exact when separated, but a penetration only measures the
#: triangles that cut the obstacle, not the depth of the solid, and ~10x slower).
MESH_MODES = ("convex", "mesh")

#: Coal's GJK tolerance used for every pair (separated shapes). Coal's default (1e-6) leaves errors
#: of ~1e-6 m on curved shapes (cylinder); 1e-9 costs a few more iterations and nothing on boxes and
#: spheres.
GJK_TOLERANCE = 1e-9

#: Coal's EPA tolerance (penetrating shapes). At 1e-9, EPA on penetrating curved shapes (the Panda's
#: collision cylinders) fails now and then, depending on the warm start of the previous query:
#: ``min_distance = -DBL_MAX`` with garbage points, or a depth of -0.66 m for a 1 cm overlap; 1e-6
#: gave no failure on the same 4000 queries.
EPA_TOLERANCE = 1e-6


def _readonly(a) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


def _nearest_rotation(R: np.ndarray) -> np.ndarray:
    """The rotation closest to an (almost) rotation matrix ``R`` (SVD), so that every consumer
    (Pinocchio, Drake's strict ``RotationMatrix``) gets the same exactly orthonormal matrix.
    """
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def parse_pose(X_WO, name: str = "X_WO") -> np.ndarray:
    """A pose as a 4 x 4 homogeneous matrix.

    ``X_WO`` may be a 4 x 4 homogeneous matrix, a pair ``(R_WO, p_WO)`` (3 x 3 rotation, position
    [m]), a position ``p_WO`` alone (identity rotation), or a ``pinocchio.SE3``. The rotation must
    be proper (``R^T R = I`` within 1e-6, ``det R = +1``); it is then projected onto the nearest
    exact rotation.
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
    X = np.eye(4)
    X[:3, :3] = _nearest_rotation(R)
    X[:3, 3] = p
    return X


def _name(value, argument: str = "name") -> str:
    if not isinstance(value, str) or not value:
        raise InputError(f"{argument}: expected a non-empty string, got {value!r}")
    return value


def _pose_repr(X: np.ndarray) -> str:
    p = ", ".join(f"{v:.4g}" for v in X[:3, 3])
    if np.array_equal(X[:3, :3], np.eye(3)):
        return f"p_WO=({p})"
    return f"p_WO=({p}), R_WO={np.round(X[:3, :3], 4).tolist()}"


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
        raise NotImplementedError

    def _set_pose(self) -> None:
        object.__setattr__(self, "name", _name(self.name))
        object.__setattr__(self, "X_WO", _readonly(parse_pose(self.X_WO, "X_WO")))


def positive_length(value, argument: str) -> float:
    """``value`` as a positive finite length [m]; :class:`InputError` naming ``argument`` otherwise."""
    try:
        return V.positive_scalar(value, argument)
    except InputError as exc:
        raise InputError(f"{exc} [m]") from None


@dataclass(frozen=True, eq=False)
class Box(Obstacle):
    """A box centred at the origin of its frame O.

    Args:
        name: unique name of the obstacle.
        size: full side lengths ``(sx, sy, sz)`` along the axes of O [m], all positive.
        X_WO: pose of O in the world: 4 x 4 homogeneous matrix, ``(R_WO, p_WO)`` or ``p_WO``.
    """

    name: str
    size: np.ndarray
    X_WO: np.ndarray = field(default=(0.0, 0.0, 0.0))

    def __post_init__(self):
        self._set_pose()
        s = V.vector(self.size, "size", 3)
        if np.any(s <= 0):
            raise InputError(f"size: expected three positive side lengths (sx, sy, sz) [m], got {s.tolist()}")
        object.__setattr__(self, "size", _readonly(s))

    def coal_geometry(self) -> coal.Box:
        return coal.Box(*map(float, self.size))

    def __repr__(self) -> str:
        return f"Box({self.name!r}, size={tuple(float(v) for v in self.size)}, {_pose_repr(self.X_WO)})"


@dataclass(frozen=True, eq=False)
class Sphere(Obstacle):
    """A sphere centred at the origin of its frame O.

    Args:
        name: unique name of the obstacle.
        radius: radius [m], positive.
        X_WO: pose of O in the world: 4 x 4 homogeneous matrix, ``(R_WO, p_WO)`` or ``p_WO``.
    """

    name: str
    radius: float
    X_WO: np.ndarray = field(default=(0.0, 0.0, 0.0))

    def __post_init__(self):
        self._set_pose()
        object.__setattr__(self, "radius", positive_length(self.radius, "radius"))

    def coal_geometry(self) -> coal.Sphere:
        return coal.Sphere(self.radius)

    def __repr__(self) -> str:
        return f"Sphere({self.name!r}, radius={self.radius:.4g}, {_pose_repr(self.X_WO)})"


@dataclass(frozen=True, eq=False)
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
    X_WO: np.ndarray = field(default=(0.0, 0.0, 0.0))

    def __post_init__(self):
        self._set_pose()
        object.__setattr__(self, "radius", positive_length(self.radius, "radius"))
        object.__setattr__(self, "length", positive_length(self.length, "length"))

    def coal_geometry(self) -> coal.Cylinder:
        return coal.Cylinder(self.radius, self.length)

    def __repr__(self) -> str:
        return f"Cylinder({self.name!r}, radius={self.radius:.4g}, length={self.length:.4g}, {_pose_repr(self.X_WO)})"


def check_obstacles(obstacles, name: str = "obstacles") -> tuple[Obstacle, ...]:
    """``obstacles`` (one spec or a sequence of them) as a tuple of specs with distinct names."""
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


# ---------------------------------------------------------------------------------- task frame
def normal_task_frame(normal, reference=(0.0, 0.0, 1.0)) -> np.ndarray:
    """The task rotation ``R_WT`` whose **y axis** is the separating normal.

    Columns of ``R_WT`` are the task axes in world coordinates:

    - ``y_T = n / |n|``: along the normal (from the link towards the obstacle), the stiff axis;
    - ``z_T``: the part of ``reference`` orthogonal to ``n``, normalised (default: world z, so for
      a planar arm, whose normals lie in the plane, ``z_T`` is the world z axis and the "planar"
      rows (vx, vy, wz) of a :class:`~multipoint_ctrl.CompliancePoint` are tangent, normal and
      rotation in the plane, as the paper's ``x_v1, y_v1``);
    - ``x_T = y_T x z_T`` (right-handed), tangent to the obstacle.

    The result is continuous in ``n`` except where ``n`` is (anti)parallel to ``reference``
    (within 1e-6 in the sine of the angle): there no continuous choice exists and ``z_T`` is built
    from the world axis least aligned with ``n`` instead.

    Args:
        normal: a non-zero 3-vector (need not be unit).
        reference: a non-zero 3-vector, the preferred direction of ``z_T``.
    """
    n = V.vector(normal, "normal", 3)
    r = V.vector(reference, "reference", 3)
    nn, rn = float(np.linalg.norm(n)), float(np.linalg.norm(r))
    if not nn > 0:
        raise InputError("normal: expected a non-zero 3-vector, got [0, 0, 0]")
    if not rn > 0:
        raise InputError("reference: expected a non-zero 3-vector, got [0, 0, 0]")
    y = n / nn
    r = r / rn
    z = r - (r @ y) * y
    if np.linalg.norm(z) < 1e-6:
        r = np.eye(3)[int(np.argmin(np.abs(y)))]
        z = r - (r @ y) * y
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


# ---------------------------------------------------------------------------------- closest points
@dataclass(frozen=True, eq=False)
class ClosestPoint:
    """The closest points of one link and one obstacle at a configuration.

    Attributes:
        link: the link's body frame name (e.g. "link3"), a frame of the robot model.
        obstacle: the obstacle's name.
        distance: signed distance [m]: positive when separated, negative (minus the penetration
            depth) when they overlap.
        p_WP: the closest point P on the link, in the world [m].
        p_LP: the same point in the link's frame L [m]: the ``offset`` of a virtual end-point on
            frame ``link``.
        p_WQ: the closest point Q on the obstacle, in the world [m].
        normal_W: unit separating direction, from the link towards the obstacle, in the world:
            ``p_WQ - p_WP = distance * normal_W``; moving the link along ``-normal_W`` increases
            the distance.
        geometry: name of the link's collision geometry that realised the minimum (a link may have
            several).
    """

    link: str
    obstacle: str
    distance: float
    p_WP: np.ndarray
    p_LP: np.ndarray
    p_WQ: np.ndarray
    normal_W: np.ndarray
    geometry: str

    def task_frame(self, reference=(0.0, 0.0, 1.0)) -> np.ndarray:
        """:func:`normal_task_frame` of ``normal_W``: ``R_WT`` with its y axis along the normal."""
        return normal_task_frame(self.normal_W, reference)

    def __repr__(self) -> str:
        f = lambda a: "(" + ", ".join(f"{v:.4g}" for v in a) + ")"  # noqa: E731
        return (
            f"ClosestPoint(link={self.link!r}, obstacle={self.obstacle!r}, distance={self.distance:.6g}, "
            f"p_LP={f(self.p_LP)}, p_WP={f(self.p_WP)}, p_WQ={f(self.p_WQ)}, normal_W={f(self.normal_W)})"
        )


class ObstacleScene:
    """The arm's collision geometry and the obstacles, for Coal's signed distances through Pinocchio.

    Args:
        robot: the arm (:class:`~multipoint_ctrl.RobotModel`); it is copied (the scene runs its own
            forward kinematics, once per ``q``; ``scene.robot`` is the copy).
        obstacles: a sequence of :class:`Box`, :class:`Sphere`, :class:`Cylinder` with distinct
            names (may be empty: then there are no pairs and ``min_distance`` is ``inf``).
        links: names of the robot's link (body) frames whose collision geometry is paired with every
            obstacle; default: every link that has collision geometry, in the model's order
            (including links fixed to the base, e.g. the Panda's ``panda_link0``).
        collision_urdf: the URDF to read the collision geometry from (default ``robot.urdf_path``);
            it must describe the same links, e.g. example-robot-data's ``panda_collision.urdf``
            (spheres and cylinders) for the Panda instead of ``panda.urdf`` (STL meshes).
        meshes: "convex" (default: each mesh replaced by its convex hull, as Drake's distance
            queries do) or "mesh" (Coal's triangle surface; see :data:`MESH_MODES`).

    The geometry model is built with ``pin.buildGeomFromUrdf`` on the (possibly reduced) model of
    ``robot``, so geometry of locked joints (the Panda's fingers) rides on the joint they were
    merged into. Obstacles are geometry objects on the universe (joint 0, frame 0).

    Accuracy: box-box and box-sphere pairs are exact to ~1e-11 m (checked against Drake and a
    closed-form reference), cylinder pairs to ~1e-9 m in distance (GJK at :data:`GJK_TOLERANCE`).
    Drake's own box-box distance (FCL) is wrong by up to centimetres for boxes with parallel edges,
    as a planar arm next to upright boxes has: use this scene, not Drake's queries, for clearances.
    Cost: Coal itself takes ~0.2 us per pair; the Python around it ~4 us per (link, obstacle) pair
    (~100-150 us for the six-link arm and four obstacles).
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[Obstacle] = (),
        links: Sequence[str] | None = None,
        *,
        collision_urdf=None,
        meshes: str = "convex",
    ):
        if not isinstance(robot, RobotModel):
            raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
        self.obstacles = check_obstacles(obstacles)
        if meshes not in MESH_MODES:
            raise InputError(f"meshes: expected one of {', '.join(map(repr, MESH_MODES))}, got {meshes!r}")
        path = collision_urdf if collision_urdf is not None else robot.urdf_path
        if path is None:
            raise InputError(
                "robot: expected a RobotModel loaded from a URDF (robot.urdf_path set) or a collision_urdf, got neither"
            )
        if not isinstance(path, str | Path) or not Path(path).is_file():
            raise InputError(f"collision_urdf: expected an existing URDF file, got {path!r}")
        self.robot = robot.copy()
        self.collision_urdf = Path(path)
        self.meshes = meshes
        model = self.robot.model
        try:
            gm = pin.buildGeomFromUrdf(
                model, str(path), pin.GeometryType.COLLISION, package_dirs=list(self.robot.package_dirs)
            )
        except (RuntimeError, ValueError, OSError) as exc:
            raise InputError(
                f"collision_urdf: expected a URDF whose collision geometry Pinocchio can load "
                f"onto the robot's model, got {str(path)!r}: {exc}"
            ) from exc
        if meshes == "convex":
            for g in gm.geometryObjects:
                if isinstance(g.geometry, coal.BVHModelBase):
                    g.geometry.buildConvexRepresentation(False)
                    g.geometry = g.geometry.convex

        # link name -> indices of its geometry objects
        by_link: dict[str, list[int]] = {}
        for i, g in enumerate(gm.geometryObjects):
            by_link.setdefault(model.frames[g.parentFrame].name, []).append(i)
        available = [f.name for f in model.frames if f.name in by_link]
        if links is None:
            chosen = available
        else:
            if isinstance(links, str) or not isinstance(links, Sequence | tuple | list):
                raise InputError(f"links: expected a sequence of link names, got {links!r}")
            chosen = list(links)
            for i, ln in enumerate(chosen):
                if not isinstance(ln, str) or not model.existFrame(ln):
                    raise FrameNotFound(ln, self.robot.frame_names, f"links[{i}]")
                if ln not in by_link:
                    raise InputError(
                        f"links[{i}]: expected a link with collision geometry, got {ln!r}; "
                        f"links with collision geometry: {', '.join(available)}"
                    )
            dup = sorted({n for n in chosen if chosen.count(n) > 1})
            if dup:
                raise DuplicateNameError(f"links: expected distinct link names, got duplicates {dup}")
        clash = sorted({o.name for o in self.obstacles} & {g.name for g in gm.geometryObjects})
        if clash:
            raise DuplicateNameError(f"obstacles: expected names distinct from the robot's geometry names, got {clash}")
        self.links: tuple[str, ...] = tuple(chosen)
        self.available_links: tuple[str, ...] = tuple(available)

        obstacle_ids = [
            gm.addGeometryObject(pin.GeometryObject(o.name, 0, 0, o.pose, o.coal_geometry())) for o in self.obstacles
        ]
        # One group of collision pairs per (link, obstacle), each pair (link geometry, obstacle);
        # the pairs of a group are contiguous in the geometry model's list.
        pair_names: list[str] = []
        flipped: list[bool] = []
        self._pairs: list[tuple[str, str]] = []
        self._group_start: list[int] = []
        group_link: list[int] = []
        for li, ln in enumerate(self.links):
            for o, oid in zip(self.obstacles, obstacle_ids):
                self._group_start.append(len(pair_names))
                self._pairs.append((ln, o.name))
                group_link.append(li)
                for gid in by_link[ln]:
                    gm.addCollisionPair(pin.CollisionPair(gid, oid))
                    flipped.append(gm.collisionPairs[len(gm.collisionPairs) - 1].first != gid)
                    pair_names.append(gm.geometryObjects[gid].name)
        self._pair_geometry = pair_names
        self._flipped = np.array(flipped, dtype=bool)
        self._group_link = np.array(group_link, dtype=int)
        self._single = all(len(by_link[ln]) == 1 for ln in self.links)
        self._link_frames = [model.getFrameId(ln) for ln in self.links]
        self.geometry_model = gm
        self.geometry_data = pin.GeometryData(gm)
        for req in self.geometry_data.distanceRequests:
            req.gjk_tolerance = GJK_TOLERANCE
            req.epa_tolerance = EPA_TOLERANCE
        self._q: np.ndarray | None = None
        self._points: list[ClosestPoint] = []

    # ------------------------------------------------------------------ queries
    @property
    def pairs(self) -> list[tuple[str, str]]:
        """The (link, obstacle) pairs, in the order of :meth:`closest_points`."""
        return list(self._pairs)

    def closest_points(self, q) -> list[ClosestPoint]:
        """For every (link, obstacle) pair at ``q``, its closest points (see :class:`ClosestPoint`).

        Forward kinematics and Coal run once per ``q``; calling again with the same ``q`` returns
        the cached results. Order: links in the order of ``links``, for each link the obstacles in
        the order given (the order of :attr:`pairs`). A link with several collision geometries
        reports the one closest to the obstacle.
        """
        q = self.robot.check_q(q)
        if self._q is not None and np.array_equal(q, self._q):
            return list(self._points)
        robot, gm, gd = self.robot, self.geometry_model, self.geometry_data
        robot.update(q)
        pin.updateGeometryPlacements(robot.model, robot.data, gm, gd)
        pin.computeDistances(gm, gd)
        if not self._pairs:
            self._q, self._points = q.copy(), []
            return []
        raw = [(dr.min_distance, dr.getNearestPoint1(), dr.getNearestPoint2(), dr.normal) for dr in gd.distanceResults]
        d = np.array([r[0] for r in raw])
        p1 = np.array([r[1] for r in raw])
        p2 = np.array([r[2] for r in raw])
        n = np.array([r[3] for r in raw])
        f = self._flipped
        p_link = np.where(f[:, None], p2, p1)
        p_obst = np.where(f[:, None], p1, p2)
        n[f] *= -1.0
        if self._single:
            sel = np.arange(len(d))
        else:
            bounds = [*self._group_start, len(d)]
            sel = np.array([a + int(np.argmin(d[a:b])) for a, b in zip(bounds[:-1], bounds[1:])])
        d, p_link, p_obst, n = d[sel], p_link[sel], p_obst[sel], n[sel]
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        n = np.divide(n, norm, out=n, where=norm > 0)
        X_WL = [robot.data.oMf[i].homogeneous for i in self._link_frames]
        X_WL = np.array(X_WL)[self._group_link]
        R_WL, p_WL = X_WL[:, :3, :3], X_WL[:, :3, 3]
        p_LP = np.einsum("kji,kj->ki", R_WL, p_link - p_WL)
        for a in (p_link, p_LP, p_obst, n):
            a.setflags(write=False)
        geometry = self._pair_geometry
        out = [
            ClosestPoint(ln, on, float(d[g]), p_link[g], p_LP[g], p_obst[g], n[g], geometry[sel[g]])
            for g, (ln, on) in enumerate(self._pairs)
        ]
        self._q, self._points = q.copy(), out
        return list(out)

    def min_distance(self, q) -> float:
        """The smallest signed distance [m] over all (link, obstacle) pairs at ``q`` (``inf`` if none)."""
        return min((c.distance for c in self.closest_points(q)), default=float("inf"))

    def closest(self, q) -> ClosestPoint | None:
        """The (link, obstacle) pair of smallest signed distance at ``q`` (``None`` if there are no pairs)."""
        return min(self.closest_points(q), key=lambda c: c.distance, default=None)

    def __repr__(self) -> str:
        return (
            f"ObstacleScene({self.robot.name!r}, links={list(self.links)}, "
            f"obstacles={[o.name for o in self.obstacles]}, meshes={self.meshes!r})"
        )
