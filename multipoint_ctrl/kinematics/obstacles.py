"""The closest points of an arm's links to obstacles: :class:`ObstacleScene` (Coal through Pinocchio).

The geometric ground of obstacle-driven virtual end-points: the paper defines a virtual end-point
as the point of the arm closest to an obstacle. This module gives

- :class:`ObstacleScene`: a Pinocchio ``GeometryModel`` of the arm's collision shapes (from its URDF)
  plus the obstacles, attached to the universe, with one collision pair per (link geometry,
  obstacle); :meth:`ObstacleScene.closest_points` runs forward kinematics once per ``q`` and Coal's
  signed distance (``pin.computeDistances``) for every pair, and reports for each (link, obstacle)
  the signed distance, the closest point on the link (in the world and in the link's frame, where a
  :class:`~multipoint_ctrl.CompliancePoint` can be placed) and on the obstacle, and the separating
  normal (:class:`ClosestPoint`);
- :func:`normal_task_frame`: the task rotation ``R_WT`` whose **y axis** is that normal.

The obstacle specs (:class:`Box`, :class:`Sphere`, :class:`Cylinder`) live in
:mod:`multipoint_ctrl.kinematics.shapes` and are importable from here too. The paper's scene (two
boxes around link 3) is :func:`multipoint_ctrl.apps.scenarios.paper_obstacles`. The same
obstacles go into Drake's SceneGraph through ``multipoint_ctrl.drake.obstacles.register_obstacles``;
nothing here imports pydrake.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..core import validate as V
from ..errors import DuplicateNameError, FrameNotFound, InputError
from .robot_model import RobotModel
from .shapes import Box, Cylinder, Obstacle, PoseLike, Sphere, check_obstacles, parse_pose, positive_length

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
    "PoseLike",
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


# ---------------------------------------------------------------------------------- task frame
def normal_task_frame(normal: ArrayLike, reference: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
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

    Returns:
        ``R_WT`` (3 x 3), columns ``x_T, y_T, z_T``.

    Raises:
        InputError: a zero ``normal`` or ``reference``.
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

    def task_frame(self, reference: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
        """:func:`normal_task_frame` of ``normal_W``: ``R_WT`` with its y axis along the normal.

        Args:
            reference: the preferred direction of the task z axis (default world z).

        Returns:
            ``R_WT`` (3 x 3).
        """
        return normal_task_frame(self.normal_W, reference)

    def __repr__(self) -> str:
        def f(a: np.ndarray) -> str:
            return "(" + ", ".join(f"{v:.4g}" for v in a) + ")"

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
    """

    def __init__(
        self,
        robot: RobotModel,
        obstacles: Sequence[Obstacle] = (),
        links: Sequence[str] | None = None,
        *,
        collision_urdf: str | Path | None = None,
        meshes: str = "convex",
    ) -> None:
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
        available = [n for n in self.robot.frame_names if n in by_link]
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
            for o, oid in zip(self.obstacles, obstacle_ids, strict=True):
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
        self._link_frames = [self.robot.frame_id(ln, frame_type="body") for ln in self.links]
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

    def closest_points(self, q: ArrayLike) -> list[ClosestPoint]:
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
            sel = np.array([a + int(np.argmin(d[a:b])) for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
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

    def min_distance(self, q: ArrayLike) -> float:
        """The smallest signed distance [m] over all (link, obstacle) pairs at ``q`` (``inf`` if none)."""
        return min((c.distance for c in self.closest_points(q)), default=float("inf"))

    def closest(self, q: ArrayLike) -> ClosestPoint | None:
        """The (link, obstacle) pair of smallest signed distance at ``q`` (``None`` if there are no pairs)."""
        return min(self.closest_points(q), key=lambda c: c.distance, default=None)

    def __repr__(self) -> str:
        return (
            f"ObstacleScene({self.robot.name!r}, links={list(self.links)}, "
            f"obstacles={[o.name for o in self.obstacles]}, meshes={self.meshes!r})"
        )
