"""Points and outward normals on the surface of an arm's links: samples of their collision geometry.

The links' collision geometry comes from a URDF through Pinocchio (``pin.buildGeomFromUrdf(...,
pin.COLLISION)``, Coal shapes). Each link's surface, the union of its shapes, is sampled at a
given spacing: random points on every shape (area-weighted), those inside another shape of the
same link dropped (they are not on the union's surface), then thinned to one point per cube of
side ``spacing``. Points and normals are stored in the frame of the link's parent **joint**, so that
every sample of a joint moves with that joint's placement and Jacobian.

Shapes: Coal's sphere, cylinder, capsule and box exactly; a mesh (or a Coal convex) by its convex
hull, as Drake's contact and distance queries treat meshes.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull

from ..errors import DuplicateNameError, FrameNotFound, InputError
from .robot_model import RobotModel

__all__ = ["LinkSurfaces", "sample_link_surfaces", "Shape"]

#: Random points drawn per ``spacing^2`` of area before thinning (enough to fill every cube).
_OVERSAMPLE = 6.0
#: A point counts as inside another shape when it is deeper than this [m].
_INSIDE = 1e-6


@dataclass(frozen=True, eq=False)
class Shape:
    """One convex shape in its parent joint's frame: ``kind`` and the parameters to test a point.

    Attributes:
        kind: "sphere", "cylinder", "capsule", "box" or "hull".
        X_JG: the shape's placement in the joint frame (4 x 4).
        size: radius (sphere); radius, half length (cylinder, capsule); half sides (box); unused (hull).
        planes: the hull's facets ``a . x + b <= 0`` inside (k x 4, shape frame), hull only.
    """

    kind: str
    X_JG: np.ndarray
    size: np.ndarray
    planes: np.ndarray

    def depth(self, p_J: np.ndarray) -> np.ndarray:
        """For points ``p_J`` (N x 3, joint frame): positive where inside the shape (a lower bound of the depth [m])."""
        R, t = self.X_JG[:3, :3], self.X_JG[:3, 3]
        x = (p_J - t) @ R  # shape frame
        s = self.size
        if self.kind == "sphere":
            out: np.ndarray = s[0] - np.linalg.norm(x, axis=1)
        elif self.kind == "cylinder":
            out = np.minimum(s[0] - np.hypot(x[:, 0], x[:, 1]), s[1] - np.abs(x[:, 2]))
        elif self.kind == "capsule":
            z = np.clip(x[:, 2], -s[1], s[1])
            out = s[0] - np.linalg.norm(x - np.column_stack([np.zeros_like(z), np.zeros_like(z), z]), axis=1)
        elif self.kind == "box":
            out = np.min(s - np.abs(x), axis=1)
        else:
            out = -np.max(x @ self.planes[:, :3].T + self.planes[:, 3], axis=1)
        return out


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def _disc(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    rho, phi = radius * np.sqrt(rng.uniform(size=n)), rng.uniform(0.0, 2 * np.pi, n)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi)])


def _sample_shape(
    geometry: object, rng: np.random.Generator, density: float, name: str
) -> tuple[np.ndarray, np.ndarray, str, np.ndarray, np.ndarray]:
    """Points and outward normals (shape frame) on one Coal shape, ``density`` points per m^2.

    Returns ``(points, normals, kind, size, planes)``.
    """
    empty = np.zeros((0, 4))
    if isinstance(geometry, coal.Sphere):
        r = float(geometry.radius)
        n = _unit(rng, max(8, int(density * 4 * np.pi * r**2)))
        return r * n, n, "sphere", np.array([r]), empty
    if isinstance(geometry, coal.Cylinder | coal.Capsule):
        r, h = float(geometry.radius), float(geometry.halfLength)
        capsule = isinstance(geometry, coal.Capsule)
        side = max(8, int(density * 2 * np.pi * r * 2 * h))
        phi, z = rng.uniform(0.0, 2 * np.pi, side), rng.uniform(-h, h, side)
        pts = [np.column_stack([r * np.cos(phi), r * np.sin(phi), z])]
        nrm = [np.column_stack([np.cos(phi), np.sin(phi), np.zeros(side)])]
        if capsule:
            u = _unit(rng, max(8, int(density * 4 * np.pi * r**2)))
            shift = np.where(u[:, 2:] >= 0, h, -h) * np.array([0.0, 0.0, 1.0])
            pts.append(r * u + shift)
            nrm.append(u)
        else:
            for sign in (1.0, -1.0):
                m = max(4, int(density * np.pi * r**2))
                xy = _disc(rng, m, r)
                pts.append(np.column_stack([xy, np.full(m, sign * h)]))
                nrm.append(np.tile([0.0, 0.0, sign], (m, 1)))
        kind = "capsule" if capsule else "cylinder"
        return np.vstack(pts), np.vstack(nrm), kind, np.array([r, h]), empty
    if isinstance(geometry, coal.Box):
        hs = np.asarray(geometry.halfSide, dtype=float)
        pts, nrm = [], []
        for axis in range(3):
            a, b = [i for i in range(3) if i != axis]
            m = max(4, int(density * 4 * hs[a] * hs[b]))
            for sign in (1.0, -1.0):
                p = np.empty((m, 3))
                p[:, axis] = sign * hs[axis]
                p[:, a] = rng.uniform(-hs[a], hs[a], m)
                p[:, b] = rng.uniform(-hs[b], hs[b], m)
                pts.append(p)
                nrm.append(np.tile(np.eye(3)[axis] * sign, (m, 1)))
        return np.vstack(pts), np.vstack(nrm), "box", hs, empty
    if isinstance(geometry, coal.BVHModelBase | coal.ConvexBase):
        raw = geometry.vertices() if isinstance(geometry, coal.BVHModelBase) else geometry.points()
        hull = ConvexHull(np.asarray(raw, dtype=float))
        tri = hull.points[hull.simplices]  # k x 3 x 3
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        m = max(16, int(density * area.sum()))
        face = rng.choice(len(tri), size=m, p=area / area.sum())
        u, w = rng.uniform(size=m), rng.uniform(size=m)
        flip = u + w > 1.0
        u[flip], w[flip] = 1.0 - u[flip], 1.0 - w[flip]
        t = tri[face]
        pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + w[:, None] * (t[:, 2] - t[:, 0])
        nrm = hull.equations[face, :3]
        return pts, nrm, "hull", np.zeros(0), hull.equations
    raise InputError(
        f"collision_urdf: expected spheres, cylinders, capsules, boxes or meshes, got {type(geometry).__name__} "
        f"in geometry {name!r}"
    )


def _thin(points: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of one point per cube of side ``spacing`` (the first one drawn in each)."""
    cells = np.floor(points / spacing).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    return np.sort(first)


@dataclass(frozen=True, eq=False)
class LinkSurfaces:
    """Surface samples of the links, in their parent joints' frames.

    Attributes:
        links: the links (body frame names), in the model's order.
        link_frame: each link's frame index in the robot model.
        link_joint: each link's parent joint index (1.. the first moving joint).
        points_J: every sample, in its link's parent joint frame [m] (N x 3).
        normals_J: the outward unit normal at each sample, same frame (N x 3).
        link_of: each sample's index into ``links`` (N,).
        shapes: each link's convex shapes (joint frame), for inside tests.
        spacing: the thinning cube's side [m].
    """

    links: tuple[str, ...]
    link_frame: tuple[int, ...]
    link_joint: tuple[int, ...]
    points_J: np.ndarray
    normals_J: np.ndarray
    link_of: np.ndarray
    shapes: tuple[tuple[Shape, ...], ...]
    spacing: float

    @property
    def size(self) -> int:
        """Number of samples."""
        return int(self.points_J.shape[0])

    def of_link(self, link: str) -> np.ndarray:
        """Indices of the samples of ``link``."""
        return np.flatnonzero(self.link_of == self.links.index(link))


def sample_link_surfaces(
    robot: RobotModel,
    *,
    collision_urdf: str | os.PathLike[str] | None = None,
    links: Sequence[str] | None = None,
    spacing: float = 0.01,
    seed: int = 0,
    thin: bool = True,
) -> LinkSurfaces:
    """Sample the surface of each link's collision geometry (see the module's docstring).

    Args:
        robot: the arm.
        collision_urdf: the URDF with the collision geometry (default ``robot.urdf_path``), e.g.
            example-robot-data's ``panda_collision.urdf`` (spheres and cylinders, what Drake's
            contact uses) for the Panda.
        links: the links to sample; default every link with collision geometry that moves (parent
            joint other than the universe).
        spacing: the side of the thinning cube [m]: neighbouring samples are ``spacing`` to
            ``sqrt(3) spacing`` apart.
        seed: the random generator's seed (the samples are reproducible).
        thin: False keeps every random point (``spacing^2`` sets their density only), e.g. to draw
            contact points that are not on the thinned grid.

    Raises:
        InputError: no URDF, a URDF Pinocchio cannot load, a shape this module does not sample, an
            unknown link or one without collision geometry, a non-positive spacing.
    """
    if not isinstance(robot, RobotModel):
        raise InputError(f"robot: expected a RobotModel, got {type(robot).__name__}")
    if not (isinstance(spacing, int | float) and 0.0 < float(spacing) < 1.0):
        raise InputError(f"spacing: expected a length in (0, 1) m, got {spacing!r}")
    path = collision_urdf if collision_urdf is not None else robot.urdf_path
    if path is None or not Path(path).is_file():
        raise InputError(f"collision_urdf: expected an existing URDF file (or robot.urdf_path), got {path!r}")
    model = robot.model
    try:
        gm = pin.buildGeomFromUrdf(model, str(path), pin.GeometryType.COLLISION, package_dirs=robot.package_dirs)
    except (RuntimeError, ValueError, OSError) as exc:
        raise InputError(
            f"collision_urdf: expected a URDF whose collision geometry Pinocchio can load, got {path}: {exc}"
        ) from exc
    by_link: dict[str, list[pin.GeometryObject]] = {}
    for g in gm.geometryObjects:
        by_link.setdefault(model.frames[g.parentFrame].name, []).append(g)
    moving = [f.name for f in model.frames if f.name in by_link and by_link[f.name][0].parentJoint > 0]
    if links is None:
        chosen = moving
    else:
        if isinstance(links, str):
            raise InputError(f"links: expected a sequence of link names, got {links!r}")
        chosen = list(links)
        for i, name in enumerate(chosen):
            if not isinstance(name, str) or not model.existFrame(name):
                raise FrameNotFound(name, robot.frame_names, f"links[{i}]")
            if name not in moving:
                raise InputError(f"links[{i}]: expected a moving link with collision geometry ({moving}), got {name!r}")
        if len(set(chosen)) != len(chosen):
            raise DuplicateNameError(f"links: expected distinct link names, got {chosen}")
        chosen = [n for n in moving if n in chosen]
    rng = np.random.default_rng(seed)
    density = _OVERSAMPLE / float(spacing) ** 2
    all_p, all_n, all_l, shapes_of = [], [], [], []
    for li, name in enumerate(chosen):
        parts, shapes = [], []
        for g in by_link[name]:
            p_G, n_G, kind, size, planes = _sample_shape(g.geometry, rng, density, g.name)
            X = g.placement.homogeneous  # geometry in its parent joint's frame
            R, t = X[:3, :3], X[:3, 3]
            parts.append((p_G @ R.T + t, n_G @ R.T))
            shapes.append(Shape(kind, X, size, planes))
        keep_p, keep_n = [], []
        for k, (p, n) in enumerate(parts):
            outside = np.ones(len(p), dtype=bool)
            for j, shape in enumerate(shapes):
                if j != k:
                    outside &= shape.depth(p) <= _INSIDE
            keep_p.append(p[outside])
            keep_n.append(n[outside])
        p, n = np.vstack(keep_p), np.vstack(keep_n)
        if thin:
            idx = _thin(p, float(spacing))
            p, n = p[idx], n[idx]
        all_p.append(p)
        all_n.append(n)
        all_l.append(np.full(len(p), li))
        shapes_of.append(tuple(shapes))
    points = np.vstack(all_p) if all_p else np.zeros((0, 3))
    normals = np.vstack(all_n) if all_n else np.zeros((0, 3))
    for a in (points, normals):
        a.setflags(write=False)
    link_of = np.concatenate(all_l) if all_l else np.zeros(0, dtype=int)
    link_of.setflags(write=False)
    return LinkSurfaces(
        tuple(chosen),
        tuple(model.getFrameId(n) for n in chosen),
        tuple(int(by_link[n][0].parentJoint) for n in chosen),
        points,
        normals,
        link_of,
        tuple(shapes_of),
        float(spacing),
    )
